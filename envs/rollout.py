"""The one episode loop: reset, then act and step until the episode ends.

Every caller that runs episodes uses :func:`rollout`: episode specs (:mod:`envs.spec`),
policy evaluation and rendering (:mod:`agents.episodes`) and the speed benchmark
(:mod:`envs.benchmark`). Hooks see every rendered frame (``on_frame``) and every step's
outcome (``on_step``, e.g. to count or time steps); neither changes the episode.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

Observation = dict[str, np.ndarray]
Actor = Callable[[Observation, int], Any]
"""``act(obs, step)`` → the action (2,) for policy step ``step`` (0-based) given ``obs``."""
StepHook = Callable[[int, Observation, float, bool, bool, dict[str, Any]], None]
"""``on_step(step, obs, reward, terminated, truncated, info)`` after each step."""


class Env(Protocol):
    """What :func:`rollout` needs of an env (``envs.warehouse_nav.WarehouseNavEnv``)."""

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Observation, dict[str, Any]]: ...

    def step(self, action: np.ndarray) -> tuple[Observation, float, bool, bool, dict[str, Any]]: ...

    def render(self) -> np.ndarray | None: ...


@runtime_checkable
class PredictingPolicy(Protocol):
    """SB3's ``predict`` protocol (every policy of :mod:`agents.registry`; that package's
    ``Policy`` is this protocol)."""

    def predict(
        self,
        observation: Observation,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, Any]: ...


@dataclass(frozen=True)
class RolloutResult:
    """Outcome of one :func:`rollout`.

    Attributes:
        metrics: ``info["episode_metrics"]`` of the last step, or None when ``max_steps``
            ran out before the episode ended.
        total_reward: undiscounted return over the steps taken.
        n_steps: policy steps taken.
    """

    metrics: dict[str, Any] | None
    total_reward: float
    n_steps: int


def policy_actor(policy: PredictingPolicy, *, show_plan_on: Any = None) -> Actor:
    """An actor calling ``policy.predict(obs, state, episode_start, deterministic=True)``
    with the recurrent state carried over and ``episode_start`` (1,) True at step 0 only
    (SB3's convention); actions as float32.

    ``show_plan_on``: an env whose ``set_planned_path`` receives the policy's
    ``planned_path`` ((T, 2) world-frame [m]; None when the policy has none) after each
    ``predict``, so rendered frames show the plan.
    """
    state: Any = None
    first, later = np.ones(1, dtype=bool), np.zeros(1, dtype=bool)

    def act(obs: Observation, step: int) -> np.ndarray:
        nonlocal state
        if step == 0:
            state = None
        action, state = policy.predict(
            obs, state=state, episode_start=first if step == 0 else later, deterministic=True
        )
        if show_plan_on is not None:
            show_plan_on.set_planned_path(getattr(policy, "planned_path", None))
        return np.asarray(action, dtype=np.float32)

    return act


def action_list_actor(actions: Sequence[Sequence[float]]) -> Actor:
    """An actor replaying a fixed list of actions (float32); use ``max_steps=len(actions)``."""

    def act(obs: Observation, step: int) -> np.ndarray:
        return np.asarray(actions[step], dtype=np.float32)

    return act


def rollout(
    env: Env,
    act: Actor,
    *,
    seed: int | None = None,
    options: Mapping[str, Any] | None = None,
    max_steps: int | None = None,
    on_frame: Callable[[np.ndarray], None] | None = None,
    on_step: StepHook | None = None,
    reset_obs: Observation | None = None,
) -> RolloutResult:
    """Reset ``env`` (``seed``, ``options``) and step it with ``act`` until the episode
    ends or ``max_steps`` steps were taken (None: no bound but the env's own).

    ``on_frame`` receives ``env.render()`` after the reset and after every step (the env
    needs ``render_mode="rgb_array"``); ``on_step`` every step's outcome. A caller that
    reset the env itself (to report reset errors its own way) passes the observation
    ``reset`` returned as ``reset_obs`` (then ``seed`` and ``options`` must be None).
    """
    if reset_obs is None:
        obs, _ = env.reset(seed=seed, options=dict(options) if options else None)
    elif seed is not None or options:
        raise ValueError("rollout: pass seed/options or reset_obs, not both")
    else:
        obs = reset_obs
    if on_frame is not None:
        on_frame(env.render())  # type: ignore[arg-type]
    total, steps = 0.0, 0
    metrics: dict[str, Any] | None = None
    while max_steps is None or steps < max_steps:
        obs, reward, terminated, truncated, info = env.step(act(obs, steps))
        total += float(reward)
        if on_step is not None:
            on_step(steps, obs, reward, terminated, truncated, info)
        steps += 1
        if on_frame is not None:
            on_frame(env.render())  # type: ignore[arg-type]
        if terminated or truncated:
            metrics = info["episode_metrics"]
            break
    return RolloutResult(metrics=metrics, total_reward=total, n_steps=steps)
