"""Env-steps/s of the vector env (8 envs, one predictor call per step) vs 8 per-env envs
stepped one after another, per predictor, in one run. Prints JSON.

Both sides step the same seeded episodes (env i resets with ``seed + i``; later episodes
continue each env's random stream) with the same random actions, on the busiest recording
window, collisions not ending episodes, ``time_limit`` 120 s, resets inside the timed loop
(next-step autoreset on both sides), 1 torch thread; each figure is the best of 3 passes,
the two sides' passes alternating. The sides share one predictor; every pass starts with
its forecast memo empty (a pass reuses only the forecasts of its own episodes).
``tf_over_cvm_vector`` is tf-agent-action's rate over cvm's in the vector env.

With ``--cpu`` every pass is timed in this process's CPU time (``time.process_time``)
instead of wall time: on a loaded machine that moves much less with the other processes.

Usage: python benchmarks/bench_vector.py [--steps N] [--envs N] [--cpu]
"""

from __future__ import annotations

import argparse
import json
import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from envs.benchmark import busiest_recording, forget_forecasts
from envs.config import EnvConfig
from envs.vector_env import WarehouseNavVectorEnv
from envs.warehouse_nav import WarehouseNavEnv
from predictors import get_predictor

PREDICTORS = ("cvm", "tf-agent-action", "none")


def _config(predictor: str, recording: str) -> EnvConfig:
    return EnvConfig(
        predictor=get_predictor(predictor),
        recording=recording,
        terminate_on_collision=False,
        time_limit=120.0,
    )


def _vector_pass(
    config: EnvConfig, actions: np.ndarray, seed: int, clock: Callable[[], float]
) -> Callable[[], float]:
    """A timed pass of one :class:`WarehouseNavVectorEnv` (built and warmed up here)."""
    n_steps, n_envs, _ = actions.shape
    venv = WarehouseNavVectorEnv(n_envs, config)
    venv.reset(seed=seed)
    for t in range(10):  # warm-up
        venv.step(actions[t])

    def timed() -> float:
        forget_forecasts(config.predictor)
        start = clock()
        venv.reset(seed=seed)
        for t in range(n_steps):
            venv.step(actions[t])
        return clock() - start

    return timed


def _per_env_pass(
    config: EnvConfig, actions: np.ndarray, seed: int, clock: Callable[[], float]
) -> Callable[[], float]:
    """A timed pass of ``n_envs`` WarehouseNavEnvs stepped one after another (the same
    next-step resets as the vector env)."""
    n_steps, n_envs, _ = actions.shape
    envs = [WarehouseNavEnv(config) for _ in range(n_envs)]
    for i, env in enumerate(envs):  # warm-up
        env.reset(seed=seed + i)
        for t in range(10):
            env.step(actions[t, i])

    def timed() -> float:
        ended = [False] * n_envs
        forget_forecasts(config.predictor)
        start = clock()
        for i, env in enumerate(envs):
            env.reset(seed=seed + i)
        for t in range(n_steps):
            for i, env in enumerate(envs):
                if ended[i]:
                    env.reset()
                    ended[i] = False
                else:
                    _, _, terminated, truncated, _ = env.step(actions[t, i])
                    ended[i] = terminated or truncated
        return clock() - start

    return timed


def rates(
    config: EnvConfig,
    actions: np.ndarray,
    seed: int,
    repeats: int,
    clock: Callable[[], float] = time.perf_counter,
) -> tuple[float, float]:
    """(vector, per-env) env-steps/s, the best of ``repeats`` passes each; the two sides'
    passes alternate, so a change of load affects both alike. ``clock`` [s]: wall time,
    or ``time.process_time`` for this process's CPU time."""
    n_steps, n_envs, _ = actions.shape
    vector = _vector_pass(config, actions, seed, clock)
    alone = _per_env_pass(config, actions, seed, clock)
    best_vector = best_alone = math.inf
    for _ in range(repeats):
        best_vector = min(best_vector, vector())
        best_alone = min(best_alone, alone())
    return n_steps * n_envs / best_vector, n_steps * n_envs / best_alone


def run(
    n_steps: int = 400,
    n_envs: int = 8,
    seed: int = 0,
    repeats: int = 3,
    clock: Callable[[], float] = time.perf_counter,
) -> dict[str, Any]:
    """One row per predictor of :data:`PREDICTORS` and the tf/cvm ratio in the vector env."""
    import torch

    torch.set_num_threads(1)
    probe = WarehouseNavEnv(EnvConfig(predictor="none"))
    recording, _ = busiest_recording(probe)
    rng = np.random.default_rng(seed)
    actions = rng.uniform(-1, 1, size=(n_steps, n_envs, 2)).astype(np.float32)
    rows = []
    for name in PREDICTORS:
        config = _config(name, recording)
        vector, alone = rates(config, actions, seed, repeats, clock)
        rows.append(
            {
                "predictor": name,
                "vector_env_steps_per_s": vector,
                "per_env_steps_per_s": alone,
                "vector_over_per_env": vector / alone,
            }
        )
    rate = {row["predictor"]: row["vector_env_steps_per_s"] for row in rows}
    return {
        "rows": rows,
        "tf_over_cvm_vector": rate["tf-agent-action"] / rate["cvm"],
        "target_tf_over_cvm_vector": 0.6,
        "n_envs": n_envs,
        "n_steps": n_steps,
        "clock": "cpu" if clock is time.process_time else "wall",
        "recording": recording,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--steps", type=int, default=400)
    parser.add_argument("--envs", type=int, default=8)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--cpu", action="store_true", help="time CPU time of this process, not wall time"
    )
    args = parser.parse_args()
    clock = time.process_time if args.cpu else time.perf_counter
    result = run(n_steps=args.steps, n_envs=args.envs, seed=args.seed, clock=clock)
    print(json.dumps(result, sort_keys=True))


if __name__ == "__main__":
    main()
