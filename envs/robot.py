"""Robot action models and their free-space rollouts (the step itself: :mod:`envs.dynamics`).

One class per action type (chosen by ``EnvConfig.robot_model``) maps a normalised action
in [-1, 1]² to a velocity command. Out-of-range actions are clipped to [-1, 1]; NaN or
infinite actions are an error. Commands respect speed, turn-rate and acceleration limits.

:func:`unicycle_rollout` and :func:`holonomic_rollout` predict, for many constant
commands at once (their ``*_sequence_rollout`` variants for one command per step), the
positions the env's robot reaches in free space (no contacts), by repeating the env's step:
planners score candidate actions with them, and ``tests/test_env_robot.py`` checks that
they agree with the env's physics.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from envs.config import EnvConfig
from envs.dynamics import (
    holonomic_command,
    holonomic_paths,
    holonomic_targets,
    unicycle_command,
    unicycle_constant_paths,
    unicycle_paths,
    unicycle_targets,
)
from thor_sim.data.errors import fmt_value
from thor_sim.data.model import PREDICTION_LENGTH


class Limits(Protocol):
    """The limits a rollout needs (an :class:`EnvConfig` or a policy's limits)."""

    @property
    def dt(self) -> float: ...
    @property
    def max_acceleration(self) -> float: ...
    @property
    def max_angular_acceleration(self) -> float: ...


@dataclass(slots=True)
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


_FLOATS = (np.dtype(np.float32), np.dtype(np.float64))


def check_action(action: np.ndarray) -> tuple[float, float]:
    """Validate an action: shape (2,), finite; returns it clipped to [-1, 1] as two floats."""
    if type(action) is np.ndarray and action.dtype in _FLOATS and action.shape == (2,):
        a0, a1 = action.tolist()  # the values np.asarray(action, np.float64) holds
        if math.isfinite(a0) and math.isfinite(a1):
            return min(max(a0, -1.0), 1.0), min(max(a1, -1.0), 1.0)
    try:
        a = np.asarray(action, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(
            f"action must be two numbers (an array of shape (2,)), got "
            f"{type(action).__name__} {fmt_value(action)}"
        ) from None
    if a.shape != (2,):
        raise ValueError(f"action must have shape (2,), got {a.shape}")
    a0, a1 = a.tolist()
    if not (math.isfinite(a0) and math.isfinite(a1)):
        raise ValueError(f"action must be finite, got {[a0, a1]}")
    return min(max(a0, -1.0), 1.0), min(max(a1, -1.0), 1.0)


def _f64(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float64)


def unicycle_rollout(
    speed_cmd: np.ndarray,
    turn_cmd: np.ndarray,
    speed0: float,
    turn0: float,
    limits: Limits,
    n_steps: int = PREDICTION_LENGTH,
) -> np.ndarray:
    """Robot-frame positions (C, n_steps, 2) [m] of C constant commands.

    The robot starts at the origin, heading +x, with forward speed ``speed0`` [m/s] and
    turn rate ``turn0`` [rad/s]; commands ``speed_cmd`` (C,) [m/s], ``turn_cmd`` (C,)
    [rad/s] are approached under the acceleration limits step by step, and each step
    integrates at the mid-step heading (the env's step, :mod:`envs.dynamics`).
    """
    dt = limits.dt
    return unicycle_constant_paths(
        _f64(speed_cmd).reshape(-1),
        _f64(turn_cmd).reshape(-1),
        float(speed0),
        float(turn0),
        limits.max_acceleration * dt,
        limits.max_angular_acceleration * dt,
        dt,
        n_steps,
    )


def unicycle_sequence_rollout(
    speed_cmd: np.ndarray,
    turn_cmd: np.ndarray,
    speed0: float,
    turn0: float,
    limits: Limits,
    reachable: bool = False,
) -> tuple[np.ndarray, np.ndarray]:
    """Robot-frame positions (C, T, 2) [m] and headings (C, T) [rad] of C command
    *sequences* ``speed_cmd``, ``turn_cmd`` (C, T) [m/s, rad/s], one command per step,
    each approached under the acceleration limits from the previous step's speed and turn
    rate (the env's step, :mod:`envs.dynamics`); start at the origin heading +x with
    ``speed0``, ``turn0``. Constant rows give :func:`unicycle_rollout`'s positions.
    ``reachable``: the caller guarantees every step's change is within the limits (the
    commands are then used as they are)."""
    dt = limits.dt
    return unicycle_paths(
        _f64(speed_cmd),
        _f64(turn_cmd),
        float(speed0),
        float(turn0),
        limits.max_acceleration * dt,
        limits.max_angular_acceleration * dt,
        dt,
        reachable,
    )


def holonomic_sequence_rollout(
    velocity_cmd: np.ndarray, velocity0: np.ndarray, limits: Limits, reachable: bool = False
) -> np.ndarray:
    """Robot-frame positions (C, T, 2) [m] of C velocity-command sequences (C, T, 2)
    [m/s] from velocity ``velocity0`` (2,), each step's command approached by at most
    ``max_acceleration · dt`` (as :meth:`HolonomicModel.command`); ``reachable`` as in
    :func:`unicycle_sequence_rollout`."""
    v0x, v0y = np.asarray(velocity0, dtype=np.float64).reshape(2).tolist()
    dt = limits.dt
    return holonomic_paths(
        _f64(velocity_cmd), v0x, v0y, limits.max_acceleration * dt, dt, reachable
    )


def holonomic_rollout(
    velocity_cmd: np.ndarray,
    velocity0: np.ndarray,
    limits: Limits,
    n_steps: int = PREDICTION_LENGTH,
) -> np.ndarray:
    """Robot-frame positions (C, n_steps, 2) [m] of C constant velocity commands (C, 2)
    [m/s] from velocity ``velocity0`` (2,), approached at ``max_acceleration`` step by
    step (as :meth:`HolonomicModel.command`)."""
    cmd = np.repeat(_f64(velocity_cmd).reshape(-1, 1, 2), n_steps, axis=1)
    return holonomic_sequence_rollout(cmd, velocity0, limits)


def _to_world(local: np.ndarray, state: RobotState) -> np.ndarray:
    """Robot-frame positions (..., 2) of a robot at ``state`` into the world frame."""
    c, s = math.cos(state.heading), math.sin(state.heading)
    return state.position + local @ np.array([[c, s], [-s, c]])


class UnicycleModel:
    """Action (speed, turn rate) ∈ [-1, 1]²: ``a[0] ≥ 0`` scales ``max_speed``, ``a[0] < 0``
    scales ``max_reverse_speed``; ``a[1]`` scales ``max_turn_rate`` (positive = left)."""

    def __init__(self, config: EnvConfig) -> None:
        self.config = config
        c = config
        self._limits = (
            c.max_speed,
            c.max_reverse_speed,
            c.max_turn_rate,
            c.max_acceleration * c.dt,
            c.max_angular_acceleration * c.dt,
            c.dt,
        )  # unicycle_command's, after the state (the config is frozen)

    def command(self, action: np.ndarray, state: RobotState) -> tuple[np.ndarray, float, float]:
        """Velocity command for one policy step.

        Returns ``(velocity (2,) [m/s] world frame at the new heading, turn_rate [rad/s],
        forward speed [m/s])`` after acceleration limits over ``dt``.
        """
        vx, vy, turn, speed = self.command_values(action, state)
        return np.array([vx, vy]), turn, speed

    def command_values(
        self, action: np.ndarray, state: RobotState
    ) -> tuple[float, float, float, float]:
        """:meth:`command` as four floats: velocity x, y [m/s], turn rate, forward speed."""
        a0, a1 = check_action(action)
        return unicycle_command(a0, a1, state.speed, state.turn_rate, state.heading, *self._limits)

    def rollout(self, actions: np.ndarray, state: RobotState, n_steps: int) -> np.ndarray:
        """World-frame positions (C, n_steps, 2) [m] after holding each normalised action
        (C, 2) (clipped to [-1, 1]) for ``n_steps`` steps from ``state``, in free space."""
        c = self.config
        a = np.clip(np.asarray(actions, dtype=np.float64).reshape(-1, 2), -1.0, 1.0)
        speed, turn = unicycle_targets(a, c.max_speed, c.max_reverse_speed, c.max_turn_rate)
        local = unicycle_rollout(speed, turn, state.speed, state.turn_rate, c, n_steps)
        return _to_world(local, state)


class HolonomicModel:
    """Action (forward, left) ∈ [-1, 1]² scales ``max_speed`` in the robot frame; the
    commanded speed is capped at ``max_speed``; heading stays fixed."""

    def __init__(self, config: EnvConfig) -> None:
        self.config = config

    def command(self, action: np.ndarray, state: RobotState) -> tuple[np.ndarray, float, float]:
        """See :meth:`UnicycleModel.command` (turn rate is always 0)."""
        vx, vy, turn, speed = self.command_values(action, state)
        return np.array([vx, vy]), turn, speed

    def command_values(
        self, action: np.ndarray, state: RobotState
    ) -> tuple[float, float, float, float]:
        """:meth:`command` as four floats: velocity x, y [m/s], turn rate (0), speed."""
        c = self.config
        a0, a1 = check_action(action)
        vx, vy, speed = holonomic_command(
            a0,
            a1,
            state.heading,
            float(state.velocity[0]),
            float(state.velocity[1]),
            c.max_speed,
            c.max_acceleration * c.dt,
        )
        return vx, vy, 0.0, speed

    def rollout(self, actions: np.ndarray, state: RobotState, n_steps: int) -> np.ndarray:
        """See :meth:`UnicycleModel.rollout`."""
        c = self.config
        a = np.clip(np.asarray(actions, dtype=np.float64).reshape(-1, 2), -1.0, 1.0)
        local = holonomic_targets(a, c.max_speed)
        ch, sh = math.cos(state.heading), math.sin(state.heading)
        to_local = np.array([[ch, -sh], [sh, ch]])  # world → robot frame (row vectors)
        rel = holonomic_rollout(local, state.velocity @ to_local, c, n_steps)
        return _to_world(rel, state)


def make_robot_model(config: EnvConfig) -> UnicycleModel | HolonomicModel:
    """The action model named by ``config.robot_model``."""
    return UnicycleModel(config) if config.robot_model == "unicycle" else HolonomicModel(config)
