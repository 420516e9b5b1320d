"""The compiled views of the simulated people (thor_sim.world.people_kernels), the table
writes of the compiled reactive step (thor_sim.world.reactive_kernels.plan_kernel) and
the env's forecast inputs under reactive people equal their Python references bit for
bit: on hand-built tables with hand-computed values, and on crowds driven step by step."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from test_reactive import STOPPED_ROBOT, head_on_scene, line, make, walkers

from envs.forecast_inputs import _observed_batch, forecast_inputs
from envs.warehouse_nav import WarehouseNavEnv
from thor_sim.data.model import Recording
from thor_sim.world.index import HistoryBatch
from thor_sim.world.people_kernels import simulated_history, simulated_visible
from thor_sim.world.people_simulated import SimulatedPeople
from thor_sim.world.reactive_kernels import history_rows

NEVER = -(10**9)


def test_visible_rows_hand_computed() -> None:
    """Row 1 was written off the log at step 3: its entry takes the simulated position and
    the backward difference; rows 0 and 2 keep the log's entries; nobody off the log
    leaves the table alone (empty result)."""
    table = np.array(
        [
            [0.0, 1.0, 1.0, 0.5, 0.0, 2.0, 4.0],
            [1.0, 3.0, 3.0, 0.0, 0.5, 1.0, 5.0],
            [2.0, 6.0, 6.0, 0.0, 0.0, 0.0, -1.0],
        ]
    )
    table.setflags(write=False)
    pos = np.zeros((3, 5, 2))
    pos[1, 2] = (2.0, 3.5)
    pos[1, 3] = (2.5, 3.0)  # moved (+0.5, -0.5) in 0.5 s: (1, -1) m/s
    back_valid = np.ones((5, 3), dtype=bool)
    last = np.array([NEVER, 3, 1])  # row 2 was off the log only before step 3
    out = simulated_visible(table, pos, 3, 0.5, back_valid, last)
    expected = table.copy()
    expected[1, 1:5] = (2.5, 3.0, 1.0, -1.0)
    np.testing.assert_array_equal(out, expected)
    assert out.flags.writeable and not table.flags.writeable
    back_valid[3, 1] = False  # no sample before: velocity 0
    expected[1, 3:5] = 0.0
    np.testing.assert_array_equal(simulated_visible(table, pos, 3, 0.5, back_valid, last), expected)
    assert simulated_visible(table, pos, 4, 0.5, back_valid, last).shape == (0, 7)


def test_history_windows_hand_computed() -> None:
    """Entry 1 (row 2) was written off the log at step 9: its whole window at step 10 is
    the simulated one (positions and their differences); entry 0 (row 0) keeps the logged
    window; when nobody's window holds a simulated sample the result is empty."""
    n_people, n_steps = 3, 12
    pos = np.zeros((n_people, n_steps, 2))
    pos[2, :, 0] = 0.5 * np.arange(n_steps)  # +x at 1.25 m/s on a 0.4 s grid
    run = np.full((n_steps, n_people), 8)
    back_valid = np.ones((n_steps, n_people), dtype=bool)
    logged_p = np.full((2, 8, 2), -1.0)
    logged_v = np.full((2, 8, 2), -2.0)
    rows = np.array([0, 2])
    last = np.array([NEVER, NEVER, 9])
    p, v = simulated_history(pos, rows, 10, 0.4, run, back_valid, last, logged_p, logged_v)
    np.testing.assert_array_equal(p[0], logged_p[0])
    np.testing.assert_array_equal(v[0], logged_v[0])
    np.testing.assert_array_equal(p[1], np.stack([0.5 * np.arange(3, 11), np.zeros(8)], 1))
    np.testing.assert_array_equal(v[1], np.tile([0.5 / 0.4, 0.0], (8, 1)))
    # Written at step 1 only: outside the window of step 10 (steps 3..10, velocity from 2).
    last[2] = 1
    p, v = simulated_history(pos, rows, 10, 0.4, run, back_valid, last, logged_p, logged_v)
    assert p.shape == v.shape == (0, 8, 2)
    last[2] = 2  # the velocity of the window's first step reads step 2
    p, _ = simulated_history(pos, rows, 10, 0.4, run, back_valid, last, logged_p, logged_v)
    assert p.shape == (2, 8, 2)


def test_history_windows_equal_the_python_windows_on_random_tables() -> None:
    """Windows cut by a tracking start, the first grid steps, missing differences and
    people written off the log before, inside and after each window."""
    rng = np.random.default_rng(11)
    n_people, n_steps = 7, 40
    pos = rng.uniform(0.0, 10.0, size=(n_people, n_steps, 2))
    pos_py = [[tuple(p) for p in step] for step in pos.transpose(1, 0, 2).tolist()]
    for _ in range(200):
        run = rng.integers(1, 9, size=(n_steps, n_people))
        back_valid = rng.random((n_steps, n_people)) < 0.8
        grid = SimpleNamespace(run=run, back_valid=back_valid)
        last = np.where(rng.random(n_people) < 0.3, NEVER, rng.integers(0, n_steps, n_people))
        g = int(rng.integers(0, n_steps))
        rows = np.sort(rng.choice(n_people, size=int(rng.integers(1, n_people + 1)), replace=False))
        logged_p = rng.uniform(size=(len(rows), 8, 2))
        logged_v = rng.uniform(size=(len(rows), 8, 2))
        got_p, got_v = simulated_history(
            pos, rows, g, 0.4, run, back_valid, last, logged_p, logged_v
        )
        sel = [i for i, r in enumerate(rows.tolist()) if last[r] >= g - 8]
        if not sel:
            assert got_p.shape == (0, 8, 2)
            continue
        ref_p, ref_v = logged_p.copy(), logged_v.copy()
        history_rows(pos_py, pos, sel, rows.tolist(), g, 0.4, grid, ref_p, ref_v)
        np.testing.assert_array_equal(got_p, ref_p)
        np.testing.assert_array_equal(got_v, ref_v)


def crowds(rec: Recording) -> tuple[SimulatedPeople, SimulatedPeople, WarehouseNavEnv]:
    """A compiled and a reference crowd on ``rec`` in the box room, and their env."""
    env = make(rec, human_model="reactive", time_limit=8.0, **STOPPED_ROBOT)
    env.reset(seed=0)
    world = env._world
    pair = []
    for compiled in (True, False):
        crowd = SimulatedPeople(world.index, world.static_map, world.person_radius)
        crowd.compiled = compiled
        crowd.reset(0)
        pair.append(crowd)
    return pair[0], pair[1], env


def assert_same_tables(a: SimulatedPeople, b: SimulatedPeople) -> None:
    """Every table and view the compiled and the reference plan keep."""
    for name in ("pos", "seg_vel", "sample_vel", "changed", "deviating", "_last_changed"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert a.pos_py == b.pos_py
    assert a.seg_vel_py == b.seg_vel_py
    assert a._any_changed == b._any_changed
    assert a._state == b._state


def test_plan_writes_every_table_as_the_reference_and_drops_an_ended_track() -> None:
    """Person 0 walks at a robot standing at (5, 5) and deviates; their track ends at
    sample 14 while they still deviate: the compiled plan (which drops them inside the
    kernel) writes the same tables, views, marks and state as the Python plan at every
    sample, and the history windows and visible rows built from them are the same."""
    walk = line((9.5, 5.0), (-1.0, 0.0), 30)
    rec = walkers([walk, line((0.8, 0.8), (0.3, 0.0), 30)], "ends")
    valid = np.ones((2, 30), dtype=bool)
    valid[0, 15:] = False  # person 0 last seen at sample 14
    rec = type(rec)(**{**rec.__dict__, "valid": valid})
    fast, ref, env = crowds(rec)
    index = fast.index
    batches = index.grid.history_batches(env.config.min_history)
    robot = ((5.0, 5.0), (0.0, 0.0), 0.3)
    deviating = []
    for k in range(29):
        assert fast.plan(k, *robot) == ref.plan(k, *robot)
        assert_same_tables(fast, ref)
        deviating.append(bool(fast.deviating[0]))
        g = k + 1
        np.testing.assert_array_equal(fast.visible(g), ref.visible(g))
        hf, hr = fast.history(batches[g], g), ref.history(batches[g], g)
        assert (hf is batches[g]) == (hr is batches[g])
        np.testing.assert_array_equal(hf.positions, hr.positions)
        np.testing.assert_array_equal(hf.velocities, hr.velocities)
    assert fast.changed[0].any() and deviating[13]  # deviating up to the end of the track
    assert not any(deviating[14:])  # dropped with it


def test_plan_without_a_robot_while_people_deviate() -> None:
    """The robot stops existing while person 0 deviates: the compiled plan keeps moving
    them back to the log exactly as the reference does."""
    fast, ref, _ = crowds(head_on_scene())
    for k in range(40):
        robot = ((5.0, 5.0), (0.0, 0.0), 0.3) if k < 8 else (None, (0.0, 0.0), 0.0)
        assert fast.plan(k, *robot) == ref.plan(k, *robot)
        assert_same_tables(fast, ref)
    assert fast.changed[0, 9:].any() and not fast.deviating.any()


@pytest.mark.parametrize("compiled", [True, False])
def test_forecast_inputs_equal_a_fresh_batch_of_the_simulated_windows(
    compiled: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The env's cached path reuses the logged batch's ``observed`` mask for the
    simulated windows: every field equals the batch built from scratch."""
    monkeypatch.setattr(SimulatedPeople, "compiled", compiled)
    env = make(head_on_scene(), human_model="reactive", **STOPPED_ROBOT)
    env.reset(seed=0)
    people, cache, simulated = env._world.people, {}, 0
    for _ in range(40):
        env.step(np.zeros(2, dtype=np.float32))
        g = env.state.start_index + env.state.steps
        got, rows = forecast_inputs(people, g, env.config.min_history, False, cache=cache)
        logged = env.index.grid.history_batches(env.config.min_history)[g]
        inputs = people.history(logged, g)
        assert isinstance(inputs, HistoryBatch)
        ref, ref_rows = _observed_batch(env.index, g, inputs, False)
        np.testing.assert_array_equal(rows, ref_rows)
        for name in ("observed", "positions", "velocities", "actions", "agent_class"):
            np.testing.assert_array_equal(getattr(got, name), getattr(ref, name), err_msg=name)
        assert got.dt == ref.dt and got.future_positions is None
        simulated += inputs is not logged
    assert simulated > 10  # the windows held simulated samples
