"""predictive-mpc on hand-built scenes: a person crossing, a shelf in the way, determinism."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import build_box_room, build_standing_person

from agents.episodes import rollout
from agents.planners.mpc.planner import PredictiveMPC
from agents.registry import available_policies, get_policy
from envs.warehouse_nav import WarehouseNavEnv
from thor_sim.data.model import Recording
from thor_sim.world.layout import Obstacle

START_TIME = 3.2  # [s] 8 logged steps before the episode


def crossing_person(n: int = 120) -> Recording:
    """One person walking -y along x = 5 at 1 m/s: y = 11.8 − t, logged while inside
    the 0..10 m room; they cross y = 5 at t = 6.8 s, 3.6 s into an episode starting at
    3.2 s, when a robot driving straight +x along y = 5 from x = 1 gets there."""
    times = np.round(0.4 * np.arange(n), 10)
    y = 11.8 - times
    valid = (y > 0.5) & (y < 9.5)
    positions = np.stack([np.full(n, 5.0), y], axis=-1)[None].copy()
    positions[0, ~valid] = np.nan
    return Recording(
        name="crossing",
        scenario="s",
        source="<test>",
        times=times,
        ag_ids=("Helmet_1",),
        agent_class=np.array([0]),
        positions=positions,
        valid=valid[None],
        actions=np.zeros((1, n), dtype=np.int64),
    )


def crossing_env(predictor: str = "oracle") -> WarehouseNavEnv:
    return WarehouseNavEnv(
        scene_layout=build_box_room(obstacles=()),
        scene_recordings=[crossing_person()],
        predictor=predictor,
        time_limit=20.0,
    )


CROSSING = {
    "recording": "crossing",
    "start_time": START_TIME,
    "robot_start": (1.0, 5.0, 0.0),
    "goal": (9.0, 5.0),
}


def run(env: WarehouseNavEnv, policy, options: dict) -> tuple[dict, np.ndarray, list]:
    """Episode metrics, robot positions (S, 2) and actions of one episode."""
    obs, info = env.reset(seed=0, options=options)
    positions, actions = [info["robot_pose"][:2]], []
    start = np.ones(1, dtype=bool)
    while True:
        action, _ = policy.predict(obs, episode_start=start)
        start = np.zeros(1, dtype=bool)
        actions.append(action.copy())
        obs, _, terminated, truncated, info = env.step(action)
        positions.append(info["robot_pose"][:2])
        if terminated or truncated:
            return info["episode_metrics"], np.array(positions), actions


def test_registered() -> None:
    assert "predictive-mpc" in available_policies()
    assert {"goal-seeker", "reactive-stop", "predictive-sampler"} <= set(available_policies())


def test_the_crossing_scene_is_a_collision_for_the_goal_seeker() -> None:
    env = crossing_env()
    metrics, _, _ = run(env, get_policy("goal-seeker", env_config=env.config), CROSSING)
    assert metrics["collision"]  # the scene is a real test


@pytest.mark.parametrize("predictor", ["oracle", "cvm"])
def test_person_crossing_in_front_it_waits_or_swerves(predictor: str) -> None:
    env = crossing_env(predictor)
    policy = get_policy("predictive-mpc", env_config=env.config, layout=env.layout)
    metrics, positions, _ = run(env, policy, CROSSING)
    assert not metrics["collision"] and metrics["n_collisions_human"] == 0
    assert metrics["min_distance_to_human"] > 0.1  # surface distance [m]
    assert metrics["success"]
    # it did not just outrun the person: at the crossing time it had not passed x = 5
    # with the person still in its lane, or it left the lane
    k = int(round((6.8 - START_TIME) / 0.4))
    x, y = positions[k]
    assert x < 4.6 or abs(y - 5.0) > 0.6 or x > 5.6


def test_shelf_between_start_and_goal_it_goes_around() -> None:
    wall = np.array([[4.5, 2.0], [5.5, 2.0], [5.5, 8.0], [4.5, 8.0]])
    env = WarehouseNavEnv(
        scene_layout=build_box_room(obstacles=(Obstacle("shelf", "shelf", wall),)),
        scene_recordings=[build_standing_person((0.5, 0.5), n=200, name="corner")],
        predictor="none",
        time_limit=30.0,
    )
    policy = get_policy("predictive-mpc", env_config=env.config, layout=env.layout)
    options = {
        "recording": "corner",
        "start_time": 3.2,
        "robot_start": (2.0, 5.0, 0.0),
        "goal": (8.0, 5.0),
    }
    metrics, positions, _ = run(env, policy, options)
    assert metrics["success"] and metrics["n_collisions_static"] == 0
    # it went round an end of the shelf (y < 2 or y > 8 while between x 4.5 and 5.5)
    between = positions[(positions[:, 0] > 4.5) & (positions[:, 0] < 5.5)]
    assert len(between) and np.all((between[:, 1] < 2.0) | (between[:, 1] > 8.0))
    # the goal-seeker drives into the shelf
    g, _, _ = run(env, get_policy("goal-seeker", env_config=env.config), options)
    assert not g["success"]


def test_same_seed_same_actions_other_seed_other_actions() -> None:
    env = crossing_env()
    a = run(env, get_policy("predictive-mpc", env_config=env.config, layout=env.layout), CROSSING)
    b = run(env, get_policy("predictive-mpc", env_config=env.config, layout=env.layout), CROSSING)
    assert len(a[2]) == len(b[2])
    for x, y in zip(a[2], b[2], strict=True):
        np.testing.assert_array_equal(x, y)
    c = run(
        env,
        get_policy("predictive-mpc", env_config=env.config, layout=env.layout, seed=7),
        CROSSING,
    )
    assert any(not np.array_equal(x, y) for x, y in zip(a[2], c[2], strict=False))
    # the generator restarts at each episode start: a reused policy repeats itself
    reused = get_policy("predictive-mpc", env_config=env.config, layout=env.layout)
    first, second = run(env, reused, CROSSING), run(env, reused, CROSSING)
    for x, y in zip(first[2], second[2], strict=True):
        np.testing.assert_array_equal(x, y)


def test_warm_start_is_the_shifted_previous_plan() -> None:
    env = crossing_env()
    policy = get_policy("predictive-mpc", env_config=env.config, layout=env.layout)
    obs, _ = env.reset(seed=0, options=CROSSING)
    action, _ = policy.predict(obs, episode_start=np.ones(1, dtype=bool))
    assert not policy.warm_started
    plan = policy.commands.copy()
    # the action is the plan's first command, normalised (speed / 1.2, turn / 1.5)
    np.testing.assert_allclose(action, [plan[0, 0] / 1.2, plan[0, 1] / 1.5], rtol=1e-6)
    path = policy.planned_path
    assert path.shape == (12, 2)
    assert np.linalg.norm(path[0] - obs["pose"][:2]) < 0.6  # one step from the robot
    np.testing.assert_array_equal(policy.warm_start, np.concatenate([plan[1:], plan[-1:]]))
    obs, *_ = env.step(action)
    policy.predict(obs)
    assert policy.warm_started
    policy.predict(obs, episode_start=np.ones(1, dtype=bool))
    assert not policy.warm_started


def test_layout_from_env_config_and_refusals(make_env) -> None:
    env = make_env(predictor="none")
    with pytest.raises(ValueError, match="needs the layout"):
        PredictiveMPC(limits=get_policy("goal-seeker").limits)
    policy = get_policy("predictive-mpc")  # the default env's layout (the shipped lab)
    assert policy.layout.name == get_policy("predictive-mpc").layout.name
    obs, _ = env.reset(seed=0)
    batch = {k: np.stack([v, v]) for k, v in obs.items()}
    mpc = get_policy("predictive-mpc", env_config=env.config, layout=env.layout)
    with pytest.raises(ValueError, match="one env at a time"):
        mpc.predict(batch)
    without = {k: v for k, v in obs.items() if k != "pose"}
    with pytest.raises(ValueError, match="'pose'"):
        mpc.predict(without)
    with pytest.raises(ValueError, match="n_samples must be an integer >= 1"):
        get_policy("predictive-mpc", env_config=env.config, layout=env.layout, n_samples=0)
    one = {k: v[None] for k, v in obs.items()}
    assert mpc.predict(one, episode_start=np.ones(1, dtype=bool))[0].shape == (1, 2)
    m = rollout(env, mpc, 0)  # the shared episode loop
    assert m["episode_steps"] > 0


def dropout_person(n: int = 120) -> Recording:
    """The crossing person of :func:`crossing_person` with a tracking dropout: not logged
    for 4 steps (1.6 s) from t = 4.8 s, while still 2 m from the robot's lane, and back
    at y = 5.4 (t = 6.4 s) just before the lane (a replayed person vanishes meanwhile)."""
    rec = crossing_person(n)
    valid = rec.valid.copy()
    positions = rec.positions.copy()
    gap = (rec.times > 4.7) & (rec.times < 6.3)
    valid[0, gap] = False
    positions[0, gap] = np.nan
    return Recording(
        name="dropout",
        scenario="s",
        source="<test>",
        times=rec.times,
        ag_ids=rec.ag_ids,
        agent_class=rec.agent_class,
        positions=positions,
        valid=valid,
        actions=rec.actions,
    )


def test_a_person_in_a_tracking_dropout_is_remembered_along_the_forecast() -> None:
    env = WarehouseNavEnv(
        scene_layout=build_box_room(obstacles=()),
        scene_recordings=[dropout_person()],
        predictor="oracle",
        time_limit=20.0,
        gap_fill=0.0,  # the replayed person vanishes in the dropout
    )
    options = {**CROSSING, "recording": "dropout"}
    remembering = get_policy("predictive-mpc", env_config=env.config, layout=env.layout)
    assert remembering.memory_steps == 5
    metrics, _, _ = run(env, remembering, options)
    assert not metrics["collision"] and metrics["success"]
    # forgetting the person the moment they vanish: they reappear onto the robot's path
    forgetting = get_policy(
        "predictive-mpc", env_config=env.config, layout=env.layout, memory_steps=0
    )
    metrics, _, _ = run(env, forgetting, options)
    assert metrics["collision"]


def test_a_person_in_a_filled_dropout_is_seen_without_memory() -> None:
    """With ``gap_fill`` (default 2.0 s) the 4-step dropout is filled: the person stays
    observed, and the MPC without a track memory avoids them too."""
    env = WarehouseNavEnv(
        scene_layout=build_box_room(obstacles=()),
        scene_recordings=[dropout_person()],
        predictor="oracle",
        time_limit=20.0,
    )
    options = {**CROSSING, "recording": "dropout"}
    forgetting = get_policy(
        "predictive-mpc", env_config=env.config, layout=env.layout, memory_steps=0
    )
    metrics, _, _ = run(env, forgetting, options)
    assert not metrics["collision"] and metrics["success"]


def test_track_memory_keeps_vanished_people_along_their_forecast() -> None:
    from agents.planners.mpc.memory import TrackMemory

    memory = TrackMemory(steps=2, gate=0.5)
    steps = np.arange(1, 13)
    a = 1.0 + 0.5j * steps  # walking +y at 1.25 m/s (0.5 m per step)
    b = np.full(12, 5.0 + 0.0j)  # standing
    ghost_now, ghost_future = memory.update(np.array([1.0, 5.0]), np.stack([a, b]))
    assert len(ghost_now) == 0  # nothing remembered yet
    # next decision: only b is present; a is a ghost where its forecast puts it now
    ghost_now, ghost_future = memory.update(np.array([5.1 + 0j]), np.stack([b]))
    np.testing.assert_array_equal(ghost_now, [a[0]])
    np.testing.assert_array_equal(ghost_future[0], np.concatenate([a[1:], a[-1:]]))
    # a present person within the gate of a ghost's position is that person: no ghost
    ghost_now, _ = memory.update(np.array([5.0 + 0j, 1.0 + 1.1j]), np.stack([b, a]))
    assert len(ghost_now) == 0
    # a ghost lives `steps` decisions, then it is forgotten
    for expected in ([a[0]], [a[1]], []):
        ghost_now, _ = memory.update(np.array([5.0 + 0j]), np.stack([b]))
        np.testing.assert_array_equal(ghost_now, expected)
    with pytest.raises(ValueError, match="memory_steps must be an integer >= 0"):
        get_policy("predictive-mpc", memory_steps=-1)
