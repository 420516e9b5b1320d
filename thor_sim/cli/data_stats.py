"""`thor-sim data stats`: statistics of a tracklet file or directory."""

from __future__ import annotations

from enum import StrEnum
from pathlib import Path
from typing import Annotated, Any

import typer

from thor_sim.cli.common import print_json, user_errors


class DataFormat(StrEnum):
    """Values of ``--format``."""

    auto = "auto"
    act = "act"
    lhmp = "lhmp"
    runs = "runs"
    tracks = "tracks"


def _fmt(value: float | None, digits: int = 2) -> str:
    return "-" if value is None or value != value else f"{value:.{digits}f}"


def _print_table(summary: dict[str, Any]) -> None:
    from rich.console import Console
    from rich.table import Table

    console = Console()
    console.print(
        f"[bold]{summary['path']}[/bold] (format {summary['format']}, {summary['n_rows']} rows): "
        f"{summary['n_tracklets']} tracklets from {summary['n_recordings']} recordings; "
        f"speed {_fmt(summary['speed_mean'])} ± {_fmt(summary['speed_std'])} m/s, "
        f"acceleration {_fmt(summary['acceleration_mean'])} ± "
        f"{_fmt(summary['acceleration_std'])} m/s², "
        f"distance {_fmt(summary['distance_mean'])} ± {_fmt(summary['distance_std'])} m"
    )
    if "extraction" in summary:
        counts = ", ".join(f"{k.removeprefix('n_')} {v}" for k, v in summary["extraction"].items())
        console.print(f"extraction: {counts}")
    classes = Table(title="agent classes")
    classes.add_column("agent class")
    classes.add_column("tracklets", justify="right")
    for name, count in summary["agent_classes"].items():
        classes.add_row(name, str(count))
    console.print(classes)
    if summary["actions"]:
        actions = Table(title="actions (tracklets containing the action)")
        for header in ("action", "tracklets", "speed [m/s]", "accel. [m/s²]", "distance [m]"):
            actions.add_column(header, justify="left" if header == "action" else "right")
        ordered = sorted(summary["actions"].items(), key=lambda kv: -kv[1]["n_tracklets"])
        for name, row in ordered:
            actions.add_row(
                name,
                str(row["n_tracklets"]),
                f"{_fmt(row['speed_mean'])} ± {_fmt(row['speed_std'])}",
                _fmt(row["acceleration_mean"]),
                f"{_fmt(row['distance_mean'])} ± {_fmt(row['distance_std'])}",
            )
        console.print(actions)
    else:
        console.print("no action labels")


def stats(
    path: Annotated[
        Path | None,
        typer.Argument(
            help="Tracklet/track CSV file or directory, or builtin:train / builtin:eval "
            "(default: builtin:train, the data the default checkpoints learn from)."
        ),
    ] = None,
    format: Annotated[
        DataFormat, typer.Option("--format", help="File format; auto detects it from the header.")
    ] = DataFormat.auto,
    predictability: Annotated[
        bool,
        typer.Option(
            "--predictability",
            help="Also report constant-velocity ADE/FDE, turn angles, heading changes, stops "
            "and the per-action speed ratios to the published table.",
        ),
    ] = False,
    plot: Annotated[
        Path | None,
        typer.Option(
            "--plot",
            help="Also write FILE.png: speed distribution per action and tracklet counts "
            "per agent class and per action.",
        ),
    ] = None,
    json_output: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
) -> None:
    """Speed, acceleration and distance statistics per agent class and action."""
    with user_errors():
        if plot is not None and plot.suffix.lower() != ".png":
            raise ValueError(f"--plot must end in .png, got {plot.name!r}")
        from thor_sim.data.builtin import builtin_split, default_data_dir
        from thor_sim.data.loaders import load
        from thor_sim.data.stats import compute_stats

        split = builtin_split(path, default="train", key="PATH")
        title = f"built-in data ({split} split)" if split is not None else path.name  # type: ignore[union-attr]
        if split is not None:
            path = default_data_dir(split)
        result = load(path, format=format.value)
        summary: dict[str, Any] = {
            "path": str(path),
            "format": result.format,
            "n_rows": result.n_rows,
            **compute_stats(result.tracklets),
        }
        if result.extraction is not None:
            summary["extraction"] = result.extraction.as_dict()
        if predictability:
            from thor_sim.synthetic.calibration import calibration_table, predictability_report

            summary["predictability"] = predictability_report(result.tracklets)
            summary["calibration"] = calibration_table(result.tracklets)
        if plot is not None:
            from thor_sim.data.plots import plot_stats

            plot_stats(result.tracklets, plot, title=title)
            summary["plot"] = str(plot)
        if json_output:
            print_json(summary)
        else:
            _print_table(summary)
            if plot is not None:
                typer.echo(f"wrote {plot}")
            if predictability:
                from thor_sim.cli.data_generate import print_calibration, print_predictability

                print_predictability(summary["predictability"])
                print_calibration(summary["calibration"])
