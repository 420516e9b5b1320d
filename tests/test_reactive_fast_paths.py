"""The fast paths of reactive people equal what they replace: the Python-float views built
on demand (SampleRows), the physics reading the crowd's arrays through vector views, the
history windows and visible rows of a step made in one call, and the forecast batch that
shares the logged batch's checked fields."""

from __future__ import annotations

import hashlib
import math

import numpy as np
import pytest
from test_people_kernels import crowds
from test_reactive import STOPPED_ROBOT, head_on_scene, make

import thor_sim.world.replay as replay_module
from envs.forecast_inputs import _observed_batch, _with_history
from predictors.protocol import ObservedBatch
from thor_sim.world.index import HistoryBatch
from thor_sim.world.people_kernels import (
    simulated_history,
    simulated_views_into,
    simulated_visible,
)
from thor_sim.world.people_rows import SampleRows

NEVER = -(10**9)


def _rows_fixture() -> tuple[np.ndarray, np.ndarray, list[list[tuple[float, float]]]]:
    """A (2, 3, 2) log (row 1 untracked at sample 2), its tuples, and a copy written at
    (row 0, sample 1) and, with the logged value, at (row 1, sample 0)."""
    log = np.array([[[0.0, 1.0], [2.0, 3.0], [4.0, 5.0]], [[6.0, 7.0], [8.0, 9.0], [math.nan] * 2]])
    log_py = [[tuple(p) for p in step] for step in log.transpose(1, 0, 2).tolist()]
    table = log.copy()
    table[0, 1] = (2.5, -3.0)
    table[1, 0] = (6.0, 7.0)  # written, but the logged value
    return table, log, log_py


def test_sample_rows_are_the_table_with_the_logs_own_tuples_where_it_agrees() -> None:
    table, log, log_py = _rows_fixture()
    rows = SampleRows(table, log, log_py)
    assert len(rows) == 3
    assert rows[1] == [(2.5, -3.0), (8.0, 9.0)]
    assert rows[1][1] is log_py[1][1] and rows[0][1] is log_py[0][1]
    assert rows[0][0] is log_py[0][0]
    assert rows[2][1] is log_py[2][1]  # NaN: the log's own (equal to itself by identity)
    assert rows[-1] == rows[2] and rows[1:] == [rows[1], rows[2]]
    assert list(rows) == [rows[0], rows[1], rows[2]]
    with pytest.raises(IndexError):
        rows[3]
    # Equal to the lists the Python-float path keeps (a copy of log_py written in place).
    written = [list(step) for step in log_py]
    written[1][0] = (2.5, -3.0)
    assert rows == written and written == rows
    written[1][0] = (2.5, -3.5)
    assert rows != written
    table[0, 1] = (2.5, -3.5)  # a view: it reads the table as it is now
    assert rows == written
    assert rows[1][0] == (2.5, -3.5) and type(rows[1][0][0]) is float
    assert np.array(rows).shape == (3, 2, 2)


def _episode_hash(n_steps: int = 30) -> str:
    """Hash of the observations and the simulated tables of one reactive episode."""
    env = make(head_on_scene(), human_model="reactive", **STOPPED_ROBOT)
    obs, _ = env.reset(seed=0)
    h = hashlib.sha256()
    for _ in range(n_steps):
        obs, *_ = env.step(np.array([0.3, 0.2], dtype=np.float32))
        for key in sorted(obs):
            h.update(np.ascontiguousarray(obs[key]).tobytes())
    people = env._world.people
    assert people.changed.any()
    h.update(people.pos.tobytes())
    h.update(np.array(env._world.robot_pose()[0]).tobytes())
    return h.hexdigest()


def test_reactive_physics_through_vector_views_equals_the_tuple_path(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The world's bodies read the crowd's arrays through vector views (rebuilt at every
    reset, when the crowd's arrays are new ones); the same episode with the tuple path
    (the Python-float views) is bit-identical."""
    env = make(head_on_scene(), human_model="reactive", **STOPPED_ROBOT)
    env.reset(seed=0)
    for _ in range(20):
        env.step(np.zeros(2, dtype=np.float32))
    world, people = env._world, env._world.people
    assert people.changed.any() and world._vectors is not None
    pos, vel = world._vectors
    n_agents, n_steps = people.pos.shape[:2]
    for table, view in ((people.pos, pos), (people.seg_vel, vel)):
        got = np.array([(view[i].x, view[i].y) for i in range(n_agents * n_steps)])
        assert got.tobytes() == table.reshape(-1, 2).tobytes()  # NaN included
    before = people.pos
    env.reset(seed=0)
    assert people.pos is not before  # new arrays: new views
    pos = world._vectors[0]
    got = np.array([(pos[i].x, pos[i].y) for i in range(n_agents * n_steps)])
    assert got.tobytes() == env.index.positions.reshape(-1, 2).tobytes()

    fast = _episode_hash()
    monkeypatch.setattr(replay_module, "vector_view", lambda a: None)
    assert _episode_hash() == fast


def test_views_of_a_step_are_the_history_windows_and_the_visible_rows() -> None:
    """simulated_views_into writes simulated_history and simulated_visible of the same
    step into the caller's copies, on tables where row 2 was written off the log at step 9
    (its window changes) and at step 10 (its visible entry too); it returns how many
    entries of each it wrote and leaves the rest of the copies as they were."""
    n_people, n_steps, g, dt = 3, 12, 10, 0.4
    pos = np.zeros((n_people, n_steps, 2))
    pos[2, :, 0] = 0.5 * np.arange(n_steps)
    run = np.full((n_steps, n_people), 8)
    back_valid = np.ones((n_steps, n_people), dtype=bool)
    rows = np.array([0, 2])
    logged_p, logged_v = np.full((2, 8, 2), 7.0), np.full((2, 8, 2), -7.0)
    table = np.array([[0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 2.0], [2.0, 0.0, 0.0, 0.0, 0.0, 3.0, 4.0]])
    for last, written in (
        (np.array([NEVER, NEVER, 9]), False),
        (np.array([NEVER, NEVER, 10]), True),
    ):
        args = (pos, rows, g, dt, run, back_valid, last)
        p, v, visible = logged_p.copy(), logged_v.copy(), table.copy()
        assert simulated_views_into(*args, p, v, visible) == (1, 1 if written else 0)
        want_p, want_v = simulated_history(*args, logged_p, logged_v)
        np.testing.assert_array_equal(p, want_p)
        np.testing.assert_array_equal(v, want_v)
        np.testing.assert_array_equal(p[0], logged_p[0])  # row 0 stays on the log
        np.testing.assert_array_equal(p[1, :, 0], 0.5 * np.arange(3, 11))
        np.testing.assert_array_equal(v[1, :, 0], np.full(8, 1.25))
        if written:  # row 2 at (5, 0) moving 0.5 m per 0.4 s
            np.testing.assert_array_equal(
                visible, simulated_visible(table, pos, g, dt, back_valid, last)
            )
            np.testing.assert_array_equal(visible[1], [2.0, 5.0, 0.0, 1.25, 0.0, 3.0, 4.0])
        else:
            np.testing.assert_array_equal(visible, table)
            assert simulated_visible(table, pos, g, dt, back_valid, last).shape == (0, 7)


def test_visible_rows_made_with_the_history_are_void_once_planned_on() -> None:
    """History windows asked for before the step that decides their sample: the visible
    rows made with them go stale when that plan moves people, so the crowd makes them
    again (equal to the reference crowd's)."""
    fast, ref, env = crowds(head_on_scene())
    batches = fast.index.grid.history_batches(env.config.min_history)
    robot = ((5.0, 5.0), (0.0, 0.0), 0.3)
    moved = 0
    for k in range(40):
        fast.history(batches[k + 1], k + 1)  # before sample k + 1 is decided
        before = fast.pos[:, k + 1].copy()
        assert fast.plan(k, *robot) == ref.plan(k, *robot)
        moved += not np.array_equal(before, fast.pos[:, k + 1], equal_nan=True)
        np.testing.assert_array_equal(fast.visible(k + 1), ref.visible(k + 1))
    assert moved > 5


def test_the_simulated_batch_shares_the_checked_fields_or_is_made_afresh() -> None:
    """Same rows, actions and classes: the logged batch with the simulated windows (its
    observed mask and dt the same objects); anything else: a batch built and checked
    from scratch."""
    env = make(head_on_scene(), human_model="reactive", **STOPPED_ROBOT)
    env.reset(seed=0)
    index, g = env.index, 12
    logged = index.grid.history_batches(env.config.min_history)[g]
    result = _observed_batch(index, g, logged, False)
    positions, velocities = logged.positions + 1.0, logged.velocities * 2.0
    inputs = HistoryBatch(logged.rows, positions, velocities, logged.actions, logged.agent_class)
    batch, rows = _with_history(index, g, result, inputs)
    assert isinstance(batch, ObservedBatch) and rows is result[1]
    assert batch.positions is positions and batch.velocities is velocities
    assert batch.observed is result[0].observed and batch.actions is logged.actions
    assert (batch.dt, batch.future_positions, batch.future_actions) == (result[0].dt, None, None)
    other_actions = logged.actions.copy()
    inputs = HistoryBatch(logged.rows, positions, velocities, other_actions, logged.agent_class)
    batch, _ = _with_history(index, g, result, inputs)
    assert batch.actions is other_actions and batch.observed is not result[0].observed
    np.testing.assert_array_equal(batch.observed, result[0].observed)


def test_compiled_hypot_rounds_as_cpython_over_every_normal_exponent() -> None:
    """py_hypot's scales from the larger input's bits: equal to CPython's hypot for
    inputs of every binary exponent of normal numbers (the ends included, and the
    largest doubles where libm's frexp / ldexp take over), zeros and mixed magnitudes."""
    from thor_sim.world.pyfloat import py_hypot

    rng = np.random.default_rng(7)
    n = 40_000
    mantissas = rng.uniform(0.5, 1.0, (n, 2)) * rng.choice([-1.0, 1.0], (n, 2))
    exponents = rng.integers(-1021, 1025, (n, 2))
    exponents[:, 1] = np.where(rng.random(n) < 0.5, exponents[:, 0], exponents[:, 1])
    pairs = np.ldexp(mantissas, exponents)
    pairs[::7, 1] = 0.0
    edges = [2.0**-1022, 2.0**-1021, 2.0**1022, 2.0**1023, 1.7976931348623157e308, 4.5e307]
    for x, y in [*pairs.tolist(), *((a, b) for a in edges for b in (*edges, 1.0, 0.0))]:
        want = math.hypot(x, y)
        assert py_hypot(x, y) == want, (x, y)
    assert math.isinf(py_hypot(1.7976931348623157e308, 1.7976931348623157e308))


def test_the_world_asks_its_people_to_plan_once_per_sample(monkeypatch: pytest.MonkeyPatch) -> None:
    """The world skips plan_until at substeps whose samples are already decided (once
    per env step here: four substeps per 0.4 s sample); the episode is the same as with
    a call at every substep."""
    from thor_sim.world.people_simulated import SimulatedPeople
    from thor_sim.world.replay import ReplayWorld

    calls = [0]
    plan_until = SimulatedPeople.plan_until

    def counted(self, last, robot):
        calls[0] += 1
        return plan_until(self, last, robot)

    monkeypatch.setattr(SimulatedPeople, "plan_until", counted)
    once = _episode_hash()
    n_once = calls[0]
    calls[0] = 0
    every = property(lambda self: -1, lambda self, value: None)  # never remembered
    monkeypatch.setattr(ReplayWorld, "_planned_to", every, raising=False)
    assert _episode_hash() == once
    assert (n_once, calls[0]) == (30, 4 * 30)  # 30 steps of 4 substeps
