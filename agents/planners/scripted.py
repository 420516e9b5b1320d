"""Scripted policies that ignore forecasts: ``goal-seeker`` and ``reactive-stop``."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from agents.protocol import (
    RobotLimits,
    ScriptedPolicy,
    check_non_negative,
    check_positive,
    goal_command,
)


# --------------------------------------------------------------------------- goal-seeker
@dataclass(frozen=True)
class GoalSeeker(ScriptedPolicy):
    """``goal-seeker``: turn towards the goal and drive at full speed; ignores people.

    Attributes:
        limits: the robot.
        turn_gain: turn rate per radian of bearing to the goal [1/s].
        slowdown_distance: speed ramps down linearly inside this goal distance [m].
    """

    limits: RobotLimits = field(default_factory=RobotLimits)
    turn_gain: float = 2.0
    slowdown_distance: float = 0.8

    def __post_init__(self) -> None:
        check_positive(self, ("turn_gain",))
        check_non_negative(self, ("slowdown_distance",))

    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        return goal_command(obs["robot"][:2], self.limits, self.turn_gain, self.slowdown_distance)


# --------------------------------------------------------------------------- reactive-stop
@dataclass(frozen=True)
class ReactiveStop(ScriptedPolicy):
    """``reactive-stop``: goal-seeker that slows down for, then stops at, people ahead.

    A visible person (``people_mask``) is *ahead* when their position projected on the
    commanded direction of motion is positive and their lateral offset is below
    ``robot_radius + person_radius + lateral_margin``. With ``d`` the centre distance to
    the nearest person ahead, the speed is scaled by
    ``clip((d - stop_distance) / (slow_distance - stop_distance), 0, 1)``: zero at or
    inside ``stop_distance``, full beyond ``slow_distance``. Turning is not limited, so the
    robot can still turn away.

    Attributes:
        limits: the robot.
        turn_gain, slowdown_distance: as :class:`GoalSeeker`.
        stop_distance: centre distance [m] at or below which the robot stops.
        slow_distance: centre distance [m] below which the robot slows down.
        lateral_margin: extra half-width of the corridor ahead [m].
    """

    limits: RobotLimits = field(default_factory=RobotLimits)
    turn_gain: float = 2.0
    slowdown_distance: float = 0.8
    stop_distance: float = 1.2
    slow_distance: float = 2.5
    lateral_margin: float = 0.3

    def __post_init__(self) -> None:
        check_positive(self, ("turn_gain",))
        check_non_negative(self, ("slowdown_distance", "stop_distance", "lateral_margin"))
        if self.slow_distance <= self.stop_distance:
            raise ValueError(
                f"slow_distance ({self.slow_distance} m) must exceed stop_distance "
                f"({self.stop_distance} m)"
            )

    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        lim = self.limits
        action = goal_command(obs["robot"][:2], lim, self.turn_gain, self.slowdown_distance)
        if lim.robot_model == "holonomic":
            norm = float(np.hypot(*action))
            direction = action / norm if norm > 0 else np.array([1.0, 0.0])
        else:
            direction = np.array([1.0 if action[0] >= 0 else -1.0, 0.0])
        people = obs["people_position"][obs["people_mask"] > 0.5]  # (M, 2)
        along = people @ direction
        lateral = np.abs(people[:, 0] * direction[1] - people[:, 1] * direction[0])
        half_width = lim.robot_radius + lim.person_radius + self.lateral_margin
        ahead = (along > 0) & (lateral < half_width)
        if ahead.any():
            d = float(np.min(np.hypot(people[ahead, 0], people[ahead, 1])))
            factor = np.clip(
                (d - self.stop_distance) / (self.slow_distance - self.stop_distance), 0.0, 1.0
            )
            if lim.robot_model == "holonomic":
                action = action * factor
            else:
                action = np.array([action[0] * factor, action[1]])
        return action
