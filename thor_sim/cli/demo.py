"""`thor-sim demo`: the main job on the built-in warehouse.

1. the built-in synthetic THÖR-MAGNI-Act warehouse (generated once, cached) and its
   calibration against the published statistics;
2. the default predictor checkpoints (shipped, or trained once with a progress bar);
3. the sweep ``thor_sim/assets/sweeps/demo.yaml``: predictors {none, cvm,
   tf-agent-action, mtl-agent-action, oracle} x policies {goal-seeker,
   predictive-mpc} on the same 100 seeded episodes, written to ``runs/demo/``
   (episodes.jsonl, summary.csv, paired.csv, by_action.csv, report.md, plots, a GIF).
   ``predictive-mpc`` plans on the forecasts; ``goal-seeker`` ignores them, so its paired
   differences must be zero (the sanity row). Re-running resumes; after a
   code or config change ``--fresh`` moves the old outputs aside (see ``thor-sim evaluate``).
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

import typer

from thor_sim.cli.common import print_json, user_errors

DEMO_MODELS = ("tf-agent-action", "mtl-agent-action")


def demo_sweep_path() -> Path:
    """The packaged demo sweep file."""
    return Path(str(resources.files("thor_sim") / "assets" / "sweeps" / "demo.yaml"))


def demo(
    out: Path = typer.Option(Path("runs/demo"), "--out", help="Output directory."),
    workers: int = typer.Option(2, "--workers", min=1, help="Parallel episodes."),
    episodes: int | None = typer.Option(
        None,
        "--episodes",
        min=1,
        help="Episodes per predictor x policy (default: the sweep's 100).",
    ),
    fresh: bool = typer.Option(
        False, "--fresh", help="Move the outputs already in --out to OUT/previous/<time>/."
    ),
    json_out: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Built-in data → default checkpoints → predictors x policies sweep → runs/demo/."""
    import logging
    import time

    from rich.console import Console

    from agents.experiments.report import write_report
    from agents.experiments.sweep import SweepInterrupted, parse_sweep, run_sweep
    from predictors.defaults import default_checkpoint
    from predictors.training import TrainConfig
    from thor_sim.cli.evaluate import command_line, exit_on_failures
    from thor_sim.data.builtin import default_data_dir, default_recordings, default_tracklets
    from thor_sim.progress import RichProgress, reporting
    from thor_sim.synthetic.calibration import calibration_table
    from thor_sim.yaml_io import read_yaml

    console = Console(stderr=True)
    logging.basicConfig(level=logging.WARNING)
    started = time.perf_counter()
    with user_errors():
        console.print("[bold]1/3[/] built-in warehouse data")
        tracklets = default_tracklets("train")
        table = calibration_table(tracklets)
        within = sum(bool(row["within"]) for row in table)
        console.print(
            f"    builtin:train: {len(tracklets)} tracklets in {default_data_dir('train')} "
            f"(the checkpoints learn from them); mean speed within tolerance of the "
            f"published value for {within}/{len(table)} rows (global + per action)"
        )
        console.print(
            f"    builtin:eval: {len(default_recordings('eval'))} held-out runs in "
            f"{default_data_dir('eval')} (the sweep replays them)"
        )
        console.print("[bold]2/3[/] default predictor checkpoints")
        checkpoints = {}
        for name in DEMO_MODELS:
            checkpoints[name] = str(default_checkpoint(name, config=TrainConfig(progress=True)))
            console.print(f"    {name}: {checkpoints[name]}")
        console.print(f"[bold]3/3[/] evaluation sweep → {out}")
        raw = read_yaml(demo_sweep_path())
        if episodes is not None:
            raw["n_episodes"] = episodes
        sweep = parse_sweep(raw, source=str(demo_sweep_path()))
        with reporting(None if json_out else RichProgress(console)):  # a bar per phase
            try:
                result = run_sweep(
                    sweep,
                    out,
                    workers=workers,
                    fresh=fresh,
                    progress=not json_out,
                    command=command_line(),
                )
            except SweepInterrupted as exc:
                console.print(f"{exc}; rerun the same command to resume")
                raise typer.Exit(code=128 + exc.signum) from None
            write_report(result)
    elapsed = time.perf_counter() - started
    if json_out:
        from agents.experiments.sweep.verdict import read_verdicts

        paired = result.files.get("paired")
        print_json(
            {
                **result.as_dict(),
                "verdicts": read_verdicts(Path(paired))
                if paired and Path(paired).is_file()
                else [],
                "seconds": elapsed,
                "checkpoints": checkpoints,
                "calibration": table,
            }
        )
    else:
        from thor_sim.cli.evaluate import print_summary

        print_summary(result, title=f"demo: {result.n_tasks} episodes in {elapsed:.0f} s")
        console.print(f"report: {result.files.get('report', result.out)}")
    exit_on_failures(result)
