"""Environment speed measurement used by ``thor-sim bench env`` and ``benchmarks/bench_env.py``."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from envs.config import EnvConfig
from envs.rollout import action_list_actor, rollout
from envs.warehouse_nav import WarehouseNavEnv

BENCH_PREDICTORS: tuple[str, ...] = ("none", "cvm", "tf-agent-action", "oracle")


def busiest_recording(env: WarehouseNavEnv) -> tuple[str, float]:
    """Name and start time [s] of the 0.4 s window where most people are visible at once."""
    best = ("", -1.0, -1)
    for rec in env.recordings:
        counts = rec.valid.sum(axis=0)
        i = int(np.argmax(counts[7:])) + 7
        if counts[i] > best[2]:
            best = (rec.name, float(rec.times[i]), int(counts[i]))
    return best[0], best[1]


def forget_forecasts(predictor: Any) -> Any:
    """Empty ``predictor``'s forecast memo (a learned predictor's
    :class:`~predictors.forecast_memo.ForecastMemo`), so a timed pass never reuses the
    forecasts of another; returns the memo, or None for a predictor without one."""
    memo = getattr(predictor, "memo", None)
    if memo is not None:
        memo.clear()
    return memo


def env_steps_per_s(
    predictor: str,
    *,
    n_steps: int = 2000,
    seed: int = 0,
    config: dict[str, Any] | None = None,
    repeats: int = 3,
    clock: Callable[[], float] = time.perf_counter,
) -> tuple[float, float, float | None]:
    """Env steps per second with ``predictor`` (random actions, resets included): the
    best of ``repeats`` passes over the same seeded episodes, as the bare replay loop is
    timed (best of its repeats), so both sides of a ratio are measured alike; ``clock``
    [s]: wall time, or e.g. ``time.process_time`` for CPU time.

    Every pass starts with the predictor's forecast memo empty (a learned predictor's
    :class:`~predictors.forecast_memo.ForecastMemo`), so a pass reuses forecasts of its
    own episodes only, never those of the pass before.

    Returns ``(steps_per_s, mean visible people per step, the memo's hit rate in the best
    pass or None for a predictor without one)``.
    """
    import torch

    torch.set_num_threads(1)
    cfg = EnvConfig.from_kwargs(
        **{
            "predictor": predictor,
            "terminate_on_collision": False,
            "time_limit": 120.0,
            **(config or {}),
        }
    )
    env = WarehouseNavEnv(config=cfg)
    rng = np.random.default_rng(seed)
    actions = rng.uniform(-1, 1, size=(n_steps, 2)).astype(np.float32)
    # Warm-up (first predictor call, caches).
    rollout(env, action_list_actor(actions), seed=seed, max_steps=20)
    people = 0.0
    done = 0

    def act(obs: dict[str, np.ndarray], step: int) -> np.ndarray:
        return actions[done + step]

    def count(step: int, obs: dict[str, np.ndarray], *_: Any) -> None:
        nonlocal people
        people += float(obs["people_mask"].sum())

    best, hit_rate = math.inf, None
    for _ in range(repeats):
        people, done = 0.0, 0
        memo = forget_forecasts(env.predictor)
        start = clock()
        episode_seed: int | None = seed  # later episodes continue the env's random stream
        while done < n_steps:
            result = rollout(env, act, seed=episode_seed, max_steps=n_steps - done, on_step=count)
            done += result.n_steps
            episode_seed = None
        elapsed = clock() - start
        if elapsed < best:
            best = elapsed
            hit_rate = None if memo is None else memo.stats.hit_rate
    return n_steps / best, people / n_steps, hit_rate


def reset_ms(
    predictor: str = "cvm",
    *,
    n_resets: int = 50,
    seed: int = 0,
    repeats: int = 3,
    clock: Callable[[], float] = time.perf_counter,
) -> float:
    """Mean time [ms] (``clock``: wall time by default) of ``env.reset(seed=seed + i)``
    over ``n_resets`` seeded episodes of the default env (every recording, as in
    training), best of ``repeats`` passes (the first pass also builds each recording's
    tables once)."""
    env = WarehouseNavEnv(config=EnvConfig.from_kwargs(predictor=predictor))
    best = math.inf
    for _ in range(repeats):
        start = clock()
        for i in range(n_resets):
            env.reset(seed=seed + i)
        best = min(best, clock() - start)
    return best / n_resets * 1e3


def run_env_benchmark(
    n_steps: int = 2000,
    seed: int = 0,
    *,
    predictors: tuple[str, ...] = BENCH_PREDICTORS,
    repeats: int = 3,
    clock: Callable[[], float] = time.perf_counter,
) -> dict[str, Any]:
    """Env steps/s for every predictor in :data:`BENCH_PREDICTORS`, a ``reactive`` row (cvm
    with ``human_model: reactive``) and the bare replay loop, measured in one run, single
    env, 1 torch thread; every row is the best of 3 passes, like the bare loop (timed
    first and last, the faster kept: the ratios never favour the env). Also the
    mean reset time with cvm (``reset_ms_cvm``: episode sampling, a fresh space, the first
    observation), which dominates training when episodes are short, and the forecast
    memo's hit rate of each learned predictor's row (``forecast_memo_hit_rate``: the share
    of people whose forecast the pass had already computed, in an earlier episode).

    ``predictors`` (the rows to time besides ``reactive``; cvm among them, the row the
    reactive one is compared with), ``repeats`` and ``clock`` [s] (wall time, or ``time.process_time`` for CPU
    time: ``benchmarks/bench_env_cpu.py``) apply to every row, the bare loop's included."""
    from thor_sim.world.benchmark import bare_replay_steps_per_s

    if "cvm" not in predictors:
        raise ValueError(f"predictors must include cvm (the reactive row's), got {predictors}")
    probe = WarehouseNavEnv(config=EnvConfig(predictor="none"))
    recording, start_time = busiest_recording(probe)
    rec = next(r for r in probe.recordings if r.name == recording)
    config = {"recording": recording}
    physics_dt = probe.config.dt / probe.config.substeps
    # The bare loop is timed before and after the env rows and the faster figure kept, so
    # a load change during the run does not favour either side of the ratios.
    timing = {"repeats": repeats, "clock": clock}
    bare_first = bare_replay_steps_per_s(rec, probe.layout, physics_dt=physics_dt, **timing)
    steps: dict[str, float] = {}
    people: dict[str, float] = {}
    memo_hits: dict[str, float] = {}
    for name in predictors:
        steps[name], people[name], hit_rate = env_steps_per_s(
            name, n_steps=n_steps, seed=seed, config=config, **timing
        )
        if hit_rate is not None:
            memo_hits[name] = hit_rate
    # Reactive people (human_model: reactive) with cvm, on the same episodes.
    steps["reactive"], _, _ = env_steps_per_s(
        "cvm", n_steps=n_steps, seed=seed, config={**config, "human_model": "reactive"}, **timing
    )
    reset = reset_ms("cvm", seed=seed, repeats=repeats, clock=clock)
    bare_last = bare_replay_steps_per_s(rec, probe.layout, physics_dt=physics_dt, **timing)
    bare = max(bare_first, bare_last)
    return {
        "steps_per_s": steps,
        "bare_replay_steps_per_s": bare,
        "ratio_to_bare": {k: v / bare for k, v in steps.items()},
        "n_people": int(rec.valid.sum(axis=0).max()),
        "mean_observed_people": people["cvm"],
        "recording": recording,
        "n_steps": n_steps,
        "reset_ms_cvm": reset,
        "forecast_memo_hit_rate": memo_hits,
        "bare_replay_steps_per_s_first_last": [bare_first, bare_last],
    }
