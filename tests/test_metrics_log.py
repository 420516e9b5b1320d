"""Validation of EpisodeLog / CollisionEvent: every bad input raises a clear ValueError."""

from __future__ import annotations

import math

import numpy as np
import pytest

from thor_sim.metrics import CollisionEvent, EpisodeLog, ForecastLog

NAN = math.nan


def fields(**overrides) -> dict:
    """Valid EpisodeLog fields (3 states, 2 people), with overrides."""
    base = {
        "dt": 0.4,
        "times": np.array([0.0, 0.4, 0.8]),
        "robot_positions": np.zeros((3, 2)),
        "robot_velocities": np.zeros((3, 2)),
        "robot_radius": 0.3,
        "goal": np.array([5.0, 0.0]),
        "goal_radius": 0.5,
        "people_positions": np.ones((3, 2, 2)),
        "people_velocities": np.zeros((3, 2, 2)),
        "people_radius": 0.25,
        "people_actions": np.full((3, 2), -1),
        "people_agent_class": np.array([0, 4]),
        "collisions": (),
        "success": False,
        "timeout": False,
        "forecasts": None,
    }
    base.update(overrides)
    return base


def test_valid_log_accepts_lists_and_is_read_only() -> None:
    log = EpisodeLog(**fields(times=[0.0, 0.4, 0.8], goal=[5, 0], success=np.bool_(False)))
    assert log.n_steps == 3
    assert log.n_people == 2
    assert log.times.dtype == np.float64
    assert log.success is False
    with pytest.raises(ValueError, match="read-only"):
        log.robot_positions[0, 0] = 1.0
    people = np.ones((3, 2, 2))
    EpisodeLog(**fields(people_positions=people))
    people[0, 0, 0] = 2.0  # the caller's own array stays writable
    assert log.people_positions.flags.writeable is False


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"dt": 0.0}, "dt must be a finite number > 0"),
        ({"dt": NAN}, "dt must be a finite number > 0"),
        ({"times": np.zeros(0), "robot_positions": np.zeros((0, 2))}, "at least one recorded"),
        ({"times": np.array([0.0, 0.4, 1.0])}, "spaced by dt = 0.4"),
        ({"times": np.array([0.0, 0.4, NAN])}, "times must be finite"),
        ({"robot_positions": np.zeros((3, 3))}, r"robot_positions has shape \(3, 3\)"),
        ({"robot_positions": np.full((3, 2), NAN)}, "robot_positions must be finite"),
        ({"robot_velocities": np.zeros((2, 2))}, "robot_velocities has shape"),
        ({"goal": np.zeros(3)}, "goal has shape"),
        ({"robot_radius": -0.1}, "robot_radius must be a finite number >= 0"),
        ({"goal_radius": math.inf}, "goal_radius must be a finite number >= 0"),
        ({"people_positions": np.ones((2, 2, 2))}, "people_positions has shape"),
        ({"people_positions": np.full((3, 2, 2), np.inf)}, "finite or NaN"),
        ({"people_positions": np.array([[[NAN, 1.0]] * 2] * 3)}, "x and y must be NaN together"),
        ({"people_velocities": np.full((3, 2, 2), np.inf)}, "finite or NaN"),
        ({"people_velocities": np.zeros((3, 1, 2))}, "people_velocities has shape"),
        ({"people_actions": np.full((3, 2), 14)}, "people_actions must hold ACTIONS"),
        ({"people_actions": np.full((3, 2), -2)}, "people_actions must hold ACTIONS"),
        ({"people_actions": np.full((3, 1), 0)}, "people_actions has shape"),
        ({"people_agent_class": np.array([0, 7])}, "people_agent_class must hold AGENT_CLASSES"),
        ({"collisions": ("bump",)}, r"collisions\[0\] is not a CollisionEvent"),
        (
            {"collisions": (CollisionEvent(3, 1.2, "static", -1, 0.0),)},
            r"collisions\[0\].step = 3 is outside 0..2",
        ),
        (
            {"collisions": (CollisionEvent(1, 0.2, "human", 2, 0.0),)},
            r"collisions\[0\].person = 2 is outside 0..1",
        ),
        ({"success": 1}, "success must be a bool"),
        ({"success": True, "timeout": True}, "both with success and timeout"),
        ({"forecasts": "cvm"}, "must be a ForecastLog or None"),
    ],
)
def test_bad_log_fields(overrides, message) -> None:
    with pytest.raises(ValueError, match=message):
        EpisodeLog(**fields(**overrides))


def test_invisible_people_may_have_nan_velocities() -> None:
    people = np.ones((3, 2, 2))
    people[1, 0] = NAN
    velocities = np.zeros((3, 2, 2))
    velocities[1, 0] = NAN
    assert EpisodeLog(**fields(people_positions=people, people_velocities=velocities)).n_people == 2


def test_forecast_log_properties() -> None:
    fc = ForecastLog(step=[0, 1], person=[0, 1], positions=np.zeros((2, 12, 2)))
    assert fc.n_forecasts == 2
    assert fc.horizon == 12
    assert fc.action_probs is None
    assert EpisodeLog(**fields(forecasts=fc)).forecasts is fc


@pytest.mark.parametrize(
    ("args", "message"),
    [
        ((1, 0.4, "wall", -1, 0.0), "kind must be one of"),
        ((-1, 0.4, "static", -1, 0.0), "step must be an int >= 0"),
        ((1.5, 0.4, "static", -1, 0.0), "step must be an int >= 0"),
        ((1, 0.4, "human", -1, 0.0), "needs a person index >= 0"),
        ((1, 0.4, "static", 0, 0.0), "must have person -1"),
        ((1, NAN, "static", -1, 0.0), "time must be finite"),
        ((1, 0.4, "static", -1, -1.0), "robot_speed must be a finite number >= 0"),
    ],
)
def test_bad_collision_events(args, message) -> None:
    with pytest.raises(ValueError, match=message):
        CollisionEvent(*args)
