"""predictive-mpc's compiled decision against its numpy formulation and the cost formula.

The kernel (agents/planners/mpc/kernels.py) sums in another order than the numpy reference
(agents/planners/mpc/numpy_reference.py: BLAS and pairwise sums), so they agree to rounding; the field
lookup is one kernel (thor_sim/world/fields.py, tests/test_field_kernel.py).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_mpc_cost import _policy, _reference_cost, _scene

from agents.episodes import make_env
from agents.planners.mpc import kernels
from agents.planners.mpc.numpy_reference import plan_numpy, relevant
from agents.planners.mpc.planner import PredictiveMPC
from agents.registry import get_policy
from thor_sim.world.fields import planning_fields

T = 12


def _kernel_cost(policy: PredictiveMPC, seq: np.ndarray, u0, pose, now, future, fields):
    """The kernel's J and robot-frame path (T,) complex of one sequence (T, 2)."""
    grid, cost = fields.field, policy._cost
    inv = 1.0 / grid.resolution
    steps = cost.steps.copy()
    steps["people_far"] = np.inf
    people, step = kernels._relevant_people(now, future, steps)
    path = np.empty(T, dtype=np.complex128)
    j = kernels._cost(
        np.ascontiguousarray(seq),
        u0,
        policy._config,
        cost.steps,
        grid.kernel,
        complex(math.cos(pose[2]), math.sin(pose[2])) * inv,
        complex(pose[0] - grid.origin[0], pose[1] - grid.origin[1]) * inv,
        people,
        step,
        path,
    )
    return j, path


@pytest.mark.parametrize("model", ["unicycle", "holonomic"])
def test_kernel_cost_equals_the_formula_term_by_term(model: str) -> None:
    """The scene of test_mpc_cost (a wall, points beyond the grid, two walkers and a person
    held in place; some sequences stand still beside that person)."""
    policy, fields, pose, u0, now, future, seqs = _scene(model)
    costs = []
    for i in range(seqs.shape[2]):
        ref, ref_path = _reference_cost(policy, seqs[:, :, i], u0, pose, now, future, fields)
        j, path = _kernel_cost(policy, seqs[:, :, i], u0, pose, now, future, fields)
        assert j == pytest.approx(ref, rel=1e-9, abs=1e-9), i
        np.testing.assert_allclose(path.real, ref_path[:, 0], atol=1e-12)
        np.testing.assert_allclose(path.imag, ref_path[:, 1], atol=1e-12)
        costs.append(j)
    assert np.ptp(costs) > policy.w_collision  # contacts somewhere: a real test


def test_kernel_keeps_the_people_the_numpy_filter_keeps() -> None:
    policy = _policy("unicycle")
    rng = np.random.default_rng(2)
    now = rng.uniform(-12, 12, 40) + 1j * rng.uniform(-12, 12, 40)
    future = now[:, None] + np.cumsum(rng.normal(0, 0.4, (40, T)) * (1 + 1j), axis=1)
    people, step = kernels._relevant_people(now, future, policy._cost.steps)
    want_now, want_future = relevant(policy, now, future)
    assert 0 < len(want_now) < 40  # some near, some far
    np.testing.assert_array_equal(people, want_future)
    previous = np.concatenate([want_now[:, None], want_future[:, :-1]], axis=1)
    np.testing.assert_array_equal(step, (want_future - previous) - 1e-12)


@pytest.mark.parametrize("model", ["unicycle", "holonomic"])
def test_compiled_decisions_match_the_numpy_formulation(model: str) -> None:
    """Three episodes of the built-in warehouse with cvm forecasts, every decision planned
    by both from the same inputs (the same noise); the kernel's plan is executed."""
    env = make_env({"predictor": "cvm", "robot_model": model})
    mpc = get_policy("predictive-mpc", env_config=env.config, seed=0)
    worst, decisions, with_people, warm = 0.0, 0, 0, 0
    for episode in range(3):
        obs, _ = env.reset(seed=episode)
        mpc.reset()
        for _ in range(40):
            inputs = mpc.decision_inputs(obs)
            noise = inputs.noises.copy()
            plan, path = mpc.plan(inputs)
            ref_plan, ref_path = plan_numpy(
                mpc,
                inputs.fields,
                inputs.pose,
                inputs.u0,
                inputs.guess,
                inputs.guide,
                noise,
                inputs.now,
                inputs.future,
            )
            worst = max(worst, float(np.abs(plan - ref_plan).max()))
            worst = max(worst, float(np.abs(path - ref_path).max()))
            decisions += 1
            with_people += len(relevant(mpc, inputs.now, inputs.future)[0]) > 0
            warm += inputs.guess is not None
            state = mpc._state
            state.plan, state.guess = plan, np.concatenate([plan[1:], plan[-1:]])
            obs, _, terminated, truncated, _ = env.step(mpc._normalised(plan[0]))
            if terminated or truncated:
                break
    assert worst < 1e-9
    assert decisions > 40 and with_people > decisions // 2 and warm == decisions - 3


def _guide_reference(field, x, y, c, s, limits, holonomic):
    """The descent command from GridField.channel_at (plain Python)."""
    h = 0.15
    gx = field.channel_at(x + h, y, 1) - field.channel_at(x - h, y, 1)
    gy = field.channel_at(x, y + h, 1) - field.channel_at(x, y - h, 1)
    dx, dy = -(gx * c + gy * s), -(gy * c - gx * s)
    norm = math.hypot(dx, dy)
    if norm < 1e-9:
        return 0.0, 0.0
    if holonomic:
        return dx * (limits.max_speed / norm), dy * (limits.max_speed / norm)
    bearing = math.atan2(dy, dx)
    turn = min(max(2.0 * bearing, -limits.max_turn_rate), limits.max_turn_rate)
    return limits.max_speed * max(0.0, math.cos(bearing)), turn


@pytest.mark.parametrize("holonomic", [False, True])
def test_guide_is_the_channel_at_descent(holonomic: bool) -> None:
    """Equal to rounding: CPython's math.hypot is not the C library's (numba's)."""
    policy = _policy("holonomic" if holonomic else "unicycle")
    field = planning_fields(policy.layout, np.array([8.0, 8.0])).field
    rng = np.random.default_rng(4)
    lim = policy.limits
    for x, y, heading in zip(*rng.uniform([-1, -1, -3], [11, 11, 3], (300, 3)).T, strict=True):
        c, s = math.cos(heading), math.sin(heading)
        got = kernels.guide(
            field.kernel,
            x,
            y,
            c,
            s,
            lim.max_speed,
            lim.max_turn_rate,
            holonomic,
        )
        assert got == pytest.approx(_guide_reference(field, x, y, c, s, lim, holonomic), rel=1e-14)
    # (5, 5) is 4.2 m from the goal: it moves
    assert (
        kernels.guide(
            field.kernel,
            5.0,
            5.0,
            1.0,
            0.0,
            lim.max_speed,
            lim.max_turn_rate,
            holonomic,
        )[0]
        > 0
    )


def test_observed_people_reads_present_slots_and_holds_the_unforecast() -> None:
    mask = np.array([1.0, 0.0, 1.0], dtype=np.float32)
    positions = np.array([1.0, 2.0, 9.0, 9.0, -3.0, 0.5], dtype=np.float32)
    horizon = 12
    forecast = np.zeros((3, horizon, 2), dtype=np.float32)
    forecast[0, :, 0] = np.arange(1, horizon + 1)  # person 0: x = 1, 2, ... 12
    forecast[2] = 7.0  # ignored: person 2 has no forecast
    fmask = np.array([1.0, 1.0, 0.0], dtype=np.float32)
    now, future = kernels.observed_people(mask, positions, forecast.ravel(), fmask, 12)
    np.testing.assert_array_equal(now, [1 + 2j, -3 + 0.5j])
    np.testing.assert_array_equal(future[0], np.arange(1, 13) + 0j)
    np.testing.assert_array_equal(future[1], np.full(12, -3 + 0.5j))
    empty = kernels.observed_people(np.zeros(3, np.float32), positions, forecast.ravel(), fmask, 12)
    assert empty[0].shape == (0,) and empty[1].shape == (0, 12)
