"""The robot's step (envs/dynamics.py) on hand-computed steps, and every rollout that
repeats it: the env's model, the free-space rollouts, the MPC's cost and the sampler."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agents.planners.mpc import kernels as mpc_kernels
from agents.planners.mpc.records import config_record, step_record
from envs.config import EnvConfig
from envs.dynamics import (
    approach,
    cap_norm,
    holonomic_command,
    unicycle_command,
    unicycle_displacement,
)
from envs.robot import (
    RobotState,
    UnicycleModel,
    holonomic_rollout,
    holonomic_sequence_rollout,
    unicycle_rollout,
    unicycle_sequence_rollout,
)
from thor_sim.world.fields import GridField

# max_speed 1, reverse 0.5, turn 1 rad/s, Δv ≤ 0.2 m/s and Δω ≤ 0.3 rad/s per 0.1 s step
LIMITS = (1.0, 0.5, 1.0, 0.2, 0.3, 0.1)


def test_approach_moves_at_most_max_change() -> None:
    assert approach(0.0, 1.0, 0.2) == 0.2
    assert approach(0.0, -1.0, 0.2) == -0.2
    assert approach(0.5, 0.6, 0.2) == 0.6


def test_unicycle_step_acceleration_clip() -> None:
    vx, vy, turn, speed = unicycle_command(1.0, 0.0, 0.0, 0.0, 0.0, *LIMITS)
    assert (vx, vy, turn, speed) == (0.2, 0.0, 0.0, 0.2)


def test_unicycle_step_reverse_speed_limit() -> None:
    """Full reverse scales max_reverse_speed (0.5), reached from -0.4 within one step."""
    vx, vy, turn, speed = unicycle_command(-1.0, 0.0, -0.4, 0.0, 0.0, *LIMITS)
    assert speed == -0.5 and vx == -0.5 and vy == 0.0 and turn == 0.0


def test_unicycle_step_turn_rate_limit_and_mid_step_heading() -> None:
    # from 0.9 rad/s the full left turn reaches max_turn_rate 1.0
    _, _, turn, _ = unicycle_command(0.0, 1.0, 0.0, 0.9, 0.0, *LIMITS)
    assert turn == 1.0
    # from 0 it is limited to 0.3 rad/s; the velocity is at heading 0.5 · 0.3 · 0.1
    vx, vy, turn, speed = unicycle_command(1.0, 1.0, 0.0, 0.0, 0.0, *LIMITS)
    assert turn == pytest.approx(0.3) and speed == pytest.approx(0.2)
    assert (vx, vy) == pytest.approx((0.2 * math.cos(0.015), 0.2 * math.sin(0.015)), abs=1e-15)


def test_unicycle_displacement_by_hand() -> None:
    dx, dy, heading = unicycle_displacement(math.pi / 2, 1.0, 0.0, 0.5)
    assert dx == pytest.approx(0.0, abs=1e-15) and dy == 0.5 and heading == math.pi / 2
    # a quarter turn in one step: along the mid-step heading pi/4
    dx, dy, heading = unicycle_displacement(0.0, 2.0, math.pi, 0.5)
    assert (dx, dy) == pytest.approx((math.sqrt(0.5), math.sqrt(0.5)), abs=1e-15)
    assert heading == pytest.approx(math.pi / 2)


def test_holonomic_step_speed_cap_and_acceleration_clip() -> None:
    s = math.sqrt(0.5)
    assert cap_norm(3.0, 4.0, 1.0) == pytest.approx((0.6, 0.8))
    assert cap_norm(0.3, 0.4, 1.0) == (0.3, 0.4)
    # (1, 1) is capped to speed 1 along 45°, approached by 0.2 m/s from rest
    vx, vy, speed = holonomic_command(1.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.2)
    assert (vx, vy) == pytest.approx((0.2 * s, 0.2 * s)) and speed == pytest.approx(0.2)
    # heading +90°: forward is +y; reached when within the limit
    vx, vy, speed = holonomic_command(1.0, 0.0, math.pi / 2, 0.0, 0.9, 1.0, 0.2)
    assert (vx, vy) == pytest.approx((0.0, 1.0), abs=1e-15) and speed == pytest.approx(1.0)


def _env_steps(speed_cmd: np.ndarray, turn_cmd: np.ndarray, config: EnvConfig) -> np.ndarray:
    """Positions (T, 2) of the env's step repeated in free space, in plain Python."""
    c = config
    v = w = x = y = h = 0.0
    out = []
    for target_v, target_w in zip(speed_cmd, turn_cmd, strict=True):
        v = v + min(max(target_v - v, -c.max_acceleration * c.dt), c.max_acceleration * c.dt)
        dw = c.max_angular_acceleration * c.dt
        w = w + min(max(target_w - w, -dw), dw)
        mid = h + 0.5 * w * c.dt
        x += v * c.dt * math.cos(mid)
        y += v * c.dt * math.sin(mid)
        h = h + w * c.dt
        out.append((x, y))
    return np.array(out)


def test_rollouts_are_the_env_step_repeated_bit_for_bit() -> None:
    """Constant and sequence rollouts from rest equal the step repeated (before, the
    constant rollout clipped in closed form and summed headings another way)."""
    config = EnvConfig()
    rng = np.random.default_rng(3)
    speed = rng.uniform(-0.3, 1.2, 8)
    turn = rng.uniform(-1.5, 1.5, 8)
    constant = unicycle_rollout(speed, turn, 0.0, 0.0, config)
    seq_v = rng.uniform(-0.3, 1.2, (8, 12))
    seq_w = rng.uniform(-1.5, 1.5, (8, 12))
    sequence, _ = unicycle_sequence_rollout(seq_v, seq_w, 0.0, 0.0, config)
    for i in range(8):
        np.testing.assert_array_equal(
            constant[i], _env_steps(np.full(12, speed[i]), np.full(12, turn[i]), config)
        )
        np.testing.assert_array_equal(sequence[i], _env_steps(seq_v[i], seq_w[i], config))
    np.testing.assert_array_equal(
        holonomic_rollout(np.array([[1.0, 0.5]]), np.zeros(2), config),
        holonomic_sequence_rollout(np.tile([1.0, 0.5], (1, 12, 1)), np.zeros(2), config),
    )


def test_env_model_command_is_the_primitive() -> None:
    config = EnvConfig()
    state = RobotState(np.zeros(2), 0.3, np.zeros(2), speed=0.4, turn_rate=-0.2)
    velocity, turn, speed = UnicycleModel(config).command(np.array([0.7, -0.9]), state)
    c = config
    want = unicycle_command(
        0.7,
        -0.9,
        0.4,
        -0.2,
        0.3,
        c.max_speed,
        c.max_reverse_speed,
        c.max_turn_rate,
        c.max_acceleration * c.dt,
        c.max_angular_acceleration * c.dt,
        c.dt,
    )
    assert (velocity[0], velocity[1], turn, speed) == want


def test_mpc_cost_path_is_the_sequence_rollout_bit_for_bit() -> None:
    """The compiled MPC cost rolls out with the env's step: its path equals
    unicycle_sequence_rollout(reachable=True) exactly (before: another heading sum)."""
    config = EnvConfig()
    rng = np.random.default_rng(5)
    cmd = np.stack([rng.uniform(0.0, 1.0, 12), rng.uniform(-1.0, 1.0, 12)], axis=1)
    field = GridField(np.zeros(2), 1.0, np.zeros((3, 3, 2)), np.zeros(2))
    cfg = config_record(
        dt=config.dt,
        goal_radius=0.0,
        inv_temperature=1.0,
        static_short=0.0,
        static_contact=-1.0,
        lo_0=-1.0,
        lo_1=-1.0,
        hi_0=1.0,
        hi_1=1.0,
        du_0=1.0,
        du_1=1.0,
        holonomic=False,
    )
    names = ("goal", "static_short", "static_contact", "smooth_0", "smooth_1", "turn")
    steps = step_record(
        12,
        **dict.fromkeys(names, 0.0),
        reverse=0.0,
        people_near=0.0,
        people_contact=0.0,
        radius=0.0,
        people_reach=0.0,
        people_far=0.0,
    )
    path = np.empty(12, dtype=np.complex128)
    none = np.empty((0, 12), dtype=np.complex128)
    mpc_kernels._cost(cmd, np.zeros(2), cfg, steps, field.kernel, 1 + 0j, 0j, none, none, path)
    want, _ = unicycle_sequence_rollout(cmd[None, :, 0], cmd[None, :, 1], 0.0, 0.0, config, True)
    np.testing.assert_array_equal(path.real, want[0, :, 0])
    np.testing.assert_array_equal(path.imag, want[0, :, 1])


@pytest.mark.parametrize("holonomic", [False, True])
def test_mpc_braking_and_guide_sequences_are_the_env_approach(holonomic: bool) -> None:
    """The MPC's deterministic sequences approach their target by the env's step
    (before: a closed form equal only to rounding)."""
    du = (0.2, 0.3)
    cfg = config_record(
        dt=0.1,
        goal_radius=0.0,
        inv_temperature=1.0,
        static_short=0.0,
        static_contact=0.0,
        lo_0=-1.0,
        lo_1=-1.0,
        hi_0=1.0,
        hi_1=1.0,
        du_0=du[0],
        du_1=du[1],
        holonomic=holonomic,
    )
    rng = np.random.default_rng(7)
    for _ in range(50):
        u0 = rng.uniform(-1.0, 1.0, 2)
        target = rng.uniform(-1.0, 1.0, 2)
        out = np.empty((12, 2))
        mpc_kernels._approach(u0, target[0], target[1], cfg, out)
        c0, c1 = u0
        for t in range(12):
            if holonomic:
                d0, d1 = cap_norm(target[0] - c0, target[1] - c1, du[0])
                c0, c1 = c0 + d0, c1 + d1
            else:
                c0, c1 = approach(c0, target[0], du[0]), approach(c1, target[1], du[1])
            assert (out[t, 0], out[t, 1]) == (c0, c1)
