"""A finished sweep's output directory read back: its records, the recorded configuration
of every record and whether that configuration can still be re-simulated.

Every record of ``OUT/episodes.jsonl`` carries its fingerprint (one digest per component,
:mod:`agents.experiments.sweep.identity`) and ``OUT/sweep.json`` maps each digest to what it was
computed from: the full env config, the predictor spec and checkpoint, the policy spec,
parameters and model files. :func:`task_of` rebuilds the record's :class:`EpisodeTask`
from them; :func:`check_unchanged` runs the sweep preflight on that configuration today
and names every component (code, env, data, layout, checkpoints, policy files) whose
digest moved since the sweep ran.
"""

from __future__ import annotations

import dataclasses
import json
import logging
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from agents.experiments.sweep.cells import Cell, EpisodeTask, Key, PolicyEntry, SweepError
from agents.experiments.sweep.config import NO_PREDICTOR, SweepConfig, _freeze, env_config
from agents.experiments.sweep.identity import COMPONENTS, SHARED, describe_differences
from agents.experiments.sweep.store import EPISODES_FILE, MANIFEST_FILE, iter_records, record_key

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class RunDir:
    """A sweep output directory: ``records`` in file order (the last line of a key wins),
    ``components`` the manifest's component → digest → description."""

    out: Path
    records: tuple[dict[str, Any], ...]
    components: dict[str, dict[str, Any]]
    sweep_source: str

    def cells(self) -> list[Cell]:
        """Every (predictor, policy label, variant) of the records, in first-seen order."""
        return list(dict.fromkeys(cell_of(r) for r in self.records))

    def record(self, cell: Cell, episode: int) -> dict[str, Any]:
        """The record of episode ``episode`` of ``cell``.

        Raises:
            SweepError: no such record (naming the cell's episodes on file).
        """
        mine = [r for r in self.records if cell_of(r) == cell]
        for rec in mine:
            if int(rec["episode"]) == episode:
                return rec
        have = sorted(int(r["episode"]) for r in mine)
        span = f"episodes {have[0]}..{have[-1]}" if have else "no episodes"
        raise SweepError(
            f"{self.out / EPISODES_FILE}: no record of episode {episode} of "
            f"{cell_label(cell)} (it has {span})"
        )


def cell_of(record: Mapping[str, Any]) -> Cell:
    """(predictor, policy label, variant) of a record."""
    return (str(record["predictor"]), str(record["policy"]), str(record.get("variant") or ""))


def cell_label(cell: Cell) -> str:
    """``predictor/policy[/variant]``, the cell's name in summary.csv and the reports."""
    return "/".join(x for x in cell if x)


def load_run(out: str | Path) -> RunDir:
    """Read ``OUT/episodes.jsonl`` and ``OUT/sweep.json``.

    Raises:
        SweepError: ``out`` is not a sweep output directory (naming the missing file) or a
            file in it is unreadable.
    """
    out = Path(out)
    if not out.is_dir():
        raise SweepError(f"{out}: not a directory (expected a sweep's --out directory)")
    for name in (EPISODES_FILE, MANIFEST_FILE):
        if not (out / name).is_file():
            raise SweepError(f"{out}: no {name}; expected the --out directory of a sweep")
    path = out / MANIFEST_FILE
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise SweepError(f"{path}: unreadable ({exc})") from None
    comps = data.get("components") if isinstance(data, Mapping) else None
    if not isinstance(comps, Mapping) or not all(isinstance(v, Mapping) for v in comps.values()):
        raise SweepError(f"{path}: expected a JSON object with 'components'")
    by_key: dict[Key, dict[str, Any]] = {}
    for _, rec in iter_records(out / EPISODES_FILE):
        by_key[record_key(rec)] = rec
    return RunDir(
        out=out,
        records=tuple(by_key.values()),
        components={str(k): dict(v) for k, v in comps.items()},
        sweep_source=str(data.get("sweep", "")),
    )


def find_cell(
    run: RunDir,
    label: str | None = None,
    *,
    predictor: str | None = None,
    policy: str | None = None,
    variant: str | None = None,
) -> Cell:
    """The cell named by ``label`` (``predictor/policy[/variant]``, matched whole, so
    names holding ``/`` work) or by the parts given (those left out must be unambiguous).

    Raises:
        SweepError: no cell, or several, match (naming the run's cells).
    """
    cells = run.cells()
    if label is not None:
        matches = [c for c in cells if cell_label(c) == label]
    else:
        matches = [
            c
            for c in cells
            if (predictor is None or c[0] == predictor)
            and (policy is None or c[1] == policy)
            and (variant is None or c[2] == variant)
        ]
    if len(matches) == 1:
        return matches[0]
    asked = (
        label if label is not None else f"predictor={predictor} policy={policy} variant={variant}"
    )
    names = ", ".join(cell_label(c) for c in cells)
    what = "matches no cell" if not matches else "is ambiguous"
    raise SweepError(f"{run.out}: cell {asked!r} {what}; its cells are: {names}")


def _description(run: RunDir, record: Mapping[str, Any], comp: str) -> dict[str, Any]:
    fp = record.get("fingerprint")
    if not isinstance(fp, Mapping) or comp not in fp:
        raise SweepError(
            f"{run.out / EPISODES_FILE}: the record of {cell_label(cell_of(record))} episode "
            f"{record.get('episode')} has no fingerprint {comp!r} (written by an older thor-sim)"
        )
    desc = run.components.get(comp, {}).get(str(fp[comp]))
    if not isinstance(desc, Mapping):
        raise SweepError(
            f"{run.out / MANIFEST_FILE}: no description of {comp} digest {fp[comp]!r} "
            f"(the record of {cell_label(cell_of(record))} episode {record.get('episode')})"
        )
    return dict(desc)


def task_of(run: RunDir, record: Mapping[str, Any]) -> EpisodeTask:
    """The task that produced ``record``, from its fingerprinted configuration: the
    full env config, predictor spec, policy spec and parameters, and the seed."""
    env = _description(run, record, "env")
    env.pop("predictor", None)
    pol = _description(run, record, "policy")
    fp = record["fingerprint"]
    config = env_config(env, f"{run.out / MANIFEST_FILE}: env {fp['env']!r}")
    return EpisodeTask(
        predictor=str(record["predictor"]),
        policy=str(record["policy"]),
        policy_spec=str(pol["spec"]),
        policy_params=_freeze(dict(pol.get("params") or {})),
        episode=int(record["episode"]),
        seed=int(fp["seed"]),
        env=dataclasses.replace(config, predictor=str(record["predictor"])),
        variant=str(record.get("variant") or ""),
    )


def check_unchanged(run: RunDir, records: Iterable[Mapping[str, Any]]) -> None:
    """Refuse when anything a record depends on changed since the sweep ran.

    The records are grouped by env config; each group's predictors and policies go
    through the sweep preflight (:func:`agents.experiments.sweep.preflight.preflight`) as one sweep,
    and every fingerprint component of every record is compared with today's digest.

    Raises:
        SweepError: naming each differing component (``code``, ``data``, ``layout``,
            ``env``, ``predictor 'x'`` for its checkpoint, ``policy 'y'`` for its files)
            and how its description changed.
    """
    from agents.experiments.sweep.preflight import preflight

    groups: dict[str, list[Mapping[str, Any]]] = {}
    for rec in records:
        groups.setdefault(str(rec["fingerprint"].get("env")), []).append(rec)
    problems: dict[str, str] = {}
    for recs in groups.values():
        first = task_of(run, recs[0])
        preds = tuple(dict.fromkeys(str(r["predictor"]) for r in recs))
        entries = {}
        for r in recs:
            t = task_of(run, r)
            entries[t.policy] = PolicyEntry(
                spec=t.policy_spec, label=t.policy, params=t.policy_params
            )
        sweep = SweepConfig(
            predictors=preds,
            policies=tuple(entries.values()),
            n_episodes=1,
            seed=first.seed,
            env=dataclasses.replace(first.env, predictor=NO_PREDICTOR),
            gif=None,
            source=str(run.out / MANIFEST_FILE),
        )
        identity = preflight(sweep, warn=False)
        for r in recs:
            fp = r["fingerprint"]
            now = {**identity.shared}
            now.update(predictor=identity.predictors[r["predictor"]])
            now.update(policy=identity.policies[r["policy"]])
            for comp in COMPONENTS:
                if fp.get(comp) == now[comp] or comp in problems:
                    continue
                name = r["predictor"] if comp == "predictor" else r["policy"]
                what = comp if comp in SHARED else f"{comp} {name!r}"
                old = run.components.get(comp, {}).get(str(fp.get(comp)))
                new = identity.descriptions.get(comp, {}).get(now[comp], {})
                problems[comp if comp in SHARED else what] = (
                    f"{what} ({describe_differences(old, new)})"
                )
    if problems:
        raise SweepError(
            f"{run.out}: cannot re-simulate its episodes, the configuration changed since "
            f"the sweep ran: {'; '.join(problems.values())}"
        )


def unchanged_reason(run: RunDir, records: Iterable[Mapping[str, Any]]) -> str | None:
    """None when the records can be re-simulated, else why not (one line)."""
    try:
        check_unchanged(run, records)
    except SweepError as exc:
        return str(exc)
    return None
