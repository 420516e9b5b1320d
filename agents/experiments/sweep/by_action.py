"""Action-level results of a sweep: ``by_action.csv``.

Per cell and per label (a person's action, or an agent class) over the finished episodes:

- ``n_forecasts``, ``ade``, ``fde``: closed-loop forecast errors weighted by the number of
  realised forecasts behind each episode's value (episode metrics ``prediction_by_action``
  and ``prediction_by_agent_class``), i.e. the mean over every forecast of the cell, not a
  mean of episode means;
- ``n_collisions``, ``n_near_misses``: robot–person contacts and near misses by the action
  of the person involved (``collisions_by_action``, ``near_misses_by_action``; action rows
  only, ``unlabelled`` when the person had no action label);
- ``min_distance``: the smallest surface distance to a person with that label over all the
  cell's episodes, ``mean_min_distance`` the mean of the per-episode minima and
  ``n_episodes`` the number of episodes in which the label occurred;
- ``human_deviation``, ``n_people_disturbed`` (action rows): the mean distance between the
  simulated and logged positions of people doing it (over every visible person-step of the
  cell; 0 under ``human_model: replay``) and the people disturbed (> 0.3 m) whose largest
  deviation happened while doing it (episode metric ``human_deviation_by_action``).
"""

from __future__ import annotations

import csv
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Final

from agents.experiments.sweep.config import Cell, SweepConfig

COLUMNS: Final[tuple[str, ...]] = (
    "predictor",
    "policy",
    "variant",
    "group",
    "label",
    "n_forecasts",
    "ade",
    "fde",
    "n_collisions",
    "n_near_misses",
    "min_distance",
    "mean_min_distance",
    "n_episodes",
    "human_deviation",
    "n_people_disturbed",
)
_GROUPS: Final[tuple[tuple[str, str, str, tuple[str, ...]], ...]] = (
    ("action", "prediction_by_action", "min_distance_by_action", ("collisions", "near_misses")),
    ("agent_class", "prediction_by_agent_class", "min_distance_by_agent_class", ()),
)
"""(group, forecast breakdown, distance breakdown, count breakdowns ``<x>_by_action``)."""


def _dict(metrics: Mapping[str, Any], name: str) -> Mapping[str, Any]:
    value = metrics.get(name)
    return value if isinstance(value, Mapping) else {}


def cell_by_label(metric_dicts: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """The by-label rows (without the cell columns) of one cell's episode metric dicts,
    group by group, labels in order of first appearance."""
    rows: list[dict[str, Any]] = []
    for group, pred_key, dist_key, count_keys in _GROUPS:
        acc: dict[str, dict[str, Any]] = {}

        def entry(label: str, acc: dict[str, dict[str, Any]] = acc) -> dict[str, Any]:
            return acc.setdefault(
                label,
                {
                    "n": 0,
                    "ade_sum": 0.0,
                    "fde_sum": 0.0,
                    "mins": [],
                    "collisions": 0,
                    "near_misses": 0,
                    "dev_n": 0,
                    "dev_sum": 0.0,
                    "disturbed": 0,
                },
            )

        for m in metric_dicts:
            for label, v in _dict(m, pred_key).items():
                e = entry(label)
                n = int(v.get("n", 0))
                if n and v.get("ade") is not None and v.get("fde") is not None:
                    e["n"] += n
                    e["ade_sum"] += float(v["ade"]) * n
                    e["fde_sum"] += float(v["fde"]) * n
            for label, d in _dict(m, dist_key).items():
                if d is not None:
                    entry(label)["mins"].append(float(d))
            for what in count_keys:
                for label, c in _dict(m, f"{what}_by_action").items():
                    entry(label)[what] += int(c)
            if group == "action":
                for label, v in _dict(m, "human_deviation_by_action").items():
                    e = entry(label)
                    e["dev_n"] += int(v.get("n", 0))
                    e["dev_sum"] += float(v.get("deviation") or 0.0) * int(v.get("n", 0))
                    e["disturbed"] += int(v.get("disturbed", 0))
        for label, e in acc.items():
            n, mins = e["n"], e["mins"]
            rows.append(
                {
                    "group": group,
                    "label": label,
                    "n_forecasts": n,
                    "ade": e["ade_sum"] / n if n else None,
                    "fde": e["fde_sum"] / n if n else None,
                    "n_collisions": e["collisions"] if count_keys else None,
                    "n_near_misses": e["near_misses"] if count_keys else None,
                    "min_distance": min(mins) if mins else None,
                    "mean_min_distance": sum(mins) / len(mins) if mins else None,
                    "n_episodes": len(mins),
                    "human_deviation": e["dev_sum"] / e["dev_n"] if e["dev_n"] else None,
                    "n_people_disturbed": e["disturbed"] if group == "action" else None,
                }
            )
    return rows


def by_action(sweep: SweepConfig, records: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Rows of ``by_action.csv`` for every cell in sweep order (finished episodes only)."""
    groups: dict[Cell, list[Mapping[str, Any]]] = {}
    for r in records:
        if r.get("status") == "ok":
            cell = (r["predictor"], r["policy"], r.get("variant", ""))
            groups.setdefault(cell, []).append(r.get("metrics", {}))
    out = []
    for cell in sweep.cells():
        for row in cell_by_label(groups.get(cell, [])):
            out.append({"predictor": cell[0], "policy": cell[1], "variant": cell[2], **row})
    return out


def write_by_action_csv(rows: Sequence[Mapping[str, Any]], path: Path) -> None:
    """``by_action.csv`` (:data:`COLUMNS`; empty where undefined, floats as ``repr``)."""
    with Path(path).open("w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(COLUMNS))
        writer.writeheader()
        for row in rows:
            writer.writerow(
                {
                    k: ""
                    if row.get(k) is None
                    else (repr(v) if isinstance(v := row[k], float) else v)
                    for k in COLUMNS
                }
            )
