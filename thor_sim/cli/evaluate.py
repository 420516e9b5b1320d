"""`thor-sim evaluate`: predictors × policies sweeps over a fixed, seeded episode set."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from thor_sim.cli.common import print_json, user_errors


def evaluate(
    sweep: Annotated[
        Path, typer.Argument(help="Sweep YAML (predictors, policies, n_episodes, seed, env).")
    ],
    out: Annotated[
        Path,
        typer.Option("--out", help="Output directory (episodes.jsonl, summary.csv, report.md)."),
    ],
    backend: str = typer.Option("local", "--backend", help="local or ray."),
    workers: int = typer.Option(1, "--workers", min=1, help="Parallel episodes."),
    ray_address: str | None = typer.Option(
        None, "--ray-address", help="Existing Ray cluster (default: RAY_ADDRESS, else a local Ray)."
    ),
    retry_errors: bool = typer.Option(False, "--retry-errors", help="Re-run episodes that failed."),
    no_report: bool = typer.Option(
        False, "--no-report", help="Only episodes.jsonl and summary.csv."
    ),
    json_out: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Run (or resume) a sweep; writes episodes.jsonl, summary.csv, report.md, plots, a GIF."""
    from agents.sweep import load_sweep, run_sweep

    with user_errors(ValueError):
        config = load_sweep(sweep)
        result = run_sweep(
            config,
            out,
            backend=backend,
            workers=workers,
            ray_address=ray_address,
            retry_errors=retry_errors,
            progress=not json_out,
            report=not no_report,
        )
    if json_out:
        print_json(result.as_dict())
        return
    print_summary(
        result,
        title=f"{sweep.name}: {result.n_run} run, {result.n_skipped} resumed, "
        f"{result.n_errors} failed (mean [95% CI]; all metrics in summary.csv)",
    )
    typer.echo(f"wrote {result.out}")


SHOWN: tuple[tuple[str, str], ...] = (
    ("collision", "collision rate"),
    ("min_distance_to_human", "min dist [m]"),
    ("intrusion_ratio_personal", "personal intr."),
    ("success", "success"),
    ("ade", "ADE [m]"),
)
"""(metric, column label) of the summary table printed after a sweep."""


def print_summary(result: Any, *, title: str) -> None:
    """Print a sweep's per predictor x policy means with 95% CIs as a table on stdout."""
    import sys

    from rich.console import Console
    from rich.table import Table

    from agents.report import format_ci

    table = Table(title=title)
    for col in ("predictor", "policy", "n", *(label for _, label in SHOWN)):
        table.add_column(col, no_wrap=True)
    for row in result.summary:
        table.add_row(
            row["predictor"],
            row["policy"],
            str(row["n_episodes"]),
            *(format_ci(row["metrics"].get(name)) for name, _ in SHOWN),
        )
    # Off a terminal (logs, make) rich would squeeze the table into 80 columns.
    Console(width=None if sys.stdout.isatty() else 160).print(table)
