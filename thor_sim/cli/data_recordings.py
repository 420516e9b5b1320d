"""`thor-sim data recordings`: the recordings of a data file or directory, one row each."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import typer

from thor_sim.cli.common import print_json, user_errors

logger = logging.getLogger(__name__)


def _round(value: float, digits: int = 3) -> float:
    return round(float(value), digits)


def recording_summary(rec: Any, layout: Any) -> dict[str, Any]:
    """One recording as a JSON-able dict: duration [s], agents, people at once, the tracked
    share (person-time tracked between each person's first and last sample), bounds [m],
    actions present, the share of valid samples inside the layout's obstacles and the
    content hash (the one a checkpoint's training recordings carry)."""
    from thor_sim.data.coverage import coverage
    from thor_sim.data.provenance import recording_hash
    from thor_sim.data.vocab import ACTIONS
    from thor_sim.world.occupancy import data_extent, obstacle_overlap

    valid = rec.valid & np.isfinite(rec.positions).all(axis=2)
    at_once = valid.sum(axis=0)  # (T,) people tracked at each sample
    share = coverage([rec]).tracked_share
    present = np.unique(rec.actions[valid & (rec.actions >= 0)])
    extent = data_extent([rec])
    overlap = obstacle_overlap([rec], layout)
    return {
        "name": rec.name,
        "scenario": rec.scenario,
        "source": rec.source,
        "n_steps": rec.n_steps,
        "dt": _round(rec.dt, 4),
        "duration_s": _round(rec.duration),
        "n_agents": rec.n_agents,
        "people_at_once_max": int(at_once.max()) if len(at_once) else 0,
        "people_at_once_mean": _round(at_once.mean()) if len(at_once) else 0.0,
        "tracked_share": None if share is None else _round(share, 4),
        "bounds": None if extent is None else [_round(v) for v in extent],
        "labelled": bool(len(present)),
        "actions": [ACTIONS[int(a)] for a in present],
        "n_samples": overlap.n_samples,
        "n_inside_obstacles": overlap.n_inside,
        "share_inside_obstacles": None if overlap.share is None else _round(overlap.share, 4),
        "content_hash": recording_hash(rec),
    }


def _total(recs: list[Any]) -> dict[str, Any]:
    """People at once (mean over every sample, max) and tracked share of all recordings."""
    from thor_sim.data.coverage import coverage

    cover = coverage(recs)
    share = cover.tracked_share
    return {
        "people_at_once_mean": _round(cover.people_at_once_mean),
        "people_at_once_max": cover.people_at_once_max,
        "tracked_share": None if share is None else _round(share, 4),
    }


def _print_table(summary: dict[str, Any]) -> None:
    from rich.console import Console
    from rich.table import Table

    console = Console()
    lay = summary["layout"]
    x0, y0, x1, y1 = lay["bounds"]
    console.print(
        f"[bold]{summary['path']}[/bold]: {len(summary['recordings'])} recordings; layout "
        f"{lay['name']!r} ({lay['source']}, x {x0:g}..{x1:g} m, y {y0:g}..{y1:g} m, "
        f"{lay['n_obstacles']} obstacles)"
    )
    table = Table()
    headers = (
        "recording",
        "duration s",
        "agents",
        "at once max/mean, tracked",
        "bounds m",
        "actions",
    )
    for header in (*headers, "in obstacles"):
        table.add_column(
            header,
            justify="left" if header in ("recording", "bounds m") else "right",
            overflow="fold",
        )
    for row in summary["recordings"]:
        b = row["bounds"]
        bounds = "-" if b is None else f"x {b[0]:.1f}..{b[2]:.1f} y {b[1]:.1f}..{b[3]:.1f}"
        share = row["share_inside_obstacles"]
        table.add_row(
            row["name"],
            f"{row['duration_s']:.1f}",
            str(row["n_agents"]),
            f"{row['people_at_once_max']} / {row['people_at_once_mean']:.1f}, "
            + ("-" if row["tracked_share"] is None else f"{100 * row['tracked_share']:.0f} %"),
            bounds,
            str(len(row["actions"])) if row["labelled"] else "unknown",
            "-" if share is None else f"{100 * share:.1f} %",
        )
    console.print(table)
    total = summary["total"]
    shown = "-" if total["tracked_share"] is None else f"{100 * total['tracked_share']:.1f} %"
    console.print(
        f"people at once: {total['people_at_once_mean']:.2f} on average, at most "
        f"{total['people_at_once_max']}; tracked share {shown}"
    )
    labelled = sorted({a for row in summary["recordings"] for a in row["actions"]})
    console.print(
        f"actions present: {', '.join(labelled)}"
        if labelled
        else "no action labels: actions are unknown (action-conditioned predictors refused)"
    )


def recordings(
    path: Annotated[
        Path | None,
        typer.Argument(
            help="Recording file or directory, or builtin:train / builtin:eval (default: "
            "builtin:eval, the runs episodes replay)."
        ),
    ] = None,
    layout: Annotated[
        str | None,
        typer.Option(
            "--layout",
            help="Layout YAML, map YAML (ROS map_server / THÖR-MAGNI), a shipped layout's "
            "name or 'auto' (default: the shipped layout for the built-in data, the "
            "manifest's layout for a data set directory, 'auto' for other files).",
        ),
    ] = None,
    json_output: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
) -> None:
    """Every recording: duration, agents, people at once, tracked share, bounds, actions,
    share in obstacles."""
    with user_errors():
        from thor_sim.data.builtin import builtin_split, default_data_dir, default_recordings
        from thor_sim.data.dataset import data_set_layout
        from thor_sim.world.layout import default_layout
        from thor_sim.world.layout_io import load_layout

        split = builtin_split(path, default="eval", key="PATH")
        if split is not None:
            path = None  # the built-in data: the shipped layout
            recs = list(default_recordings(split))
            shown = str(default_data_dir(split))
        else:
            from thor_sim.data.loaders import load_recordings

            recs = load_recordings(path)
            shown = str(path)
        named = None if path is None or layout is not None else data_set_layout(path)
        if named is not None:  # a data set directory: the room of its manifest
            source, layout = "manifest", named
            world = load_layout(named, recordings=recs)
        elif layout is None:
            source = "default" if path is None else "auto"
            world = default_layout() if path is None else load_layout("auto", recordings=recs)
        else:
            source = "auto" if layout == "auto" else "file"
            world = load_layout(layout, recordings=recs)
        summary: dict[str, Any] = {
            "path": shown,
            "layout": {
                "name": world.name,
                "source": source,
                "path": layout,
                "bounds": [_round(v) for v in world.bounds],
                "n_obstacles": len(world.obstacles),
            },
            "recordings": [recording_summary(rec, world) for rec in recs],
            "total": _total(recs),
        }
        if json_output:
            print_json(summary)
        else:
            _print_table(summary)
