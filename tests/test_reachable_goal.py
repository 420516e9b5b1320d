"""``reset(options=...)`` with both a robot start and a goal refuses a goal that no path
reaches (it ran an episode that could never succeed; the config's own pair was already
checked when the env is made), and keeps accepting goals behind obstacles, through gaps
the robot fits and near walls."""

from __future__ import annotations

import numpy as np
import pytest

from envs.warehouse_nav import WarehouseNavEnv
from tests.conftest import two_people_recording
from thor_sim.world.layout import Layout, Obstacle


def _bar(x0: float, y0: float, x1: float, y1: float, name: str) -> Obstacle:
    return Obstacle(name, "shelf", np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]]))


def _pen(gap: float) -> Layout:
    """The 10 m room (-5..5) with a 3 m pen of 0.2 m walls around (3, 3): its west wall
    has a gap of ``gap`` m (0: closed)."""
    walls = [
        _bar(1.5, 1.5, 4.5, 1.7, "south"),
        _bar(1.5, 4.3, 4.5, 4.5, "north"),
        _bar(4.3, 1.5, 4.5, 4.5, "east"),
    ]
    if gap > 0:
        mid = 3.0
        walls += [
            _bar(1.5, 1.5, 1.7, mid - gap / 2, "west_low"),
            _bar(1.5, mid + gap / 2, 1.7, 4.5, "west_high"),
        ]
    else:
        walls.append(_bar(1.5, 1.5, 1.7, 4.5, "west"))
    return Layout(name="pen", bounds=(-5.0, -5.0, 5.0, 5.0), obstacles=tuple(walls), stations=())


def _env(layout: Layout) -> WarehouseNavEnv:
    return WarehouseNavEnv(
        scene_layout=layout,
        scene_recordings=[two_people_recording()],
        predictor="cvm",
        time_limit=20.0,
    )


START = [-3.0, 0.0, 0.0]


def test_a_goal_inside_a_closed_pen_is_refused_in_one_line() -> None:
    env = _env(_pen(0.0))
    with pytest.raises(ValueError) as info:
        env.reset(seed=0, options={"robot_start": START, "goal": [3.0, 3.0]})
    assert str(info.value) == (
        "goal [3, 3] cannot be reached from robot_start [-3, 0] in layout 'pen': no path "
        f"keeps the robot (robot_radius {env.config.robot_radius:g} m) clear of the walls "
        "and obstacles between them, so every episode would time out; move robot_start "
        "or goal"
    )


@pytest.mark.parametrize(
    ("gap", "goal"),
    [
        (1.2, [3.0, 3.0]),  # through the pen's door (the straight line hits its wall)
        (0.0, [-4.8, 4.8]),  # in the room's corner, nearer both walls than the radius
        (0.0, [3.0, 1.2]),  # just outside the pen's south wall
    ],
)
def test_goals_a_path_reaches_are_accepted(gap: float, goal: list[float]) -> None:
    env = _env(_pen(gap))
    env.reset(seed=0, options={"robot_start": START, "goal": goal})
    np.testing.assert_array_equal(env.state.goal, goal)


def test_a_door_the_robot_fits_through_is_open_and_a_much_narrower_one_is_closed() -> None:
    """A door 2 cm wider than the robot is open; one 30 cm narrower is closed (the test
    keeps a door open that the robot only just fits through: its grid's slack)."""
    radius = _env(_pen(0.0)).config.robot_radius
    wide = _env(_pen(2 * radius + 0.02))
    wide.reset(seed=0, options={"robot_start": START, "goal": [3.0, 3.0]})
    narrow = _env(_pen(2 * radius - 0.3))
    with pytest.raises(ValueError, match="cannot be reached"):
        narrow.reset(seed=0, options={"robot_start": START, "goal": [3.0, 3.0]})


def test_the_goal_alone_or_the_start_alone_is_not_checked_against_a_drawn_partner() -> None:
    """With one end pinned the other is drawn among straight-line clear routes, so the
    pair is reachable by construction; a reachable pinned pair is checked once per reset
    with one planner per layout (not one per reset)."""
    from thor_sim.world import fields

    env = _env(_pen(1.2))
    env.reset(seed=0, options={"goal": [-4.0, -4.0]})
    env.reset(seed=1, options={"robot_start": START})
    env.reset(seed=0, options={"robot_start": START, "goal": [3.0, 3.0]})
    planners = dict(fields._PLANNERS)
    for seed in range(1, 4):
        env.reset(seed=seed, options={"robot_start": START, "goal": [3.0, 3.0]})
    assert len(fields._PLANNERS) == len(planners)
    assert all(fields._PLANNERS[key] is planner for key, planner in planners.items())
