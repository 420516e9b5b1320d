"""predictive-mpc's fused cost and rollout against a plain, term-by-term implementation of
the formula in agents/planners/mpc/planner.py's docstring, and the fields' fast lookups against __call__."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import build_box_room

from agents.planners.mpc.numpy_reference import project
from agents.planners.mpc.planner import PredictiveMPC
from agents.protocol import RobotLimits
from envs.robot import holonomic_sequence_rollout, unicycle_sequence_rollout
from thor_sim.world.fields import planning_fields

T = 12


def _policy(model: str) -> PredictiveMPC:
    return PredictiveMPC(limits=RobotLimits(robot_model=model), layout=build_box_room())


def _feasible(policy: PredictiveMPC, u0: np.ndarray, n: int, seed: int) -> np.ndarray:
    """(T, 2, n) command sequences within the policy's box and acceleration limits."""
    raw = np.random.default_rng(seed).normal(0.0, 0.3, (T, 2, n))
    return project(policy, raw, u0, out=np.empty((T, 2, n)))


def _reference_cost(policy: PredictiveMPC, seq: np.ndarray, u0, pose, now, future, fields):
    """J of one sequence (T, 2), term by term as the docstring writes it (float loops)."""
    lim = policy.limits
    now = [np.array([q.real, q.imag]) for q in now]
    future = [np.stack([q.real, q.imag], axis=-1) for q in future]
    dt = lim.dt
    if lim.robot_model == "holonomic":
        p = holonomic_sequence_rollout(seq[None], u0, lim, reachable=True)[0]
    else:
        p = unicycle_sequence_rollout(
            seq[None, :, 0], seq[None, :, 1], u0[0], u0[1], lim, reachable=True
        )[0][0]
    c, s = math.cos(pose[2]), math.sin(pose[2])
    world = lambda q: (pose[0] + q[0] * c - q[1] * s, pose[1] + q[0] * s + q[1] * c)  # noqa: E731
    prev = np.vstack([np.zeros(2), p[:-1]])
    j = 0.0
    ctg_run = math.inf
    for t in range(T):
        value = fields.field(np.array([world(p[t]), world(0.5 * (p[t] + prev[t]))]))
        ctg_run = min(ctg_run, value[0, 1])
        g = 0.0 if ctg_run < lim.goal_radius else ctg_run
        st = min(value[0, 0], value[1, 0]) - lim.robot_radius
        j += policy.w_goal * g / (lim.max_speed * dt) / T
        j += (
            policy.w_static * max(0.0, policy.static_margin - st) ** 2 / policy.static_margin**2 / T
        )
        j += policy.w_collision * (st < policy.static_contact)
        radius = (
            lim.robot_radius
            + lim.person_radius
            + policy.people_inflation
            + policy.people_growth * (t + 1) * dt
        )
        d_min = math.inf
        for q_now, q in zip(now, future, strict=True):
            a = prev[t] - (q_now if t == 0 else q[t - 1])  # robot − person at the step start
            b = p[t] - q[t]  # ... and end; closest approach on the segment
            seg = b - a
            tau = min(1.0, max(0.0, -float(a @ seg) / (float(seg @ seg) + 1e-12)))
            d = float(np.hypot(*(a + tau * seg))) - radius
            j += (
                policy.w_people
                * policy.discount**t
                * max(0.0, policy.people_margin - d) ** 2
                / (policy.people_margin**2)
            )
            d_min = min(d_min, d)
        j += policy.w_collision * policy.collision_discount**t * (d_min < 0)
        if lim.robot_model == "unicycle":
            j += policy.w_turn * (seq[t, 1] / lim.max_turn_rate) ** 2 / T
            j += policy.w_reverse * max(0.0, -seq[t, 0]) / lim.max_reverse_speed / T
        du = seq[t] - (u0 if t == 0 else seq[t - 1])
        j += policy.w_smooth * float(np.sum((du / policy._du[:, 0]) ** 2)) / T
    return j, p


def _scene(model: str):
    """(policy, fields, pose, u0, now, future, seqs (T, 2, 24)) near the wall at x = 0
    and the box (6..7, 4..6): static terms and points beyond the grid are exercised;
    people: two forecast walkers and one held in place; sequence 0 stands still next to
    the held person (no relative motion)."""
    policy = _policy(model)
    fields = planning_fields(policy.layout, np.array([8.0, 8.0]))
    pose = np.array([1.0, 5.0, 0.4])
    u0 = np.array([0.6, 0.3]) if model == "unicycle" else np.array([0.5, -0.2])
    now = np.array([1.5 + 0.3j, 0.8 - 0.6j, 2.0 + 0.0j])
    steps = np.arange(1, T + 1)
    future = np.stack(
        [now[0] + (-0.3 + 0.1j) * steps, now[1] + (0.2 + 0.25j) * steps, np.full(T, now[2])]
    )
    seqs = _feasible(policy, u0, 24, seed=3)
    seqs[:, :, 0] = 0.0
    return policy, fields, pose, u0, now, future, seqs


@pytest.mark.filterwarnings("error")  # no 0/0 for a robot and a person at rest
@pytest.mark.parametrize("model", ["unicycle", "holonomic"])
def test_fused_cost_equals_the_formula_term_by_term(model: str) -> None:
    policy, fields, pose, u0, now, future, seqs = _scene(model)
    ctx = policy._cost.decision(fields, pose, u0, now, future)
    cost, paths = policy._cost(seqs, ctx)
    for i in range(seqs.shape[2]):
        ref, ref_path = _reference_cost(policy, seqs[:, :, i], u0, pose, now, future, fields)
        assert cost[i] == pytest.approx(ref, rel=1e-9, abs=1e-9), i
        np.testing.assert_allclose(paths[:, i].real, ref_path[:, 0], atol=1e-12)
        np.testing.assert_allclose(paths[:, i].imag, ref_path[:, 1], atol=1e-12)
    # the scene is a real test: people, walls and contacts all contribute somewhere
    assert np.ptp(cost) > policy.w_collision


def test_fused_cost_without_people_and_one_sequence() -> None:
    policy = _policy("unicycle")
    fields = planning_fields(policy.layout, np.array([8.0, 8.0]))
    pose, u0 = np.array([5.0, 2.0, 1.2]), np.array([0.3, 0.0])
    none = np.zeros(0, dtype=np.complex128)
    ctx = policy._cost.decision(fields, pose, u0, none, np.zeros((0, T), dtype=np.complex128))
    seqs = _feasible(policy, u0, 5, seed=1)
    cost, _ = policy._cost(seqs, ctx)
    for i in range(5):
        ref, _ = _reference_cost(policy, seqs[:, :, i], u0, pose, none, [], fields)
        assert cost[i] == pytest.approx(ref, rel=1e-9, abs=1e-9)
        # a batch of one gives the batch's value for that sequence
        assert policy._cost(seqs[:, :, i : i + 1].copy(), ctx)[0][0] == pytest.approx(
            cost[i], rel=1e-12
        )


def test_field_lookups_agree_with_the_call_inside_and_beyond_the_grid() -> None:
    field = planning_fields(build_box_room(), np.array([9.0, 9.0])).field
    rng = np.random.default_rng(0)
    pts = rng.uniform(-2.0, 12.0, (500, 2))  # the room is 0..10: a third lie beyond
    expected = field(pts)
    assert expected.shape == (500, 2)
    np.testing.assert_allclose(field.lookup(pts[:, 0], pts[:, 1]).T, expected, atol=1e-12)
    grid = (pts - field.origin) / field.resolution
    cells = field.lookup_cells((grid[:, 0] + 1j * grid[:, 1]).reshape(25, 20))
    assert cells.shape == (2, 25, 20)
    np.testing.assert_allclose(cells.reshape(2, -1).T, expected, atol=1e-12)
    for (x, y), e in zip(pts[:50], expected[:50], strict=True):
        np.testing.assert_allclose(field.value_at(float(x), float(y)), e, atol=1e-12)
    # exact values: the clearance 2 m from the wall, 1 m beyond the first centre
    assert field.value_at(2.0, 5.0)[0] == pytest.approx(2.0, abs=1e-12)
    assert field.value_at(-0.95, 5.05)[0] == pytest.approx(-0.95, abs=1e-12)


def test_a_points_field_value_does_not_depend_on_the_rest_of_the_batch() -> None:
    """The planner's costs must not change with which other points share a lookup: the
    fast path (every point inside the grid) and the clamped path agree exactly on the
    points inside, and one channel alone equals that channel of all of them."""
    field = planning_fields(build_box_room(), np.array([9.0, 9.0])).field
    rng = np.random.default_rng(1)
    pts = rng.uniform(-2.0, 12.0, (400, 2))
    grid = (pts - field.origin) / field.resolution
    z = grid[:, 0] + 1j * grid[:, 1]
    cx, cy = field.values.shape[0] - 1, field.values.shape[1] - 1
    inside = (grid.min(axis=1) >= 0) & (grid[:, 0] < cx) & (grid[:, 1] < cy)
    assert 0 < inside.sum() < len(pts)
    mixed = field.lookup_cells(z)
    alone = field.lookup_cells(z[inside])
    assert np.array_equal(mixed[:, inside], alone)
    for x, y in pts[:40]:
        both = field.value_at(float(x), float(y))
        assert [field.channel_at(float(x), float(y), k) for k in (0, 1)] == both


def test_reused_cost_buffers_do_not_leak_between_calls() -> None:
    """The cost keeps its work arrays for the next batch of the same size: a result must
    not change when the next call runs, and a repeated call gives the same values."""
    policy = _policy("unicycle")
    fields = planning_fields(policy.layout, np.array([8.0, 8.0]))
    pose, u0 = np.array([1.0, 5.0, 0.4]), np.array([0.6, 0.3])
    now = np.array([1.5 + 0.3j])
    future = now[:, None] + (-0.3 + 0.1j) * np.arange(1, T + 1)
    ctx = policy._cost.decision(fields, pose, u0, now, future)
    first, second = _feasible(policy, u0, 8, seed=3), _feasible(policy, u0, 8, seed=4)
    cost1, paths1 = policy._cost(first, ctx)
    kept = cost1.copy(), paths1.copy()
    cost2, paths2 = policy._cost(second, ctx)
    assert not np.array_equal(paths1, paths2)
    assert np.array_equal(cost1, kept[0]) and np.array_equal(paths1, kept[1])
    again = policy._cost(first, ctx)
    assert np.array_equal(again[0], kept[0]) and np.array_equal(again[1], kept[1])
