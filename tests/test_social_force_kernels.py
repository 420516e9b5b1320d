"""The compiled social-force update (thor_sim.world.social_force_kernels) and reactive
step (thor_sim.world.reactive_kernels) equal the Python-float reference
(thor_sim.world.social_force, ReactiveCrowd.compiled = False) bit for bit: on hand-built
scenes, on thousands of random ones, and on whole reactive episodes."""

from __future__ import annotations

import hashlib
import math
from types import SimpleNamespace

import numpy as np
import pytest

from envs.benchmark import busiest_recording
from envs.config import EnvConfig
from envs.rollout import rollout
from envs.warehouse_nav import WarehouseNavEnv
from thor_sim.world import reactive
from thor_sim.world.reactive_kernels import history_rows, history_rows_compiled
from thor_sim.world.social_force import (
    BoundaryGrid,
    Reacting,
    SocialForceParams,
    Surroundings,
    social_force_update,
)
from thor_sim.world.social_force_kernels import (
    kernel_constants,
    nearest_compiled,
    py_square,
    social_force_update_compiled,
)

RADIUS = 0.27


def room() -> BoundaryGrid:
    """A 10 m × 10 m box with a 2 m × 0.5 m shelf at (4..6, 5..5.5)."""
    corners = [(0.0, 0.0), (10.0, 0.0), (10.0, 10.0), (0.0, 10.0)]
    shelf = [(4.0, 5.0), (6.0, 5.0), (6.0, 5.5), (4.0, 5.5)]
    starts, ends = [], []
    for poly in (corners, shelf):
        for i, a in enumerate(poly):
            starts.append(a)
            ends.append(poly[(i + 1) % len(poly)])
    return BoundaryGrid(np.array(starts), np.array(ends))


def person(grid: BoundaryGrid, x: float, y: float, vx: float, vy: float, **kw) -> Reacting:
    """A reacting person at (x, y) heading for (tx, ty) (default 2 m ahead along v)."""
    dist, ax, ay = grid.nearest(x, y)
    fields = dict(
        tx=x + 2.0 * vx,
        ty=y + 2.0 * vy,
        desired=math.hypot(vx, vy),
        me=0,
        near=True,
        ref_wall=0.0,
        dist=dist,
        ax=ax,
        ay=ay,
    )
    fields.update(kw)
    return Reacting(x, y, vx, vy, **fields)


def both(people, env, p=None, target=2.0, duration=0.4):
    p = SocialForceParams() if p is None else p
    ref = social_force_update(people, target, duration, env, RADIUS, p)
    got = social_force_update_compiled(people, target, duration, env, RADIUS, p)
    return [list(r) for r in ref], got


def test_head_on_with_the_robot_is_bit_identical_and_turns_aside() -> None:
    grid = room()
    q = person(grid, 2.0, 2.0, 1.0, 0.0)
    env = Surroundings([(2.0, 2.0, 1.0, 0.0)], (4.0, 2.0, -0.5, 0.0), 0.03, grid)
    ref, got = both([q], env)
    assert got == ref
    # Exactly head-on passes on the right: the person ends up below y = 2, slower.
    assert got[0][1] < 2.0 and got[0][2] < 1.0


def test_slide_along_a_shelf_and_stop_in_a_corner() -> None:
    grid = room()
    # Against the shelf's lower face (y = 5) moving up and right, no extra wall force
    # (ref_wall): slides along it.
    slide = person(grid, 5.0, 4.73, 0.6, 1.5, tx=7.0, ty=8.0, desired=1.6, ref_wall=100.0)
    # In the box's corner moving into both walls: the move is dropped.
    corner = person(
        grid, 0.27, 0.27, -1.0, -1.0, tx=-2.0, ty=-2.0, desired=1.5, me=1, ref_wall=100.0
    )
    env = Surroundings([(5.0, 4.73, 0.6, 1.5), (0.27, 0.27, -1.0, -1.0)], None, 0.0, grid)
    ref, got = both([slide, corner], env)
    assert got == ref
    assert got[0][1] == 4.73 and got[0][3] == 0.0  # slid: no motion into the shelf
    assert got[1][:4] == [0.27, 0.27, 0.0, 0.0]  # stayed


def test_crowd_substeps_and_no_boundary_are_bit_identical() -> None:
    grid = room()
    others = [(3.0, 3.0, 0.5, 0.2), (3.6, 3.1, -0.4, 0.0), (3.2, 3.9, 0.0, -0.6), (9.0, 9.0, 0, 0)]
    people = [person(grid, *o, me=i) for i, o in enumerate(others[:3])]
    p = SocialForceParams(n_substeps=3)
    env = Surroundings(others, (4.5, 3.5, -0.3, 0.1), 0.03, grid)
    ref, got = both(people, env, p, target=1.2, duration=0.4)
    assert got == ref
    empty = BoundaryGrid(np.zeros((0, 2)), np.zeros((0, 2)))
    people = [p._replace(dist=math.inf, ax=0.0, ay=0.0) for p in people]
    ref, got = both(people, Surroundings(others, None, 0.0, empty), p)
    assert got == ref
    assert got[0][4] == math.inf


def test_random_scenes_are_bit_identical() -> None:
    """Thousands of random encounters (every branch: in and out of range, the robot or
    not, the wall term, the slide): no last-bit difference anywhere."""
    grid = room()
    rng = np.random.default_rng(7)
    checked = 0
    for _ in range(1500):
        n_others = int(rng.integers(1, 7))
        xy = rng.uniform(-1.0, 11.0, size=(n_others, 2))
        v = rng.normal(0.0, 0.8, size=(n_others, 2))
        others = [(*a, *b) for a, b in zip(xy.tolist(), v.tolist(), strict=True)]
        people = [
            person(grid, *others[i], me=i, near=bool(rng.integers(2)), ref_wall=rng.uniform(0, 5))
            for i in range(int(rng.integers(1, n_others + 1)))
        ]
        robot = None if rng.random() < 0.2 else (*rng.uniform(0, 10, 2), *rng.normal(0, 0.5, 2))
        env = Surroundings(others, robot, 0.03, grid)
        p = SocialForceParams(n_substeps=int(rng.integers(1, 4)))
        ref, got = both(people, env, p, target=float(rng.uniform(0.4, 2.0)))
        assert got == ref
        checked += len(people)
    assert checked > 3000


def test_nearest_compiled_equals_the_grid_inside_and_outside() -> None:
    grid = room()
    segs, cell_start, cell_segs, cells = grid.arrays
    rng = np.random.default_rng(3)
    for x, y in rng.uniform(-5.0, 15.0, size=(3000, 2)).tolist():
        assert nearest_compiled(x, y, segs, cell_start, cell_segs, cells) == grid.nearest(x, y)


def test_constants_follow_the_params() -> None:
    c = kernel_constants(SocialForceParams(n_substeps=2, wall_strength=3.0, wall_range=0.5))
    assert c[0] == 2.0 and c[6] == 6.0 and c[12] == 2.0


def _trace(compiled: bool, recording: str, seed: int, n: int = 400) -> tuple[str, int]:
    """Hash of every observation and the simulated tables over ``n`` random-action steps of
    reactive episodes, and the number of compiled plan steps / reference social-force
    updates."""
    calls = 0
    name = "plan_kernel" if compiled else "social_force_update"
    impl = getattr(reactive, name)

    def counted(*args, **kwargs):
        nonlocal calls
        calls += 1
        return impl(*args, **kwargs)

    mp = pytest.MonkeyPatch()
    mp.setattr(reactive.ReactiveCrowd, "compiled", compiled)
    mp.setattr(reactive, name, counted)
    try:
        env = WarehouseNavEnv(
            config=EnvConfig.from_kwargs(
                predictor="cvm",
                terminate_on_collision=False,
                time_limit=60.0,
                recording=recording,
                human_model="reactive",
            )
        )
        actions = np.random.default_rng(seed).uniform(-1, 1, size=(n, 2)).astype(np.float32)
        h = hashlib.sha256()

        def on_step(step, obs, *rest) -> None:
            for key in sorted(obs):
                h.update(np.ascontiguousarray(obs[key]).tobytes())

        done, episode_seed = 0, seed
        while done < n:
            result = rollout(
                env,
                lambda o, s, d=done: actions[d + s],
                seed=episode_seed,
                max_steps=n - done,
                on_step=on_step,
            )
            crowd = env._world.people
            h.update(crowd.pos.tobytes())
            h.update(crowd.seg_vel.tobytes())
            assert crowd.changed.any()  # people did react
            done += result.n_steps
            episode_seed = None
    finally:
        mp.undo()
    return h.hexdigest(), calls


@pytest.mark.parametrize("seed", [0, 1])
def test_whole_reactive_episodes_are_bit_identical(seed: int) -> None:
    recording, _ = busiest_recording(WarehouseNavEnv(config=EnvConfig(predictor="none")))
    got, n_compiled = _trace(True, recording, seed)
    ref, n_reference = _trace(False, recording, seed)
    assert n_compiled > 300 and n_reference > 100
    assert got == ref


def test_py_square_is_pythons_power_not_the_product() -> None:
    """The reference squares with ``v ** 2`` (libm ``pow``), which differs from ``v * v``
    in the last bit for some doubles; the kernel's square must be the former."""
    values = np.random.default_rng(1).uniform(-10.0, 10.0, 20000).tolist()
    differ = [v for v in values if v**2 != v * v]
    assert len(differ) > 3  # about 0.1 % of doubles
    assert [py_square(v, 2.0) for v in differ] == [v**2 for v in differ]
    assert [py_square(v, 2.0) for v in values] == [v**2 for v in values]


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_history_rows_compiled_equals_the_python_windows(dtype) -> None:
    """Full windows, windows cut by a tracking start (run < 8), the first grid steps
    (g < 8) and a missing backward difference: the same values bit for bit."""
    rng = np.random.default_rng(5)
    n_people, n_steps = 6, 30
    pos = rng.uniform(0.0, 10.0, size=(n_people, n_steps, 2))
    run = rng.integers(1, 9, size=(n_steps, n_people))
    run[:, 0] = 8
    back_valid = rng.random((n_steps, n_people)) < 0.8
    grid = SimpleNamespace(run=run, back_valid=back_valid)
    pos_py = [[tuple(p) for p in step] for step in pos.transpose(1, 0, 2).tolist()]
    rows = [0, 2, 3, 5]
    for g in (0, 3, 7, 8, 12, 29):
        out = [np.full((len(rows), 8, 2), -1.0, dtype=dtype) for _ in range(4)]
        history_rows(pos_py, pos, [0, 1, 3], rows, g, 0.4, grid, out[0], out[1])
        history_rows_compiled(
            pos, np.array([0, 1, 3]), np.array(rows), g, 0.4, run, back_valid, out[2], out[3]
        )
        np.testing.assert_array_equal(out[2], out[0])
        np.testing.assert_array_equal(out[3], out[1])
        assert (out[0][2] == -1.0).all()  # entry 2 not selected: untouched


def test_plan_with_and_without_a_robot_equals_the_reference() -> None:
    """Two crowds on one recording, driven by hand: a robot walks into the busiest group,
    then leaves the world (``robot_x`` None) while people are still deviating; the
    compiled and the reference plan write the same tables and keep the same state."""
    env = WarehouseNavEnv(config=EnvConfig(predictor="none", human_model="reactive"))
    recording, start = busiest_recording(env)
    env = WarehouseNavEnv(
        config=EnvConfig(predictor="none", human_model="reactive", recording=recording)
    )
    env.reset(seed=0)
    world = env._world
    index = world.people.index
    crowds = []
    for compiled in (True, False):
        crowd = reactive.ReactiveCrowd(index, world.static_map, world.person_radius)
        crowd.compiled = compiled
        crowd.reset(0)
        crowds.append(crowd)
    k0 = int(np.searchsorted(index.times, start))
    row = index.visible_rows[2 * k0 + 1][0]
    reacted = 0
    for k in range(k0, k0 + 30):
        x, y = index.positions[row, k0]
        robot = (float(x) + 1.5 - 0.1 * (k - k0), float(y)) if k < k0 + 12 else None
        results = [c.plan(k, robot, (-0.25, 0.0), 0.3) for c in crowds]
        assert results[0] == results[1]
        reacted += results[0]
        np.testing.assert_array_equal(crowds[0].pos, crowds[1].pos)
        np.testing.assert_array_equal(crowds[0].seg_vel, crowds[1].seg_vel)
        assert crowds[0]._state == crowds[1]._state
        assert (crowds[0].deviating == crowds[1].deviating).all()
    assert reacted > 10 and crowds[0].changed[:, k0 + 13 :].any()
