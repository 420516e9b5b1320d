"""WarehouseNav-v1 on a tiny hand-built scene: kinematics, observation, reward, episode end."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest

import envs
from envs.observation import structured_observation
from envs.warehouse_nav import WarehouseNavEnv

OPTIONS = {
    "recording": "room_run",
    "start_time": 4.0,
    "robot_start": (-3.0, 0.0, 0.0),
    "goal": (1.0, 0.0),
}


def test_registered_and_idempotent() -> None:
    envs.register_envs()
    envs.register_envs()
    assert envs.ENV_ID in gym.registry


def test_unicycle_kinematics_and_acceleration_limit(make_env) -> None:
    env = make_env()
    env.reset(seed=0, options=OPTIONS)
    env.step(np.array([1.0, 0.0]))
    # speed ramps by max_acceleration * dt = 0.6 m/s per step: 0.6 m/s * 0.4 s = 0.24 m.
    assert env.robot.position == pytest.approx([-2.76, 0.0], abs=1e-9)
    env.step(np.array([1.0, 0.0]))
    assert env.robot.position == pytest.approx([-2.28, 0.0], abs=1e-9)  # + 1.2 * 0.4
    env.step(np.array([5.0, 0.0]))  # clipped to 1
    assert env.robot.position == pytest.approx([-1.80, 0.0], abs=1e-9)


def test_observation_in_robot_frame(make_env) -> None:
    env = make_env()
    flat, _ = env.reset(seed=0, options=OPTIONS)
    assert env.observation_space.contains(flat)
    obs = structured_observation(flat, 8, 16)
    # Goal 4 m ahead; person 0 at (0, 3) → (3, 3) in the robot frame; person 1 at t = 4 s is at
    # (-2, -3) → (1, -3); nearest first (|(1,-3)| < |(3,3)|).
    assert obs["robot"][:2] == pytest.approx([4.0, 0.0])
    assert obs["people_mask"][:3].tolist() == [1.0, 1.0, 0.0]
    assert obs["people_position"][0] == pytest.approx([1.0, -3.0])
    assert obs["people_position"][1] == pytest.approx([3.0, 3.0])
    assert obs["people_velocity"][0] == pytest.approx([0.5, 0.0])
    # cvm forecast of the walker: last displacement 0.2 m per step along +x.
    assert obs["forecast_mask"][:2].tolist() == [1.0, 1.0]
    forecast = obs["forecast"]
    assert forecast[0, 0] == pytest.approx([1.2, -3.0])
    assert forecast[0, 11] == pytest.approx([1.0 + 0.2 * 12, -3.0])
    assert forecast[1, 11] == pytest.approx([3.0, 3.0])
    # One-hot class and action.
    assert obs["people_class"][0].argmax() == 0  # Carrier-Box
    assert obs["people_action"][1].argmax() == 8  # DrawCard
    # Rays: heading 0 → 5 m to the box face at x = 2 (range max 5), wall behind at 2 m.
    assert obs["ranges"][0] == pytest.approx(5.0)
    assert obs["ranges"][8] == pytest.approx(2.0, abs=1e-6)


def test_reward_terms_named_and_weighted(make_env) -> None:
    env = make_env(reward={"progress": 2.0})
    env.reset(seed=0, options=OPTIONS)
    _, reward, _, _, info = env.step(np.array([1.0, 0.0]))
    terms, weighted = info["rewards"]["terms"], info["rewards"]["weighted"]
    assert set(terms) == {"progress", "goal", "collision", "discomfort", "predicted_collision"}
    assert terms["progress"] == pytest.approx(0.24)
    assert weighted["progress"] == pytest.approx(0.48)
    assert reward == pytest.approx(sum(weighted.values()))


def test_goal_reached_terminates_with_metrics(make_env) -> None:
    env = make_env()
    env.reset(seed=0, options=OPTIONS)
    for _ in range(30):
        _, _, terminated, truncated, info = env.step(np.array([1.0, 0.0]))
        if terminated or truncated:
            break
    assert terminated and not truncated
    m = info["episode_metrics"]
    assert m["success"] is True and m["collision"] is False
    assert m["time_to_goal"] == pytest.approx(env.steps * 0.4)


def test_collision_with_standing_person_terminates(make_env) -> None:
    env = make_env()
    env.reset(
        seed=0, options={**OPTIONS, "robot_start": (0.0, 0.5, np.pi / 2), "goal": (-4.0, 4.0)}
    )
    for _ in range(20):
        _, _, terminated, truncated, info = env.step(np.array([1.0, 0.0]))
        if terminated or truncated:
            break
    assert terminated
    m = info["episode_metrics"]
    assert m["collision"] is True and m["n_collisions_human"] >= 1
    assert m["success"] is False


def test_same_seed_same_rollout(make_env) -> None:
    def rollout() -> list[np.ndarray]:
        env = make_env(predictor="cvm")
        obs, _ = env.reset(seed=123)
        out = [np.concatenate([v.ravel() for v in obs.values()])]
        rng = np.random.default_rng(0)
        for _ in range(25):
            obs, r, term, trunc, _ = env.step(rng.uniform(-1, 1, 2))
            out.append(np.concatenate([v.ravel() for v in obs.values()] + [np.array([r])]))
            if term or trunc:
                obs, _ = env.reset()
        return out

    a, b = rollout(), rollout()
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))


def test_sampled_episode_is_on_free_space(make_env) -> None:
    env = make_env(min_route_length=3.0)
    env.reset(seed=5)
    assert env._world.static_distance(env.robot.position) > env.config.robot_radius
    assert np.hypot(*(env.goal - env.robot.position)) >= 3.0


def test_bad_actions_and_options(make_env) -> None:
    env = make_env()
    env.reset(seed=0, options=OPTIONS)
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([np.nan, 0.0]))
    with pytest.raises(ValueError, match="shape"):
        env.step(np.array([1.0, 0.0, 0.0]))
    with pytest.raises(ValueError, match="in collision"):
        env.reset(options={**OPTIONS, "robot_start": (2.5, 0.0, 0.0)})
    with pytest.raises(ValueError, match="inside an obstacle"):
        env.reset(options={**OPTIONS, "goal": (2.5, 0.5)})
    with pytest.raises(ValueError, match="outside recording"):
        env.reset(options={**OPTIONS, "start_time": 1000.0})
    with pytest.raises(ValueError, match="unknown env config"):
        make_env(speed=3)


def test_gymnasium_and_sb3_env_checkers(make_env) -> None:
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(make_env(), skip_render_check=True)
        sb3_check_env(make_env(), warn=True)


def test_flatten_wrapper_for_mlp_policies(make_env) -> None:
    from gymnasium.wrappers import FlattenObservation

    env = FlattenObservation(make_env())
    obs, _ = env.reset(seed=0, options=OPTIONS)
    k, r = 8, 16
    # + pose; the last 1 per person: people_interpolated
    assert obs.shape == (5 + k * (2 + 2 + 7 + 14 + 1 + 24 + 1 + 12 * 14 + 1) + r + 3,)


def test_short_history_is_padded_and_forecast(make_env) -> None:
    # At t = 1.2 s person 1 (tracked from t = 0.8 s) has 2 tracked steps: it is forecast
    # from a history padded with its first position. With min_history=8 nobody is: only 4
    # steps have been logged since the recording began.
    options = {**OPTIONS, "start_time": 1.2}
    env = make_env()
    env.reset(seed=0, options=options)
    batch, rows = env.forecast_inputs()
    assert rows.tolist() == [0, 1]
    walker = batch.positions[1]
    assert walker[:7, 0] == pytest.approx([-3.6] * 7)  # padded with x at t = 0.8 s
    assert walker[7] == pytest.approx([-3.4, -3.0])
    assert batch.velocities[1, :7] == pytest.approx(np.zeros((7, 2)))
    assert batch.velocities[1, 7] == pytest.approx([0.5, 0.0])
    env = make_env(min_history=8)
    env.reset(seed=0, options=options)
    assert env.forecast_inputs()[1].tolist() == []


def test_oracle_future_holds_last_tracked_position(make_env) -> None:
    env = make_env(predictor="oracle")
    obs, _ = env.reset(seed=0, options=OPTIONS)
    forecast = structured_observation(obs, 8, 16)["forecast"]
    # Person 1 (nearest) walks +x at 0.2 m per step: the oracle returns the logged future.
    assert forecast[0, :, 0] == pytest.approx(1.0 + 0.2 * np.arange(1, 13))


def test_holonomic_model_moves_sideways_with_acceleration_limit(make_env) -> None:
    env = make_env(robot_model="holonomic")
    env.reset(seed=0, options=OPTIONS)
    env.step(np.array([0.0, 1.0]))  # pure "left" in the robot frame (heading 0 → +y)
    # Velocity change capped at max_acceleration * dt = 0.6 m/s → 0.24 m in 0.4 s.
    assert env.robot.position == pytest.approx([-3.0, 0.24], abs=1e-9)
    assert env.robot.heading == pytest.approx(0.0)
    env.step(np.array([1.0, 1.0]))  # |command| capped at max_speed 1.2 m/s
    v = env.robot.velocity
    assert np.hypot(*v) <= 1.2 + 1e-9


def test_unicycle_turn_rate_limit(make_env) -> None:
    env = make_env()
    env.reset(seed=0, options=OPTIONS)
    env.step(np.array([0.0, 1.0]))  # turn left at max_turn_rate 1.5 rad/s (reached in one step)
    assert env.robot.heading == pytest.approx(0.6, abs=1e-9)
    assert env.robot.position == pytest.approx([-3.0, 0.0], abs=1e-9)


def test_oracle_holds_last_position_when_person_leaves_tracking(
    room_layout, two_people_recording
) -> None:
    import dataclasses

    rec = two_people_recording()
    valid = rec.valid.copy()
    positions = rec.positions.copy()
    valid[1, 14:] = False  # the walker is lost 4 steps after t = 4.0 s (grid step 10)
    positions[1, 14:] = np.nan
    rec = dataclasses.replace(rec, valid=valid, positions=positions)
    env = WarehouseNavEnv(scene_layout=room_layout(), scene_recordings=[rec], predictor="oracle")
    env.reset(seed=0, options=OPTIONS)
    batch, rows = env.forecast_inputs()
    walker = batch.future_positions[list(rows).index(1)]
    x_last = -4.0 + 0.5 * 13 * 0.4  # logged x at grid step 13
    assert walker[:3, 0] == pytest.approx(-4.0 + 0.5 * np.array([11, 12, 13]) * 0.4)
    assert walker[3:, 0] == pytest.approx([x_last] * 9)
