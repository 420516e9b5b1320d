"""In-sample cells: a sweep cell whose predictor or policy was trained on recordings the
cell's episodes replay.

Per cell (predictor × policy × variant) and per side the evaluation recordings (the
sweep's data with the cell's ``recording`` selection) are compared with the model's
training recordings by content hash (:func:`thor_sim.data.provenance.check_sample`): a
renamed copy of a training recording is in-sample too. Each side is ``out-of-sample``,
``in-sample`` (with the overlapping recordings), ``unknown`` (saved before training
recordings were recorded) or ``n/a`` (nothing trained: baselines, scripted policies,
plugins); the cell's mark combines both (:func:`thor_sim.data.provenance.combine_samples`).
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

from agents.experiments.sweep.cells import Cell
from agents.policy_files.metadata import policy_training_recordings
from envs.in_sample import NOT_TRAINED, evaluation_refs, sample_of, training_refs
from thor_sim.data.provenance import (
    IN_SAMPLE,
    NOT_APPLICABLE_CHECK,
    UNKNOWN,
    RecordingRef,
    SampleCheck,
    combine_samples,
)

logger = logging.getLogger(__name__)

SAMPLE_COLUMNS: Final[tuple[str, ...]] = (
    "sample",
    "predictor_sample",
    "policy_sample",
    "in_sample_recordings",
)
"""The columns of summary.csv (and the keys of a summary row) that mark a cell."""
IN_SAMPLE_MARK: Final[str] = "[in-sample]"
"""The mark of an in-sample cell in the console table, report.md and report.html."""
IN_SAMPLE_LEGEND: Final[str] = (
    f"{IN_SAMPLE_MARK}: the cell's predictor or policy was trained on recordings its "
    "episodes replay (compared by content hash): its figures are not out-of-sample "
    "(summary.csv: sample, in_sample_recordings)"
)
"""The one-line legend shown under a table with an in-sample cell."""
PAIR_SAMPLE_COLUMNS: Final[tuple[str, ...]] = ("sample", "in_sample_recordings")
"""The columns of paired.csv that mark a pair (in-sample when either cell is)."""


def policy_training(policy_json: Path | None) -> tuple[RecordingRef, ...] | None | object:
    """What a policy was trained on: ``n/a`` (a sentinel) without a ``policy.json``,
    else :func:`agents.policy_files.metadata.policy_training_recordings` of it."""
    if policy_json is None:
        return NOT_TRAINED
    return policy_training_recordings(policy_json)


@dataclass(frozen=True)
class CellSample:
    """The marks of one cell.

    Attributes:
        predictor: the predictor's check against the cell's evaluation recordings.
        policy: the policy's check.
    """

    predictor: SampleCheck = NOT_APPLICABLE_CHECK
    policy: SampleCheck = NOT_APPLICABLE_CHECK

    @property
    def cell(self) -> SampleCheck:
        """The cell's mark: in-sample when either side is."""
        return combine_samples(self.predictor, self.policy)

    def columns(self) -> dict[str, str]:
        """The :data:`SAMPLE_COLUMNS` of the cell's summary row."""
        return {
            "sample": self.cell.status,
            "predictor_sample": self.predictor.status,
            "policy_sample": self.policy.status,
            "in_sample_recordings": ";".join(self.cell.overlap),
        }


def marked(row: Mapping[str, Any], name: str) -> str:
    """``name`` with :data:`IN_SAMPLE_MARK` appended when the summary ``row`` is in-sample."""
    return f"{name} {IN_SAMPLE_MARK}" if row.get("sample") == IN_SAMPLE else name


def any_in_sample(rows: Sequence[Mapping[str, Any]]) -> bool:
    """Whether any summary (or paired) row is marked in-sample."""
    return any(row.get("sample") == IN_SAMPLE for row in rows)


def pair_columns(a: CellSample | None, b: CellSample | None) -> dict[str, str]:
    """The :data:`PAIR_SAMPLE_COLUMNS` of a pair of cells (in-sample when either is)."""
    both = combine_samples(*(s.cell for s in (a, b) if s is not None))
    return {"sample": both.status, "in_sample_recordings": ";".join(both.overlap)}


def cell_samples(
    cells: Sequence[Cell],
    recordings: Mapping[str, Sequence[Any]],
    predictors: Mapping[str, Any],
    policies: Mapping[str, tuple[RecordingRef, ...] | None | object],
) -> dict[Cell, CellSample]:
    """The marks of every cell.

    Args:
        cells: (predictor, policy label, variant) cells.
        recordings: variant → the recordings its episodes draw from (``""``: no variant).
        predictors: predictor spec → the loaded predictor.
        policies: policy label → :func:`policy_training` of it.
    """
    out: dict[Cell, CellSample] = {}
    for cell in cells:
        pred, label, variant = cell
        refs = evaluation_refs(recordings[variant])
        out[cell] = CellSample(
            predictor=sample_of(training_refs(predictors[pred]), refs),
            policy=sample_of(policies[label], refs),
        )
    return out


def warn_in_sample(samples: Mapping[Cell, CellSample], *, allowed: bool, source: str) -> list[str]:
    """Log one warning per in-sample cell (none when ``allowed``: the sweep's
    ``allow_in_sample: true``) and one note per model whose training recordings are
    unknown; returns the warning lines."""
    lines: list[str] = []
    noted: set[tuple[str, str]] = set()
    for (pred, label, variant), sample in samples.items():
        sides = [("predictor", pred, sample.predictor), ("policy", label, sample.policy)]
        for side, name, check in sides:
            if check.status == UNKNOWN and (side, name) not in noted:
                noted.add((side, name))
                logger.warning(
                    "%s: %s %r: training recordings unknown (saved before thor-sim recorded "
                    "them): its cells cannot be marked in- or out-of-sample",
                    source,
                    side,
                    name,
                )
        if allowed or sample.cell.status != IN_SAMPLE:
            continue
        cell = "/".join(x for x in (pred, label, variant) if x)
        which = " and ".join(
            f"{side} {name!r}" for side, name, check in sides if check.status == IN_SAMPLE
        )
        line = (
            f"{source}: cell {cell} is in-sample: {which} trained on evaluation "
            f"recording(s) {sample.cell.names()} (marked in-sample; `allow_in_sample: true` "
            "accepts it)"
        )
        logger.warning("%s", line)
        lines.append(line)
    return lines


def policy_json_of(spec: str) -> Path | None:
    """The ``policy.json`` of a trained policy spec (``DIR``, ``DIR/model.zip`` or a
    shipped policy's name); None for scripted and plugin policies."""
    from agents.policy_files.shipped import SHIPPED_POLICIES, shipped_policy_dir
    from agents.registry import is_policy_path

    if spec in SHIPPED_POLICIES:
        path = shipped_policy_dir(spec)
    elif is_policy_path(spec):
        path = Path(spec)
    else:
        return None
    meta = path / "policy.json" if path.is_dir() else path.parent / "policy.json"
    return meta if meta.is_file() else None


def evaluation_sample(config: Any, predictor: Any, policy_spec: str | None) -> CellSample:
    """The marks of one policy driven with ``predictor`` on ``config``'s recordings (its
    data and ``recording`` selection); ``policy_spec`` None: the policy side is ``n/a``."""
    from envs.sources import get_recordings, select_recordings

    recordings = select_recordings(get_recordings(config.data), config.recording)
    refs = evaluation_refs(recordings)
    policy = NOT_TRAINED if policy_spec is None else policy_training(policy_json_of(policy_spec))
    return CellSample(
        predictor=sample_of(training_refs(predictor), refs), policy=sample_of(policy, refs)
    )


def warn_evaluation(sample: CellSample, *, policy: str, predictor: str, where: str) -> None:
    """The warnings of :func:`warn_in_sample` for one evaluated policy (``policy eval``,
    ``compare-forecasts``)."""
    warn_in_sample({(predictor, policy, ""): sample}, allowed=False, source=where)
