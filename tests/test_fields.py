"""Planning fields of a layout: exact values on hand-built rooms."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import build_box_room

from thor_sim.world.fields import (
    GridField,
    bilinear_coefficients,
    cost_to_go_field,
    distance_field,
    layout_key,
    planning_fields,
)
from thor_sim.world.layout import Layout, Obstacle
from thor_sim.world.planner import PlannerConfig

PLAIN = PlannerConfig(resolution=0.1, clearance=0.32, comfort=0.5, comfort_weight=0.0)


def test_distance_field_is_the_exact_clearance_where_it_is_linear() -> None:
    field = distance_field(build_box_room())
    pts = np.array([[2.0, 5.0], [5.0, 5.0], [6.5, 3.0], [0.05, 5.05], [8.0, 9.5]])
    # walls at 0 and 10, box x 6..7, y 4..6
    np.testing.assert_allclose(field(pts)[:, 0], [2.0, 1.0, 1.0, 0.05, 0.5], atol=1e-12)
    # inside the box: negative (0.3 from its nearest face)
    assert field(np.array([[6.3, 5.0]]))[0, 0] == pytest.approx(-0.3, abs=1e-12)


def test_distance_field_outside_the_grid_keeps_falling() -> None:
    field = distance_field(build_box_room())
    # 1 m left of the first cell centre (x = 0.05): 0.05 there, minus 1 m
    assert field(np.array([[-0.95, 5.05]]))[0, 0] == pytest.approx(-0.95, abs=1e-12)


def test_cost_to_go_in_open_space_is_the_straight_distance() -> None:
    room = build_box_room(obstacles=())
    ctg = cost_to_go_field(room, np.array([5.05, 5.05]), PLAIN)
    pts = np.array([[5.05, 5.05], [2.05, 5.05], [5.05, 8.05], [3.05, 3.05]])
    np.testing.assert_allclose(ctg(pts)[:, 0], [0.0, 3.0, 3.0, 2 * math.sqrt(2)], atol=1e-9)
    # halfway between two centres on an axis: linear
    assert ctg(np.array([[2.1, 5.05]]))[0, 0] == pytest.approx(2.95, abs=1e-9)


def test_cost_to_go_goes_around_a_wall() -> None:
    wall = np.array([[4.5, 0.0], [5.5, 0.0], [5.5, 8.0], [4.5, 8.0]])  # gap above y = 8
    room = build_box_room(obstacles=(Obstacle("wall", "shelf", wall),))
    start, goal = np.array([2.05, 2.05]), np.array([8.05, 2.05])
    value = planning_fields(room, goal, PLAIN).cost_to_go(start[None])[0]
    # the shortest way keeps 0.32 m from the wall's top corners (4.5, 8) and (5.5, 8)
    c = 0.32
    corner_a, corner_b = np.array([4.5 - 0.0, 8.0 + c]), np.array([5.5, 8.0 + c])
    geodesic = (
        np.linalg.norm(corner_a - start)
        + np.linalg.norm(corner_b - corner_a)
        + np.linalg.norm(goal - corner_b)
    )
    # an 8-connected grid path is up to 8.2 % longer on these slopes, plus the corners
    assert geodesic - 0.2 <= value <= geodesic * 1.11
    assert value > 2 * np.linalg.norm(goal - start)  # not through the wall (6 m)


def test_cost_to_go_is_finite_inside_obstacles_and_slopes_out() -> None:
    room = build_box_room()
    fields = planning_fields(room, np.array([9.0, 9.0]), PLAIN)
    inside = fields.cost_to_go(np.array([[6.5, 5.0], [6.5, 4.5]]))
    assert np.all(np.isfinite(inside))
    edge = fields.cost_to_go(np.array([[6.5, 3.6]]))[0]  # a free cell below the box
    assert inside[1] > edge - 0.2  # deeper inside costs more than just outside


def test_fields_are_cached_by_content_not_identity() -> None:
    a, b = build_box_room(), build_box_room()
    assert a is not b and layout_key(a) == layout_key(b)
    fa = planning_fields(a, np.array([9.0, 9.0]))
    assert planning_fields(b, np.array([9.01, 9.02])) is fa  # same goal cell
    moved = Layout(
        name="room",
        bounds=(0.0, 0.0, 10.0, 10.0),
        obstacles=(Obstacle("box", "shelf", np.array([[6, 4], [7, 4], [7, 6.5], [6, 6.5]])),),
        stations=(),
    )
    assert layout_key(moved) != layout_key(a)
    assert planning_fields(moved, np.array([9.0, 9.0])) is not fa


def test_fields_with_shared_parts_equal_the_direct_construction() -> None:
    """The cost-to-go reuses the planner's clearance coefficients and the distance
    transform of a reached set (cached across goals): the field equals, bit for bit, one
    built from scratch (joint coefficients, a fresh transform) for several goals, including
    two in a walled-off pocket (another reached set) and one inside the box."""
    from scipy import ndimage
    from scipy.sparse.csgraph import dijkstra

    from thor_sim.world.fields import field_planner

    pocket = Obstacle("wall", "shelf", np.array([[8.0, 0.0], [8.2, 0.0], [8.2, 2.0], [8.0, 2.0]]))
    lid = Obstacle("lid", "shelf", np.array([[8.0, 2.0], [10.0, 2.0], [10.0, 2.2], [8.0, 2.2]]))
    room = Layout("pocket", (0.0, 0.0, 10.0, 10.0), (pocket, lid), ())
    planner = field_planner(room)
    for goal in ([2.0, 8.0], [9.0, 1.0], [5.0, 5.0], [9.1, 0.9], [3.0, 8.0]):
        fields = planning_fields(room, np.array(goal))
        cell = planner._free_cell(np.array(goal))
        dist = dijkstra(planner._graph, indices=cell).reshape(planner.nx, planner.ny)
        reached = np.isfinite(dist)
        gap, (jx, jy) = ndimage.distance_transform_edt(~reached, return_indices=True)
        ctg = np.where(reached, dist, dist[jx, jy] + 2.0 * gap * planner.config.resolution)
        direct = GridField(
            fields.field.origin,
            0.1,
            np.stack([planner.clearance_grid, ctg], axis=-1),
            np.array([-1.0, 2.0]),
        )
        assert np.array_equal(fields.field.values, direct.values)
        assert np.array_equal(fields.field.coefficients, direct.coefficients)
    inside = planning_fields(room, np.array([9.0, 1.0])).cost_to_go(np.array([[5.0, 5.0]]))
    assert inside[0] > 4.0  # the pocket's field: the room beyond the wall is far


def test_grid_field_refuses_coefficients_of_another_grid() -> None:
    values = np.arange(9.0).reshape(3, 3, 1)
    with pytest.raises(
        ValueError, match=r"coefficients_hint has shape \(5, 4, 1\), expected \(4, 4, 1\)"
    ):
        GridField(np.zeros(2), 0.1, values, np.array([-1.0]), np.zeros((5, 4, 1)))
    hinted = GridField(np.zeros(2), 0.1, values, np.array([-1.0]), bilinear_coefficients(values))
    plain = GridField(np.zeros(2), 0.1, values, np.array([-1.0]))
    np.testing.assert_array_equal(hinted.coefficients, plain.coefficients)


def test_planning_fields_keep_the_64_most_recent_goals() -> None:
    """The goal cache is bounded at 64 goals (each field is about 1.2 MB on the built-in
    layout; a training worker draws a new goal every episode): 70 goals in turn leave the
    last 64, the first is built again on its next use, with the same values."""
    from thor_sim.world import fields

    room = Layout("open", (0.0, 0.0, 4.0, 4.0), (), ())
    goals = [np.array([0.55 + 0.2 * (k % 10), 0.55 + 0.3 * (k // 10)]) for k in range(70)]
    fields._GOALS.clear()  # noqa: SLF001 - the cache under test
    first = planning_fields(room, goals[0])
    for goal in goals[1:]:
        planning_fields(room, goal)
    assert len(fields._GOALS) == 64  # noqa: SLF001
    assert planning_fields(room, goals[-1]) is planning_fields(room, goals[-1])
    again = planning_fields(room, goals[0])
    assert again is not first
    assert np.array_equal(again.field.values, first.field.values)
    assert np.array_equal(again.field.coefficients, first.field.coefficients)
