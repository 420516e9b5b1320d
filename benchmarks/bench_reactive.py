"""Reactive people against the log: CPU time per env step of a cvm env with
``human_model: reactive`` and of the same env replaying the log, on the recording and
seeded random-action episodes of ``thor-sim bench env`` (resets included). Prints JSON.

The two envs run in one process, in alternating blocks of ``--steps`` steps (the same
episodes every block); the figures are each side's fastest block and the median block, in
CPU seconds of this process (``time.process_time``), so other load on the machine moves
them less than wall-clock rates. ``ratio_min`` is what a reactive step costs in replay
cvm steps.

Usage: python benchmarks/bench_reactive.py [--steps N] [--rounds R]
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Any

import numpy as np

from envs.benchmark import busiest_recording
from envs.config import EnvConfig
from envs.rollout import rollout
from envs.warehouse_nav import WarehouseNavEnv


def block_us(env: WarehouseNavEnv, actions: np.ndarray, seed: int) -> float:
    """CPU time [µs] per step of ``len(actions)`` steps of seeded episodes of ``env``."""
    n, done, episode_seed = len(actions), 0, seed
    start = time.process_time()
    while done < n:
        result = rollout(
            env, lambda obs, step, d=done: actions[d + step], seed=episode_seed, max_steps=n - done
        )
        done += result.n_steps
        episode_seed = None  # later episodes continue the env's random stream
    return (time.process_time() - start) / n * 1e6


def run(n_steps: int = 1000, rounds: int = 5, seed: int = 0) -> dict[str, Any]:
    """The two sides' fastest and median blocks [µs per step] and their ratios."""
    import torch

    torch.set_num_threads(1)
    recording, _ = busiest_recording(WarehouseNavEnv(config=EnvConfig(predictor="none")))
    actions = np.random.default_rng(seed).uniform(-1, 1, size=(n_steps, 2)).astype(np.float32)
    envs = {
        side: WarehouseNavEnv(
            config=EnvConfig.from_kwargs(
                predictor="cvm",
                terminate_on_collision=False,
                time_limit=120.0,
                recording=recording,
                human_model=side,
            )
        )
        for side in ("replay", "reactive")
    }
    for env in envs.values():  # warm-up: tables, compiled kernels
        block_us(env, actions[:200], seed)
    blocks: dict[str, list[float]] = {side: [] for side in envs}
    for _ in range(rounds):
        for side, env in envs.items():
            blocks[side].append(block_us(env, actions, seed))
    fastest = {side: min(v) for side, v in blocks.items()}
    median = {side: float(np.median(v)) for side, v in blocks.items()}
    return {
        "recording": recording,
        "n_steps": n_steps,
        "rounds": rounds,
        "cpu_us_per_step_min": fastest,
        "cpu_us_per_step_median": median,
        "ratio_min": fastest["reactive"] / fastest["replay"],
        "ratio_median": median["reactive"] / median["replay"],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--steps", type=int, default=1000)
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    print(json.dumps(run(args.steps, args.rounds, args.seed), sort_keys=True))


if __name__ == "__main__":
    main()
