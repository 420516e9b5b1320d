"""Episode metrics when a wrapper ends the episode (Gymnasium's ``TimeLimit``).

``gymnasium.make(ENV_ID, max_episode_steps=N)`` wraps the env in
:class:`gymnasium.wrappers.TimeLimit`, which sets ``truncated=True`` after N steps without
the env knowing: in gymnasium 1.x ``env.unwrapped.spec.max_episode_steps`` is ``None``
(``make`` stores the limit only on the wrapper), so the env cannot see the limit coming.
The env is therefore registered with :class:`EpisodeMetricsAtEnd` as an additional
wrapper; ``make`` applies additional wrappers *outside* ``TimeLimit``, so this wrapper
sees the final ``truncated`` flag and, when the env itself did not end the episode, asks
it for the episode report (:meth:`envs.warehouse_nav.WarehouseNavEnv.end_episode`).

The env's own limit is ``time_limit`` [s] (``EnvConfig``); with both, the episode ends at
whichever comes first, and ``info["episode_metrics"]`` is there either way.
"""

from __future__ import annotations

from typing import Any, Final

import gymnasium as gym
from gymnasium.envs.registration import WrapperSpec

METRICS_KEY: Final[str] = "episode_metrics"


class EpisodeMetricsAtEnd(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Adds ``info["episode_metrics"]`` when an inner wrapper truncated the episode.

    Pass-through for every other step (the env's own episode ends already carry the
    metrics). The inner env must be a ``WarehouseNavEnv`` (``env.unwrapped.end_episode``).
    """

    def __init__(self, env: gym.Env) -> None:
        gym.utils.RecordConstructorArgs.__init__(self)
        gym.Wrapper.__init__(self, env)

    def step(self, action: Any) -> tuple[Any, Any, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        if (terminated or truncated) and METRICS_KEY not in info:
            info = {**info, METRICS_KEY: self.env.unwrapped.end_episode(timeout=bool(truncated))}
        return obs, reward, terminated, truncated, info


WRAPPER_SPEC: Final[WrapperSpec] = WrapperSpec(
    name="EpisodeMetricsAtEnd",
    entry_point="envs.episode_end:EpisodeMetricsAtEnd",
    kwargs={},
)
"""The additional wrapper ``ThorSim/WarehouseNav-v1`` is registered with."""
