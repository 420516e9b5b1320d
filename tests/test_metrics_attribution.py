"""Collision attribution: classify_contact on hand-computed geometry, the episode metrics,
and the env filling the contact fields."""

from __future__ import annotations

import numpy as np
import pytest

from thor_sim.metrics import CollisionEvent, EpisodeLog, compute_episode_metrics
from thor_sim.metrics.attribution import attribute, classify_contact


@pytest.mark.parametrize(
    ("velocity", "robot", "person", "kind"),
    [
        ((1.0, 0.0), (0.0, 0.0), (0.5, 0.0), "robot_into_person"),  # head-on, v·r = 0.5
        ((1.0, 0.0), (0.0, 0.0), (-0.5, 0.0), "person_into_robot"),  # driving away, v·r < 0
        ((0.0, 1.0), (0.0, 0.0), (0.5, 0.0), "person_into_robot"),  # tangential, v·r = 0
        ((0.1, 0.0), (0.0, 0.0), (0.5, 0.0), "person_into_robot"),  # speed 0.1: not > 0.1
        ((0.08, 0.08), (1.0, 1.0), (1.3, 1.4), "robot_into_person"),  # speed 0.113, v·r = 0.056
        ((0.07, 0.07), (1.0, 1.0), (1.3, 1.4), "person_into_robot"),  # speed 0.099
        ((1.0, -1.0), (2.0, 2.0), (2.0, 2.0), "person_into_robot"),  # log jumped onto the robot
        ((1.0, 1.0), (0.0, 0.0), (0.3, -0.2), "robot_into_person"),  # v·r = 0.1 > 0
        ((1.0, 1.0), (0.0, 0.0), (0.2, -0.3), "person_into_robot"),  # v·r = -0.1
    ],
)
def test_classify_contact_hand_computed(velocity, robot, person, kind):
    assert classify_contact(np.array(velocity), np.array(robot), np.array(person)) == kind


def test_classify_contact_rejects_bad_vectors():
    with pytest.raises(ValueError, match="robot_velocity must be a finite"):
        classify_contact((np.nan, 0.0), (0.0, 0.0), (1.0, 0.0))
    with pytest.raises(ValueError, match="person_position must be a finite"):
        classify_contact((1.0, 0.0), (0.0, 0.0), (1.0, 0.0, 2.0))


def _event(step, kind, person, velocity=None, robot=None, other=None, speed=None):
    if speed is None:
        speed = float(np.hypot(*velocity)) if velocity is not None else 0.0
    return CollisionEvent(
        step=step,
        time=step * 0.4,
        kind=kind,
        person=person,
        robot_speed=speed,
        robot_velocity=velocity,
        robot_position=robot,
        person_position=other,
    )


def _log(collisions, n_people=2):
    t = 6
    return EpisodeLog(
        dt=0.4,
        times=np.arange(t) * 0.4,
        robot_positions=np.zeros((t, 2)),
        robot_velocities=np.zeros((t, 2)),
        robot_radius=0.3,
        goal=np.array([10.0, 0.0]),
        goal_radius=0.5,
        people_positions=np.ones((t, n_people, 2)),
        people_velocities=np.zeros((t, n_people, 2)),
        people_radius=0.25,
        people_actions=np.full((t, n_people), -1),
        people_agent_class=np.zeros(n_people, dtype=int),
        collisions=tuple(collisions),
        success=False,
        timeout=True,
    )


def test_collision_event_fields_default_none_and_validate():
    e = CollisionEvent(step=1, time=0.4, kind="human", person=0, robot_speed=0.0)
    assert e.robot_velocity is None and attribute(e) == "unknown"
    e = _event(1, "human", 0, np.array([1.0, 0.0]), [0, 0], (0.5, 0))
    assert e.robot_velocity == (1.0, 0.0) and isinstance(e.robot_position[0], float)
    with pytest.raises(ValueError, match=r"CollisionEvent.robot_position has shape \(3,\)"):
        _event(1, "human", 0, (1.0, 0.0), (0, 0, 0), (0.5, 0))
    with pytest.raises(ValueError, match="CollisionEvent.robot_velocity must be finite"):
        _event(1, "human", 0, (np.inf, 0.0), (0, 0), (0.5, 0), speed=1.0)
    with pytest.raises(ValueError, match="static CollisionEvent must have person_position None"):
        _event(1, "static", -1, (1.0, 0.0), (0, 0), (0.5, 0))
    # A person appearing on the robot is their doing, whatever the robot was doing.
    e = CollisionEvent(1, 0.4, "human", 0, 1.0, (1.0, 0.0), (0.0, 0.0), (0.5, 0.0))
    assert e.person_appeared is False and attribute(e) == "robot_into_person"
    e = CollisionEvent(1, 0.4, "human", 0, 1.0, (1.0, 0.0), (0.0, 0.0), (0.5, 0.0), True)
    assert attribute(e) == "person_into_robot"
    assert attribute(CollisionEvent(1, 0.4, "human", 0, 1.0, person_appeared=True)) == (
        "person_into_robot"
    )
    with pytest.raises(ValueError, match="person_appeared must be a bool"):
        CollisionEvent(1, 0.4, "human", 0, 1.0, person_appeared=1)
    with pytest.raises(ValueError, match="static CollisionEvent must have person_appeared False"):
        CollisionEvent(1, 0.4, "static", -1, 1.0, person_appeared=True)


def test_episode_attribution_metrics():
    events = [
        _event(1, "static", -1, (0.5, 0.0), (0.0, 0.0)),
        _event(2, "human", 0, (1.0, 0.0), (0.0, 0.0), (0.5, 0.0)),  # robot into person
        _event(3, "human", 1, (0.0, 0.0), (0.0, 0.0), (0.5, 0.0)),  # robot standing
        _event(4, "human", 1, (-1.0, 0.0), (0.0, 0.0), (0.5, 0.0)),  # backing away
    ]
    m = compute_episode_metrics(_log(events))
    assert m["n_collisions_static"] == 1
    assert m["n_collisions_robot_into_person"] == 1
    assert m["n_collisions_person_into_robot"] == 2
    assert m["n_collisions_unattributed"] == 0
    assert m["avoidable_collision"] is True
    m = compute_episode_metrics(_log(events[2:]))
    assert m["avoidable_collision"] is False and m["collision"] is True
    m = compute_episode_metrics(_log([]))
    assert m["avoidable_collision"] is False
    unknown = CollisionEvent(step=1, time=0.4, kind="human", person=0, robot_speed=1.0)
    m = compute_episode_metrics(_log([unknown, events[2]]))
    assert m["avoidable_collision"] is None and m["n_collisions_unattributed"] == 1
    m = compute_episode_metrics(_log([unknown, events[1]]))
    assert m["avoidable_collision"] is True


# ---------------------------------------------------------------- the env fills the fields
def _env_scene(recording, **kwargs):
    from conftest import room_layout

    from envs.warehouse_nav import WarehouseNavEnv

    config = {"predictor": "none", "time_limit": 20.0, **kwargs}
    return WarehouseNavEnv(scene_layout=room_layout(), scene_recordings=[recording], **config)


OPTIONS = {"recording": "room_run", "start_time": 4.0, "robot_start": (-3.0, 0.0, 0.0)}


def test_env_robot_driving_into_a_standing_person():
    from conftest import two_people_recording

    env = _env_scene(two_people_recording(), terminate_on_collision=True)
    env.reset(seed=0, options={**OPTIONS, "robot_start": (0.0, 0.5, np.pi / 2), "goal": (-4, 4)})
    for _ in range(20):
        _, _, terminated, _, info = env.step(np.array([1.0, 0.0]))
        if terminated:
            break
    event = env.recorder.collisions[0]
    # Robot heading +y at 1.2 m/s; contact at the end of the substep reaching y = 2.54 m,
    # person 0 standing at (0, 3): v·(p - r) = 1.2 * 0.46 > 0.
    assert event.robot_velocity == pytest.approx((0.0, 1.2), abs=1e-9)
    assert event.robot_position == pytest.approx((0.0, 2.54), abs=1e-6)
    assert event.person_position == pytest.approx((0.0, 3.0))
    assert attribute(event) == "robot_into_person"
    m = info["episode_metrics"]
    assert (m["n_collisions_robot_into_person"], m["n_collisions_person_into_robot"]) == (1, 0)
    assert m["avoidable_collision"] is True


def test_env_person_log_jumping_onto_a_standing_robot():
    from conftest import two_people_recording, with_extra_person

    base = two_people_recording()
    rec = with_extra_person(base, range(15, base.n_steps), (-3.0, 0.43))
    env = _env_scene(rec, terminate_on_collision=False)
    env.reset(seed=0, options={**OPTIONS, "goal": (-4.0, -4.0)})
    for _ in range(10):
        _, _, terminated, truncated, info = env.step(np.array([0.0, 0.0]))
    event = env.recorder.collisions[0]
    assert event.person == 2 and event.robot_velocity == (0.0, 0.0)
    assert event.person_position == pytest.approx((-3.0, 0.43))
    assert event.robot_position == pytest.approx((-3.0, 0.0), abs=1e-9)
    assert attribute(event) == "person_into_robot"
    m = env.episode_metrics(success=False, timeout=False)
    assert m["avoidable_collision"] is False
    assert m["n_collisions_person_into_robot"] == 1


def test_env_person_appearing_in_front_of_a_driving_robot_is_the_persons_doing():
    """The robot drives at a spot where a person's log starts (grid step 15, 2 s into the
    episode) 0.3 m ahead of it: the robot moves towards them, but the contact begins as the
    person appears, so it is ``person_into_robot`` (it was ``robot_into_person``)."""
    from conftest import two_people_recording, with_extra_person

    rec = two_people_recording()
    action = np.array([0.3, 0.0])
    probe = _env_scene(rec, terminate_on_collision=False)
    probe.reset(seed=0, options={**OPTIONS, "goal": (4.0, 0.0)})
    for _ in range(5):  # grid step 10 -> 15
        probe.step(action)
    x, y = probe.robot.position.tolist()
    appearing = with_extra_person(rec, range(15, rec.n_steps), (x + 0.3, y))
    env = _env_scene(appearing, terminate_on_collision=False)
    env.reset(seed=0, options={**OPTIONS, "goal": (4.0, 0.0)})
    for _ in range(5):
        env.step(action)
    event = env.recorder.collisions[0]
    assert event.step == 5 and event.person == 2 and event.person_appeared is True
    assert event.person_position == pytest.approx((x + 0.3, y))
    assert (
        float(
            np.dot(event.robot_velocity, np.subtract(event.person_position, event.robot_position))
        )
        > 0
    )
    assert attribute(event) == "person_into_robot"
    m = env.episode_metrics(success=False, timeout=False)
    assert (m["n_collisions_robot_into_person"], m["n_collisions_person_into_robot"]) == (0, 1)
    assert m["avoidable_collision"] is False


def test_collisions_and_near_misses_by_action():
    from thor_sim.data.vocab import ACTION_INDEX

    log = _log([_event(3, "human", 1, (0.0, 0.0), (0.0, 0.0), (0.5, 0.0))])
    positions = np.full((6, 2, 2), 5.0)
    positions[1:3, 0] = (0.6, 0.0)  # person 0: surface distance 0.05 m at states 1, 2
    positions[2, 0] = (0.58, 0.0)  # closest at state 2
    actions = np.full((6, 2), -1)
    actions[1, 0] = ACTION_INDEX["Walk"]
    actions[2, 0] = ACTION_INDEX["WalkBox"]
    actions[3, 1] = ACTION_INDEX["DrawCard"]
    import dataclasses

    log = dataclasses.replace(log, people_positions=positions, people_actions=actions)
    m = compute_episode_metrics(log)
    assert m["n_near_misses"] == 1
    assert m["near_misses_by_action"] == {"WalkBox": 1}  # the action at the closest state
    assert m["collisions_by_action"] == {"DrawCard": 1}
    log = dataclasses.replace(log, people_actions=np.full((6, 2), -1))
    m = compute_episode_metrics(log)
    assert m["collisions_by_action"] == {"unlabelled": 1}
