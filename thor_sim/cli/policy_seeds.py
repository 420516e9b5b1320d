"""The ``thor-sim policy`` commands over training seeds: ``compare-forecasts`` and the
several-seeds form of ``policy train`` (``--seeds`` / ``--train-seeds``)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from agents.training.config import TrainConfig
from thor_sim.cli.common import print_json, user_errors


def train_default(name: str) -> Any:
    """The default of ``TrainConfig.<name>``: the commands that train (``policy train``,
    ``compare-forecasts``, ``policy defaults``) take their defaults from the dataclass."""
    return TrainConfig.__dataclass_fields__[name].default


def train_seeds_cmd(
    config: TrainConfig,
    train_seeds: int | None,
    seeds: str | None,
    backend: str,
    ray_address: str | None,
    *,
    json_out: bool,
) -> None:
    """``policy train --seeds`` / ``--train-seeds``: one run per seed in OUT/seed-<s>/
    (here or as Ray tasks), then OUT/curves.png over the seeds."""
    from agents.experiments.training_jobs import run_jobs, seed_configs, training_seeds
    from agents.training.seed_curves import write_seed_curves
    from thor_sim.progress import RichProgress, reporting

    chosen = training_seeds(config.seed, train_seeds, seeds, default=1)
    configs = seed_configs(config, chosen)
    runs: dict[int, dict[str, Any]] = {}
    with reporting(None if json_out or backend == "ray" else RichProgress()):
        for result in run_jobs(configs, backend=backend, ray_address=ray_address):
            seed = configs[result.index].seed
            runs[seed] = {
                "out": str(result.out),
                "model": str(result.out / "model.zip"),
                "timesteps": result.timesteps,
                "wall_time_s": result.wall_time,
                "steps_per_s": result.steps_per_s,
            }
            if not json_out:
                typer.echo(
                    f"seed {seed}: trained {result.timesteps} steps in {result.wall_time:.1f} s "
                    f"-> {result.out / 'model.zip'}"
                )
    curves = {config.predictor: {c.seed: c.out / "curves.csv" for c in configs}}
    png = write_seed_curves(curves, config.out / "curves.png")
    ordered = {str(s): runs[s] for s in chosen}
    if json_out:
        print_json({"out": str(config.out), "seeds": ordered, "curves": str(png)})
    elif png is not None:
        typer.echo(f"curves of {len(chosen)} seeds -> {png}")


def compare_forecasts_cmd(
    out: Annotated[Path, typer.Option("--out", help="Output directory (one run per forecast).")],
    forecasts: str = typer.Option(
        "none,cvm,tf-agent-action,oracle",
        "--forecasts",
        help="Comma-separated predictors in the observation; the first is the reference.",
    ),
    timesteps: int = typer.Option(300_000, "--timesteps", min=1, help="Env steps per run."),
    seed: int = typer.Option(
        train_default("seed"),
        "--seed",
        min=0,
        help="First training seed: --train-seeds N trains seeds SEED, SEED+1, ... (the same "
        "for every forecast source).",
    ),
    train_seeds: int | None = typer.Option(
        None,
        "--train-seeds",
        min=1,
        help="Training seeds per forecast source (default 3: the training seed is the unit of "
        "the comparison; 3 seeds roughly triple the run of one).",
    ),
    seeds: str | None = typer.Option(
        None, "--seeds", help="Comma-separated training seeds instead (e.g. 1000,1001,1002)."
    ),
    backend: str = typer.Option(
        "local",
        "--backend",
        help="local: train the runs one after another here; ray: as Ray tasks (identical "
        "results; each declares --n-workers CPUs).",
    ),
    ray_address: str | None = typer.Option(
        None, "--ray-address", help="Ray cluster address (default: RAY_ADDRESS, else a local Ray)."
    ),
    n_envs: int = typer.Option(
        train_default("n_envs"), "--n-envs", min=1, help="Vectorised training envs per run."
    ),
    n_workers: int = typer.Option(
        train_default("n_workers"),
        "--n-workers",
        min=1,
        help="Processes stepping the training envs.",
    ),
    episodes: int = typer.Option(100, "--episodes", min=1, help="Evaluation episodes."),
    eval_seed: int = typer.Option(20_000, "--eval-seed", min=0, help="Episode i: eval_seed + i."),
    workers: int = typer.Option(2, "--workers", min=1, help="Parallel evaluation processes."),
    action_prior: str = typer.Option(
        train_default("action_prior"),
        "--action-prior",
        help="The recipe's action prior (as policy train); with a planner prior the "
        "planner alone is evaluated with each forecast too.",
    ),
    lr_schedule: str = typer.Option(
        "constant",
        "--lr-schedule",
        help="constant (the 300k-step setting) or linear (the full budget's).",
    ),
    json_out: bool = typer.Option(False, "--json", help="Print the report as JSON."),
) -> None:
    """Train the recipe once per forecast source and training seed; compare them over
    seeds, then pair by pair per seed."""
    from agents.experiments.forecast_compare import (
        DEFAULT_TRAIN_SEEDS,
        CompareConfig,
        compare_forecasts,
        comparison_markdown,
        parse_forecasts,
    )
    from agents.experiments.training_jobs import training_seeds
    from agents.training.train import TrainConfig
    from thor_sim.progress import RichProgress, reporting

    with user_errors(ValueError):
        names = parse_forecasts(forecasts)
        from predictors import available_predictors

        unknown = [n for n in names if n not in available_predictors() and not Path(n).exists()]
        if unknown:
            raise ValueError(
                f"--forecasts: unknown predictor(s) {unknown}; expected names among "
                f"{available_predictors()} or checkpoint paths"
            )
        config = CompareConfig(
            out=out,
            forecasts=names,
            train=TrainConfig(
                out=out,
                timesteps=timesteps,
                seed=seed,
                n_envs=n_envs,
                n_workers=min(n_workers, n_envs),
                eval_freq=0,
                checkpoint_freq=0,
                action_prior=action_prior,
                lr_schedule=lr_schedule,
            ),
            seeds=training_seeds(seed, train_seeds, seeds, default=DEFAULT_TRAIN_SEEDS),
            eval_episodes=episodes,
            eval_seed=eval_seed,
            workers=workers,
            backend=backend,
            ray_address=ray_address,
        )
        with reporting(None if json_out else RichProgress()):  # training and evaluation bars
            report = compare_forecasts(
                config, on_event=None if json_out else lambda m: typer.echo(m, err=True)
            )
    if json_out:
        print_json(report)
        return
    typer.echo(comparison_markdown(report))
