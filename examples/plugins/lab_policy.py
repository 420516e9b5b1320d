"""A custom robot policy for thor-sim, loaded as a plugin (``lab_policy:make_cautious``).

A policy is anything with stable-baselines3's
``predict(observation, state=None, episode_start=None, deterministic=False) -> (action, state)``
(``agents.protocol.Policy``). The plugin target is a class or a factory function; it is
called with the policy's ``params`` from the sweep YAML or episode spec, plus
``env_config=`` (the env's :class:`envs.config.EnvConfig`) when it takes that keyword.

A class or function defined in a file of your own (this one, run from its directory) is a
plugin as it is. ``make_cautious`` also carries thor-sim's mark, ``@plugin``: that is what
qualifies it once the module is part of an installed package (or declare an entry point;
see docs/plugins.md). A file cannot make thor-sim call anything else.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from envs.config import EnvConfig
from thor_sim.plugins import plugin


class CautiousSeeker:
    """Drive towards the goal; slow down when any forecast position of a visible person
    comes within ``caution_distance`` of the robot.

    Observation (robot frame, x forward, y left): ``robot[:2]`` is the goal [m];
    ``forecast`` is (K, 12, 2) flattened, ``forecast_mask`` (K,).
    """

    def __init__(self, n_people: int, caution_distance: float, turn_gain: float) -> None:
        self.n_people = n_people
        self.caution_distance = caution_distance
        self.turn_gain = turn_gain

    def _act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        goal = obs["robot"][:2]
        bearing = float(np.arctan2(goal[1], goal[0]))
        turn = float(np.clip(self.turn_gain * bearing, -1.0, 1.0))
        forecast = obs["forecast"].reshape(self.n_people, -1, 2)
        present = obs["forecast_mask"] > 0.5
        speed = 1.0 if abs(bearing) < 1.0 else 0.3
        if present.any():
            nearest = float(np.min(np.hypot(*forecast[present].reshape(-1, 2).T)))
            speed *= float(np.clip(nearest / self.caution_distance, 0.2, 1.0))
        return np.array([speed, turn], dtype=np.float32)

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, Any]:
        """Actions (2,) for one observation dict, (N, 2) for a batch of N."""
        if observation["robot"].ndim == 2:  # batched: leading env axis
            n = observation["robot"].shape[0]
            actions = [self._act({k: v[i] for k, v in observation.items()}) for i in range(n)]
            return np.stack(actions), state
        return self._act(observation), state


@plugin
def make_cautious(
    env_config: EnvConfig, caution_distance: float = 2.0, turn_gain: float = 1.5
) -> CautiousSeeker:
    """The factory named in ``sweep.yaml``: reads the number of people from the env."""
    if caution_distance <= 0:
        raise ValueError(f"caution_distance must be > 0 m, got {caution_distance}")
    return CautiousSeeker(env_config.n_people, float(caution_distance), float(turn_gain))
