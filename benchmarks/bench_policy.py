"""PPO training throughput on ThorSim/WarehouseNav-v1 vs SB3 PPO on CartPole-v1 (one run).

Both use the same PPO hyper-parameters, n_envs and torch threads; ours runs on
:class:`agents.vec.BatchedForecastVecEnv` (one predictor call per step for all envs).
Also reports the raw vectorised env step rate (random actions) and the
predictive-sampler's decision time. Prints one JSON object.

    .venv/bin/python benchmarks/bench_policy.py [--timesteps 16384] [--n-envs 8] [--predictor cvm]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

import numpy as np


def _ppo_steps_per_s(venv: Any, timesteps: int, n_steps: int, seed: int) -> float:
    from stable_baselines3 import PPO

    model = PPO(
        "MlpPolicy",
        venv,
        n_steps=n_steps,
        batch_size=256,
        n_epochs=5,
        seed=seed,
        device="cpu",
        policy_kwargs={"net_arch": [64, 64]},
        verbose=0,
    )
    model.learn(total_timesteps=n_steps * venv.num_envs)  # warm-up (first rollout + update)
    t0 = time.perf_counter()
    model.learn(total_timesteps=timesteps, reset_num_timesteps=False)
    return timesteps / (time.perf_counter() - t0)


def _vec_env_steps_per_s(venv: Any, n_steps: int) -> float:
    rng = np.random.default_rng(0)
    venv.reset()
    actions = rng.uniform(-1, 1, size=(n_steps, venv.num_envs, 2)).astype(np.float32)
    t0 = time.perf_counter()
    for a in actions:
        venv.step(a)
    return n_steps * venv.num_envs / (time.perf_counter() - t0)


def _sampler_decision_us(env_config: dict[str, Any], n: int = 500) -> float:
    from agents.evaluation import make_env
    from agents.policies import get_policy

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


def main() -> None:
    import json

    import torch
    from stable_baselines3.common.env_util import make_vec_env as sb3_make_vec_env
    from stable_baselines3.common.vec_env import VecMonitor

    from agents.vec import make_vec_env

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--timesteps", type=int, default=16384)
    parser.add_argument("--n-envs", type=int, default=8)
    parser.add_argument("--n-steps", type=int, default=256)
    parser.add_argument("--predictor", default="cvm")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    torch.set_num_threads(1)
    env_config = {"predictor": args.predictor}

    ours = VecMonitor(make_vec_env(env_config, args.n_envs, seed=args.seed))
    ours_sps = _ppo_steps_per_s(ours, args.timesteps, args.n_steps, args.seed)
    raw = make_vec_env(env_config, args.n_envs, seed=args.seed)
    raw_sps = _vec_env_steps_per_s(raw, 200)
    calls_per_step = raw.n_predictor_calls / 200
    cartpole = sb3_make_vec_env("CartPole-v1", n_envs=args.n_envs, seed=args.seed)
    cartpole_sps = _ppo_steps_per_s(cartpole, args.timesteps, args.n_steps, args.seed)
    sampler_us = _sampler_decision_us(env_config)
    result = {
        "benchmark": Path(__file__).stem,
        "predictor": args.predictor,
        "n_envs": args.n_envs,
        "timesteps": args.timesteps,
        "observation_dim": int(np.prod(ours.observation_space.shape)),
        "ppo_steps_per_s": {"warehouse_nav": ours_sps, "cartpole": cartpole_sps},
        "ratio_to_cartpole": ours_sps / cartpole_sps,
        "vec_env_steps_per_s_random_actions": raw_sps,
        "predictor_calls_per_vec_step": calls_per_step,
        "predictive_sampler_decision_us": sampler_us,
    }
    print(json.dumps(result, sort_keys=True))


if __name__ == "__main__":
    main()
