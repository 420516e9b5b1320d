"""Several episodes of one sweep cell in one worker, stepped by the batched core.

:func:`run_batched` runs the episodes of one cell (same env config, predictor and policy)
``slots`` at a time in :class:`envs.vector.BatchedCore`: one predictor call per step for
all running episodes. Each episode is what :func:`agents.episodes.run_episode` makes of it
alone — its own env, its own policy instance (trained policies: the one cached instance,
as there), its seeded reset, its checked ``predict`` — so its metrics are identical; when
an episode ends, the next seed starts in its slot. An episode whose policy, reset or
forecast raises fails alone: its result is the exception and the other slots go on.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from agents.episodes import (
    RETURN_KEY,
    STEPS_KEY,
    CheckedPolicy,
    make_env,
    resolve_policy,
)
from envs.config import EnvConfig
from envs.rollout import policy_actor
from envs.vector import BatchedCore
from envs.warehouse_nav import WarehouseNavEnv
from thor_sim.interrupt import raise_if_interrupted

logger = logging.getLogger(__name__)

EpisodeResult = dict[str, Any] | BaseException
"""An episode's metrics (as :func:`agents.episodes.run_episode` returns them) or what it raised."""


@dataclass
class _Running:
    """One running episode of a slot."""

    index: int
    env: WarehouseNavEnv
    act: Callable[[Any, int], np.ndarray]
    obs: Any
    steps: int = 0
    total: float = 0.0
    closed: bool = field(default=False)


def _start(
    index: int,
    env_config: EnvConfig | Mapping[str, Any],
    policy_spec: str | Path | Any,
    seed: int,
    policy_params: Mapping[str, Any] | None,
) -> _Running:
    """Env, policy and seeded reset of one episode, in :func:`run_episode`'s order."""
    env = make_env(env_config)
    try:
        policy = resolve_policy(policy_spec, env.config, policy_params)
        name = str(policy_spec) if isinstance(policy_spec, str | Path) else None
        label = name or getattr(policy, "name", None) or type(policy).__name__
        act = policy_actor(CheckedPolicy(policy, str(label)))
        obs, _ = env.reset(seed=seed)
    except BaseException:
        env.close()
        raise
    return _Running(index=index, env=env, act=act, obs=obs)


def _metrics(info: dict[str, Any], total: float, steps: int) -> dict[str, Any]:
    """The episode metrics plus return and steps (as :func:`agents.episodes.rollout`)."""
    metrics = dict(info["episode_metrics"])
    for key in (RETURN_KEY, STEPS_KEY):
        if key in metrics:
            raise ValueError(f"episode metric {key!r} clashes with the key run_episode adds")
    metrics[RETURN_KEY] = total
    metrics[STEPS_KEY] = steps
    return metrics


def run_batched(
    env_config: EnvConfig | Mapping[str, Any],
    policy_spec: str | Path | Any,
    seeds: Sequence[int],
    *,
    policy_params: Mapping[str, Any] | None = None,
    slots: int = 8,
) -> list[EpisodeResult]:
    """The episodes ``seeds`` of one cell, ``slots`` at a time; results in seed order.

    Raises:
        Interrupted: a SIGINT/SIGTERM arrived (:mod:`thor_sim.interrupt`); no result.
    """
    if not isinstance(slots, int) or isinstance(slots, bool) or slots < 1:
        raise ValueError(f"slots must be a positive integer, got {slots!r}")
    results: list[EpisodeResult | None] = [None] * len(seeds)
    pending = iter(range(len(seeds)))
    running: dict[int, _Running] = {}
    core: BatchedCore | None = None

    def finish(slot: int, result: EpisodeResult) -> None:
        episode = running.pop(slot)
        episode.env.close()
        results[episode.index] = result

    def fill(slot: int) -> None:
        """Start the next episode that starts in ``slot`` (failed starts are results)."""
        nonlocal core
        for index in pending:
            try:
                episode = _start(index, env_config, policy_spec, seeds[index], policy_params)
            except BaseException as exc:  # noqa: BLE001 - the episode's result
                raise_if_interrupted()
                results[index] = exc
                continue
            running[slot] = episode
            if core is None:
                core = BatchedCore([episode.env] * slots)
            core.replace(slot, episode.env)
            return

    try:
        for slot in range(slots):
            fill(slot)
        while running:
            actions: dict[int, np.ndarray] = {}
            for slot, episode in list(running.items()):
                try:
                    actions[slot] = episode.act(episode.obs, episode.steps)
                except BaseException as exc:  # noqa: BLE001 - the episode's result
                    raise_if_interrupted()
                    finish(slot, exc)
            assert core is not None or not actions
            stepped = core.step_slots(actions, isolate=True) if actions else {}
            raise_if_interrupted()
            for slot, out in stepped.items():
                if isinstance(out, BaseException):
                    finish(slot, out)
                    continue
                episode = running[slot]
                episode.obs, reward, terminated, truncated, info = out
                episode.total += float(reward)
                episode.steps += 1
                if terminated or truncated:
                    try:
                        result: EpisodeResult = _metrics(info, episode.total, episode.steps)
                    except ValueError as exc:
                        result = exc
                    finish(slot, result)
            for slot in range(slots):
                if slot not in running:
                    fill(slot)
    finally:
        for episode in running.values():
            episode.env.close()
    assert all(r is not None for r in results)
    return results  # type: ignore[return-value]
