"""Safety and navigation metrics on tiny hand-built scenes with hand-computed values."""

from __future__ import annotations

import math

import numpy as np
import pytest

from thor_sim.data.vocab import ACTION_INDEX, AGENT_CLASS_INDEX, NO_ACTION
from thor_sim.metrics import METRICS, CollisionEvent, EpisodeLog, compute_episode_metrics

NAN = math.nan
ROBOT_RADIUS = 0.3
PEOPLE_RADIUS = 0.25  # combined radius 0.55 m


def make_log(
    robot_positions,
    *,
    dt=0.4,
    robot_velocities=None,
    people_positions=None,
    people_velocities=None,
    people_actions=None,
    people_agent_class=None,
    goal=(50.0, 50.0),
    goal_radius=0.5,
    collisions=(),
    success=False,
    timeout=False,
) -> EpisodeLog:
    """An EpisodeLog with zeros/defaults for whatever a test leaves out."""
    robot = np.asarray(robot_positions, dtype=float)
    n_steps = len(robot)
    people = np.zeros((n_steps, 0, 2)) if people_positions is None else np.asarray(people_positions)
    n_people = people.shape[1]
    return EpisodeLog(
        dt=dt,
        times=dt * np.arange(n_steps),
        robot_positions=robot,
        robot_velocities=np.zeros_like(robot) if robot_velocities is None else robot_velocities,
        robot_radius=ROBOT_RADIUS,
        goal=np.asarray(goal, dtype=float),
        goal_radius=goal_radius,
        people_positions=people,
        people_velocities=np.zeros_like(people) if people_velocities is None else people_velocities,
        people_radius=PEOPLE_RADIUS,
        people_actions=(
            np.full((n_steps, n_people), NO_ACTION) if people_actions is None else people_actions
        ),
        people_agent_class=(
            np.full(n_people, AGENT_CLASS_INDEX["Visitors-Alone"])
            if people_agent_class is None
            else people_agent_class
        ),
        collisions=tuple(collisions),
        success=success,
        timeout=timeout,
    )


def metric(name: str, log: EpisodeLog, **kwargs):
    return METRICS[name](log, **kwargs)


# ---------------------------------------------------------------- robot passing a person
# Robot along x at 1 m/s, dt 0.4 s, states x = 0, 0.4, ..., 2.0; a person stands at
# (1.2, 0.9), not visible at state 0. Centre distances at states 1..5: sqrt(dx² + 0.81)
# with dx = 0.8, 0.4, 0, 0.4, 0.8.
PASS_X = 0.4 * np.arange(6)
PASS_SURFACE = [math.sqrt(dx * dx + 0.81) - 0.55 for dx in (0.8, 0.4, 0.0, 0.4, 0.8)]


def passing_log(**kwargs) -> EpisodeLog:
    person = np.tile([[1.2, 0.9]], (6, 1, 1))
    person[0] = NAN
    velocities = np.tile([1.0, 0.0], (6, 1))
    return make_log(
        np.stack([PASS_X, np.zeros(6)], axis=1),
        robot_velocities=velocities,
        people_positions=person,
        **kwargs,
    )


def test_passing_person_distances_and_intrusions() -> None:
    log = passing_log()
    assert PASS_SURFACE[2] == pytest.approx(0.35)
    assert metric("min_distance_to_human", log) == pytest.approx(0.35, abs=1e-12)
    assert metric("mean_min_distance", log) == pytest.approx(sum(PASS_SURFACE) / 5, abs=1e-12)
    # surface distances 0.654, 0.435, 0.35, 0.435, 0.654: three below 0.45, five below 1.2,
    # out of all six recorded states (state 0 has nobody visible).
    assert metric("intrusion_ratio_intimate", log) == pytest.approx(3 / 6)
    assert metric("intrusion_ratio_personal", log) == pytest.approx(5 / 6)
    assert metric("n_near_misses", log) == 0
    assert metric("n_near_misses", log, near_miss_distance=0.4) == 1  # states 3 (0.35)
    assert metric("n_near_misses", log, near_miss_distance=0.5) == 1  # one run: states 2..4
    # lateral offset 0.9 m > combined radius 0.55 m: the approach never leads to contact.
    assert metric("min_ttc", log) is None


def test_no_person_ever_visible() -> None:
    log = make_log(np.zeros((3, 2)), people_positions=np.full((3, 2, 2), NAN))
    assert metric("min_distance_to_human", log) is None
    assert metric("mean_min_distance", log) is None
    assert metric("intrusion_ratio_intimate", log) == 0.0
    assert metric("intrusion_ratio_personal", log) == 0.0
    assert metric("n_near_misses", log) == 0
    assert metric("min_ttc", log) is None
    assert metric("min_distance_by_action", log) == {}
    assert metric("min_distance_by_agent_class", log) == {}
    empty = make_log(np.zeros((3, 2)))  # P = 0
    assert compute_episode_metrics(empty)["min_distance_to_human"] is None
    assert compute_episode_metrics(empty)["min_distance_by_agent_class"] == {}


# ---------------------------------------------------------------- time to collision
def test_ttc_head_on() -> None:
    # Robot (0,0)→(0.4,0) at 1 m/s; person (3,0)→(2.6,0) at -1 m/s: closing at 2 m/s.
    log = make_log(
        [[0.0, 0.0], [0.4, 0.0]],
        robot_velocities=[[1.0, 0.0], [1.0, 0.0]],
        people_positions=[[[3.0, 0.0]], [[2.6, 0.0]]],
        people_velocities=[[[-1.0, 0.0]], [[-1.0, 0.0]]],
    )
    assert metric("min_ttc", log) == pytest.approx((2.2 - 0.55) / 2.0)  # state 1: 0.825 s


def test_ttc_oblique_and_receding() -> None:
    # r = (2, 0.3), v = (-1, 0): contact when the lateral gap 0.3 < 0.55, at
    # τ = 2 - sqrt(0.55² - 0.3²). A second person moves away (no contact).
    log = make_log(
        [[0.0, 0.0]],
        people_positions=[[[2.0, 0.3], [-2.0, 0.0]]],
        people_velocities=[[[-1.0, 0.0], [-1.0, 0.0]]],
    )
    assert metric("min_ttc", log) == pytest.approx(2.0 - math.sqrt(0.55**2 - 0.3**2))


def test_ttc_skips_unknown_velocities() -> None:
    # Head-on as above, but the person's velocity at state 1 is unknown (NaN): only state 0
    # counts, τ = (3 - 0.55) / 2.
    log = make_log(
        [[0.0, 0.0], [0.4, 0.0]],
        robot_velocities=[[1.0, 0.0], [1.0, 0.0]],
        people_positions=[[[3.0, 0.0]], [[2.6, 0.0]]],
        people_velocities=[[[-1.0, 0.0]], [[NAN, NAN]]],
    )
    assert metric("min_ttc", log) == pytest.approx(1.225)
    assert metric("min_distance_to_human", log) == pytest.approx(2.2 - 0.55)


def test_ttc_zero_when_overlapping_and_ignores_invisible() -> None:
    log = make_log(
        [[0.0, 0.0], [0.0, 0.0]],
        people_positions=[[[0.5, 0.0], [NAN, NAN]], [[3.0, 0.0], [NAN, NAN]]],
        people_velocities=[[[0.0, 0.0], [NAN, NAN]], [[0.0, 0.0], [NAN, NAN]]],
    )
    assert metric("min_ttc", log) == 0.0
    assert metric("min_distance_to_human", log) == pytest.approx(-0.05)


# ---------------------------------------------------------------- near misses
# Standing robot at the origin, one person at (x_t, 0): surface distance |x_t| - 0.55 =
# 1.45, 0.15, 0.05, 1.45, -0.05, 1.45, 0.15 → runs below 0.2 m: states 1..2, 4, 6.
NEAR_X = [2.0, 0.7, 0.6, 2.0, 0.5, 2.0, 0.7]


def near_log(collisions=()) -> EpisodeLog:
    people = np.full((7, 2, 2), NAN)
    people[:, 0, 0], people[:, 0, 1] = NEAR_X, 0.0
    return make_log(np.zeros((7, 2)), people_positions=people, collisions=collisions)


def human(step: int, person: int = 0, speed: float = 0.0) -> CollisionEvent:
    return CollisionEvent(
        step=step, time=0.4 * step - 0.1, kind="human", person=person, robot_speed=speed
    )


@pytest.mark.parametrize(
    ("events", "expected"),
    [
        ((), 3),
        ((human(4),), 2),  # contact during the step entering run 4
        ((human(3),), 2),  # contact during the step leaving run 1..2
        ((human(3), human(5)), 1),  # leaving 1..2 and leaving 4
        ((human(6),), 2),  # contact during the step entering the last run 6
        ((human(4, person=1),), 3),  # another person's collision explains nothing
        ((CollisionEvent(4, 1.5, "static", -1, 0.0),), 3),
    ],
)
def test_near_misses(events, expected) -> None:
    assert metric("n_near_misses", near_log(events)) == expected


def test_near_miss_distance_parameter_is_forwarded() -> None:
    log = near_log()
    assert metric("n_near_misses", log, near_miss_distance=0.1) == 2  # states 2 and 4
    assert compute_episode_metrics(log, near_miss_distance=0.1)["n_near_misses"] == 2
    assert compute_episode_metrics(log)["n_near_misses"] == 3
    assert metric("intrusion_ratio_intimate", log) == pytest.approx(4 / 7)
    assert metric("min_distance_to_human", log) == pytest.approx(-0.05)
    assert metric("mean_min_distance", log) == pytest.approx(
        (1.45 * 3 + 0.15 * 2 + 0.05 - 0.05) / 7
    )


# ---------------------------------------------------------------- collisions
def test_collision_counts() -> None:
    events = (
        CollisionEvent(step=2, time=0.7, kind="human", person=0, robot_speed=0.0),
        CollisionEvent(step=3, time=1.1, kind="static", person=-1, robot_speed=0.04),
        CollisionEvent(step=4, time=1.5, kind="human", person=1, robot_speed=0.6),
    )
    log = make_log(np.zeros((5, 2)), people_positions=np.zeros((5, 2, 2)), collisions=events)
    assert metric("collision", log) is True
    assert metric("n_collisions_human", log) == 2
    assert metric("n_collisions_static", log) == 1
    assert metric("n_collisions_robot_stationary", log) == 1  # the static one is not human
    assert metric("n_collisions_robot_stationary", log, stationary_speed=0.7) == 2
    assert metric("n_collisions_robot_stationary", log, stationary_speed=0.0) == 0
    assert compute_episode_metrics(log, stationary_speed=0.7)["n_collisions_robot_stationary"] == 2
    assert metric("time_to_first_collision", log) == 0.7


def test_no_collisions() -> None:
    log = make_log(np.zeros((2, 2)))
    assert metric("collision", log) is False
    assert metric("n_collisions_human", log) == 0
    assert metric("n_collisions_static", log) == 0
    assert metric("n_collisions_robot_stationary", log) == 0
    assert metric("time_to_first_collision", log) is None


# ---------------------------------------------------------------- breakdowns
def test_min_distance_by_action_and_class() -> None:
    # Robot at the origin; person 0 (Carrier-Box) at x = 1.55, 1.05, 2.55 doing Walk, WalkBox,
    # WalkBox; person 1 (Visitors-Alone) at x = -0.85 (DrawCard), then invisible, then
    # unlabelled at -0.65.
    people = np.array(
        [
            [[1.55, 0.0], [-0.85, 0.0]],
            [[0.0, 1.05], [NAN, NAN]],
            [[2.55, 0.0], [-0.65, 0.0]],
        ]
    )
    a = ACTION_INDEX
    actions = [[a["Walk"], a["DrawCard"]], [a["WalkBox"], a["DrawCard"]], [a["WalkBox"], NO_ACTION]]
    classes = [AGENT_CLASS_INDEX["Carrier-Box"], AGENT_CLASS_INDEX["Visitors-Alone"]]
    log = make_log(
        np.zeros((3, 2)),
        people_positions=people,
        people_actions=actions,
        people_agent_class=classes,
    )
    assert metric("min_distance_by_action", log) == pytest.approx(
        {"Walk": 1.0, "WalkBox": 0.5, "DrawCard": 0.3}
    )
    assert list(metric("min_distance_by_action", log)) == ["Walk", "WalkBox", "DrawCard"]
    assert metric("min_distance_by_agent_class", log) == pytest.approx(
        {"Carrier-Box": 0.5, "Visitors-Alone": 0.1}
    )


# ---------------------------------------------------------------- navigation
def straight_log(**kwargs) -> EpisodeLog:
    velocities = np.tile([1.0, 0.0], (6, 1))
    velocities[0] = 0.0  # starts at rest
    return make_log(np.stack([PASS_X, np.zeros(6)], axis=1), robot_velocities=velocities, **kwargs)


def test_navigation_success() -> None:
    # Goal (1.8, 0), radius 0.25: first state inside is x = 1.6 (state 4, t = 1.6 s).
    log = straight_log(goal=(1.8, 0.0), goal_radius=0.25, success=True)
    assert metric("success", log) is True
    assert metric("timeout", log) is False
    assert metric("time_to_goal", log) == pytest.approx(1.6)
    assert metric("path_length", log) == pytest.approx(2.0)
    assert metric("path_efficiency", log) == pytest.approx((1.8 - 0.25) / 1.6)
    assert metric("mean_speed", log) == pytest.approx(5 / 6)
    assert metric("jerk", log) == pytest.approx(0.0, abs=1e-9)


def test_navigation_timeout_and_none_cases() -> None:
    log = straight_log(goal=(1.8, 0.0), goal_radius=0.25, timeout=True)
    assert metric("success", log) is False
    assert metric("timeout", log) is True
    assert metric("time_to_goal", log) is None
    assert metric("path_efficiency", log) is None
    single = make_log([[0.0, 0.0]])
    assert metric("path_length", single) == 0.0
    assert metric("jerk", single) is None
    assert metric("jerk", make_log(np.zeros((3, 2)))) is None


def test_start_inside_goal() -> None:
    log = make_log([[0.0, 0.0], [0.1, 0.0]], goal=(0.0, 0.1), goal_radius=0.5, success=True)
    assert metric("time_to_goal", log) == 0.0
    assert metric("path_efficiency", log) == 1.0


def test_detour_efficiency_and_path_length() -> None:
    # (0,0) → (3,4) → (6,0): 5 + 5 = 10 m driven; goal (6,0) radius 0.5 → shortest 5.5 m.
    log = make_log([[0, 0], [3, 4], [6, 0]], goal=(6.0, 0.0), goal_radius=0.5, success=True)
    assert metric("path_length", log) == pytest.approx(10.0)
    assert metric("path_efficiency", log) == pytest.approx(0.55)


def test_jerk_of_cubic_trajectory() -> None:
    # x = 0.01 t³ (t = step index), dt 0.5 s: third difference 0.06 m → 0.06 / 0.125 m/s³.
    steps = np.arange(6.0)
    log = make_log(np.stack([0.01 * steps**3, np.zeros(6)], axis=1), dt=0.5)
    assert metric("jerk", log) == pytest.approx(0.48)


def test_success_without_reaching_goal_is_an_error() -> None:
    with pytest.raises(ValueError, match="no recorded robot position lies within goal_radius"):
        straight_log(goal=(10.0, 0.0), goal_radius=0.25, success=True)
