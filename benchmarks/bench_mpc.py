"""predictive-mpc decision time on real episodes of the built-in warehouse (one core).

Runs seeded episodes (predictor ``oracle`` by default, so people are forecast) with the
policy in the loop, timing every ``predict`` call: wall clock and the thread's CPU time
(on a shared machine CPU time is the fairer figure). Also times a fixed numpy reference
operation, so a loaded machine shows as a slow reference. Prints one JSON object.

    .venv/bin/python benchmarks/bench_mpc.py [--steps 300] [--predictor oracle] [--seed 0]
        [--n-samples N] [--iterations I]
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np

BUDGET_MS = 2.0


def _reference_us(n: int = 2000) -> float:
    """Thread CPU time [µs] of one cumsum over a (51, 12) array: a load indicator to
    compare between runs on one machine (its value also depends on the numpy version: with
    numpy 2.4 it is about 7-12 µs on the 2-core development VM, mostly call overhead)."""
    a = np.random.default_rng(0).random((51, 12))
    t0 = time.thread_time()
    for _ in range(n):
        np.cumsum(a, axis=1)
    return (time.thread_time() - t0) / n * 1e6


def main() -> None:
    from agents.episodes import make_env
    from agents.registry import get_policy

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--predictor", default="oracle")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--n-samples", type=int, default=None, help="policy n_samples")
    parser.add_argument("--iterations", type=int, default=None, help="policy iterations")
    args = parser.parse_args()
    params = {
        k: v
        for k, v in (("n_samples", args.n_samples), ("iterations", args.iterations))
        if v is not None
    }
    env = make_env({"predictor": args.predictor, "time_limit": 30.0})
    policy = get_policy("predictive-mpc", env_config=env.config, **params)
    wall, cpu = [], []
    episode, episodes = args.seed, 0
    obs, _ = env.reset(seed=episode)
    start = np.ones(1, dtype=bool)
    policy.predict(obs, episode_start=start)  # warm-up: the goal's cost-to-go field
    while len(wall) < args.steps:
        t0, c0 = time.perf_counter(), time.thread_time()
        action, _ = policy.predict(obs, episode_start=start)
        cpu.append(time.thread_time() - c0)
        wall.append(time.perf_counter() - t0)
        start = np.zeros(1, dtype=bool)
        obs, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            episode += 1
            episodes += 1
            obs, _ = env.reset(seed=episode)
            start = np.ones(1, dtype=bool)
    w, c = np.array(wall) * 1e3, np.array(cpu) * 1e3
    result = {
        "benchmark": Path(__file__).stem,
        "predictor": args.predictor,
        "decisions": len(w),
        "episodes": episodes + 1,
        "n_samples": policy.n_samples,
        "iterations": policy.iterations,
        # the three deterministic sequences, the samples of every round, the final average
        "sequences_per_decision": 3 + policy.iterations * policy.n_samples + 1,
        "wall_ms": {"median": float(np.median(w)), "p90": float(np.percentile(w, 90))},
        "cpu_ms": {"median": float(np.median(c)), "p90": float(np.percentile(c, 90))},
        "budget_ms": BUDGET_MS,
        "within_budget_cpu_median": bool(np.median(c) <= BUDGET_MS),
        "reference_cumsum_us": _reference_us(),
        "load_average_1min": os.getloadavg()[0],
    }
    print(json.dumps(result, sort_keys=True))


if __name__ == "__main__":
    main()
