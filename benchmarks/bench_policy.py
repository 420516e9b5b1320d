"""PPO training throughput on ThorSim/WarehouseNav-v1 vs SB3 PPO on CartPole-v1 (one run).

Both use the same PPO hyper-parameters (the defaults of ``agents.training.train.TrainConfig``),
n_envs and torch threads (the recipe's: ``torch_threads`` while collecting rollouts,
``update_threads`` in the update, :class:`agents.training.recipe.UpdateThreads`); ours also
the recipe's rollout buffer (``agents.training.recipe.ALGO_KWARGS``). Ours is the
default training recipe (``--action-prior`` overrides its prior): the people-as-a-set
features extractor (:mod:`agents.models.extractor`) on ``--n-workers`` shards of
:class:`agents.training.vec.BatchedForecastVecEnv` (one predictor call per step per shard; with
a planner prior each env step also runs that planner for the observation's ``reference``
entry: ``predictive-mpc`` by default, ``--action-prior predictive-sampler`` the previous
default). CartPole runs SB3's MlpPolicy [64, 64] on its in-process
DummyVecEnv. The two train in ``--rounds`` paired rounds (CartPole ``--timesteps``
steps, then ours, both models continuing); ``ratio_to_cartpole`` is the median of the
rounds' ratios (each from runs seconds apart, so a load change on this shared machine
moves one round, not the median), with every round's figures in ``ppo_rounds``.
``ratio_to_cartpole_best`` is the best round of each side (fastest ours over fastest
CartPole). ``--vs-predictor NAME`` also trains the recipe with that predictor's forecasts
in the observation, third in every round (``vs_predictor_ratio``: its rate over
``--predictor``'s, median of the rounds; ``vs_predictor_ratio_best``: best round of each).
``--baseline`` also times the previous recipe (flat MLP, all envs in-process).
``--all-in-workers`` steps every shard of ours in a worker process (shard 0 included).
``ppo_phase_s`` splits the median round into rollout collection (env steps, policy
forward) and the PPO update. Also reports the raw vectorised env step rates (random
actions; without and with the recipe's ``reference`` entry) and the predictive-sampler's
decision time. Prints one JSON object.

    .venv/bin/python benchmarks/bench_policy.py [--timesteps 16384] [--rounds 3]
        [--n-envs 8] [--n-workers 2] [--predictor cvm] [--vs-predictor tf-agent-action]
        [--action-prior NAME] [--baseline] [--all-in-workers]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

import numpy as np


class _TimedPPO:
    """A warmed-up SB3 PPO model on ``venv`` whose :meth:`run` times further training:
    env-steps/s and the seconds spent collecting rollouts (env steps + policy forward)
    and in the update (``train``)."""

    def __init__(
        self,
        venv: Any,
        n_steps: int,
        seed: int,
        policy_kwargs: dict[str, Any] | None = None,
        policy: Any = "MlpPolicy",
        algo_kwargs: dict[str, Any] | None = None,
    ) -> None:
        from stable_baselines3 import PPO
        from stable_baselines3.common.logger import Logger

        from agents.training.recipe import UpdateThreads
        from agents.training.train import TrainConfig

        defaults = TrainConfig(out=Path("."))
        self.threads = UpdateThreads(defaults.torch_threads, defaults.update_threads)
        self.model = model = PPO(
            policy,
            venv,
            n_steps=n_steps,
            batch_size=defaults.batch_size,
            n_epochs=defaults.n_epochs,
            seed=seed,
            device="cpu",
            policy_kwargs=policy_kwargs or {"net_arch": list(defaults.net_arch)},
            verbose=0,
            **(algo_kwargs or {}),
        )
        model.set_logger(Logger(folder=None, output_formats=[]))  # no /tmp/SB3-<time> folders
        model.learn(total_timesteps=n_steps * venv.num_envs, callback=self.threads)  # warm-up
        self.phases = {"collect": 0.0, "train": 0.0}
        model.collect_rollouts = self._timed("collect", model.collect_rollouts)  # type: ignore[method-assign]
        model.train = self._timed("train", model.train)  # type: ignore[method-assign]

    def _timed(self, name: str, fn: Any) -> Any:
        def run(*args: Any, **kwargs: Any) -> Any:
            t = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                self.phases[name] += time.perf_counter() - t

        return run

    def run(self, timesteps: int) -> tuple[float, dict[str, float]]:
        """Train ``timesteps`` more steps: (env-steps/s, phase seconds of this run)."""
        before = dict(self.phases)
        t0 = time.perf_counter()
        self.model.learn(
            total_timesteps=timesteps, reset_num_timesteps=False, callback=self.threads
        )
        sps = timesteps / (time.perf_counter() - t0)
        return sps, {k: self.phases[k] - before[k] for k in self.phases}


def _vec_env_steps_per_s(venv: Any, n_steps: int) -> float:
    rng = np.random.default_rng(0)
    venv.reset()
    actions = rng.uniform(-1, 1, size=(n_steps, venv.num_envs, 2)).astype(np.float32)
    t0 = time.perf_counter()
    for a in actions:
        venv.step(a)
    return n_steps * venv.num_envs / (time.perf_counter() - t0)


def _sampler_decision_us(env_config: dict[str, Any], n: int = 500) -> float:
    from agents.episodes import make_env
    from agents.registry import get_policy

    env = make_env(env_config)
    policy = get_policy("predictive-sampler", env_config=env.config)
    obs, _ = env.reset(seed=0)
    observations = []
    for _ in range(20):
        observations.append(obs)
        obs, _, term, trunc, _ = env.step(policy.predict(obs)[0])
        if term or trunc:
            obs, _ = env.reset()
    t0 = time.perf_counter()
    for i in range(n):
        policy.predict(observations[i % len(observations)])
    return (time.perf_counter() - t0) / n * 1e6


def _best(rounds: list[dict[str, Any]], key: str) -> float:
    """The fastest round's ``key`` [env steps/s]."""
    return max(float(r[key]) for r in rounds)


def main() -> None:
    import json

    import torch
    from stable_baselines3.common.vec_env import VecMonitor

    from agents.training.vec import make_vec_env

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--timesteps", type=int, default=16384)
    parser.add_argument("--n-envs", type=int, default=8)
    parser.add_argument("--n-steps", type=int, default=256)
    parser.add_argument("--predictor", default="cvm")
    parser.add_argument(
        "--vs-predictor", default=None, help="Also time the recipe with this predictor."
    )
    parser.add_argument("--n-workers", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--rounds", type=int, default=3, help="Paired CartPole/ours rounds.")
    parser.add_argument("--baseline", action="store_true", help="Also time the flat MLP recipe.")
    parser.add_argument(
        "--all-in-workers",
        action="store_true",
        help="Step every shard in a worker process (ShardedVecEnv in_process=False).",
    )
    parser.add_argument(
        "--action-prior", default=None, help="The recipe's action prior (default: the default)."
    )
    args = parser.parse_args()
    if args.rounds < 1 or args.timesteps < 1:
        parser.error("--rounds and --timesteps must be at least 1")
    torch.set_num_threads(1)
    env_config = {"predictor": args.predictor}
    from agents.training.recipe import ALGO_KWARGS
    from agents.training.train import (
        TrainConfig,
        policy_class_for,
        policy_kwargs_for,
        training_vec_env,
    )

    prior = {} if args.action_prior is None else {"action_prior": args.action_prior}
    try:
        recipe_config = TrainConfig(out=Path("."), predictor=args.predictor, **prior)
    except ValueError as exc:
        parser.error(str(exc))  # one line, exit 2
    keys = list(recipe_config.observation_space().spaces)
    recipe = policy_kwargs_for(recipe_config, keys)

    # Paired rounds: SB3 on CartPole, then ours, `--rounds` times in turn (both models
    # keep training); each round's ratio compares runs made a few seconds apart, so a load
    # change on this shared machine moves one round, not the median.
    from stable_baselines3.common.env_util import make_vec_env as sb3_make_vec_env

    cartpole_env = sb3_make_vec_env("CartPole-v1", n_envs=args.n_envs, seed=args.seed)
    cartpole = _TimedPPO(cartpole_env, args.n_steps, args.seed)
    ours = VecMonitor(  # as agents.training.train builds it: episode outcomes only (no report)
        training_vec_env(
            recipe_config,
            args.n_envs,
            seed=args.seed,
            n_workers=args.n_workers,
            episode_report=False,
            in_process=not args.all_in_workers,
        )
    )
    recipe_ppo = _TimedPPO(
        ours, args.n_steps, args.seed, recipe, policy_class_for(recipe_config), ALGO_KWARGS
    )
    vs_env, vs_ppo = None, None
    if args.vs_predictor is not None:
        try:
            vs_config = TrainConfig(out=Path("."), predictor=args.vs_predictor, **prior)
        except ValueError as exc:
            parser.error(str(exc))
        vs_env = VecMonitor(
            training_vec_env(
                vs_config,
                args.n_envs,
                seed=args.seed,
                n_workers=args.n_workers,
                episode_report=False,
                in_process=not args.all_in_workers,
            )
        )
        vs_keys = list(vs_config.observation_space().spaces)
        vs_ppo = _TimedPPO(
            vs_env,
            args.n_steps,
            args.seed,
            policy_kwargs_for(vs_config, vs_keys),
            policy_class_for(vs_config),
            ALGO_KWARGS,
        )
    rounds = []
    for _ in range(args.rounds):
        cartpole_sps, cartpole_phases = cartpole.run(args.timesteps)
        ours_sps, ours_phases = recipe_ppo.run(args.timesteps)
        rounds.append(
            {
                "cartpole_steps_per_s": cartpole_sps,
                "warehouse_nav_steps_per_s": ours_sps,
                "ratio": ours_sps / cartpole_sps,
                "phase_s": {"cartpole": cartpole_phases, "warehouse_nav": ours_phases},
            }
        )
        if vs_ppo is not None:
            vs_sps, vs_phases = vs_ppo.run(args.timesteps)
            rounds[-1]["vs_predictor_steps_per_s"] = vs_sps
            rounds[-1]["vs_predictor_ratio"] = vs_sps / ours_sps
            rounds[-1]["phase_s"]["vs_predictor"] = vs_phases
    ours.close()
    if vs_env is not None:
        vs_env.close()
    cartpole_env.close()
    ratios = [r["ratio"] for r in rounds]
    median_round = rounds[int(np.argsort(ratios)[len(ratios) // 2])]
    baseline_sps = None
    if args.baseline:
        flat = VecMonitor(make_vec_env(env_config, args.n_envs, seed=args.seed))
        baseline_sps = _TimedPPO(flat, args.n_steps, args.seed).run(args.timesteps)[0]
    raw = make_vec_env(env_config, args.n_envs, seed=args.seed)
    raw_sps = _vec_env_steps_per_s(raw, 200)
    calls_per_step = raw.n_predictor_calls / 200
    sharded = make_vec_env(env_config, args.n_envs, seed=args.seed, n_workers=args.n_workers)
    sharded_sps = _vec_env_steps_per_s(sharded, 200)
    sharded.close()
    recipe_env = training_vec_env(recipe_config, args.n_envs, seed=args.seed)
    recipe_env_sps = _vec_env_steps_per_s(recipe_env, 200)
    sampler_us = _sampler_decision_us(env_config)
    result = {
        "benchmark": Path(__file__).stem,
        "predictor": args.predictor,
        "n_envs": args.n_envs,
        "n_workers": args.n_workers,
        "in_process_shard": not args.all_in_workers,
        "timesteps": args.timesteps,
        "observation_dim": int(np.prod(ours.observation_space.shape)),
        "action_prior": recipe_config.action_prior,
        "rounds": args.rounds,
        "ratio_to_cartpole": float(np.median(ratios)),
        "ratio_to_cartpole_min_max": [min(ratios), max(ratios)],
        "ratio_per_round": ratios,
        "ratio_to_cartpole_best": _best(rounds, "warehouse_nav_steps_per_s")
        / _best(rounds, "cartpole_steps_per_s"),
        "vs_predictor": args.vs_predictor,
        "vs_predictor_ratio": None
        if vs_ppo is None
        else float(np.median([r["vs_predictor_ratio"] for r in rounds])),
        "vs_predictor_ratio_best": None
        if vs_ppo is None
        else _best(rounds, "vs_predictor_steps_per_s") / _best(rounds, "warehouse_nav_steps_per_s"),
        "ppo_steps_per_s": {
            "warehouse_nav": median_round["warehouse_nav_steps_per_s"],
            "cartpole": median_round["cartpole_steps_per_s"],
        },
        "ppo_phase_s": median_round["phase_s"],
        "ppo_rounds": rounds,
        "baseline_flat_mlp_in_process_steps_per_s": baseline_sps,
        "baseline_ratio_to_cartpole": None
        if baseline_sps is None
        else baseline_sps / median_round["cartpole_steps_per_s"],
        "vec_env_steps_per_s_random_actions": raw_sps,
        "sharded_vec_env_steps_per_s_random_actions": sharded_sps,
        "recipe_vec_env_steps_per_s_random_actions": recipe_env_sps,
        "predictor_calls_per_vec_step": calls_per_step,
        "predictive_sampler_decision_us": sampler_us,
    }
    print(json.dumps(result, sort_keys=True))


if __name__ == "__main__":
    main()
