"""The env's episode state, the people sources, the one interpolation and the one velocity
rule, on hand-built scenes with hand-computed values."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
from conftest import build_env, room_layout, two_people_recording

import envs.config
import envs.reward
from envs.episode_checks import ResetNeeded
from envs.episode_state import EpisodeState
from thor_sim.data.model import Recording
from thor_sim.metrics.episode import PERSONAL_DISTANCE
from thor_sim.world.index import differenced_velocities, lerp, recording_index
from thor_sim.world.people import HUMAN_MODELS, LogPeople, people_source
from thor_sim.world.people_simulated import SimulatedPeople
from thor_sim.world.replay import ReplayWorld
from thor_sim.world.static_map import static_map

START = (-4.0, 1.5, 0.0)  # [m, m, rad] in conftest's room; the box is at x 2..3, y -1..1
GOAL = (4.0, 1.5)  # 8 m straight ahead
STILL = np.zeros(2, dtype=np.float32)


def test_reset_creates_the_episode_state_and_step_updates_it() -> None:
    env = build_env(robot_start=START, goal=GOAL, start_time=0.4)
    assert env.state is None and env._world is None and env._done
    with pytest.raises(ResetNeeded, match="before reset"):
        env.step(STILL)
    env.reset(seed=0)
    state = env.state
    assert isinstance(state, EpisodeState)
    assert isinstance(state.people, LogPeople) and state.people is state.world.people
    assert state.world is env._world and state.index is state.world.index
    assert state.recording is env.recordings[0] and state.index.recording is state.recording
    assert (state.start_index, state.t0, state.steps, state.n_contacts) == (1, 0.4, 0, 0)
    assert state.goal.tolist() == [4.0, 1.5]
    assert state.robot.position.tolist() == [-4.0, 1.5] and state.robot.heading == 0.0
    assert state.prev_goal_distance == 8.0
    assert state.observed is not None and not state.done
    assert len(state.recorder.positions) == 1
    # Standing still for two steps: the state advances, the robot stays.
    env.step(STILL)
    env.step(STILL)
    assert env.state is state  # updated in place, not replaced
    assert (state.steps, state.grid_index, state.n_contacts) == (2, 3, 0)
    assert state.robot.position.tolist() == [-4.0, 1.5]
    assert state.prev_goal_distance == 8.0 and state.new_contacts == []
    assert len(state.recorder.positions) == 3
    # Driving: the state's robot is the world's, its goal distance the one from there.
    _, reward, _, _, info = env.step(np.array([1.0, 0.0], dtype=np.float32))
    x, y = state.world.robot_pose()[0].tolist()
    assert state.robot.position.tolist() == [x, y] and x > -4.0 and y == 1.5
    assert state.prev_goal_distance == info["goal_distance"] == math.hypot(4.0 - x, 0.0)
    assert info["rewards"]["terms"]["progress"] == 8.0 - info["goal_distance"]
    # The env's views read the state.
    assert env.robot is state.robot and env.steps == 3 and env.grid_index == 4
    assert env.recorder is state.recorder and env._observed is state.observed
    # A reset creates a new state; the old one (and its log) is left as it was.
    env.reset(seed=0)
    assert env.state is not state and env.state.steps == 0 and state.steps == 3
    assert len(state.recorder.positions) == 4
    env.end_episode()
    assert env.state.done and env._done
    with pytest.raises(ResetNeeded, match="episode ended"):
        env.step(STILL)


def run_people(human_model: str) -> tuple[list[dict[str, np.ndarray]], list[float], object]:
    """Observations and rewards of a 20 s episode of the two people with the robot
    standing at (4, 4), at least 4.1 m from anyone (centre to centre), and its log."""
    env = build_env(robot_start=(4.0, 4.0, math.pi), goal=(-4.0, 4.0), human_model=human_model)
    obs, _ = env.reset(seed=0)
    observations, rewards = [obs], []
    done = False
    while not done:
        obs, reward, terminated, truncated, info = env.step(STILL)
        observations.append(obs)
        rewards.append(reward)
        done = terminated or truncated
    assert env.state.people.name == human_model
    return observations, rewards, env.episode_log(success=False, timeout=True)


def test_simulated_people_far_from_the_robot_are_the_log_bit_for_bit() -> None:
    log_obs, log_rewards, log = run_people("replay")
    sim_obs, sim_rewards, sim = run_people("reactive")
    assert len(log_obs) == len(sim_obs) == 51  # reset + 50 steps of 0.4 s
    for a, b in zip(log_obs, sim_obs, strict=True):
        assert a.keys() == b.keys()
        for key in a:
            np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    assert log_rewards == sim_rewards
    np.testing.assert_array_equal(log.people_positions, sim.people_positions)
    np.testing.assert_array_equal(log.people_velocities, sim.people_velocities)
    np.testing.assert_array_equal(log.forecasts.positions, sim.forecasts.positions)
    # The log keeps no second copy; the simulated source keeps the logged positions too.
    assert log.people_logged_positions is None
    np.testing.assert_array_equal(sim.people_logged_positions, sim.people_positions)


def test_people_sources_by_name() -> None:
    rec = two_people_recording()
    index, walls = recording_index(rec), static_map(room_layout())
    log = people_source("replay", index, walls, 0.27)
    assert isinstance(log, LogPeople) and log.pos is index.positions
    assert log.seg_vel_py is index.segment_velocities_py
    assert log.visible(5) is index.grid.visible_arrays[5]
    batch = index.grid.history_batches(1)[5]
    assert log.history(batch, 5) is batch and not log.plan_until(10, lambda: None)
    simulated = people_source("reactive", index, walls, 0.27)
    assert isinstance(simulated, SimulatedPeople)
    assert simulated.pos is not index.positions  # its own tables, a copy of the log
    np.testing.assert_array_equal(simulated.pos, index.positions)
    with pytest.raises(
        ValueError, match=r"^human_model must be one of \['replay', 'reactive'\], got 'reactiv'$"
    ):
        people_source("reactiv", index, walls, 0.27)
    with pytest.raises(ValueError, match="human_model must be one of"):
        ReplayWorld(room_layout(), rec, human_model="bogus")


def test_each_constant_exists_once() -> None:
    assert HUMAN_MODELS == ("replay", "reactive")
    assert envs.config.HUMAN_MODELS is HUMAN_MODELS
    assert envs.reward.PERSONAL_DISTANCE is PERSONAL_DISTANCE
    # and nowhere in the source is one of them defined a second time
    root = Path(__file__).resolve().parents[1]
    defined = {
        name: sorted(
            str(path.relative_to(root))
            for package in ("thor_sim", "predictors", "envs", "agents")
            for path in (root / package).rglob("*.py")
            if re.search(rf"^{name}\b[^=]*=", path.read_text(encoding="utf-8"), re.MULTILINE)
        )
        for name in ("HUMAN_MODELS", "ROBOT_MODELS", "PERSONAL_DISTANCE")
    }
    assert {name: len(files) for name, files in defined.items()} == {
        "HUMAN_MODELS": 1,
        "ROBOT_MODELS": 1,
        "PERSONAL_DISTANCE": 1,
    }, defined


def test_lerp_is_the_interpolation_of_the_index_and_the_replay() -> None:
    np.testing.assert_array_equal(
        lerp(np.array([0.0, 2.0]), np.array([2.0, 6.0]), 0.25), [0.5, 3.0]
    )
    # Person 1 of the two people walks +x at 0.5 m/s along y = -3 (tracked from step 2).
    rec = two_people_recording()
    positions, valid, floor = recording_index(rec).interpolate(np.array([1]), np.array([1.0]))
    assert floor.tolist() == [2] and valid.tolist() == [[True]]
    assert (
        positions[0, 0].tolist()
        == lerp(np.array([-3.6, -3.0]), np.array([-3.4, -3.0]), 0.5).tolist()
    )
    world = ReplayWorld(room_layout(), rec, physics_dt=0.1)
    world.reset(0.8)
    world.advance(0.2)
    state = world.people_state()
    assert state.index.tolist() == [0, 1]
    p0, p1 = world.index.positions[1, 2], world.index.positions[1, 3]
    assert state.positions[1].tolist() == lerp(p0, p1, (1.0 - 0.8) / (1.2 - 0.8)).tolist()


def _gap_positions() -> tuple[np.ndarray, np.ndarray]:
    """Person 0 at x = 0, 1, 3, 6 (y 0); person 1 tracked at samples 1, 2 only: (1, 1),
    (2, 3)."""
    positions = np.full((2, 4, 2), np.nan)
    positions[0, :, 0] = [0.0, 1.0, 3.0, 6.0]
    positions[0, :, 1] = 0.0
    positions[1, 1:3] = [[1.0, 1.0], [2.0, 3.0]]
    return positions, np.array([[True] * 4, [False, True, True, False]])


def test_the_one_velocity_rule_on_hand_computed_values() -> None:
    positions, valid = _gap_positions()
    dts = np.array([0.5, 0.5, 1.0])  # samples at 0, 0.5, 1.0, 2.0 s
    segment, forward = differenced_velocities(positions, valid, dts, no_previous="forward")
    _, zero = differenced_velocities(positions, valid, dts, no_previous="zero")
    assert segment[0, :, 0].tolist() == [2.0, 4.0, 3.0, 0.0]
    assert segment[1].tolist() == [[0.0, 0.0], [2.0, 4.0], [0.0, 0.0], [0.0, 0.0]]
    assert forward[0, :, 0].tolist() == [2.0, 2.0, 4.0, 3.0]  # first sample: forward
    assert zero[0, :, 0].tolist() == [0.0, 2.0, 4.0, 3.0]  # first sample: 0
    assert forward[1].tolist() == [[0.0, 0.0], [2.0, 4.0], [2.0, 4.0], [0.0, 0.0]]
    assert zero[1].tolist() == [[0.0, 0.0], [0.0, 0.0], [2.0, 4.0], [0.0, 0.0]]
    assert not forward[..., 1][0].any() and not zero[..., 1][0].any()
    # One step for every segment (a regular grid).
    _, regular = differenced_velocities(positions, valid, 0.5, no_previous="zero")
    assert regular[0, :, 0].tolist() == [0.0, 2.0, 4.0, 6.0]
    with pytest.raises(ValueError, match=r"no_previous must be one of \['zero', 'forward'\]"):
        differenced_velocities(positions, valid, 0.5, no_previous="backward")


def test_index_and_grid_tables_use_the_rule_with_their_named_edge_case() -> None:
    positions, valid = _gap_positions()
    rec = Recording(
        name="gap",
        scenario="s",
        source="<test>",
        times=np.array([0.0, 0.5, 1.0, 1.5]),
        ag_ids=("Helmet_1", "Helmet_2"),
        agent_class=np.zeros(2, dtype=np.int64),
        positions=positions,
        valid=valid,
        actions=np.zeros((2, 4), dtype=np.int64),
    )
    index = recording_index(rec)
    # The replay reports the forward difference where the previous sample is missing ...
    assert index.sample_velocities[0, :, 0].tolist() == [2.0, 2.0, 4.0, 6.0]
    assert index.sample_velocities[1, 1].tolist() == [2.0, 4.0]
    assert index.segment_velocities[0, :, 0].tolist() == [2.0, 4.0, 6.0, 0.0]
    # ... the env's grid tables 0 (what the observation and the episode log read).
    grid = index.grid.velocities  # (T, P, 2)
    assert grid[:, 0, 0].tolist() == [0.0, 2.0, 4.0, 6.0]
    assert grid[:, 1].tolist() == [[0.0, 0.0], [0.0, 0.0], [2.0, 4.0], [0.0, 0.0]]
    assert index.grid.back_valid[:, 1].tolist() == [False, False, True, False]
