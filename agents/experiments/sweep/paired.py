"""Paired comparisons of sweep cells: every cell against a reference cell on the same
seeded episodes, and ``paired.csv``.

Episode i of every cell resets with the same seed, so cells are compared pair by pair:
for each metric registered with ``paired=True``
(:func:`thor_sim.metrics.registry.paired_metrics`) the pairs are the episodes where both sides
finished (``status == "ok"``) and the metric is defined on both (e.g. ``time_to_goal``
only where both episodes reached the goal). For each comparison:

- ``mean_difference``: mean over the pairs of ``cell - reference`` (booleans as 0/1);
- ``ci_low``, ``ci_high``: 95 % percentile paired-bootstrap interval of that mean
  (:data:`N_RESAMPLES` resamples of the pairs; the generator is seeded from the sweep seed
  and the comparison's names, so adding a cell changes no other interval);
- binary metrics (``kind="binary"``): ``n01`` (reference false, cell true), ``n10`` (reference true, cell
  false) and the exact McNemar p-value, a two-sided binomial test of n01 against
  n01 + n10 at 1/2 (1 when there is no discordant pair); ``p_holm`` is that p-value
  Holm-adjusted over every McNemar test reported (each unordered pair of cells is
  compared once); ``pairs_needed`` the paired
  episodes a significant result would need at the observed discordant rates
  (:func:`mcnemar_pairs_needed`; empty when the rates are equal).

The statistics themselves are :mod:`thor_sim.metrics.paired_stats`. Each cell × reference
pair has a plain verdict decided by collision
(:mod:`agents.experiments.sweep.verdict`): ``verdict`` (its label) and ``verdict_text`` (the sentence)
on every row of that pair in ``paired.csv``.
"""

from __future__ import annotations

import csv
import hashlib
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np

from agents.experiments.sweep.config import Cell, SweepConfig
from agents.experiments.sweep.provenance_check import CellSample, pair_columns
from thor_sim.metrics.paired_stats import (
    CONFIDENCE,
    N_RESAMPLES,
    holm,
    mcnemar_exact,
    mcnemar_pairs_needed,
    paired_bootstrap_ci,
)
from thor_sim.metrics.registry import binary_metrics, paired_metrics

__all__ = [
    "CONFIDENCE",
    "CSV_COLUMNS",
    "N_RESAMPLES",
    "PAIR_COLUMNS",
    "Comparison",
    "compare",
    "comparison_seed",
    "holm",
    "mcnemar_exact",
    "mcnemar_pairs_needed",
    "paired_bootstrap_ci",
    "paired_comparisons",
    "write_paired_csv",
]

PAIR_COLUMNS: Final[tuple[str, ...]] = (
    "predictor",
    "policy",
    "variant",
    "reference_predictor",
    "reference_policy",
    "reference_variant",
)
"""The columns of paired.csv that name a comparison's cell and reference."""
CSV_COLUMNS: Final[tuple[str, ...]] = (
    *PAIR_COLUMNS,
    "metric",
    "n_pairs",
    "n_excluded",
    "mean_cell",
    "mean_reference",
    "mean_difference",
    "ci_low",
    "ci_high",
    "n01",
    "n10",
    "p_value",
    "p_holm",
    "pairs_needed",
    "sample",
    "in_sample_recordings",
    "verdict",
    "verdict_text",
)


@dataclass(frozen=True)
class Comparison:
    """One cell against its reference on one metric.

    ``n_pairs`` pairs were usable, ``n_excluded`` episodes of the sweep were not (a failed
    side or an undefined value). Means, bounds and p-values are None when ``n_pairs`` is 0;
    ``n01``/``n10``/``p_value``/``p_holm`` are None for continuous metrics.
    """

    cell: Cell
    reference: Cell
    metric: str
    n_pairs: int
    n_excluded: int
    mean_cell: float | None
    mean_reference: float | None
    mean_difference: float | None
    ci_low: float | None
    ci_high: float | None
    n01: int | None = None
    n10: int | None = None
    p_value: float | None = None
    p_holm: float | None = None

    @property
    def binary(self) -> bool:
        return self.metric in binary_metrics()

    @property
    def pairs_needed(self) -> int | None:
        """Binary metrics: paired episodes a McNemar test would need at the observed
        discordant rates (:func:`mcnemar_pairs_needed`; α 0.05, power 0.8); None for
        continuous metrics, no pairs, or equal rates."""
        if self.n01 is None or self.n10 is None or self.n_pairs == 0:
            return None
        return mcnemar_pairs_needed(self.n01, self.n10, self.n_pairs)

    def row(self) -> dict[str, Any]:
        """The ``paired.csv`` row (None → empty cell)."""
        (pred, pol, var), (rpred, rpol, rvar) = self.cell, self.reference
        values = {
            "predictor": pred,
            "policy": pol,
            "variant": var,
            "reference_predictor": rpred,
            "reference_policy": rpol,
            "reference_variant": rvar,
            "metric": self.metric,
            "n_pairs": self.n_pairs,
            "n_excluded": self.n_excluded,
            "mean_cell": self.mean_cell,
            "mean_reference": self.mean_reference,
            "mean_difference": self.mean_difference,
            "ci_low": self.ci_low,
            "ci_high": self.ci_high,
            "n01": self.n01,
            "n10": self.n10,
            "p_value": self.p_value,
            "p_holm": self.p_holm,
            "pairs_needed": self.pairs_needed,
        }
        return {k: "" if v is None else v for k, v in values.items()}


def comparison_seed(sweep_seed: int, cell: Cell, reference: Cell, metric: str) -> list[int]:
    """Bootstrap seed of one comparison: the sweep seed and a hash of its names."""
    text = "\0".join([*cell, *reference, metric])
    return [sweep_seed, int(hashlib.sha256(text.encode("utf-8")).hexdigest()[:15], 16)]


def _value(record: Mapping[str, Any] | None, metric: str) -> float | None:
    if record is None or record.get("status") != "ok":
        return None
    v = record.get("metrics", {}).get(metric)
    if v is None or isinstance(v, Mapping):
        return None
    v = float(v)
    return v if math.isfinite(v) else None


def compare(
    cell_records: Mapping[int, Mapping[str, Any]],
    reference_records: Mapping[int, Mapping[str, Any]],
    *,
    cell: Cell,
    reference: Cell,
    metric: str,
    n_episodes: int,
    sweep_seed: int,
) -> Comparison:
    """The paired comparison of one cell with its reference on ``metric`` (records by
    episode index; episodes 0..n_episodes-1)."""
    pairs = []
    for i in range(n_episodes):
        a, b = _value(cell_records.get(i), metric), _value(reference_records.get(i), metric)
        if a is not None and b is not None:
            pairs.append((a, b))
    n = len(pairs)
    base: dict[str, Any] = dict(
        cell=cell, reference=reference, metric=metric, n_pairs=n, n_excluded=n_episodes - n
    )
    if n == 0:
        return Comparison(
            **base,
            mean_cell=None,
            mean_reference=None,
            mean_difference=None,
            ci_low=None,
            ci_high=None,
        )
    arr = np.array(pairs)
    diff = arr[:, 0] - arr[:, 1]
    low, high = paired_bootstrap_ci(diff, seed=comparison_seed(sweep_seed, cell, reference, metric))
    extra: dict[str, Any] = {}
    if metric in binary_metrics():
        n01 = int(np.count_nonzero((arr[:, 1] == 0) & (arr[:, 0] == 1)))
        n10 = int(np.count_nonzero((arr[:, 1] == 1) & (arr[:, 0] == 0)))
        extra = {"n01": n01, "n10": n10, "p_value": mcnemar_exact(n01, n10)}
    return Comparison(
        **base,
        mean_cell=float(arr[:, 0].mean()),
        mean_reference=float(arr[:, 1].mean()),
        mean_difference=float(diff.mean()),
        ci_low=low,
        ci_high=high,
        **extra,
    )


def paired_comparisons(
    sweep: SweepConfig,
    records: Sequence[Mapping[str, Any]],
    metrics: Sequence[str] | None = None,
) -> list[Comparison]:
    """Every cell of the sweep against each of its references on each metric (default:
    :func:`thor_sim.metrics.registry.paired_metrics`, read when called), in sweep order: each unordered pair of cells once (:meth:`SweepConfig.comparison_pairs`; a cell
    is never compared with itself, a pair's mirror is dropped), with McNemar p-values
    Holm-adjusted over the binary comparisons returned (the rows of ``paired.csv``)."""
    by_cell: dict[Cell, dict[int, Mapping[str, Any]]] = {}
    for r in records:
        cell = (r["predictor"], r["policy"], r.get("variant", ""))
        by_cell.setdefault(cell, {})[int(r["episode"])] = r
    if metrics is None:
        metrics = paired_metrics()
    out: list[Comparison] = []
    for cell, ref in sweep.comparison_pairs():
        for metric in metrics:
            out.append(
                compare(
                    by_cell.get(cell, {}),
                    by_cell.get(ref, {}),
                    cell=cell,
                    reference=ref,
                    metric=metric,
                    n_episodes=sweep.n_episodes,
                    sweep_seed=sweep.seed,
                )
            )
    tested = [k for k, c in enumerate(out) if c.p_value is not None]
    if tested:
        import dataclasses

        adjusted = holm([out[k].p_value for k in tested])  # type: ignore[misc]
        for k, p in zip(tested, adjusted, strict=True):
            out[k] = dataclasses.replace(out[k], p_holm=p)
    return out


def write_paired_csv(
    comparisons: Sequence[Comparison],
    path: Path,
    verdicts: Mapping[tuple[Cell, Cell], tuple[str, str]],
    samples: Mapping[Cell, CellSample] | None = None,
) -> None:
    """``paired.csv``: one row per comparison (:data:`CSV_COLUMNS`); floats as ``repr``;
    ``verdict`` / ``verdict_text``: the (label, sentence) of ``verdicts`` for the row's
    (cell, reference) (:func:`agents.experiments.sweep.verdict.verdict_columns`; empty for a pair
    without one); ``sample`` / ``in_sample_recordings``: the pair's in-sample mark from
    the cells' ``samples`` (in-sample when either cell is; empty without ``samples``)."""
    with Path(path).open("w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(CSV_COLUMNS))
        writer.writeheader()
        for c in comparisons:
            row = c.row()
            row["verdict"], row["verdict_text"] = verdicts.get((c.cell, c.reference), ("", ""))
            if samples is not None:
                row.update(pair_columns(samples.get(c.cell), samples.get(c.reference)))
            writer.writerow({k: repr(v) if isinstance(v, float) else v for k, v in row.items()})
