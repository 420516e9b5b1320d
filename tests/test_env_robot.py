"""The env's robot dynamics and the vectorised rollouts planners use agree (free space)."""

from __future__ import annotations

import numpy as np
import pytest

from agents.registry import RobotLimits
from agents.registry import holonomic_rollout as agents_holonomic_rollout
from agents.registry import unicycle_rollout as agents_unicycle_rollout
from envs.robot import holonomic_rollout, unicycle_rollout
from envs.warehouse_nav import WarehouseNavEnv
from thor_sim.data.model import Recording
from thor_sim.world.layout import Layout

# Free space: an empty 10 m x 10 m room, one person standing in a corner; the robot
# starts in the middle and moves at most 1.5 m/s * 2.4 s = 3.6 m.
EMPTY = Layout(name="empty", bounds=(-5.0, -5.0, 5.0, 5.0), obstacles=(), stations=())
OPTIONS = {"recording": "corner", "start_time": 4.0, "robot_start": (0.0, 0.0, 0.3)}


ACTIONS = [
    np.array([1.0, 0.0]),
    np.array([0.7, 0.5]),
    np.array([0.4, -1.0]),
    np.array([-0.5, 0.2]),
    np.array([1.0, 1.0]),
]


def env_positions(rec: Recording, model: str, first: np.ndarray, action: np.ndarray, n: int):
    """The robot state after one step of ``first``, the env's robot model and the world
    positions (n, 2) of the ``n`` steps of ``action`` that follow."""
    env = WarehouseNavEnv(
        scene_layout=EMPTY,
        scene_recordings=[rec],
        predictor="none",
        robot_model=model,
        time_limit=20.0,
    )
    env.reset(seed=0, options={**OPTIONS, "goal": (-4.0, 4.0)})
    env.step(first)  # a moving, turning start state
    start = env.robot
    out = []
    for _ in range(n):
        env.step(action)
        out.append(env.robot.position.copy())
    assert env.n_contacts == 0
    return start, env.robot_model, np.array(out)


@pytest.mark.parametrize("model", ["unicycle", "holonomic"])
@pytest.mark.parametrize("k", range(len(ACTIONS)))
def test_env_steps_match_the_model_rollout(model: str, k: int, standing_person) -> None:
    n = 5
    corner = standing_person((4.5, 4.5), n=60, name="corner")
    start, robot_model, positions = env_positions(
        corner, model, np.array([0.5, 0.6]), ACTIONS[k], n
    )
    predicted = robot_model.rollout(ACTIONS[k][None], start, n)[0]
    np.testing.assert_allclose(positions, predicted, atol=1e-9)


def test_agents_rollouts_are_the_env_rollouts() -> None:
    rng = np.random.default_rng(3)
    limits = RobotLimits()
    speed, turn = rng.uniform(-1, 1.5, 20), rng.uniform(-1, 1, 20)
    np.testing.assert_array_equal(
        agents_unicycle_rollout(speed, turn, 0.4, -0.2, limits),
        unicycle_rollout(speed, turn, 0.4, -0.2, limits),
    )
    velocity = rng.uniform(-1.5, 1.5, (20, 2))
    np.testing.assert_array_equal(
        agents_holonomic_rollout(velocity, np.array([0.3, -0.1]), limits),
        holonomic_rollout(velocity, np.array([0.3, -0.1]), limits),
    )


@pytest.mark.parametrize("model", ["unicycle", "holonomic"])
def test_env_steps_match_the_sequence_rollout(model: str, standing_person) -> None:
    from envs.robot import _to_world, holonomic_sequence_rollout, unicycle_sequence_rollout

    corner = standing_person((4.5, 4.5), n=60, name="corner")
    env = WarehouseNavEnv(
        scene_layout=EMPTY, scene_recordings=[corner], predictor="none", robot_model=model
    )
    env.reset(seed=0, options={**OPTIONS, "goal": (-4.0, 4.0)})
    env.step(np.array([0.5, 0.6]))
    start = env.robot
    start = type(start)(
        start.position.copy(), start.heading, start.velocity.copy(), start.speed, start.turn_rate
    )
    seq = np.array(ACTIONS)  # (5, 2): a different action every step
    out = []
    for a in seq:
        env.step(a)
        out.append(env.robot.position.copy())
    c = env.config
    if model == "unicycle":
        speed = np.where(seq[:, 0] >= 0, seq[:, 0] * c.max_speed, seq[:, 0] * c.max_reverse_speed)
        local, _ = unicycle_sequence_rollout(
            speed[None], seq[None, :, 1] * c.max_turn_rate, start.speed, start.turn_rate, c
        )
    else:
        cmd = seq * c.max_speed
        norm = np.hypot(cmd[:, 0], cmd[:, 1])[:, None]
        cmd = np.where(norm > c.max_speed, cmd * c.max_speed / norm, cmd)
        ch, sh = np.cos(start.heading), np.sin(start.heading)
        v0 = start.velocity @ np.array([[ch, -sh], [sh, ch]])
        local = holonomic_sequence_rollout(cmd[None], v0, c)
    np.testing.assert_allclose(np.array(out), _to_world(local[0], start), atol=1e-9)
    # constant rows are the constant-command rollout
    if model == "unicycle":
        s, w = np.array([0.8, -0.2]), np.array([0.5, -1.0])
        const, _ = unicycle_sequence_rollout(
            np.repeat(s[:, None], 12, 1), np.repeat(w[:, None], 12, 1), 0.3, 0.1, c
        )
        np.testing.assert_allclose(const, unicycle_rollout(s, w, 0.3, 0.1, c), atol=1e-12)


def test_reachable_sequences_skip_the_approach_exactly() -> None:
    from envs.robot import holonomic_sequence_rollout, unicycle_sequence_rollout

    limits = RobotLimits()
    rng = np.random.default_rng(5)
    dv, dw = limits.max_acceleration * limits.dt, limits.max_angular_acceleration * limits.dt
    speed = 0.4 + np.cumsum(rng.uniform(-dv, dv, (6, 12)), axis=1)  # changes within limits
    turn = -0.2 + np.cumsum(rng.uniform(-dw, dw, (6, 12)), axis=1)
    a = unicycle_sequence_rollout(speed, turn, 0.4, -0.2, limits)
    b = unicycle_sequence_rollout(speed, turn, 0.4, -0.2, limits, reachable=True)
    np.testing.assert_allclose(a[0], b[0], atol=1e-12)
    np.testing.assert_allclose(a[1], b[1], atol=1e-12)
    step = rng.normal(size=(6, 12, 2))
    step *= 0.9 * dv / np.linalg.norm(step, axis=-1, keepdims=True)
    v = np.array([0.3, -0.1]) + np.cumsum(step, axis=1)
    np.testing.assert_allclose(
        holonomic_sequence_rollout(v, np.array([0.3, -0.1]), limits),
        holonomic_sequence_rollout(v, np.array([0.3, -0.1]), limits, reachable=True),
        atol=1e-12,
    )
    # unreachable commands are approached, not jumped to
    jump = unicycle_sequence_rollout(np.full((1, 12), 1.2), np.zeros((1, 12)), 0.0, 0.0, limits)
    assert jump[0][0, 0, 0] == pytest.approx(dv * limits.dt)
