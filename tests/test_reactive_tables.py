"""Reactive people: the per-step fast paths (boundary grid, scalar forces, shared tables,
partial history windows) against direct computations."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import build_box_room
from test_reactive import STOPPED_ROBOT, head_on_scene, line, make, run, walkers

from thor_sim.world.layout import Obstacle
from thor_sim.world.social_force import (
    BoundaryGrid,
    SocialForceParams,
    _pair_force,
    nearest_boundary,
)
from thor_sim.world.static_map import static_map


def test_boundary_grid_finds_the_same_segment_as_a_full_scan() -> None:
    diamond = np.array([[2.0, 7.0], [3.0, 8.0], [2.0, 9.0], [1.0, 8.0]])
    layout = build_box_room(
        obstacles=(
            Obstacle("box", "shelf", np.array([[6.0, 4.0], [7.0, 4.0], [7.0, 6.0], [6.0, 6.0]])),
            Obstacle("diamond", "shelf", diamond),
        )
    )
    sm = static_map(layout)
    grid = BoundaryGrid(sm.edge_starts, sm.edge_ends, cell=0.5)
    rng = np.random.default_rng(3)
    # Random points, points on cell borders and corners, and points outside the grid.
    regular = np.stack(np.meshgrid(np.arange(-1, 11.01, 0.25), np.arange(-1, 11.01, 0.25)), -1)
    points = np.vstack(
        [rng.uniform(-0.5, 10.5, (3000, 2)), regular.reshape(-1, 2), [[-40.0, 3.0], [5.0, 60.0]]]
    )
    dist, away = nearest_boundary(points, sm.edge_starts, sm.edge_ends)
    got = np.array([grid.nearest(x, y) for x, y in points.tolist()])
    np.testing.assert_allclose(got[:, 0], dist, rtol=0, atol=1e-12)
    np.testing.assert_allclose(got[:, 1:], away, rtol=0, atol=1e-9)


def test_boundary_grid_without_segments_is_infinitely_far() -> None:
    grid = BoundaryGrid(np.zeros((0, 2)), np.zeros((0, 2)))
    assert grid.nearest(1.0, 2.0) == (math.inf, 0.0, 0.0)


def test_pair_force_hand_computed() -> None:
    p = SocialForceParams()
    # Walking +x at 1 m/s at someone standing 2 m ahead: e = (1, 0), D = 2 (1, 0) + e =
    # (3, 0), t = (1, 0), B = 0.35 * 3, theta = 0 (head-on: pass on the right, -y).
    base = 4.5 * math.exp(-2.0 / 1.05)
    fx, fy = _pair_force(0.0, 0.0, 1.0, 0.0, 2.0, 0.0, 0.0, 0.0, 2.0, 0.0, 4.5, p)
    assert fx == pytest.approx(-base, rel=1e-12)
    assert fy == pytest.approx(-base, rel=1e-12)
    # The robot: the centre distance is corrected by the radius difference (offset).
    fx, fy = _pair_force(0.0, 0.0, 1.0, 0.0, 2.0, 0.0, 0.0, 0.0, 2.0, 0.5, 18.0, p)
    assert fx == pytest.approx(-18.0 * math.exp(-1.5 / 1.05), rel=1e-12)
    # Standing still, someone 1 m to the left (+y) and a bit ahead: theta < 0 is the
    # angle from t to e; with D = e it is 0 and the push is away (-y) and right (+x).
    base = 4.5 * math.exp(-1.0 / 0.35)
    fx, fy = _pair_force(0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 0.0, 4.5, p)
    assert (fx, fy) == (pytest.approx(base, rel=1e-12), pytest.approx(-base, rel=1e-12))


def test_reactive_episode_keeps_the_index_and_its_own_tables_consistent() -> None:
    env = make(head_on_scene(), human_model="reactive", **STOPPED_ROBOT)
    run(env)
    idx, crowd = env.index, env._world.people
    assert crowd.changed.any()  # someone was moved
    # The recording index's shared Python tables are never written.
    np.testing.assert_array_equal(np.array(idx.positions_py).transpose(1, 0, 2), idx.positions)
    seg = np.array(idx.segment_velocities_py).transpose(1, 0, 2)
    np.testing.assert_array_equal(seg, idx.segment_velocities)
    # The crowd's Python views equal its arrays, sample by sample.
    np.testing.assert_array_equal(np.array(crowd.pos_py).transpose(1, 0, 2), crowd.pos)
    np.testing.assert_array_equal(np.array(crowd.seg_vel_py).transpose(1, 0, 2), crowd.seg_vel)
    # The segment velocities are the simulated positions' differences.
    n = env.grid_index
    dts = np.asarray(idx.dts_list[: n - 1])[:, None]
    np.testing.assert_array_equal(
        crowd.seg_vel[0, : n - 1], (crowd.pos[0, 1:n] - crowd.pos[0, : n - 1]) / dts
    )
    # A reset puts everyone back on the log.
    env.reset(seed=0)
    crowd = env._world.people
    np.testing.assert_array_equal(crowd.pos, idx.positions)
    assert crowd.pos_py == list(idx.positions_py)
    assert crowd.seg_vel_py == list(idx.segment_velocities_py)


def test_history_of_a_person_tracked_for_fewer_than_8_steps_is_simulated() -> None:
    # Appears (tracked from sample 3) 1.7 m in front of a stopped robot, walking at it.
    walk = line((8.4, 5.0), (-1.0, 0.0), 20)  # to (0.8, 5), then standing there
    rec = walkers([np.vstack([walk, np.repeat(walk[-1:], 10, axis=0)])], "appear")
    rec = type(rec)(**{**rec.__dict__, "valid": np.arange(30)[None] >= 3})
    env = make(rec, human_model="reactive", **STOPPED_ROBOT)
    env.reset(seed=0)
    crowd = env._world.people
    for _ in range(7):
        env.step(np.zeros(2, dtype=np.float32))
    g = env.grid_index  # 7: tracked at 3..7 (5 steps)
    assert g == 7 and crowd.changed[0, 4 : g + 1].all()
    batch, rows = env.forecast_inputs()
    assert rows.tolist() == [0]
    src = [3, 3, 3, 3, 4, 5, 6, 7]  # padded with the first tracked sample
    np.testing.assert_array_equal(batch.positions[0], crowd.pos[0, src])
    expected = np.zeros((8, 2))
    expected[4:] = (crowd.pos[0, 4:8] - crowd.pos[0, 3:7]) / env.recording.dt
    np.testing.assert_array_equal(batch.velocities[0], expected)
