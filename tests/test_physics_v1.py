"""WarehouseNav-v1 physics and time (issue 9 findings 4, 5, 6): dt matches the data,
substeps bound the robot's travel, the robot stays inside the walls, contacts and minimum
distances agree at substep resolution, ``robot_pose`` in every info."""

from __future__ import annotations

import dataclasses
import functools

import gymnasium as gym
import numpy as np
import pytest
from conftest import with_extra_person

import envs
from envs.config import EnvConfig
from envs.warehouse_nav import WarehouseNavEnv
from thor_sim.metrics.safety import min_distance_to_human
from thor_sim.world.replay import ReplayWorld

OPTIONS = {
    "recording": "room_run",
    "start_time": 4.0,
    "robot_start": (-3.0, 0.0, 0.0),
    "goal": (1.0, 0.0),
}


@pytest.fixture(name="make_env")
def make_none_env(make_env):
    """The shared scene env with no predictor (physics only)."""
    return functools.partial(make_env, predictor="none")


# ---------------------------------------------------------------- finding 4: dt
def test_dt_other_than_the_data_step_is_refused(make_env) -> None:
    # Before v1, dt=0.1 ran: after 20 steps the physics was at t = 6 s (walker at x = -1)
    # while the observation indexed the log at t = 12 s (walker at x = 2).
    with pytest.raises(
        ValueError,
        match=r"dt = 0.1 s does not match the step of recording "
        r"'room_run' \(0.4 s\)",
    ):
        make_env(dt=0.1)


def test_irregular_time_grid_is_refused(make_env, two_people_recording) -> None:
    rec = two_people_recording()
    times = rec.times.copy()
    times[50:] += 0.1  # one 0.5 s step
    rec = dataclasses.replace(rec, times=times)
    with pytest.raises(ValueError, match=r"not on a regular 0.4 s grid: the step from t = 19.6 s"):
        make_env(rec)


def test_observed_people_match_their_bodies(make_env) -> None:
    env = make_env()
    env.reset(seed=0, options={**OPTIONS, "goal": (-3.0, 4.0)})
    for _ in range(20):
        env.step(np.array([0.0, 0.0]))
    state = env._world.people_state()
    assert env._world.time == pytest.approx(4.0 + 20 * 0.4)
    assert state.positions[state.index.tolist().index(1)] == pytest.approx(
        env.index.grid.positions[env.grid_index, 1]
    )


# ---------------------------------------------------------------- finding 5: speed
def test_substeps_are_derived_from_speed_dt_and_radius() -> None:
    assert EnvConfig().substeps == 4
    fast = EnvConfig(max_speed=16.0, physics_substeps=4)
    assert fast.substeps == 22  # floor(16 * 0.4 / 0.3) + 1
    assert fast.max_speed * fast.dt / fast.substeps < fast.robot_radius
    assert EnvConfig(physics_substeps=10).substeps == 10  # a minimum, never lowered
    with pytest.raises(ValueError, match="needs 1334 physics substeps"):
        EnvConfig(max_speed=1000.0)


@pytest.mark.parametrize("x0", [-4.0, -3.5, -2.5, -2.25])
def test_fast_robot_does_not_pass_the_east_wall(x0: float, make_env) -> None:
    # v0: with 4 substeps these starts ended at x = 60..62 m (the wall is at x = 5).
    env = make_env(max_speed=16.0, max_acceleration=1000.0, terminate_on_collision=False)
    env.reset(seed=0, options={**OPTIONS, "robot_start": (x0, 1.5, 0.0), "goal": (-4.0, -4.0)})
    for _ in range(10):
        _, _, _, _, info = env.step(np.array([1.0, 0.0]))
        assert -5.0 < info["robot_pose"][0] < 5.0
    assert env.robot.position[0] == pytest.approx(5.0 - 0.3, abs=0.01)
    assert info["n_collisions"] == 1  # one static contact with the east wall
    assert env._world.n_wall_clamps == 0  # the substeps alone kept it in


def test_robot_centre_is_put_back_inside_the_walls(room_layout, two_people_recording) -> None:
    # A bare world with one 0.4 s substep: 20 m/s jumps 8 m, past the 1 m thick wall.
    world = ReplayWorld(room_layout(), two_people_recording(), physics_dt=0.4)
    world.reset(4.0)
    world.add_robot(0.3, (3.0, 1.5))
    world.set_robot_velocity((20.0, 0.0), 0.0)
    world.advance(0.4)
    position, _ = world.robot_pose()
    assert position.tolist() == [pytest.approx(4.7), pytest.approx(1.5)]
    assert world.robot_velocity().tolist() == [0.0, 0.0]
    assert world.n_wall_clamps == 1
    contacts = world.pop_contacts()
    assert [(c.kind, c.other) for c in contacts] == [("static", -1)]
    assert contacts[0].robot_speed == pytest.approx(20.0)
    with pytest.raises(ValueError, match="outside the walls"):
        world.add_robot(0.3, (6.0, 0.0))


# ---------------------------------------------------------------- finding 6: contacts
@pytest.mark.parametrize(
    ("steps", "time_limit"),
    [(range(15, 120), 2.0), (range(15, 120), 20.0), ([15], 20.0)],
    ids=["appears-at-the-last-state", "appears-and-stays", "appears-for-one-sample"],
)
def test_person_appearing_on_the_robot_is_a_contact(
    steps, time_limit: float, make_env, two_people_recording
) -> None:
    # A third person appears at grid step 15 (t = 6 s) 0.43 m from the standing robot:
    # surface distance 0.43 - 0.3 - 0.27 = -0.14 m. v0 reported collision false when the
    # episode ended at that state.
    env = make_env(
        with_extra_person(two_people_recording(), steps, (-3.0, 0.43)),
        time_limit=time_limit,
        terminate_on_collision=False,
    )
    env.reset(seed=0, options={**OPTIONS, "goal": (-4.0, -4.0)})
    for _ in range(50):
        _, _, terminated, truncated, info = env.step(np.array([0.0, 0.0]))
        if terminated or truncated:
            break
    m = info["episode_metrics"]
    assert m["min_distance_to_human"] == pytest.approx(-0.14)
    assert m["collision"] is True and m["n_collisions_human"] == 1
    assert m["time_to_first_collision"] == pytest.approx(2.0)  # 6 s - 4 s start
    event = env.recorder.collisions[0]
    assert (event.step, event.kind, event.person) == (5, "human", 2)


def test_contact_time_has_substep_resolution(make_env) -> None:
    env = make_env(terminate_on_collision=True)
    env.reset(
        seed=0, options={**OPTIONS, "robot_start": (0.0, 0.5, np.pi / 2), "goal": (-4.0, 4.0)}
    )
    for _ in range(20):
        _, _, terminated, _, info = env.step(np.array([1.0, 0.0]))
        if terminated:
            break
    event = env.recorder.collisions[0]
    # Person at (0, 3): contact once the robot centre passes y = 3 - 0.57 = 2.43 m. It starts
    # at y = 0.5 and moves 0.24, 0.48, 0.48, 0.48 m (y = 2.18 after step 4), then 0.12 m per
    # 0.1 s substep: 2.30, 2.42, 2.54 -> the contact begins at t = 1.9 s, inside step 5
    # (v0 reported the step's end, 2.0 s).
    assert event.step == 5
    assert event.time == pytest.approx(1.9)
    assert info["episode_metrics"]["time_to_first_collision"] == pytest.approx(event.time)


def test_negative_min_distance_iff_contact_in_random_episodes(
    make_env, two_people_recording
) -> None:
    rng = np.random.default_rng(7)
    recording = with_extra_person(
        two_people_recording(), range(10, 12), (0.0, -1.5)
    )  # a short-lived log jump
    env = make_env(recording, terminate_on_collision=False, time_limit=12.0)
    seen_contact = seen_clear = 0
    for seed in range(12):
        env.reset(seed=seed)
        while True:
            _, _, terminated, truncated, info = env.step(rng.uniform(-1, 1, 2))
            if terminated or truncated:
                break
        m = info["episode_metrics"]
        negative = m["min_distance_to_human"] is not None and m["min_distance_to_human"] < 0
        assert negative == (m["n_collisions_human"] > 0), (seed, m)
        by_label = list(m["min_distance_by_agent_class"].values())
        assert (min(by_label, default=1.0) < 0) == negative
        seen_contact += negative
        seen_clear += not negative
    assert seen_contact and seen_clear  # both cases were exercised


def test_logs_without_substep_distances_use_the_states(make_env) -> None:
    env = make_env()
    env.reset(seed=0, options=OPTIONS)
    env.step(np.array([1.0, 0.0]))
    log = env.episode_log(success=False, timeout=True)
    assert log.people_min_distances.shape == (2, 2)
    plain = dataclasses.replace(log, people_min_distances=None)
    # The walker at (-2, -3) is 3.03 m from the robot at (-3, 0) at reset.
    assert min_distance_to_human(plain) == pytest.approx(
        min(
            np.hypot(*(log.people_positions[t, p] - log.robot_positions[t])) - 0.57
            for t in range(2)
            for p in range(2)
        )
    )
    assert min_distance_to_human(log) <= min_distance_to_human(plain)


# ---------------------------------------------------------------- info, id
def test_robot_pose_in_every_info(make_env) -> None:
    env = make_env()
    _, info = env.reset(seed=0, options=OPTIONS)
    assert info["robot_pose"] == (-3.0, 0.0, 0.0)
    _, _, _, _, info = env.step(np.array([1.0, 0.0]))
    x, y, heading = info["robot_pose"]
    assert (x, y, heading) == (pytest.approx(-2.76), pytest.approx(0.0), pytest.approx(0.0))
    assert all(type(v) is float for v in info["robot_pose"])
    env.step(np.array([0.0, 1.0]))
    _, _, _, _, info = env.step(np.array([0.0, 1.0]))
    assert info["robot_pose"][2] == pytest.approx(env.robot.heading)


def test_v1_registered_and_v0_not() -> None:
    assert envs.ENV_ID == "ThorSim/WarehouseNav-v1"
    assert "ThorSim/WarehouseNav-v1" in gym.registry
    assert "ThorSim/WarehouseNav-v0" not in gym.registry
    doc = WarehouseNavEnv.__doc__ or ""
    assert "- v1: ``dt`` must match the data's step" in doc


# ---------------------------------------------------------------- finding 8: types
@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        (
            {"terminate_on_collision": "false"},
            r"terminate_on_collision: expected true or false, got 'false' \(str\)",
        ),
        (
            {"terminate_on_collision": 0},
            r"terminate_on_collision: expected true or false, got 0 \(int\)",
        ),
        (
            {"goal": "12"},
            r"goal: expected a list of 2 numbers \[x \(m\), y \(m\)\], got '12' \(str\)",
        ),
        ({"goal": [1.0, "2"]}, r"goal\[1\]: expected a number"),
        ({"robot_start": [1.0, 2.0]}, "robot_start: expected a list of 3 numbers"),
        ({"n_people": True}, r"n_people: expected an integer, got True \(bool\)"),
        ({"n_rays": 8.0}, r"n_rays: expected an integer, got 8.0 \(float\)"),
        ({"dt": "0.4"}, r"dt: expected a number, got '0.4' \(str\)"),
        ({"max_speed": False}, r"max_speed: expected a number, got False \(bool\)"),
        ({"recording": 3}, r"recording: expected a string, got 3 \(int\)"),
        ({"predictor": True}, "predictor: expected a predictor name"),
        ({"reward": {"goal": "10"}}, r"reward.goal: expected a number, got '10' \(str\)"),
        ({"reward": {"goal": True}}, r"reward.goal: expected a number, got True \(bool\)"),
        ({"reward": [1, 2]}, "reward: expected a mapping"),
    ],
)
def test_config_types_are_strict(kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        EnvConfig.from_kwargs(**kwargs)


def test_good_values_are_normalised() -> None:
    c = EnvConfig(
        goal=[1, 2],
        robot_start=np.array([0.0, 1.0, 0.5]),
        n_people=np.int64(3),
        dt=np.float64(0.4),
        reward={"goal": 5},
    )
    assert c.goal == (1.0, 2.0) and type(c.goal[0]) is float
    assert c.robot_start == (0.0, 1.0, 0.5)
    assert c.n_people == 3 and type(c.n_people) is int
    assert c.reward.goal == 5.0 and type(c.reward.goal) is float


def test_env_overrides_are_yaml_and_validated() -> None:
    from thor_sim.cli.policy import parse_env_overrides

    got = parse_env_overrides(
        [
            "goal=[1, 2]",
            "terminate_on_collision=false",
            "n_people=3",
            "reward={progress: 2}",
            "data=",
        ]
    )
    assert got == {
        "goal": (1.0, 2.0),
        "terminate_on_collision": False,
        "n_people": 3,
        "reward": {"progress": 2},
        "data": None,
    }
    with pytest.raises(ValueError, match=r"--env goal=12: goal: expected a list of 2 numbers"):
        parse_env_overrides(["goal=12"])
    with pytest.raises(ValueError, match=r"--env goal=\[1,: VALUE is not a YAML value"):
        parse_env_overrides(["goal=[1,"])
