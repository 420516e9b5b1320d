"""`thor-sim evaluate`: predictors × policies sweeps over a fixed, seeded episode set."""

from __future__ import annotations

import shlex
import sys
from pathlib import Path
from typing import Annotated, Any

import typer

from thor_sim.cli.common import EXIT_FAILURES, print_json, user_error, user_errors
from thor_sim.errors import is_path_error
from thor_sim.interrupt import signals_raise

MAX_LISTED_FAILURES = 10
"""Failed episodes listed on stderr (all of them are in report.md and episodes.jsonl)."""


def command_line() -> str:
    """The command line as typed (``thor-sim ...``), for the report's provenance."""
    return shlex.join(["thor-sim", *sys.argv[1:]])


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
    fresh: bool = typer.Option(
        False,
        "--fresh",
        help="Move the outputs already in --out to OUT/previous/<time>/ and start again "
        "(needed when --out holds records of another configuration).",
    ),
    check: bool = typer.Option(
        False, "--check", help="Only the preflight: resolve everything, run no episode."
    ),
    n_episodes: int | None = typer.Option(
        None, "--n-episodes", min=1, help="Override the sweep's n_episodes (smoke runs)."
    ),
    no_report: bool = typer.Option(
        False, "--no-report", help="Only episodes.jsonl and summary.csv."
    ),
    json_out: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Run (or resume) a sweep; writes episodes.jsonl, summary.csv, report.md, plots, a GIF.

    Each phase (preflight, episodes, statistics, plots, GIF, report) shows a progress bar
    on stderr; --json shows none and prints one JSON object on stdout.

    Exit codes: 0 all episodes finished, 1 some failed (listed), 2 bad sweep/--out/lock/
    records of another configuration (nothing ran), 70 internal error, 130/143 interrupted.
    """
    from agents.experiments.report import write_report
    from agents.experiments.sweep import SweepInterrupted, check_sweep, load_sweep, run_sweep
    from thor_sim.cli.sweep_console import written_lines
    from thor_sim.progress import RichProgress, reporting

    # SIGINT / SIGTERM stop the whole command (the report too) with 130 / 143.
    # Every phase (preflight, episodes, statistics, plots, GIF) shows a bar on stderr.
    with user_errors(), signals_raise(), reporting(None if json_out else RichProgress()):
        config = load_sweep(sweep)
        if n_episodes is not None:
            config = config.with_n_episodes(n_episodes)
        if check:
            checked = check_sweep(
                config,
                out,
                backend=backend,
                workers=workers,
                retry_errors=retry_errors,
                fresh=fresh,
            )
            if json_out:
                print_json(checked.as_dict())
            else:
                typer.echo(
                    f"{sweep}: ok — {len(config.predictors)} predictor(s) x "
                    f"{len(config.policies)} policy(ies) x {config.n_episodes} episode(s) = "
                    f"{checked.n_tasks} episodes; {checked.n_resumable} already in {out}, "
                    f"{checked.n_to_run} to run (fingerprint {checked.fingerprint})"
                )
            return
        try:
            result = run_sweep(
                config,
                out,
                backend=backend,
                workers=workers,
                ray_address=ray_address,
                retry_errors=retry_errors,
                fresh=fresh,
                progress=not json_out,
                command=command_line(),
            )
        except SweepInterrupted as exc:
            typer.echo(
                f"{exc} after {exc.n_done} new episode(s); every finished episode is in "
                f"{out / 'episodes.jsonl'}: rerun the same command to resume",
                err=True,
            )
            raise typer.Exit(code=128 + exc.signum) from None
        try:
            write_report(result, full=not no_report)
        except OSError as exc:
            if not is_path_error(exc):
                raise
            name = f" {exc.filename}" if exc.filename else ""
            user_error(f"--out {out}: cannot write the report{name} ({exc.strerror or exc})")
    if json_out:
        from agents.experiments.sweep.verdict import read_verdicts

        paired = result.files.get("paired")
        found = read_verdicts(Path(paired)) if paired and Path(paired).is_file() else []
        print_json({**result.as_dict(), "verdicts": found})
    else:
        if result.moved_to is not None:
            typer.echo(f"moved the previous outputs to {result.moved_to}", err=True)
        print_summary(
            result,
            title=f"{sweep.name}: {result.n_run} run, {result.n_skipped} resumed, "
            f"{result.n_errors} failed (mean [95% CI]; all metrics in summary.csv)",
        )
        for line in written_lines(result):
            typer.echo(line)
    exit_on_failures(result)


def exit_on_failures(result: Any) -> None:
    """List the failed episodes on stderr and exit with code 1 when there are any
    (resumed failures count: they are in the summary too)."""
    failures = result.failures
    if not failures:
        return
    typer.echo(
        f"{len(failures)} of {result.n_tasks} episode(s) failed "
        f"(see {result.out / 'report.md'}; --retry-errors re-runs them):",
        err=True,
    )
    for r in failures[:MAX_LISTED_FAILURES]:
        typer.echo(
            f"  {r['predictor']} / {r['policy']} / episode {r['episode']}: {r.get('error')}",
            err=True,
        )
    if len(failures) > MAX_LISTED_FAILURES:
        typer.echo(f"  ... and {len(failures) - MAX_LISTED_FAILURES} more", err=True)
    raise typer.Exit(code=EXIT_FAILURES)


def print_summary(result: Any, *, title: str) -> None:
    """Print a sweep's summary table (the layout that fits the terminal) and its verdicts
    on stdout (:func:`thor_sim.cli.sweep_console.print_summary`)."""
    from thor_sim.cli.sweep_console import print_summary as show

    show(result, title=title)
