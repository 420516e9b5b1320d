"""`thor-sim report`: write report.html for an existing sweep run directory."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from thor_sim.cli.common import print_json, user_errors


def report(
    run_dir: Annotated[Path, typer.Argument(help="A sweep's --out directory.")],
    no_traces: bool = typer.Option(
        False, "--no-traces", help="Tables and charts only: re-simulate no episode."
    ),
    max_traces: int = typer.Option(
        200, "--max-traces", min=0, help="Episodes re-simulated and embedded at most."
    ),
    json_out: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Write RUN_DIR/report.html: the sweep's tables and charts, the episode table and
    viewer, the discordant pairs. The embedded episodes are re-simulated from the run's
    recorded configuration; when the code, data or checkpoints changed since the sweep
    ran, the page is written without them and says why.
    """
    from agents.experiments.report_html import write_html_report
    from thor_sim.progress import RichProgress, reporting

    with user_errors(), reporting(None if json_out else RichProgress()):
        written = write_html_report(
            run_dir, traces=not no_traces and max_traces > 0, cap=max_traces
        )
    summary = {
        "out": str(written.path),
        "bytes": written.n_bytes,
        "traces": written.n_traces,
        "note": written.note,
    }
    if json_out:
        print_json(summary)
        return
    if written.note:
        typer.echo(written.note, err=True)
    typer.echo(
        f"wrote {written.path} ({written.n_bytes / 1e6:.1f} MB, {written.n_traces} episode "
        "traces); open it in a browser"
    )
