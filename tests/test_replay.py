"""ReplayWorld on a tiny hand-built scene: a 10 × 10 m room with one box obstacle."""

from __future__ import annotations

import math

import numpy as np
import pymunk
import pytest

from thor_sim.data.model import Recording
from thor_sim.data.vocab import ACTION_INDEX, AGENT_CLASS_INDEX, NO_ACTION
from thor_sim.world.benchmark import bare_replay_steps_per_s, replay_steps_per_s
from thor_sim.world.geometry import convex_parts
from thor_sim.world.layout import Obstacle
from thor_sim.world.replay import (
    CAT_HUMAN,
    CAT_STATIC,
    STATIC_FILTER,
    ContactEvent,
    ReplayWorld,
)

BOX = np.array([[6.0, 4.0], [7.0, 4.0], [7.0, 6.0], [6.0, 6.0]])
WALK, WALK_BOX, DRAW = ACTION_INDEX["Walk"], ACTION_INDEX["WalkBox"], ACTION_INDEX["DrawCard"]


def two_people() -> Recording:
    """A walks (1, 1) + (0.5, 0) t over 0…4 s; B walks (2, 8) + (0, -0.25) t, tracked 0.8…2.8 s."""
    times = np.round(0.4 * np.arange(11), 10)
    pos = np.full((2, 11, 2), np.nan)
    pos[0, :, 0] = 1.0 + 0.5 * times
    pos[0, :, 1] = 1.0
    valid = np.zeros((2, 11), dtype=bool)
    valid[0] = True
    valid[1, 2:8] = True
    pos[1, 2:8, 0] = 2.0
    pos[1, 2:8, 1] = 8.0 - 0.25 * times[2:8]
    actions = np.full((2, 11), NO_ACTION)
    actions[0, :5] = WALK
    actions[0, 5:] = WALK_BOX
    actions[1, 2:8] = DRAW
    return Recording(
        name="tiny",
        scenario="Scenario_test",
        source="<test>",
        times=times,
        ag_ids=("Helmet_1", "Helmet_2"),
        agent_class=np.array(
            [AGENT_CLASS_INDEX["Carrier-Box"], AGENT_CLASS_INDEX["Visitors-Alone"]]
        ),
        positions=pos,
        valid=valid,
        actions=actions,
    )


def person_bodies(world: ReplayWorld) -> list[pymunk.Body]:
    return [b for b in world.space.bodies if b.body_type == pymunk.Body.KINEMATIC]


@pytest.fixture
def world(box_room) -> ReplayWorld:
    return ReplayWorld(box_room(), two_people())


# ---------------------------------------------------------------------- interpolation


def test_reset_puts_visible_people_at_logged_positions(world: ReplayWorld) -> None:
    state = world.people_state()
    assert world.time == 0.0
    assert state.index.tolist() == [0]
    assert state.ag_ids == ("Helmet_1",)
    np.testing.assert_array_equal(state.positions, [[1.0, 1.0]])
    np.testing.assert_allclose(state.velocities, [[0.5, 0.0]], atol=1e-12)  # forward at t0
    assert state.actions.tolist() == [WALK]
    assert state.agent_class.tolist() == [AGENT_CLASS_INDEX["Carrier-Box"]]
    assert len(person_bodies(world)) == 1
    assert tuple(person_bodies(world)[0].position) == (1.0, 1.0)


def test_advance_interpolates_between_samples(world: ReplayWorld) -> None:
    world.advance(0.2)
    assert world.time == pytest.approx(0.2)
    state = world.people_state()
    np.testing.assert_allclose(state.positions, [[1.1, 1.0]], atol=1e-12)
    np.testing.assert_allclose(state.velocities, [[0.5, 0.0]], atol=1e-12)
    (body,) = person_bodies(world)
    assert body.position.x == pytest.approx(1.1, abs=1e-12)
    assert body.position.y == pytest.approx(1.0, abs=1e-12)


def test_bodies_reach_the_log_with_substeps_crossing_samples(box_room) -> None:
    world = ReplayWorld(box_room(), two_people(), physics_dt=0.3)
    world.advance(1.0)  # 4 substeps of 0.25 s, crossing samples at 0.4 and 0.8
    assert world.time == pytest.approx(1.0)
    bodies = {id(b): b for b in person_bodies(world)}
    assert len(bodies) == 2
    state = world.people_state()
    np.testing.assert_allclose(state.positions, [[1.5, 1.0], [2.0, 7.75]], atol=1e-12)
    got = sorted((b.position.x, b.position.y) for b in bodies.values())
    np.testing.assert_allclose(got, [[1.5, 1.0], [2.0, 7.75]], atol=1e-9)


def test_people_appear_and_disappear_with_validity(world: ReplayWorld) -> None:
    world.advance(0.4)
    assert world.people_state().index.tolist() == [0]
    world.advance(0.4)  # t = 0.8: B's first valid sample
    state = world.people_state()
    assert state.index.tolist() == [0, 1]
    assert state.ag_ids == ("Helmet_1", "Helmet_2")
    np.testing.assert_allclose(state.positions[1], [2.0, 7.8], atol=1e-12)
    np.testing.assert_allclose(state.velocities[1], [0.0, -0.25], atol=1e-12)  # forward
    assert state.actions.tolist() == [WALK, DRAW]
    assert len(person_bodies(world)) == 2
    world.advance(2.0)  # t = 2.8: B's last valid sample, still visible
    assert world.people_state().index.tolist() == [0, 1]
    world.advance(0.1)  # t = 2.9: between a valid and an invalid sample
    assert world.people_state().index.tolist() == [0]
    assert len(person_bodies(world)) == 1


def test_nobody_visible_after_the_end(world: ReplayWorld) -> None:
    world.advance(4.0)
    assert world.people_state().index.tolist() == [0]
    np.testing.assert_allclose(world.people_state().positions, [[3.0, 1.0]], atol=1e-12)
    world.advance(0.4)
    state = world.people_state()
    assert len(state) == 0
    assert state.positions.shape == (0, 2)
    assert person_bodies(world) == []


def test_actions_hold_until_the_next_sample(world: ReplayWorld) -> None:
    world.reset(1.6)
    assert world.people_state().actions.tolist() == [WALK, DRAW]
    world.advance(0.2)
    assert world.people_state().actions.tolist() == [WALK, DRAW]
    world.advance(0.2)
    assert world.people_state().actions.tolist() == [WALK_BOX, DRAW]


def logged(
    world: ReplayWorld, rows: list[int], times: list[float]
) -> tuple[np.ndarray, np.ndarray]:
    """Logged positions (M, n, 2) and validity (M, n) from the world's recording index."""
    positions, valid, _ = world.index.interpolate(np.array(rows), np.array(times))
    return positions, valid


def test_history_and_future_exact_values(world: ReplayWorld) -> None:
    positions, valid = logged(world, [0, 1], [0.0, 0.4, 0.8, 1.2])
    assert positions.shape == (2, 4, 2)
    assert valid.tolist() == [[True] * 4, [False, False, True, True]]
    np.testing.assert_allclose(positions[0, :, 0], [1.0, 1.2, 1.4, 1.6], atol=1e-12)
    np.testing.assert_allclose(positions[1, 2:], [[2.0, 7.8], [2.0, 7.7]], atol=1e-12)
    assert np.isnan(positions[1, :2]).all()
    positions, valid = logged(world, [0], [0.8, 1.0, 1.2])
    np.testing.assert_allclose(positions[0, :, 0], [1.4, 1.5, 1.6], atol=1e-12)

    future, fvalid = logged(world, [1, 0], [2.4, 2.8, 3.2])
    assert fvalid.tolist() == [[True, True, False], [True, True, True]]
    np.testing.assert_allclose(future[0, :2], [[2.0, 7.4], [2.0, 7.3]], atol=1e-12)
    np.testing.assert_allclose(future[1, :, 0], [2.2, 2.4, 2.6], atol=1e-12)
    positions, valid = logged(world, [0], [-0.8 + 0.4 * i for i in range(8)])  # before t = 0
    assert valid.tolist() == [[False, False] + [True] * 6]
    assert np.isnan(positions[0, :2]).all()


def test_future_past_the_end_is_invalid(world: ReplayWorld) -> None:
    future, valid = logged(world, [0], [4.0, 4.4, 4.8])
    assert valid.tolist() == [[True, False, False]]
    assert future[0, 0, 0] == pytest.approx(3.0)


def test_logged_actions(world: ReplayWorld) -> None:
    actions = world.index.actions_at(np.array([0, 1]), np.array([1.4, 1.8, 2.2]))
    assert actions.tolist() == [[WALK, WALK, WALK_BOX], [DRAW, DRAW, DRAW]]  # 2.0 s: WalkBox
    assert world.index.actions_at(np.array([1]), np.array([0.0, 3.0])).tolist() == [
        [NO_ACTION, NO_ACTION]
    ]


# ---------------------------------------------------------------------- robot and contacts


def test_robot_driven_into_a_person_reports_a_human_contact(box_room) -> None:
    world = ReplayWorld(box_room(), two_people())
    world.add_robot(0.3, (3.0, 1.0))
    world.set_robot_velocity((-1.0, 0.0), 0.0)
    world.advance(0.8)
    assert world.pop_contacts() == []  # gap 2 - 0.57 m closes at 1.5 m/s after 0.953 s
    world.advance(0.4)
    contacts = world.pop_contacts()
    assert contacts == [
        ContactEvent(
            time=pytest.approx(1.0),
            kind="human",
            other=0,
            robot_speed=1.0,
            robot_velocity=(-1.0, 0.0),
            robot_position=pytest.approx((2.0, 1.0)),  # 3 m - 1 s at 1 m/s
            other_position=(1.5, 1.0),  # person 0 at 1.0 s
        )
    ]
    assert world.pop_contacts() == []


def test_robot_driven_into_a_wall_and_an_obstacle_reports_static_contacts(
    box_room, standing_person
) -> None:
    world = ReplayWorld(box_room(), standing_person((9.0, 9.0)))
    world.add_robot(0.3, (1.05, 5.0))
    world.set_robot_velocity((-1.0, 0.0), 0.0)
    world.advance(0.7)  # gap 0.75 m closes at 1 m/s after 0.75 s
    assert world.pop_contacts() == []
    world.advance(0.1)
    (contact,) = world.pop_contacts()
    assert (contact.kind, contact.other, contact.robot_speed) == ("static", -1, 1.0)
    assert contact.time == pytest.approx(0.8)
    world.advance(1.0)  # keeps pushing: no new contact, stays out of the wall
    assert world.pop_contacts() == []
    position, _ = world.robot_pose()
    assert position[0] >= 0.3 - 0.05

    world.reset(0.0)
    world.add_robot(0.3, (4.0, 5.0), heading=0.5)
    world.set_robot_velocity((2.0, 0.0), 0.0)
    world.advance(0.8)  # gap 1.7 m closes at 2 m/s after 0.85 s
    assert world.pop_contacts() == []
    world.advance(0.2)
    (contact,) = world.pop_contacts()
    assert (contact.kind, contact.other, contact.robot_speed) == ("static", -1, 2.0)
    assert contact.time == pytest.approx(0.9)


def test_robot_pose_velocity_and_turning(box_room, standing_person) -> None:
    world = ReplayWorld(box_room(), standing_person((9.0, 9.0)))
    world.add_robot(0.3, (2.0, 2.0), heading=0.25)
    position, heading = world.robot_pose()
    np.testing.assert_array_equal(position, [2.0, 2.0])
    assert heading == 0.25
    world.set_robot_velocity((0.5, 1.0), 0.5)
    world.advance(0.4)
    position, heading = world.robot_pose()
    np.testing.assert_allclose(position, [2.2, 2.4], atol=1e-12)
    assert heading == pytest.approx(0.45)
    np.testing.assert_allclose(world.robot_velocity(), [0.5, 1.0])
    world.reset(0.0)
    assert world.robot is None
    with pytest.raises(RuntimeError, match="add_robot"):
        world.robot_pose()
    with pytest.raises(RuntimeError, match="add_robot"):
        world.set_robot_velocity((0.0, 0.0), 0.0)
    with pytest.raises(RuntimeError, match="add_robot"):
        world.robot_velocity()


def test_reset_clears_contacts_and_robot(box_room, standing_person) -> None:
    world = ReplayWorld(box_room(), standing_person((9.0, 9.0)))
    world.add_robot(0.3, (0.31, 5.0))
    world.set_robot_velocity((-1.0, 0.0), 0.0)
    world.advance(0.1)
    world.reset(0.0)
    assert world.pop_contacts() == []
    assert [b for b in world.space.bodies if b.body_type == pymunk.Body.DYNAMIC] == []


# ---------------------------------------------------------------------- geometry


def test_ray_distances_exact_to_wall_and_obstacle(world: ReplayWorld) -> None:
    angles = np.array([0.0, math.pi, math.pi / 2, -math.pi / 2, math.atan2(0.5, 3.0)])
    d = world.ray_distances((3.0, 5.0), angles, max_range=20.0)
    np.testing.assert_allclose(d, [3.0, 3.0, 5.0, 5.0, math.hypot(3.0, 0.5)], atol=1e-12)
    d = world.ray_distances((3.0, 5.0), angles, max_range=4.0)
    np.testing.assert_allclose(d, [3.0, 3.0, 4.0, 4.0, math.hypot(3.0, 0.5)], atol=1e-12)
    d = world.ray_distances((3.0, 5.0), angles, max_range=2.0)
    np.testing.assert_array_equal(d, [2.0] * 5)
    # Same as pymunk's own segment queries against the CAT_STATIC shapes
    for angle, dist in zip(angles, world.ray_distances((3.0, 5.0), angles, 20.0), strict=True):
        end = (3.0 + 20.0 * math.cos(angle), 5.0 + 20.0 * math.sin(angle))
        hit = world.space.segment_query_first((3.0, 5.0), end, 0.0, STATIC_FILTER)
        assert hit is not None
        assert hit.point.get_distance((3.0, 5.0)) == pytest.approx(dist, abs=1e-9)


def test_rays_ignore_people(world: ReplayWorld) -> None:
    d = world.ray_distances((0.5, 1.0), np.array([0.0]), max_range=20.0)
    assert d.tolist() == [10.0 - 0.5]  # person A at (1, 1) is not static


def test_static_distance(world: ReplayWorld) -> None:
    assert world.static_distance((3.0, 5.0)) == pytest.approx(3.0)
    assert world.static_distance((3.0, 5.0), radius=0.5) == pytest.approx(2.5)
    assert world.static_distance((6.5, 5.0)) == pytest.approx(-0.5)  # inside the box
    assert world.static_distance((5.0, 5.0), max_distance=0.5) == pytest.approx(0.5)


def test_shape_filters(world: ReplayWorld) -> None:
    categories = {s.filter.categories for s in world.space.shapes}
    assert categories == {CAT_STATIC, CAT_HUMAN}


def test_non_convex_obstacle_is_split_into_triangles(box_room, standing_person) -> None:
    l_shape = np.array([[2.0, 2.0], [6.0, 2.0], [6.0, 3.0], [3.0, 3.0], [3.0, 6.0], [2.0, 6.0]])
    parts = convex_parts(l_shape)
    assert len(parts) == 4
    area = sum(
        0.5
        * abs((p[1, 0] - p[0, 0]) * (p[2, 1] - p[0, 1]) - (p[1, 1] - p[0, 1]) * (p[2, 0] - p[0, 0]))
        for p in parts
    )
    assert area == pytest.approx(7.0)
    world = ReplayWorld(box_room((Obstacle("L", "shelf", l_shape),)), standing_person((9.0, 9.0)))
    assert world.static_distance((4.0, 4.0)) == pytest.approx(1.0)  # in the notch
    assert world.static_distance((2.5, 5.0)) < 0
    assert world.ray_distances((4.0, 4.0), np.array([math.pi, -math.pi / 2]), 20.0).tolist() == [
        1.0,
        1.0,
    ]
    assert len(convex_parts(l_shape[::-1])) == 4  # clockwise input too


def test_convex_parts_rejects_non_simple_polygons() -> None:
    crossing = np.array([[4.0, 1.0], [0.0, 2.0], [4.0, 3.0], [0.0, 3.0], [1.0, 1.0], [2.0, 4.0]])
    with pytest.raises(ValueError, match="not simple"):
        convex_parts(crossing)


# ---------------------------------------------------------------------- determinism and errors


def _rollout(world: ReplayWorld) -> list[tuple]:
    world.reset(0.0)
    world.add_robot(0.3, (3.0, 1.2))
    out = []
    for i in range(9):
        world.set_robot_velocity((-1.0 + 0.1 * i, 0.05 * i), 0.1)
        world.advance(0.4)
        pose, heading = world.robot_pose()
        state = world.people_state()
        out.append(
            (pose.tobytes(), heading, state.positions.tobytes(), tuple(world.pop_contacts()))
        )
    return out


def test_same_inputs_give_identical_state_sequences(box_room) -> None:
    a = ReplayWorld(box_room(), two_people())
    b = ReplayWorld(box_room(), two_people())
    first = _rollout(a)
    assert any(step[3] for step in first)  # the robot does meet person A
    assert first == _rollout(b)
    assert first == _rollout(a)  # and again after a reset


def test_invalid_arguments(box_room, standing_person) -> None:
    with pytest.raises(ValueError, match="physics_dt"):
        ReplayWorld(box_room(), two_people(), physics_dt=0.0)
    with pytest.raises(ValueError, match="person_radius"):
        ReplayWorld(box_room(), two_people(), person_radius=-1.0)
    with pytest.raises(ValueError, match="at least 2"):
        ReplayWorld(box_room(), standing_person((1.0, 1.0), n=1))
    world = ReplayWorld(box_room(), two_people())
    with pytest.raises(ValueError, match="outside recording 'tiny'"):
        world.reset(4.5)
    with pytest.raises(ValueError, match="outside recording"):
        world.reset(-0.1)
    with pytest.raises(ValueError, match="duration"):
        world.advance(-0.4)
    with pytest.raises(ValueError, match="radius, mass and max_force"):
        world.add_robot(0.0, (1.0, 1.0))


def test_advance_zero_does_nothing(world: ReplayWorld) -> None:
    world.advance(0.0)
    assert world.time == 0.0


def test_benchmark_helpers_run(box_room) -> None:
    assert replay_steps_per_s(two_people(), box_room(), repeats=1) > 0
    assert bare_replay_steps_per_s(two_people(), box_room(), repeats=1) > 0


def test_irregular_time_grid_and_offset_clock(box_room) -> None:
    times = np.array([100.0, 100.1, 100.3, 100.6])
    pos = np.zeros((1, 4, 2))
    pos[0, :, 0] = [1.0, 2.0, 4.0, 7.0]  # 10 m/s throughout
    recording = Recording(
        name="irregular",
        scenario="s",
        source="<test>",
        times=times,
        ag_ids=("Helmet_1",),
        agent_class=np.array([0]),
        positions=pos,
        valid=np.ones((1, 4), dtype=bool),
        actions=np.zeros((1, 4), dtype=np.int64),
    )
    world = ReplayWorld(box_room(), recording, physics_dt=0.05)
    assert world.time == 100.0
    world.advance(0.45)
    np.testing.assert_allclose(world.people_state().positions, [[5.5, 0.0]], atol=1e-9)
    np.testing.assert_allclose(world.people_state().velocities, [[10.0, 0.0]], atol=1e-9)
    (body,) = person_bodies(world)
    assert body.position.x == pytest.approx(5.5, abs=1e-9)
    positions, valid = logged(world, [0], [100.05, 100.25, 100.45])
    np.testing.assert_allclose(positions[0, :, 0], [1.5, 3.5, 5.5], atol=1e-9)
    assert valid.all()


def test_a_space_built_ahead_replays_like_a_fresh_one(box_room) -> None:
    """prepare_space builds the next reset's space early (a training worker's idle time):
    the replay after that reset is the one after a plain reset, contacts included."""

    def drive(world: ReplayWorld) -> list:
        world.reset(0.0)
        world.add_robot(0.3, (3.0, 1.0))
        world.set_robot_velocity((-1.0, 0.0), 0.0)
        out = []
        for _ in range(4):
            world.advance(0.4)
            out.append((world.robot_pose()[0].tolist(), world.pop_contacts()))
        return out

    plain, ahead = ReplayWorld(box_room(), two_people()), ReplayWorld(box_room(), two_people())
    ahead.prepare_space()
    waiting = ahead._next_space
    ahead.prepare_space()  # one waits already: kept
    assert ahead._next_space is waiting
    got = drive(ahead)
    assert ahead.space is waiting[0] and ahead._next_space is None
    assert got == drive(plain)
    assert any(contacts for _, contacts in got)  # the drive hits person 0
