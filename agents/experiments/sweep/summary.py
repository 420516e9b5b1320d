"""Per-cell (predictor × policy [× variant]) summaries of sweep records and
``summary.csv``."""

from __future__ import annotations

import csv
import logging
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from agents.experiments.sweep.config import Cell, SweepConfig
from agents.experiments.sweep.provenance_check import SAMPLE_COLUMNS, CellSample

logger = logging.getLogger(__name__)


def summarise_records(sweep: SweepConfig, records: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per cell (sweep order) from records sorted by key.

    Each row: ``predictor``, ``policy``, ``variant`` (only in sweeps with ``variants``),
    ``n_episodes`` (finished without error), ``n_errors``, and ``metrics``:
    ``thor_sim.metrics.aggregate`` of the scalar episode metrics (name → {mean, ci_low,
    ci_high, n}; n counts the episodes where the metric is defined). A cell with episodes
    in which nobody was visible (``empty_episode``) is warned about; their share is the
    ``empty_episode`` mean.
    """
    from thor_sim.metrics import aggregate

    groups: dict[tuple[str, str, str], list[dict[str, Any]]] = {}
    for r in records:
        groups.setdefault((r["predictor"], r["policy"], r.get("variant", "")), []).append(r)
    rows = []
    for cell in sweep.cells():
        group = groups.get(cell, [])
        ok = [r["metrics"] for r in group if r.get("status") == "ok"]
        row: dict[str, Any] = {"predictor": cell[0], "policy": cell[1]}
        if sweep.variants:
            row["variant"] = cell[2]
        row.update(
            n_episodes=len(ok), n_errors=len(group) - len(ok), metrics=aggregate(ok) if ok else {}
        )
        n_empty = sum(1 for m in ok if m.get("empty_episode") is True)
        if n_empty:
            logger.warning(
                "%s / %s: %d of %d episodes had nobody in them (empty_episode); their "
                "collision-free outcomes say nothing about people",
                cell[0],
                cell[1],
                n_empty,
                len(ok),
            )
        rows.append(row)
    return rows


def with_samples(
    summary: list[dict[str, Any]], samples: Mapping[Cell, CellSample]
) -> list[dict[str, Any]]:
    """The summary rows with each cell's in-sample marks (:data:`SAMPLE_COLUMNS`:
    ``sample``, ``predictor_sample``, ``policy_sample``, ``in_sample_recordings``) after
    ``n_errors``."""
    out = []
    for row in summary:
        cell = (row["predictor"], row["policy"], row.get("variant", ""))
        marks = samples.get(cell, CellSample()).columns()
        head = {k: v for k, v in row.items() if k != "metrics"}
        out.append({**head, **marks, "metrics": row["metrics"]})
    return out


def metric_names(summary: list[dict[str, Any]]) -> list[str]:
    """Union of the aggregated metric names, first-seen order."""
    names: dict[str, None] = {}
    for row in summary:
        names.update(dict.fromkeys(row["metrics"]))
    return list(names)


def write_summary_csv(summary: list[dict[str, Any]], path: Path) -> None:
    """``summary.csv``: predictor, policy, (variant,) n_episodes, n_errors, (the in-sample
    marks of :func:`with_samples`,) then per scalar metric ``<m>_mean``, ``<m>_ci_low``, ``<m>_ci_high`` (empty when undefined)
    and ``<m>_n``, the number of episodes behind them (e.g. ``time_to_goal`` averages
    only the successful episodes)."""
    names = metric_names(summary)
    with_variant = any("variant" in row for row in summary)
    header = ["predictor", "policy"] + (["variant"] if with_variant else [])
    header += ["n_episodes", "n_errors"]
    marks = [c for c in SAMPLE_COLUMNS if any(c in row for row in summary)]
    header += marks
    for name in names:
        header += [f"{name}_mean", f"{name}_ci_low", f"{name}_ci_high", f"{name}_n"]
    with Path(path).open("w", newline="", encoding="utf-8") as fh:
        writer = csv.writer(fh)
        writer.writerow(header)
        for row in summary:
            line: list[Any] = [row["predictor"], row["policy"]]
            line += [row.get("variant", "")] if with_variant else []
            line += [row["n_episodes"], row["n_errors"]]
            line += [row.get(c, "") for c in marks]
            for name in names:
                agg = row["metrics"].get(name, {})
                line += [_cell(agg.get(k)) for k in ("mean", "ci_low", "ci_high")]
                line.append(int(agg.get("n", 0)))
            writer.writerow(line)


def _cell(value: Any) -> str:
    return "" if value is None else repr(float(value))
