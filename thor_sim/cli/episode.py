"""`thor-sim episode replay`: re-simulate one episode of a finished sweep from its run
directory and give its trace (JSON, GIF or MP4)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from thor_sim.cli.common import EXIT_FAILURES, print_json, user_error, user_errors

if TYPE_CHECKING:
    from agents.experiments.episode_trace import EpisodeTrace
    from agents.experiments.sweep.cells import EpisodeTask

_SUFFIXES = (".json", ".gif", ".mp4")


def replay(
    run_dir: Annotated[Path, typer.Argument(help="A sweep's --out directory.")],
    episode: int = typer.Option(
        ..., "--episode", min=0, help="Episode index (as in episodes.jsonl)."
    ),
    cell: str | None = typer.Option(
        None,
        "--cell",
        help="The cell as in summary.csv and the report: predictor/policy, or predictor/policy/variant.",
    ),
    predictor: str | None = typer.Option(None, "--predictor", help="Pick the cell by predictor."),
    policy: str | None = typer.Option(None, "--policy", help="Pick the cell by policy label."),
    variant: str | None = typer.Option(None, "--variant", help="Pick the cell by variant."),
    out: Path | None = typer.Option(
        None, "--out", help="Write the trace (.json) or an animation (.gif, .mp4)."
    ),
    json_out: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Re-run episode I of a cell exactly as the sweep ran it (refused when the code,
    data, layout, env, checkpoints or policy files changed since) and check that its
    metrics equal the episode's record in episodes.jsonl.

    Exit codes: 0 identical, 1 the re-run's metrics differ (listed), 2 bad input or a
    changed configuration.
    """
    from agents.experiments.episode_trace import metric_differences, outcome_of, trace_task
    from agents.experiments.sweep.rundir import (
        cell_label,
        check_unchanged,
        find_cell,
        load_run,
        task_of,
    )

    with user_errors():
        if out is not None and out.suffix.lower() not in _SUFFIXES:
            user_error(f"--out {out}: expected a file ending in {', '.join(_SUFFIXES)}")
        if cell is not None and (predictor or policy or variant):
            user_error("--cell names the whole cell; leave out --predictor/--policy/--variant")
        run = load_run(run_dir)
        chosen = find_cell(run, cell, predictor=predictor, policy=policy, variant=variant)
        record = run.record(chosen, episode)
        if record.get("status") != "ok":
            user_error(
                f"{run_dir}: episode {episode} of {cell_label(chosen)} failed in the sweep "
                f"({record.get('error')}); there is no trace to replay"
            )
        check_unchanged(run, [record])
        task = task_of(run, record)
        trace = trace_task(task)
        differences = metric_differences(trace.metrics, record)
        if out is not None:
            rendered = _write(out, task, trace)
            if rendered is not None:  # the animation's run is checked too
                differences += [
                    f"{d} (in the animation's run)" for d in metric_differences(rendered, record)
                ]
    summary = {
        "cell": cell_label(chosen),
        "episode": episode,
        "seed": task.seed,
        "steps": trace.n_states - 1,
        "outcome": outcome_of(trace.metrics),
        "metrics_identical": not differences,
        "differences": differences,
        "out": str(out) if out is not None else None,
    }
    if json_out:
        print_json(summary)
    else:
        same = "identical to" if not differences else "DIFFERENT from"
        typer.echo(
            f"{summary['cell']} episode {episode} (seed {task.seed}): {summary['steps']} steps, "
            f"{summary['outcome']}; metrics {same} its record in {run_dir / 'episodes.jsonl'}"
        )
        for line in differences:
            typer.echo(f"  {line}", err=True)
        if out is not None:
            typer.echo(f"wrote {out}")
    if differences:
        raise typer.Exit(code=EXIT_FAILURES)


def _write(out: Path, task: EpisodeTask, trace: EpisodeTrace) -> dict[str, Any] | None:
    """The trace as JSON (None), or the episode rendered again as an animation (its
    metrics)."""
    from agents.episodes import render_episode
    from agents.experiments.episode_trace import trace_json

    out.parent.mkdir(parents=True, exist_ok=True)
    if out.suffix.lower() == ".json":
        out.write_text(json.dumps(trace_json(trace), allow_nan=False) + "\n", encoding="utf-8")
        return None
    return render_episode(
        task.env,
        task.policy_spec,
        task.seed,
        out,
        policy_params=dict(task.policy_params),
    )
