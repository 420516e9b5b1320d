"""Grid planner with clearance: paths avoid obstacles and are short."""

from __future__ import annotations

import numpy as np
import pytest

from thor_sim.world.layout import Layout, Obstacle, default_layout
from thor_sim.world.planner import Planner, PlannerConfig, path_length, sample_path


def _wall_layout() -> Layout:
    """A 10 x 4 m room with a wall from y=0 to y=3 at x=4.9..5.1 (gap at the top)."""
    wall = Obstacle("wall", "wall", np.array([[4.9, 0.0], [5.1, 0.0], [5.1, 3.0], [4.9, 3.0]]))
    return Layout(name="wall", bounds=(0.0, 0.0, 10.0, 4.0), obstacles=(wall,), stations=())


def test_straight_line_when_visible() -> None:
    planner = Planner(_wall_layout(), PlannerConfig(clearance=0.3))
    path = planner.plan(np.array([1.0, 1.0]), np.array([3.0, 2.0]))
    np.testing.assert_array_equal(path, [[1.0, 1.0], [3.0, 2.0]])


def test_detour_around_wall_keeps_clearance() -> None:
    layout = _wall_layout()
    planner = Planner(layout, PlannerConfig(clearance=0.3))
    start, goal = np.array([1.0, 1.0]), np.array([9.0, 1.0])
    path = planner.plan(start, goal)
    np.testing.assert_array_equal(path[0], start)
    np.testing.assert_array_equal(path[-1], goal)
    pts = sample_path(path, 0.01)
    assert layout.clearance(pts).min() >= 0.3 - 1e-9
    assert pts[:, 1].max() > 3.0  # went over the top of the wall
    # near-optimal: the shortest path touching the 0.3 m-inflated wall end (5, 3.3)
    best = 2 * np.hypot(4.0, 2.3)
    assert best <= path_length(path) <= best * 1.06


def test_endpoint_inside_obstacle_moves_to_nearest_free_cell() -> None:
    layout = _wall_layout()
    planner = Planner(layout, PlannerConfig(clearance=0.3))
    path = planner.plan(np.array([5.0, 1.0]), np.array([8.0, 1.0]))
    assert layout.clearance(path[:1])[0] >= 0.3
    assert abs(path[0, 1] - 1.0) < 0.1


def test_unreachable_goal_raises() -> None:
    full = Obstacle("full", "wall", np.array([[4.9, 0.0], [5.1, 0.0], [5.1, 4.0], [4.9, 4.0]]))
    layout = Layout(name="split", bounds=(0.0, 0.0, 10.0, 4.0), obstacles=(full,), stations=())
    planner = Planner(layout, PlannerConfig(clearance=0.3))
    with pytest.raises(ValueError, match="no path from"):
        planner.plan(np.array([1.0, 1.0]), np.array([9.0, 1.0]))


def test_config_validation() -> None:
    with pytest.raises(ValueError, match="resolution must be > 0"):
        PlannerConfig(resolution=0.0)
    with pytest.raises(ValueError, match="clearance must be >= 0"):
        PlannerConfig(clearance=-1.0)


def test_all_station_paths_in_default_layout_avoid_obstacles() -> None:
    layout = default_layout()
    planner = Planner(layout, PlannerConfig(clearance=0.4))
    points = [s.position for s in layout.stations if s.kind != "goal"]
    worst = np.inf
    for a in points:
        for b in points:
            path = planner.plan(a, b)
            pts = sample_path(path, 0.02)
            assert not layout.inside_obstacle(pts).any()
            worst = min(worst, layout.clearance(pts).min())
    assert worst >= 0.4 - 1e-9


def test_repeated_queries_are_identical() -> None:
    layout = default_layout()
    planner = Planner(layout)
    a, b = layout.station("card_5").position, layout.station("card_1").position
    first = planner.plan(a, b)
    np.testing.assert_array_equal(first, planner.plan(a, b))
    np.testing.assert_array_equal(first, Planner(layout).plan(a, b))


def test_sample_path_spacing() -> None:
    pts = sample_path(np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]]), 0.5)
    np.testing.assert_allclose(pts, [[0, 0], [0.5, 0], [1, 0], [1, 0.5], [1, 1]])


def test_a_planner_keeps_at_most_max_trees_shortest_path_trees(monkeypatch) -> None:
    """A planner cached for a process (the reachability check of pinned episodes) was
    asked about ever new goals and kept one tree (about 1 MB) per goal cell; it keeps
    the newest MAX_TREES, and a goal asked again after its tree went gets the same path."""
    from thor_sim.world import planner as planner_module

    monkeypatch.setattr(planner_module, "MAX_TREES", 3)
    planner = Planner(_wall_layout(), PlannerConfig(clearance=0.3))
    start = np.array([1.0, 1.0])
    goals = [np.array([9.0, 0.5 + 0.5 * i]) for i in range(5)]  # behind the wall
    first = planner.plan(start, goals[0])
    for goal in goals[1:]:
        planner.plan(start, goal)
        assert len(planner._trees) <= 3
    assert len(planner._trees) == 3
    planner._paths.clear()  # ask again: the tree of goals[0] is built anew
    np.testing.assert_array_equal(planner.plan(start, goals[0]), first)
