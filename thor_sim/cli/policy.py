"""`thor-sim policy` commands: train robot policies with stable-baselines3, evaluate policies."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from thor_sim.cli.common import print_json, user_errors
from thor_sim.cli.policy_info import info_cmd
from thor_sim.cli.policy_seeds import compare_forecasts_cmd
from thor_sim.cli.policy_seeds import train_default as _train_default

app = typer.Typer(no_args_is_help=True)


def _headline() -> tuple[str, ...]:
    """Rows of the ``policy eval`` table: the return, then the registered headline metrics."""
    from thor_sim.metrics.registry import headline_metrics

    return ("episode_return", *headline_metrics())


def parse_env_overrides(items: list[str] | None) -> dict[str, Any]:
    """``KEY=VALUE`` strings → EnvConfig overrides.

    Each VALUE is parsed as a YAML scalar or flow value (``false``, ``0.4``, ``[1, 2]``,
    ``{progress: 2}``) and validated like a config file entry: unknown keys, wrong types
    (``goal=12``, ``terminate_on_collision=maybe``) and bad YAML are a ValueError naming
    the item and the expected type.
    """
    from envs.config import EnvConfig
    from thor_sim.yaml_io import YamlError, parse_yaml

    overrides: dict[str, Any] = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ValueError(f"--env expects KEY=VALUE, got {item!r}")
        try:
            parsed = parse_yaml(value, "--env")
        except YamlError as exc:
            raise ValueError(f"--env {item}: VALUE is not a YAML value ({exc.reason})") from None
        try:
            overrides[key] = EnvConfig.check_override(key, parsed)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"--env {item}: {exc}") from None
    return overrides


def parse_imitation(steps: int, items: list[str] | None) -> dict[str, Any] | None:
    """``--imitation-steps`` and ``--imitation KEY=VALUE`` items → ``TrainConfig.imitation``
    (None when ``steps`` is 0); VALUEs are YAML scalars, checked by ImitationConfig."""
    from thor_sim.yaml_io import YamlError, parse_yaml

    if not steps:
        if items:
            raise ValueError("--imitation needs --imitation-steps N (N > 0) to turn it on")
        return None
    settings: dict[str, Any] = {"demo_steps": steps}
    for item in items or []:
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ValueError(f"--imitation expects KEY=VALUE, got {item!r}")
        if key == "demo_steps":
            raise ValueError("set the demonstration steps with --imitation-steps")
        try:
            settings[key] = parse_yaml(value, "--imitation")
        except YamlError as exc:
            raise ValueError(
                f"--imitation {item}: VALUE is not a YAML value ({exc.reason})"
            ) from None
    return settings


@app.command("train")
def train(
    out: Annotated[
        Path, typer.Option("--out", help="Output directory (model.zip, logs, checkpoints).")
    ],
    algo: str = typer.Option(_train_default("algo"), "--algo", help="ppo or a2c."),
    predictor: str = typer.Option(
        _train_default("predictor"), "--predictor", help="Predictor in the loop."
    ),
    timesteps: int = typer.Option(
        _train_default("timesteps"), "--timesteps", min=1, help="Total env steps (the full budget)."
    ),
    n_envs: int = typer.Option(
        _train_default("n_envs"), "--n-envs", min=1, help="Vectorised envs (one predictor call)."
    ),
    n_workers: int = typer.Option(
        _train_default("n_workers"),
        "--n-workers",
        min=1,
        help="Processes stepping the envs (1 = all in-process).",
    ),
    extractor: str = typer.Option(
        _train_default("extractor"),
        "--extractor",
        help="set (people as a set, default) or flat (SB3 MLP).",
    ),
    seed: int = typer.Option(
        _train_default("seed"),
        "--seed",
        min=0,
        help="Seeds torch, numpy, the actions and env i's first reset (seed + i); the "
        "default keeps them out of the demo (0-99) and held-out (5000+) episodes.",
    ),
    env: Annotated[
        list[str] | None, typer.Option("--env", help="EnvConfig override KEY=VALUE (repeat).")
    ] = None,
    n_steps: int = typer.Option(
        _train_default("n_steps"), "--n-steps", min=1, help="Rollout steps per env per update."
    ),
    n_epochs: int = typer.Option(
        _train_default("n_epochs"), "--n-epochs", min=1, help="PPO passes per update."
    ),
    learning_rate: float = typer.Option(
        _train_default("learning_rate"), "--learning-rate", min=0.0, help="Adam step size."
    ),
    lr_schedule: str = typer.Option(
        _train_default("lr_schedule"),
        "--lr-schedule",
        help="linear: the step size falls linearly to 0 over the run; or constant.",
    ),
    checkpoint_freq: int = typer.Option(
        _train_default("checkpoint_freq"), "--checkpoint-freq", min=0, help="Env steps; 0 = off."
    ),
    eval_freq: int = typer.Option(
        _train_default("eval_freq"), "--eval-freq", min=0, help="Env steps; 0 = off."
    ),
    eval_episodes: int = typer.Option(
        _train_default("eval_episodes"),
        "--eval-episodes",
        min=1,
        help="Episodes of the fixed evaluation set.",
    ),
    action_prior: str = typer.Option(
        _train_default("action_prior"),
        "--action-prior",
        help="goal: mean action = the goal-seeker's command + a learned correction "
        "(agents.models.prior_policy.GoalPriorPolicy); predictive-sampler / predictive-mpc: mean "
        "action = that planner's command on the same forecasts (the observation's "
        "'reference' entry) + a learned correction (ReferencePriorPolicy; the MPC plans on "
        "the map and keeps its plan across steps, about 1.5x longer rollouts); none: SB3's "
        "MlpPolicy.",
    ),
    log_std_init: float = typer.Option(
        _train_default("log_std_init"),
        "--log-std-init",
        help="Initial log std of the Gaussian actions (exploration).",
    ),
    imitation_steps: int = typer.Option(
        0,
        "--imitation-steps",
        min=0,
        help="Warm start: env steps of expert demonstrations (predictive-mpc) cloned into "
        "the policy before PPO, then 2 DAgger rounds of 8000 steps (--imitation "
        "dagger_rounds=0: plain cloning); 0 = off. Writes DIR/imitation.json, DIR/warm_start.",
    ),
    imitation: Annotated[
        list[str] | None,
        typer.Option(
            "--imitation",
            help="Warm-start setting KEY=VALUE (repeat; keys of agents.training.imitation."
            "ImitationConfig: expert, demo_envs, demo_seed, epochs, log_std, ...).",
        ),
    ] = None,
    train_seeds: int | None = typer.Option(
        None,
        "--train-seeds",
        min=1,
        help="Train seeds SEED, SEED+1, ... (N runs), one model per seed in DIR/seed-<s>/.",
    ),
    seeds: str | None = typer.Option(
        None,
        "--seeds",
        help="Comma-separated training seeds (e.g. 1000,1001,1002): one model per seed in "
        "DIR/seed-<s>/, each loadable by path, and DIR/curves.png over the seeds.",
    ),
    backend: str = typer.Option(
        "local",
        "--backend",
        help="With several seeds: local (one after another here) or ray (as Ray tasks, "
        "identical results).",
    ),
    ray_address: str | None = typer.Option(
        None, "--ray-address", help="Ray cluster address (default: RAY_ADDRESS, else a local Ray)."
    ),
    json_out: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Train a policy with stable-baselines3; DIR/model.zip then loads by path as a policy."""
    from agents.training.train import TrainConfig, train_policy
    from thor_sim.progress import RichProgress, reporting

    with user_errors(ValueError):
        config = TrainConfig(
            imitation=parse_imitation(imitation_steps, imitation),
            out=out,
            algo=algo,
            predictor=predictor,
            timesteps=timesteps,
            n_envs=n_envs,
            n_workers=min(n_workers, n_envs),
            extractor=extractor,
            seed=seed,
            env=parse_env_overrides(env),
            n_steps=n_steps,
            n_epochs=n_epochs,
            learning_rate=learning_rate,
            lr_schedule=lr_schedule,
            checkpoint_freq=checkpoint_freq,
            eval_freq=eval_freq,
            eval_episodes=eval_episodes,
            action_prior=action_prior,
            log_std_init=log_std_init,
        )
        if seeds is not None or train_seeds is not None:
            from thor_sim.cli.policy_seeds import train_seeds_cmd

            train_seeds_cmd(config, train_seeds, seeds, backend, ray_address, json_out=json_out)
            return
        from agents.experiments.training_jobs import check_backend

        check_backend(backend, ray_address)
        if backend != "local":
            raise ValueError("--backend ray trains several seeds: give --seeds or --train-seeds")
        # setup, rollouts, updates, evaluation: bars with the ETA and rolling return,
        # success and collision rate on stderr (agents.training.progress)
        with reporting(None if json_out else RichProgress()):
            result = train_policy(config)
    figures = {
        "out": str(result.out),
        "model": str(result.model_path),
        "timesteps": result.timesteps,
        "wall_time_s": result.wall_time,
        "steps_per_s": result.steps_per_s,
        "curves": str(result.out / "curves.png"),
        "best_eval_reward": result.best_eval_reward,
        "last_eval_reward": result.last_eval_reward,
    }
    if json_out:
        print_json(figures)
        return
    typer.echo(
        f"trained {algo} for {result.timesteps} steps in {result.wall_time:.1f} s "
        f"({result.steps_per_s:,.0f} steps/s) -> {result.model_path}"
    )
    if result.last_eval_reward is not None:
        typer.echo(
            f"eval reward: last {result.last_eval_reward:.3f}, best {result.best_eval_reward:.3f}"
        )


@app.command("eval")
def evaluate_policy(
    policy: str = typer.Option(..., "--policy", help="Policy name or trained-policy DIR / .zip."),
    predictor: str | None = typer.Option(
        None, "--predictor", help="Predictor (default: cvm, or the one a trained policy used)."
    ),
    episodes: int = typer.Option(20, "--episodes", min=1, help="Episodes of the fixed set."),
    seed: int = typer.Option(0, "--seed", min=0, help="Episode i resets with seed + i."),
    env: Annotated[
        list[str] | None, typer.Option("--env", help="EnvConfig override KEY=VALUE (repeat).")
    ] = None,
    trust_pickle: bool = typer.Option(
        False,
        "--trust-pickle",
        help="Load a trained policy with stable-baselines3's unpickling load, which runs code "
        "from the file: only for files you trust (also THOR_SIM_TRUST_PICKLE=1). Default: the "
        "safe loader, which runs nothing from the file.",
    ),
    json_out: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Evaluate one policy on a fixed seeded episode set: mean and 95% CI per metric."""
    from agents.episodes import EpisodeSet, evaluate_policy_on_set, summarise
    from agents.experiments.sweep.provenance_check import IN_SAMPLE_LEGEND, marked
    from agents.registry import Policy, get_policy, is_policy_path
    from envs.in_sample import checked_by_caller
    from thor_sim.data.provenance import IN_SAMPLE
    from thor_sim.progress import RichProgress, reporting

    with user_errors(ValueError):
        overrides: dict[str, Any] = {}
        policy_obj: str | Policy = policy
        if is_policy_path(policy):
            if not Path(policy).exists():
                get_policy(policy)  # raises the unknown-policy error naming the valid names
            from agents.policy_files.trained import load_trained_policy, trained_env_overrides
            from envs.config import EnvConfig

            # {} for a plain SB3 zip; a plugin predictor recorded in policy.json is refused
            # unless --predictor names it
            overrides = trained_env_overrides(policy, predictor=predictor)
            _evaluation_data(overrides)
        overrides.update(parse_env_overrides(env))
        if predictor is not None:
            overrides["predictor"] = predictor
        overrides.setdefault("predictor", "cvm")
        if is_policy_path(policy):
            # Loaded once, checked against the env it will drive (training config + --env).
            policy_obj = load_trained_policy(
                policy,
                env_config=EnvConfig.from_kwargs(**overrides),
                trust_pickle=True if trust_pickle else None,
            )
        sample = _in_sample(policy, overrides)
        with checked_by_caller(), reporting(None if json_out else RichProgress()):  # a bar
            results = evaluate_policy_on_set(overrides, policy_obj, EpisodeSet(episodes, seed))
        summary = summarise(results)
    if json_out:
        print_json(
            {
                "policy": policy,
                "predictor": overrides["predictor"],
                "n_episodes": episodes,
                "seed": seed,
                **sample.columns(),
                "summary": summary,
            }
        )
        return
    from rich.console import Console
    from rich.table import Table

    table = Table(
        title=marked(
            sample.columns(),
            f"{policy} with {overrides['predictor']}: {episodes} episodes (seed {seed}+i)",
        )
    )
    for col in ("metric", "mean", "95% CI"):
        table.add_column(col, justify="left" if col == "metric" else "right")
    for name in _headline():
        agg = summary.get(name)
        if not agg or agg["mean"] is None:
            table.add_row(name, "–", "–")
            continue
        ci = "–" if agg["ci_low"] is None else f"[{agg['ci_low']:.3f}, {agg['ci_high']:.3f}]"
        table.add_row(name, f"{agg['mean']:.3f}", ci)
    Console().print(table)
    if sample.cell.status == IN_SAMPLE:
        typer.echo(IN_SAMPLE_LEGEND)


def _in_sample(policy: str, overrides: dict[str, Any]) -> Any:
    """The policy's and its predictor's in-sample marks on the evaluation env (warned)."""
    from agents.episodes import _cached_predictor
    from agents.experiments.sweep.provenance_check import evaluation_sample, warn_evaluation
    from envs.config import EnvConfig

    predictor = str(overrides["predictor"])
    config = EnvConfig.from_kwargs(**overrides)
    sample = evaluation_sample(config, _cached_predictor(predictor), policy)
    warn_evaluation(sample, policy=policy, predictor=predictor, where="policy eval")
    return sample


def _evaluation_data(overrides: dict[str, Any]) -> None:
    """Drop a trained policy's recorded built-in training data (``data`` and its
    ``recording`` selection) from ``overrides``: ``policy eval`` replays ``builtin:eval``
    unless ``--env data=...`` says otherwise. A policy's own data path is kept."""
    from thor_sim.data.builtin import builtin_split

    if builtin_split(overrides.get("data"), default="train") is not None:
        overrides.pop("data", None)
        overrides.pop("recording", None)


app.command("info")(info_cmd)
app.command("compare-forecasts")(compare_forecasts_cmd)


@app.command("defaults")
def defaults(
    names: str | None = typer.Option(
        None, "--names", help="Comma-separated shipped policies (default: all, e.g. ppo-cvm)."
    ),
    ship: bool = typer.Option(
        False,
        "--ship",
        help="Also copy them into agents/policy_files/policies_shipped/ (shipped files).",
    ),
    timesteps: int | None = typer.Option(
        None, "--timesteps", min=1, help="Override the recipe's env steps."
    ),
    n_workers: int = typer.Option(
        _train_default("n_workers"),
        "--n-workers",
        min=1,
        help="Processes stepping the training envs.",
    ),
    json_out: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Train the shipped policies on builtin:train (cached; --ship packages them)."""
    import time

    from agents.policy_files.shipped import SHIPPED_POLICIES, shipped_names
    from agents.training.shipped import train_shipped
    from thor_sim.progress import RichProgress, reporting

    with user_errors(ValueError):
        wanted = [n.strip() for n in names.split(",") if n.strip()] if names else shipped_names()
        unknown = [n for n in wanted if n not in SHIPPED_POLICIES]
        if unknown:
            raise ValueError(
                f"--names: unknown shipped policy {unknown}; expected {shipped_names()}"
            )
        out: dict[str, Any] = {}
        for name in wanted:
            tick = time.perf_counter()
            with reporting(None if json_out else RichProgress()):  # the training's bars
                path = train_shipped(name, ship=ship, timesteps=timesteps, n_workers=n_workers)
            out[name] = {"path": str(path), "seconds": time.perf_counter() - tick}
            if not json_out:
                typer.echo(f"{name:<10} {path} ({out[name]['seconds']:.0f} s)")
    if json_out:
        print_json({"policies": out})
