"""predictive-mpc's fast decision (agents/planners/mpc/kernels.py: the fields read without
the field kernel's calls, helpers inlined) against its plain form
(agents/planners/mpc/kernels_reference.py): bit for bit, sequence by sequence and decision
by decision. Whole episodes: tests/test_mpc_fast_path.py (PredictiveMPC.act_reference
decides through the plain form)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import build_box_room
from test_mpc_cost import _feasible, _scene

from agents.planners.mpc import kernels, kernels_reference
from agents.planners.mpc.planner import PredictiveMPC
from agents.protocol import RobotLimits
from thor_sim.world.fields import cell_value, locate, planning_fields

T = 12


def _wide(model: str) -> PredictiveMPC:
    """The planner of test_mpc_cost's box room with margins wide enough that the walls and
    the people add to the cost at almost every step (a changed rounding shows)."""
    return PredictiveMPC(
        limits=RobotLimits(robot_model=model),
        layout=build_box_room(),
        static_margin=4.0,
        people_margin=3.0,
    )


def _frame(grid, pose) -> tuple[complex, complex]:
    inv = 1.0 / grid.resolution
    rot = complex(math.cos(pose[2]), math.sin(pose[2])) * inv
    return rot, complex(pose[0] - grid.origin[0], pose[1] - grid.origin[1]) * inv


def test_fields_at_is_the_field_kernel_bit_for_bit() -> None:
    """The cost's written-out lookup against locate / cell_value (thor_sim/world/fields.py)
    at points inside the box room's grid, on its cell lines and beyond it."""
    field = planning_fields(build_box_room(), np.array([8.0, 8.0])).field.kernel
    rng = np.random.default_rng(5)
    cx, cy = field.cells_x, field.cells_y
    points = [(x, y) for x, y in rng.uniform([-20, -20], [cx + 20, cy + 20], (4000, 2))]
    points += [(float(i), float(j)) for i in range(-1, cx + 2) for j in (0, 3, cy)]
    beyond = 0
    for gx, gy in points:
        k, fx, fy, out = locate(field, gx, gy)
        want = (cell_value(field, k, fx, fy, out, 0), cell_value(field, k, fx, fy, out, 1))
        got = kernels._fields_at(field.coefficients, cx, cy, field.outside, gx, gy)
        assert np.array(got).tobytes() == np.array(want).tobytes(), (gx, gy)
        beyond += out > 0
    assert 1000 < beyond < 3500


@pytest.mark.parametrize("model", ["unicycle", "holonomic"])
def test_fast_cost_equals_the_plain_cost_bit_for_bit(model: str) -> None:
    """The scene of test_mpc_cost (a wall, points beyond the grid, two walkers, a person held
    in place), every person kept at every step."""
    _, fields, pose, u0, now, future, seqs = _scene(model)
    policy = _wide(model)
    grid = fields.field
    rot, origin = _frame(grid, pose)
    steps = policy._cost.steps.copy()
    steps["people_far"] = np.inf
    people, step = kernels._relevant_people(now, future, steps)
    assert len(people) == 3
    costs, beyond = [], 0
    for i in range(seqs.shape[2]):
        seq = np.ascontiguousarray(seqs[:, :, i])
        path, want_path = np.empty(T, np.complex128), np.empty(T, np.complex128)
        args = (u0, policy._config, steps, grid.kernel, rot, origin, people, step)
        got = kernels._cost(seq, *args, path)
        want = kernels_reference._cost_reference(seq, *args, want_path)
        assert got == want, i
        assert path.tobytes() == want_path.tobytes(), i
        cells = path * rot + origin
        beyond += bool(
            (cells.real < 0).any()
            or (cells.imag < 0).any()
            or (cells.real > grid.kernel.cells_x).any()
            or (cells.imag > grid.kernel.cells_y).any()
        )
        costs.append(got)
    assert beyond > 0  # the lookups beyond the grid were exercised
    assert np.ptp(costs) > policy.w_collision  # contacts somewhere: a real test


@pytest.mark.parametrize("model", ["unicycle", "holonomic"])
def test_fast_decision_equals_the_plain_decision_bit_for_bit(model: str) -> None:
    """Random decisions near the wall and the box of test_mpc_cost's layout: cold and warm
    starts, none to eight people around the robot."""
    policy = _wide(model)
    fields = planning_fields(policy.layout, np.array([8.0, 8.0]))
    grid = fields.field
    rng = np.random.default_rng(11)
    n, iterations = policy.n_samples, policy.iterations
    with_people = 0
    for k in range(40):
        pose = rng.uniform([-0.5, -0.5, -3.0], [10.5, 10.5, 3.0])  # some beyond the grid
        u0 = _feasible(policy, np.zeros(2), 1, seed=k)[0, :, 0].copy()
        guess = np.ascontiguousarray(_feasible(policy, u0, 1, seed=100 + k)[:, :, 0])
        noises = rng.normal(0.0, 0.3, (T, 2, iterations * n))
        m = int(rng.integers(0, 9))
        now = rng.uniform(-3, 3, m) + 1j * rng.uniform(-3, 3, m)
        moves = rng.normal(0.0, 0.25, (m, T)) + 1j * rng.normal(0.0, 0.25, (m, T))
        future = now[:, None] + np.cumsum(moves, axis=1)
        with_people += len(kernels._relevant_people(now, future, policy._cost.steps)[0]) > 0
        rot, origin = _frame(grid, pose)
        args = (
            u0,
            guess,
            k % 2 == 1,
            0.4,
            -0.2,
            noises,
            n,
            iterations,
            policy._config,
            policy._cost.steps,
            grid.kernel,
            rot,
            origin,
            now,
            future,
        )
        plan, path = kernels.decide_flat(*args)
        want_plan, want_path = kernels_reference.decide_reference(*args)
        assert plan.tobytes() == want_plan.tobytes(), k
        assert path.tobytes() == want_path.tobytes(), k
    assert with_people > 20
