"""Scripted policies on hand-made observations: exact expected commands."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agents.registry import (
    GoalSeeker,
    PredictiveSampler,
    ReactiveStop,
    RobotLimits,
    available_policies,
    flatten_observation,
    get_policy,
    holonomic_rollout,
    is_batched,
    obstacle_points,
    unicycle_rollout,
)
from envs.config import EnvConfig

K, R = 8, 16


def make_obs(goal=(5.0, 0.0), people=(), velocity=(0.0, 0.0), ranges=None):
    """One observation in the env's layout; ``people`` = [(x, y)] robot frame."""
    obs = {
        "robot": np.array([goal[0], goal[1], velocity[0], velocity[1], 0.0], np.float32),
        "people_position": np.zeros((K, 2), np.float32),
        "people_velocity": np.zeros((K, 2), np.float32),
        "people_class": np.zeros((K, 7), np.float32),
        "people_action": np.zeros((K, 14), np.float32),
        "people_mask": np.zeros(K, np.float32),
        "forecast": np.zeros((K, 12, 2), np.float32),
        "forecast_mask": np.zeros(K, np.float32),
        "forecast_action_probs": np.zeros((K, 12, 14), np.float32),
        "ranges": np.full(R, 5.0, np.float32) if ranges is None else np.asarray(ranges, np.float32),
    }
    for i, p in enumerate(people):
        obs["people_position"][i] = p
        obs["people_mask"][i] = 1.0
    return {k: v.ravel() for k, v in obs.items()}  # the env's flat entries


def set_forecast(obs, i, positions):
    obs["forecast"].reshape(K, 12, 2)[i] = positions
    obs["forecast_mask"][i] = 1.0


def test_structured_entries_give_the_same_commands():
    obs = make_obs(people=[(3.0, 3.0)])
    set_forecast(obs, 0, np.stack([np.full(12, 3.0), 3.0 - 0.6 * np.arange(1, 13)], axis=-1))
    shapes = {
        "people_position": (K, 2),
        "people_velocity": (K, 2),
        "people_class": (K, 7),
        "people_action": (K, 14),
        "forecast": (K, 12, 2),
        "forecast_action_probs": (K, 12, 14),
    }
    structured = {k: v.reshape(shapes.get(k, v.shape)) for k, v in obs.items()}
    sampler = get_policy("predictive-sampler")
    np.testing.assert_array_equal(sampler.predict(structured)[0], sampler.predict(obs)[0])


def test_wrong_people_shapes_are_an_error():
    obs = make_obs()
    obs["forecast"] = obs["forecast"][:-2]
    with pytest.raises(ValueError, match=r"observation\['forecast'\]"):
        get_policy("predictive-sampler").predict(obs)


def test_registry_names():
    assert available_policies() == [
        "goal-seeker",
        "reactive-stop",
        "predictive-sampler",
        "predictive-mpc",
        "ppo-cvm",
    ]
    assert isinstance(get_policy("goal-seeker"), GoalSeeker)
    assert isinstance(get_policy("reactive-stop"), ReactiveStop)
    assert isinstance(get_policy("predictive-sampler"), PredictiveSampler)


def test_get_policy_takes_limits_from_env_config():
    cfg = EnvConfig(max_speed=2.0, robot_radius=0.4, ray_range=4.0)
    p = get_policy("predictive-sampler", env_config=cfg, people_margin=0.8)
    assert p.limits.max_speed == 2.0 and p.limits.robot_radius == 0.4
    assert p.ray_range == 4.0 and p.people_margin == 0.8


@pytest.mark.parametrize(
    ("goal", "expected"),
    [
        ((5.0, 0.0), [1.0, 0.0]),
        ((0.4, 0.0), [0.5, 0.0]),  # inside the 0.8 m slow-down distance
        ((-5.0, 0.0), [0.0, 1.0]),  # behind: turn in place (bearing +π)
        ((3.0, 3.0), [math.cos(math.pi / 4), 1.0]),  # 2 · π/4 / 1.5 > 1 → saturated
        ((0.0, 0.0), [0.0, 0.0]),
    ],
)
def test_goal_seeker_commands(goal, expected):
    action, state = get_policy("goal-seeker").predict(make_obs(goal=goal))
    assert state is None
    assert action.dtype == np.float32 and action.shape == (2,)
    np.testing.assert_allclose(action, expected, atol=1e-6)


def test_goal_seeker_holonomic_drives_straight_at_goal():
    p = GoalSeeker(limits=RobotLimits(robot_model="holonomic"))
    np.testing.assert_allclose(p.predict(make_obs(goal=(0.0, -4.0)))[0], [0.0, -1.0], atol=1e-7)


@pytest.mark.parametrize(
    ("people", "expected_speed"),
    [
        ([(0.5, 0.0)], 0.0),  # 0.5 m ahead: stop
        ([(1.2, 0.0)], 0.0),  # exactly at stop_distance
        ([(1.85, 0.0)], 0.5),  # halfway between stop (1.2) and slow (2.5) distance
        ([(3.0, 0.0)], 1.0),  # beyond slow_distance
        ([(-0.5, 0.0)], 1.0),  # behind
        ([(0.5, 1.0)], 1.0),  # beside: lateral 1.0 > 0.3 + 0.27 + 0.3
        ([(3.0, 0.0), (1.85, 0.0)], 0.5),  # the nearest person ahead counts
    ],
)
def test_reactive_stop_speed(people, expected_speed):
    action, _ = get_policy("reactive-stop").predict(make_obs(people=people))
    np.testing.assert_allclose(action, [expected_speed, 0.0], atol=1e-6)


def test_reactive_stop_ignores_masked_people():
    obs = make_obs(people=[(0.5, 0.0)])
    obs["people_mask"][0] = 0.0
    np.testing.assert_allclose(get_policy("reactive-stop").predict(obs)[0], [1.0, 0.0])


def test_reactive_stop_keeps_turning_while_stopped():
    action, _ = get_policy("reactive-stop").predict(make_obs(goal=(3.0, 1.0), people=[(0.6, 0.1)]))
    assert action[0] == 0.0 and action[1] > 0


def test_reactive_stop_rejects_bad_distances():
    with pytest.raises(ValueError, match="slow_distance"):
        ReactiveStop(stop_distance=2.0, slow_distance=1.0)


def test_sampler_free_space_drives_at_goal():
    np.testing.assert_allclose(get_policy("predictive-sampler").predict(make_obs())[0], [1.0, 0.0])


def test_sampler_slows_for_person_forecast_to_cross_ahead():
    # A person 3 m ahead, 3 m to the left, forecast to walk right across the robot's path
    # at 1.5 m/s: full speed straight ahead would meet them; the sampler slows down.
    obs = make_obs(people=[(3.0, 3.0)])
    steps = np.arange(1, 13)
    set_forecast(obs, 0, np.stack([np.full(12, 3.0), 3.0 - 0.6 * steps], axis=-1))
    action, _ = get_policy("predictive-sampler").predict(obs)
    np.testing.assert_allclose(action, [0.75, 0.0])
    # The same person without a forecast is held at (3, 3): no conflict, full speed.
    obs["forecast_mask"][0] = 0.0
    np.testing.assert_allclose(get_policy("predictive-sampler").predict(obs)[0], [1.0, 0.0])


def test_sampler_holds_people_without_forecast_in_place():
    # A standing person 2 m straight ahead without a forecast blocks the straight line.
    obs = make_obs(people=[(2.0, 0.0)])
    action, _ = get_policy("predictive-sampler").predict(obs)
    assert not np.allclose(action, [1.0, 0.0]) and action[1] != 0.0
    # With a forecast that they walk away ahead of the robot at 2 m/s, straight is fine.
    steps = np.arange(1, 13)
    set_forecast(obs, 0, np.stack([2.0 + 0.8 * steps, np.zeros(12)], axis=-1))
    np.testing.assert_allclose(get_policy("predictive-sampler").predict(obs)[0], [1.0, 0.0])


def test_sampler_avoids_wall_from_ranges():
    ranges = np.full(R, 5.0)
    ranges[[0, 1, 15]] = [1.0, 1.0 / math.cos(2 * math.pi / 16), 1.0 / math.cos(2 * math.pi / 16)]
    obs = make_obs(goal=(5.0, 0.0), ranges=ranges)  # a wall 1 m ahead
    action, _ = get_policy("predictive-sampler").predict(obs)
    paths = get_policy("predictive-sampler").rollout(action[None].astype(np.float64), obs)
    points = obstacle_points(obs["ranges"].astype(np.float64), 5.0)
    d = np.hypot(*(paths[0][:, None, :] - points[None]).transpose(2, 0, 1))
    assert d.min() >= 0.3  # never closer than the robot radius


def test_sampler_random_candidates_are_seeded():
    a = PredictiveSampler(n_random=5, seed=3).candidates()
    b = PredictiveSampler(n_random=5, seed=3).candidates()
    c = PredictiveSampler(n_random=5, seed=4).candidates()
    assert a.shape == (54 + 5, 2)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a[54:], c[54:])
    np.testing.assert_array_equal(a[:54], PredictiveSampler().grid)


def test_sampler_rejects_bad_params():
    with pytest.raises(ValueError, match="speed_levels"):
        PredictiveSampler(speed_levels=(1.5,))
    with pytest.raises(ValueError, match="discount"):
        PredictiveSampler(discount=0.0)
    with pytest.raises(ValueError, match="n_random"):
        PredictiveSampler(n_random=-1)
    with pytest.raises(ValueError, match="people_margin"):
        PredictiveSampler(people_margin=0.0)


@pytest.mark.parametrize("name", ["goal-seeker", "reactive-stop", "predictive-sampler"])
def test_batched_predict_matches_single(name):
    obs_list = [
        make_obs(),
        make_obs(goal=(1.0, 2.0), people=[(1.0, 0.1)]),
        make_obs(goal=(-2.0, -1.0)),
    ]
    batch = {k: np.stack([o[k] for o in obs_list]) for k in obs_list[0]}
    policy = get_policy(name)
    actions, _ = policy.predict(
        batch, state="s", episode_start=np.ones(3, bool), deterministic=True
    )
    assert actions.shape == (3, 2)
    for i, obs in enumerate(obs_list):
        np.testing.assert_array_equal(actions[i], policy.predict(obs)[0])


def test_unicycle_rollout_exact():
    lim = RobotLimits()
    paths = unicycle_rollout(np.array([1.0, 0.0]), np.array([0.0, 0.0]), 1.0, 0.0, lim)
    np.testing.assert_allclose(paths[0, :, 0], 0.4 * np.arange(1, 13))
    np.testing.assert_allclose(paths[0, :, 1], 0.0)
    # From rest, speed ramps at 1.5 m/s² · 0.4 s = 0.6 m/s per step up to 1.0 m/s.
    ramp = unicycle_rollout(np.array([1.0]), np.array([0.0]), 0.0, 0.0, lim)
    np.testing.assert_allclose(ramp[0, :3, 0], [0.24, 0.24 + 0.4, 0.24 + 0.8])
    # Turning in place never moves.
    spin = unicycle_rollout(np.array([0.0]), np.array([1.5]), 0.0, 0.0, lim)
    np.testing.assert_allclose(spin, 0.0)


def test_holonomic_rollout_exact():
    lim = RobotLimits(robot_model="holonomic")
    paths = holonomic_rollout(np.array([[0.0, 0.6]]), np.array([0.0, 0.6]), lim)
    np.testing.assert_allclose(paths[0, :, 1], 0.24 * np.arange(1, 13))


def test_obstacle_points_interpolate_between_hits():
    ranges = np.array([1.0, 5.0, 5.0, 5.0])  # one hit straight ahead
    np.testing.assert_allclose(obstacle_points(ranges, 5.0), [[1.0, 0.0]])
    ranges = np.array([1.0, 1.0, 5.0, 5.0])  # ahead and left: join them
    pts = obstacle_points(ranges, 5.0, subdivisions=1)
    np.testing.assert_allclose(pts, [[1.0, 0.0], [0.0, 1.0], [0.5, 0.5]], atol=1e-12)
    assert obstacle_points(np.full(4, 5.0), 5.0).shape == (0, 2)


def test_flatten_observation_order_and_batch():
    obs = make_obs(goal=(1.0, 2.0))
    keys = tuple(sorted(obs))
    flat = flatten_observation(obs, keys)
    assert flat.shape == (sum(v.size for v in obs.values()),)
    assert flat.dtype == np.float32
    batch = {k: np.stack([v, v]) for k, v in obs.items()}
    np.testing.assert_array_equal(flatten_observation(batch, keys), np.stack([flat, flat]))
    with pytest.raises(ValueError, match="lacks key"):
        flatten_observation({"robot": obs["robot"]}, keys)


def test_is_batched_rejects_bad_robot_shape():
    with pytest.raises(ValueError, match="robot"):
        is_batched({"robot": np.zeros(4)})


def test_get_policy_errors(tmp_path):
    with pytest.raises(ValueError, match="unknown policy 'nope'"):
        get_policy("nope")
    with pytest.raises(ValueError, match="unknown parameter"):
        get_policy("goal-seeker", speed=1.0)
    with pytest.raises(FileNotFoundError, match="no trained policy"):
        get_policy(tmp_path)
    (tmp_path / "model.zip").write_bytes(b"")
    # without policy.json the zip is read as a plain stable-baselines3 zip
    with pytest.raises(ValueError, match="not a readable zip archive"):
        get_policy(tmp_path)
    (tmp_path / "policy.json").write_text('{"algo": "dqn", "observation_keys": []}')
    with pytest.raises(ValueError, match="unknown algo 'dqn'"):
        get_policy(tmp_path)
    (tmp_path / "policy.json").write_text("not json")
    with pytest.raises(ValueError, match="expected JSON"):
        get_policy(tmp_path)
    with pytest.raises(ValueError, match="takes no parameters"):
        get_policy(tmp_path, seed=1)


def test_trained_policy_names_are_re_exported():
    import agents.policy_files.trained as trained
    import agents.registry as policies

    for name in ("TrainedPolicy", "load_trained_policy", "PolicyFileError", "MODEL_FILE"):
        assert getattr(policies, name) is getattr(trained, name)
    with pytest.raises(AttributeError):
        policies.nothing_here  # noqa: B018


def test_robot_limits_validation():
    with pytest.raises(ValueError, match="robot_model"):
        RobotLimits(robot_model="tank")
    with pytest.raises(ValueError, match="max_speed"):
        RobotLimits(max_speed=float("nan"))
