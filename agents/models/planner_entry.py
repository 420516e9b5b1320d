"""A scripted planner's command as an observation entry: the reference of a residual policy.

:class:`ReferenceActionWrapper` adds the entry ``reference`` (2,) — the normalised action
a scripted planner (:data:`REFERENCE_PLANNERS`) would take on this observation — to the
env's Dict observation. A policy trained on it
(:class:`agents.models.prior_policy.ReferencePriorPolicy`, ``thor-sim policy train
--action-prior predictive-sampler``) drives with mean action ``reference + learned
correction``: residual reinforcement learning over a local planner. The entry is
computed once per env step (so PPO's minibatch passes reuse it); :func:`with_reference`
computes the same entry when a trained policy drives an env without the wrapper
(:class:`agents.policy_files.trained.TrainedPolicy`).

``predictive-sampler`` decides from the current observation alone. ``predictive-mpc``
keeps an episode state (its warm start, remembered people, its sampling generator): the
wrapper restarts it at every env reset and then feeds it every observation of the
episode in order, and a trained policy restarts it at ``episode_start`` — the same
decisions on the same episode, as long as the policy sees every step's observation once
(one planner per env; a batch of several observations is refused).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Final

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from envs.config import EnvConfig

REFERENCE_ENTRY: Final[str] = "reference"
REFERENCE_METADATA_KEY: Final[str] = "reference_planner"
"""``policy.json`` key naming the planner of a policy that observes ``reference``."""
REFERENCE_PLANNERS: Final[tuple[str, ...]] = ("predictive-sampler", "predictive-mpc")
"""Planners a residual policy can start from."""
STATEFUL_REFERENCE_PLANNERS: Final[tuple[str, ...]] = ("predictive-mpc",)
"""Planners with an episode state (restarted at each episode start; one per env)."""


def check_reference_planner(name: Any) -> str:
    """``name`` if it is one of :data:`REFERENCE_PLANNERS`, else a ValueError."""
    if name not in REFERENCE_PLANNERS:
        raise ValueError(
            f"reference planner must be one of {list(REFERENCE_PLANNERS)}, got {name!r}"
        )
    return str(name)


def reference_space() -> spaces.Box:
    """Box(-1, 1, (2,), float32): a normalised action."""
    return spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)


def with_reference_space(dict_space: spaces.Dict) -> spaces.Dict:
    """``dict_space`` plus the ``reference`` entry (gymnasium sorts the keys)."""
    if REFERENCE_ENTRY in dict_space.spaces:
        raise ValueError(f"the observation already has a {REFERENCE_ENTRY!r} entry")
    return spaces.Dict({**dict_space.spaces, REFERENCE_ENTRY: reference_space()})


def reference_planner(name: str, env_config: EnvConfig, layout: Any = None) -> Any:
    """A new scripted planner ``name`` (:data:`REFERENCE_PLANNERS`) for ``env_config``,
    with its default parameters (``get_policy(name, env_config=env_config)``). The MPC
    plans on ``layout`` (an env's own, e.g. a programmatic scene's), by default the one
    ``env_config`` names."""
    from agents.planners.mpc.planner import PredictiveMPC
    from agents.planners.sampler.planner import PredictiveSampler

    if check_reference_planner(name) == "predictive-mpc":
        return PredictiveMPC.from_env(env_config, layout)
    return PredictiveSampler.from_env(env_config)


def with_reference(
    observation: Mapping[str, Any], planner: Any, episode_start: Any = None
) -> dict[str, Any]:
    """The Dict ``observation`` (one or a batch) plus ``reference``: ``planner``'s
    actions (2,) or (N, 2) float32. ``episode_start`` (SB3's (N,) flags) goes to the
    planner: a stateful one restarts its episode there."""
    if REFERENCE_ENTRY in observation:
        raise ValueError(f"the observation already has a {REFERENCE_ENTRY!r} entry")
    action, _ = planner.predict(observation, episode_start=episode_start, deterministic=True)
    return {**observation, REFERENCE_ENTRY: np.asarray(action, dtype=np.float32)}


def with_reference_batch(
    observations: list[Mapping[str, Any]], planner: Any
) -> list[dict[str, Any]]:
    """:func:`with_reference` of each of several single observations, the planner
    deciding all of them in one batched ``predict`` call (on the entries it ``reads``,
    when it names them; else on all)."""
    if not observations:
        return []
    if any(REFERENCE_ENTRY in obs for obs in observations):
        raise ValueError(f"the observation already has a {REFERENCE_ENTRY!r} entry")
    first = observations[0]
    keys = [k for k in getattr(planner, "reads", first) if k in first]  # what it decides from
    batch = {k: np.stack([obs[k] for obs in observations]) for k in keys}
    actions, _ = planner.predict(batch, deterministic=True)
    actions = np.asarray(actions, dtype=np.float32)
    return [{**obs, REFERENCE_ENTRY: a} for obs, a in zip(observations, actions, strict=True)]


class ReferenceActionWrapper(gym.ObservationWrapper):
    """Adds ``reference`` (2,): the action of the scripted planner ``planner`` on the
    observation (see the module docstring). Wraps a ``WarehouseNavEnv`` (or a wrapper of
    it with the Dict observation). A stateful planner restarts its episode at every
    ``reset`` and must see each observation once, in order (``observation`` decides)."""

    def __init__(self, env: gym.Env, planner: str) -> None:
        super().__init__(env)
        self.planner_name = check_reference_planner(planner)
        base = env.unwrapped  # the planner plans on the layout the env replays in
        self.planner = reference_planner(planner, base.config, base.layout)  # type: ignore[attr-defined]
        self.stateful = planner in STATEFUL_REFERENCE_PLANNERS
        self.observation_space = with_reference_space(env.observation_space)  # type: ignore[arg-type]
        self._prepared_goal: np.ndarray | None = None  # the goal last passed to prepare

    def prepare(self, goal: np.ndarray | None) -> None:
        """Let the planner build ahead what it needs for an episode to ``goal`` (2,) [m]
        (its ``prepare(goal)``, if it has one; once per goal): called by
        :meth:`agents.training.vec.BatchedForecastVecEnv.prepare_resets`. Changes no decision."""
        prepare = getattr(self.planner, "prepare", None)
        if goal is None or prepare is None or goal is self._prepared_goal:
            return
        prepare(goal)
        self._prepared_goal = goal

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        if self.stateful:
            self.planner.reset()
        return super().reset(**kwargs)

    def observation(self, observation: dict[str, Any]) -> dict[str, Any]:
        return with_reference(observation, self.planner)
