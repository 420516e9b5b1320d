"""Robot action models: map a normalised action in [-1, 1]² to a velocity command.

One class per action type (chosen by ``EnvConfig.robot_model``). Out-of-range actions are
clipped to [-1, 1]; NaN or infinite actions are an error. Commands respect speed, turn-rate
and acceleration limits.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from envs.config import EnvConfig


@dataclass
class RobotState:
    """Kinematic state of the robot.

    Attributes:
        position: (2,) [m] world frame.
        heading: [rad] world frame.
        velocity: (2,) [m/s] world frame.
        speed: signed forward speed [m/s] (unicycle) or |velocity| (holonomic).
        turn_rate: [rad/s].
    """

    position: np.ndarray
    heading: float
    velocity: np.ndarray
    speed: float = 0.0
    turn_rate: float = 0.0


def check_action(action: np.ndarray) -> tuple[float, float]:
    """Validate an action: shape (2,), finite; returns it clipped to [-1, 1] as two floats."""
    a = np.asarray(action, dtype=np.float64)
    if a.shape != (2,):
        raise ValueError(f"action must have shape (2,), got {a.shape}")
    a0, a1 = a.tolist()
    if not (math.isfinite(a0) and math.isfinite(a1)):
        raise ValueError(f"action must be finite, got {[a0, a1]}")
    return min(max(a0, -1.0), 1.0), min(max(a1, -1.0), 1.0)


def _approach(current: float, target: float, max_change: float) -> float:
    return current + min(max(target - current, -max_change), max_change)


class UnicycleModel:
    """Action (speed, turn rate) ∈ [-1, 1]²: ``a[0] ≥ 0`` scales ``max_speed``, ``a[0] < 0``
    scales ``max_reverse_speed``; ``a[1]`` scales ``max_turn_rate`` (positive = left)."""

    def __init__(self, config: EnvConfig) -> None:
        self.config = config

    def command(self, action: np.ndarray, state: RobotState) -> tuple[np.ndarray, float, float]:
        """Velocity command for one policy step.

        Returns ``(velocity (2,) [m/s] world frame at the new heading, turn_rate [rad/s],
        forward speed [m/s])`` after acceleration limits over ``dt``.
        """
        c = self.config
        a0, a1 = check_action(action)
        target_speed = a0 * (c.max_speed if a0 >= 0 else c.max_reverse_speed)
        target_turn = a1 * c.max_turn_rate
        speed = _approach(state.speed, target_speed, c.max_acceleration * c.dt)
        turn = _approach(state.turn_rate, target_turn, c.max_angular_acceleration * c.dt)
        heading = state.heading + 0.5 * turn * c.dt  # mid-step heading
        velocity = np.array([speed * math.cos(heading), speed * math.sin(heading)])
        return velocity, turn, speed


class HolonomicModel:
    """Action (forward, left) ∈ [-1, 1]² scales ``max_speed`` in the robot frame; the
    commanded speed is capped at ``max_speed``; heading stays fixed."""

    def __init__(self, config: EnvConfig) -> None:
        self.config = config

    def command(self, action: np.ndarray, state: RobotState) -> tuple[np.ndarray, float, float]:
        """See :meth:`UnicycleModel.command` (turn rate is always 0)."""
        c = self.config
        a = np.array(check_action(action))
        cos_h, sin_h = math.cos(state.heading), math.sin(state.heading)
        local = a * c.max_speed
        norm = float(np.hypot(*local))
        if norm > c.max_speed:
            local = local * (c.max_speed / norm)
        target = np.array(
            [cos_h * local[0] - sin_h * local[1], sin_h * local[0] + cos_h * local[1]]
        )
        delta = target - state.velocity
        max_change = c.max_acceleration * c.dt
        dn = float(np.hypot(*delta))
        if dn > max_change:
            delta = delta * (max_change / dn)
        velocity = state.velocity + delta
        return velocity, 0.0, float(np.hypot(*velocity))


def make_robot_model(config: EnvConfig) -> UnicycleModel | HolonomicModel:
    """The action model named by ``config.robot_model``."""
    return UnicycleModel(config) if config.robot_model == "unicycle" else HolonomicModel(config)
