"""Per predictor × policy summaries of sweep records and ``summary.csv``."""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

from agents.sweep.config import SweepConfig


def summarise_records(sweep: SweepConfig, records: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per predictor × policy (sweep order) from records sorted by key.

    Each row: ``predictor``, ``policy``, ``n_episodes`` (finished without error),
    ``n_errors``, and ``metrics``: ``thor_sim.metrics.aggregate`` of the scalar episode
    metrics (name → {mean, ci_low, ci_high, n}).
    """
    from thor_sim.metrics import aggregate

    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in records:
        groups.setdefault((r["predictor"], r["policy"]), []).append(r)
    rows = []
    for pred in sweep.predictors:
        for pol in sweep.policies:
            group = groups.get((pred, pol.label), [])
            ok = [r["metrics"] for r in group if r.get("status") == "ok"]
            rows.append(
                {
                    "predictor": pred,
                    "policy": pol.label,
                    "n_episodes": len(ok),
                    "n_errors": len(group) - len(ok),
                    "metrics": aggregate(ok) if ok else {},
                }
            )
    return rows


def metric_names(summary: list[dict[str, Any]]) -> list[str]:
    """Union of the aggregated metric names, first-seen order."""
    names: dict[str, None] = {}
    for row in summary:
        names.update(dict.fromkeys(row["metrics"]))
    return list(names)


def write_summary_csv(summary: list[dict[str, Any]], path: Path) -> None:
    """``summary.csv``: predictor, policy, n_episodes, n_errors, ``<m>_mean``,
    ``<m>_ci_low``, ``<m>_ci_high`` per scalar metric (empty when undefined)."""
    names = metric_names(summary)
    header = ["predictor", "policy", "n_episodes", "n_errors"]
    for name in names:
        header += [f"{name}_mean", f"{name}_ci_low", f"{name}_ci_high"]
    with Path(path).open("w", newline="", encoding="utf-8") as fh:
        writer = csv.writer(fh)
        writer.writerow(header)
        for row in summary:
            line: list[Any] = [row["predictor"], row["policy"], row["n_episodes"], row["n_errors"]]
            for name in names:
                agg = row["metrics"].get(name, {})
                line += [_cell(agg.get(k)) for k in ("mean", "ci_low", "ci_high")]
            writer.writerow(line)


def _cell(value: Any) -> str:
    return "" if value is None else repr(float(value))
