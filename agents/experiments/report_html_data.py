"""What ``report.html`` shows, read from a sweep's run directory: the summary and paired
tables (``summary.csv``, ``paired.csv`` with its verdicts), the episode table, the
discordant pairs of every comparison and which episodes get an embedded trace.

Everything here is plain data (JSON-able); :mod:`agents.experiments.report_html` re-simulates the
chosen episodes and writes the page.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Final

from agents.experiments.episode_trace import outcome_of
from agents.experiments.sweep.cells import Cell
from agents.experiments.sweep.rundir import RunDir, cell_label, cell_of
from agents.experiments.sweep.store import PAIRED_FILE, SUMMARY_FILE
from thor_sim.metrics.registry import METRIC_INFO

MAX_TRACES: Final[int] = 200
"""At most this many episodes are re-simulated and embedded in one report."""
MAX_TRACE_BYTES: Final[int] = 18_000_000
"""...and their encoded traces take at most this many bytes (the rest of the page:
Plotly's ~4.6 MB and the tables)."""
EPISODE_COLUMNS: Final[tuple[tuple[str, str], ...]] = (
    *(
        (name, METRIC_INFO[name].short_label)
        for name in (
            "collision",
            "success",
            "min_distance_to_human",
            "time_to_goal",
            "intrusion_ratio_personal",
            "ade",
        )
    ),
    ("episode_steps", "steps"),
)
"""(metric, label) of the episode table (labels from the metric registry)."""


def _number(text: str) -> Any:
    """A CSV cell as a float when it is one (empty → None), else the text."""
    if text == "":
        return None
    try:
        value = float(text)
    except ValueError:
        return text
    return value if math.isfinite(value) else None


def read_csv(path: Path) -> list[dict[str, Any]]:
    """The rows of a CSV the sweep wrote (numbers parsed); empty when the file is absent."""
    if not path.is_file():
        return []
    with path.open(newline="", encoding="utf-8") as fh:
        return [{k: _number(v) for k, v in row.items()} for row in csv.DictReader(fh)]


def _text(value: Any) -> str:
    return "" if value is None else str(value)


def summary_rows(run: RunDir, metrics: tuple[tuple[str, str], ...]) -> list[dict[str, Any]]:
    """One row per cell of ``summary.csv``: ``cell`` (its label), ``n``, ``failed``, per
    metric ``[mean, ci_low, ci_high]`` (None where undefined) and, when the file marks
    cells, ``sample`` and ``in_sample_recordings``."""
    rows = []
    for row in read_csv(run.out / SUMMARY_FILE):
        cell = (_text(row["predictor"]), _text(row["policy"]), _text(row.get("variant")))
        values = {
            name: [row.get(f"{name}_{part}") for part in ("mean", "ci_low", "ci_high")]
            for name, _ in metrics
        }
        marks = {k: _text(row[k]) for k in ("sample", "in_sample_recordings") if k in row}
        rows.append(
            {
                "cell": cell_label(cell),
                "n": row["n_episodes"],
                "failed": row["n_errors"],
                "values": values,
                **marks,
            }
        )
    return rows


def paired_rows(run: RunDir) -> list[dict[str, Any]]:
    """The rows of ``paired.csv`` with ``cell`` and ``reference`` labels added (every
    column kept, ``verdict`` and ``verdict_text`` included when present)."""
    rows = []
    for row in read_csv(run.out / PAIRED_FILE):
        cell = tuple(_text(row[k]) for k in ("predictor", "policy", "variant"))
        ref = tuple(_text(row[f"reference_{k}"]) for k in ("predictor", "policy", "variant"))
        rows.append({**row, "cell": cell_label(cell), "reference": cell_label(ref)})  # type: ignore[arg-type]
    return rows


def by_cell(run: RunDir) -> dict[Cell, dict[int, dict[str, Any]]]:
    """cell → episode → record."""
    out: dict[Cell, dict[int, dict[str, Any]]] = {}
    for rec in run.records:
        out.setdefault(cell_of(rec), {})[int(rec["episode"])] = rec
    return out


def episode_table(run: RunDir, cells: list[Cell]) -> dict[str, list[Any]]:
    """The episode table, column by column: ``cell`` (index into ``cells``),
    ``episode``, ``seed``, ``outcome`` and one column per :data:`EPISODE_COLUMNS` metric
    (booleans as 0/1, None where undefined)."""
    index = {c: i for i, c in enumerate(cells)}
    table: dict[str, list[Any]] = {k: [] for k in ("cell", "episode", "seed", "outcome")}
    table.update({name: [] for name, _ in EPISODE_COLUMNS})
    records = sorted(run.records, key=lambda r: (index[cell_of(r)], int(r["episode"])))
    for rec in records:
        metrics = rec.get("metrics") if rec.get("status") == "ok" else None
        table["cell"].append(index[cell_of(rec)])
        table["episode"].append(int(rec["episode"]))
        table["seed"].append(rec.get("seed"))
        table["outcome"].append(outcome_of(metrics))
        for name, _ in EPISODE_COLUMNS:
            value = (metrics or {}).get(name)
            if isinstance(value, bool):
                value = int(value)
            if isinstance(value, float) and not math.isfinite(value):
                value = None
            table[name].append(round(value, 4) if isinstance(value, float) else value)
    return table


def _collided(rec: Mapping[str, Any] | None) -> bool | None:
    if rec is None or rec.get("status") != "ok":
        return None
    value = (rec.get("metrics") or {}).get("collision")
    return None if value is None else bool(value)


def discordant_pairs(run: RunDir, pairs: list[tuple[Cell, Cell]]) -> list[dict[str, Any]]:
    """Per compared (cell, reference): the episodes where exactly one of the two collided
    (both finished), in episode order, each ``[episode, cell collided (0/1)]``."""
    records = by_cell(run)
    out = []
    for cell, ref in pairs:
        mine, theirs = records.get(cell, {}), records.get(ref, {})
        episodes = []
        for ep in sorted(set(mine) & set(theirs)):
            a, b = _collided(mine[ep]), _collided(theirs[ep])
            if a is not None and b is not None and a != b:
                episodes.append([ep, int(a)])
        out.append({"cell": cell_label(cell), "reference": cell_label(ref), "episodes": episodes})
    return out


def comparison_pairs(paired: list[dict[str, Any]], cells: list[Cell]) -> list[tuple[Cell, Cell]]:
    """The (cell, reference) pairs of ``paired.csv``, in its order, each once."""
    by_label = {cell_label(c): c for c in cells}
    seen: dict[tuple[Cell, Cell], None] = {}
    for row in paired:
        a, b = by_label.get(row["cell"]), by_label.get(row["reference"])
        if a is not None and b is not None:
            seen[(a, b)] = None
    return list(seen)


def choose_traces(
    run: RunDir,
    cells: list[Cell],
    discordant: list[dict[str, Any]],
    cap: int = MAX_TRACES,
) -> list[tuple[Cell, int]]:
    """The episodes to embed, at most ``cap``, each once: first both sides of the
    discordant pairs, taken round-robin over the comparisons (so each gets some), then
    the same episodes of every cell from episode 0 up (any two cells can be paired on
    them). Failed episodes are left out."""
    records = by_cell(run)
    by_label = {cell_label(c): c for c in cells}
    chosen: dict[tuple[Cell, int], None] = {}

    def add(cell: Cell, episode: int) -> None:
        rec = records.get(cell, {}).get(episode)
        if len(chosen) < cap and rec is not None and rec.get("status") == "ok":
            chosen[(cell, episode)] = None

    queues = [
        [(by_label[d["cell"]], by_label[d["reference"]], ep) for ep, _ in d["episodes"]]
        for d in discordant
    ]
    depth = max((len(q) for q in queues), default=0)
    for k in range(depth):
        for queue in queues:
            if k < len(queue):
                cell, ref, ep = queue[k]
                add(cell, ep)
                add(ref, ep)
    episodes = sorted({ep for eps in records.values() for ep in eps})
    for ep in episodes:
        for cell in cells:
            add(cell, ep)
    return list(chosen)
