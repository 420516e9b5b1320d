"""Robot dynamics: action models and their vectorised rollouts (one implementation).

One class per action type (chosen by ``EnvConfig.robot_model``) maps a normalised action
in [-1, 1]² to a velocity command. Out-of-range actions are clipped to [-1, 1]; NaN or
infinite actions are an error. Commands respect speed, turn-rate and acceleration limits.

:func:`unicycle_rollout` and :func:`holonomic_rollout` predict, for many constant
commands at once (their ``*_sequence_rollout`` variants for one command per step), the positions the env's robot reaches in free space (no contacts):
planners score candidate actions with them, and ``tests/test_env_robot.py`` checks that
they agree with the env's physics.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from envs.config import EnvConfig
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


def _approach(current: float, target: float, max_change: float) -> float:
    return current + min(max(target - current, -max_change), max_change)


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
    [rad/s] are approached under the acceleration limits, and each step integrates at the
    mid-step heading (as :meth:`UnicycleModel.command`).
    """
    dt = limits.dt
    k = np.arange(1, n_steps + 1)[None, :]  # (1, T)
    dv = limits.max_acceleration * dt * k
    dw = limits.max_angular_acceleration * dt * k
    speed = np.clip(speed_cmd[:, None], speed0 - dv, speed0 + dv)  # (C, T)
    turn = np.clip(turn_cmd[:, None], turn0 - dw, turn0 + dw)
    heading_end = np.cumsum(turn * dt, axis=1)
    heading_mid = heading_end - 0.5 * turn * dt
    step = speed * dt
    return np.stack(
        [
            np.cumsum(step * np.cos(heading_mid), axis=1),
            np.cumsum(step * np.sin(heading_mid), axis=1),
        ],
        axis=-1,
    )


def _rate_limited(cmd: np.ndarray, x0: float, max_change: float) -> np.ndarray:
    """(C, T) values reached when approaching commands ``cmd`` (C, T) step by step from
    ``x0`` by at most ``max_change`` per step (as :func:`_approach`)."""
    out = np.empty_like(cmd)
    x = np.full(len(cmd), float(x0))
    for k in range(cmd.shape[1]):
        x = x + np.clip(cmd[:, k] - x, -max_change, max_change)
        out[:, k] = x
    return out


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
    rate (as :meth:`UnicycleModel.command`); start at the origin heading +x with
    ``speed0``, ``turn0``. Constant rows give :func:`unicycle_rollout`'s positions.
    ``reachable``: the caller guarantees every step's change is within the limits (the
    commands are then reached exactly and the step-by-step approach is skipped)."""
    dt = limits.dt
    speed = np.asarray(speed_cmd, dtype=np.float64)
    turn = np.asarray(turn_cmd, dtype=np.float64)
    if not reachable:
        speed = _rate_limited(speed, speed0, limits.max_acceleration * dt)
        turn = _rate_limited(turn, turn0, limits.max_angular_acceleration * dt)
    heading_end = np.cumsum(turn * dt, axis=1)
    heading_mid = heading_end - 0.5 * turn * dt
    step = speed * dt
    positions = np.stack(
        [
            np.cumsum(step * np.cos(heading_mid), axis=1),
            np.cumsum(step * np.sin(heading_mid), axis=1),
        ],
        axis=-1,
    )
    return positions, heading_end


def holonomic_sequence_rollout(
    velocity_cmd: np.ndarray, velocity0: np.ndarray, limits: Limits, reachable: bool = False
) -> np.ndarray:
    """Robot-frame positions (C, T, 2) [m] of C velocity-command sequences (C, T, 2)
    [m/s] from velocity ``velocity0`` (2,), each step's command approached by at most
    ``max_acceleration · dt`` (as :meth:`HolonomicModel.command`); ``reachable`` as in
    :func:`unicycle_sequence_rollout`."""
    cmd = np.asarray(velocity_cmd, dtype=np.float64)
    if reachable:
        return np.cumsum(cmd * limits.dt, axis=1)
    max_change = limits.max_acceleration * limits.dt
    velocity = np.empty_like(cmd)
    v = np.broadcast_to(np.asarray(velocity0, dtype=np.float64), (len(cmd), 2))
    for k in range(cmd.shape[1]):
        delta = cmd[:, k] - v
        norm = np.hypot(delta[:, 0], delta[:, 1])
        scale = np.where(norm > max_change, max_change / np.maximum(norm, 1e-12), 1.0)
        v = v + delta * scale[:, None]
        velocity[:, k] = v
    return np.cumsum(velocity * limits.dt, axis=1)


def holonomic_rollout(
    velocity_cmd: np.ndarray,
    velocity0: np.ndarray,
    limits: Limits,
    n_steps: int = PREDICTION_LENGTH,
) -> np.ndarray:
    """Robot-frame positions (C, n_steps, 2) [m] of C constant velocity commands (C, 2)
    [m/s] from velocity ``velocity0`` (2,), approached at ``max_acceleration`` (as
    :meth:`HolonomicModel.command`)."""
    dt = limits.dt
    delta = velocity_cmd - velocity0  # (C, 2)
    norm = np.hypot(delta[:, 0], delta[:, 1])[:, None]  # (C, 1)
    reach = limits.max_acceleration * dt * np.arange(1, n_steps + 1)[None, :]  # (1, T)
    frac = np.where(norm > 0, np.minimum(1.0, reach / np.maximum(norm, 1e-12)), 1.0)  # (C, T)
    velocity = velocity0 + frac[..., None] * delta[:, None, :]  # (C, T, 2)
    return np.cumsum(velocity * dt, axis=1)


def _to_world(local: np.ndarray, state: RobotState) -> np.ndarray:
    """Robot-frame positions (..., 2) of a robot at ``state`` into the world frame."""
    c, s = math.cos(state.heading), math.sin(state.heading)
    return state.position + local @ np.array([[c, s], [-s, c]])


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

    def rollout(self, actions: np.ndarray, state: RobotState, n_steps: int) -> np.ndarray:
        """World-frame positions (C, n_steps, 2) [m] after holding each normalised action
        (C, 2) (clipped to [-1, 1]) for ``n_steps`` steps from ``state``, in free space."""
        c = self.config
        a = np.clip(np.asarray(actions, dtype=np.float64), -1.0, 1.0)
        speed = np.where(a[:, 0] >= 0, a[:, 0] * c.max_speed, a[:, 0] * c.max_reverse_speed)
        local = unicycle_rollout(
            speed, a[:, 1] * c.max_turn_rate, state.speed, state.turn_rate, c, n_steps
        )
        return _to_world(local, state)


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

    def rollout(self, actions: np.ndarray, state: RobotState, n_steps: int) -> np.ndarray:
        """See :meth:`UnicycleModel.rollout`."""
        c = self.config
        local = np.clip(np.asarray(actions, dtype=np.float64), -1.0, 1.0) * c.max_speed
        norm = np.hypot(local[:, 0], local[:, 1])[:, None]
        local = np.where(norm > c.max_speed, local * (c.max_speed / np.maximum(norm, 1e-12)), local)
        ch, sh = math.cos(state.heading), math.sin(state.heading)
        to_local = np.array([[ch, -sh], [sh, ch]])  # world → robot frame (row vectors)
        rel = holonomic_rollout(local, state.velocity @ to_local, c, n_steps)
        return _to_world(rel, state)


def make_robot_model(config: EnvConfig) -> UnicycleModel | HolonomicModel:
    """The action model named by ``config.robot_model``."""
    return UnicycleModel(config) if config.robot_model == "unicycle" else HolonomicModel(config)
