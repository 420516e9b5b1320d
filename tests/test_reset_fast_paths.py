"""The reset path's compiled pieces against their references, bit for bit: the bucket-queue
Dijkstra (thor_sim/world/shortest_path.py) against the binary heap and scipy, and a goal's
field arrays in one pass (thor_sim/world/goal_field.py) against their numpy formulation."""

from __future__ import annotations

import numpy as np
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from envs.sources import get_layout
from thor_sim.world import shortest_path
from thor_sim.world.fields import _static_coefficients, field_planner, layout_key, planning_fields
from thor_sim.world.goal_field import goal_arrays, goal_arrays_numpy
from thor_sim.world.layout import Layout, Obstacle
from thor_sim.world.shortest_path import _buckets, _dijkstra, dijkstra_lengths


def _csr(graph):
    return graph.indptr, graph.indices, graph.data.astype(np.float64)


def test_buckets_equal_the_heap_and_scipy_on_the_builtin_grid() -> None:
    """Every 41st free cell of the built-in layout's planning grid as the source."""
    planner = field_planner(get_layout(None, None))
    indptr, indices, weights = _csr(planner._graph)
    width = 0.5 * float(weights.min())
    sources = np.flatnonzero(planner.free.ravel())[::41]
    assert len(sources) > 100
    for source in sources:
        got = _buckets(indptr, indices, weights, int(source), width)
        assert np.array_equal(got, _dijkstra(indptr, indices, weights, int(source)))
        assert np.array_equal(got, dijkstra_lengths(planner._graph, int(source)))
    assert np.array_equal(got, dijkstra(planner._graph, indices=int(sources[-1])))


def test_buckets_equal_the_heap_on_random_graphs_of_spread_weights() -> None:
    """Weights from 0.05 to 12 (a ring of ~480 buckets), ties (multiples of 0.05) and
    unreached vertices."""
    rng = np.random.default_rng(11)
    for _ in range(30):
        n = 80
        rows, cols = rng.integers(0, n, 320), rng.integers(0, n, 320)
        keep = rows != cols
        w = np.where(rng.random(keep.sum()) < 0.5, rng.integers(1, 240, keep.sum()) * 0.05, 0.0)
        w = w + (w == 0) * rng.uniform(0.05, 12.0, keep.sum())
        graph = coo_matrix((w, (rows[keep], cols[keep])), shape=(n, n)).tocsr()
        indptr, indices, weights = _csr(graph)
        for source in (0, 33, 79):
            got = _buckets(indptr, indices, weights, source, 0.5 * float(weights.min()))
            assert np.array_equal(got, _dijkstra(indptr, indices, weights, source))
            assert np.array_equal(got, dijkstra(graph, indices=source))
    assert not np.isfinite(got).all()  # some vertices unreached


def test_zero_weights_or_too_many_buckets_take_the_heap(monkeypatch) -> None:
    calls = []
    monkeypatch.setattr(shortest_path, "_buckets", lambda *a: calls.append(a) or None)
    zero = coo_matrix(([0.0, 1.0], ([0, 1], [1, 2])), shape=(3, 3)).tocsr()
    np.testing.assert_array_equal(dijkstra_lengths(zero, 0), [0.0, 0.0, 1.0])
    spread = coo_matrix(([1e-6, 1.0], ([0, 1], [1, 2])), shape=(3, 3)).tocsr()
    np.testing.assert_array_equal(dijkstra_lengths(spread, 0), [0.0, 1e-6, 1.0 + 1e-6])
    assert calls == []
    dijkstra_lengths(coo_matrix(([0.5, 1.0], ([0, 1], [1, 2])), shape=(3, 3)).tocsr(), 0)
    assert len(calls) == 1


def test_goal_arrays_equal_their_numpy_formulation() -> None:
    """Goals on the built-in layout (every cell reached from the open floor, cells inside
    shelves filled) and in a walled-off pocket (most cells filled from the pocket)."""
    pocket = Obstacle("wall", "shelf", np.array([[8.0, 0.0], [8.2, 0.0], [8.2, 2.0], [8.0, 2.0]]))
    lid = Obstacle("lid", "shelf", np.array([[8.0, 2.0], [10.0, 2.0], [10.0, 2.2], [8.0, 2.2]]))
    room = Layout("pocket", (0.0, 0.0, 10.0, 10.0), (pocket, lid), ())
    builtin = get_layout(None, None)
    cases = [(builtin, g) for g in ([2.0, 2.0], [9.0, 3.5], [15.0, 6.0])]
    cases += [(room, g) for g in ([9.0, 1.0], [2.0, 8.0])]
    filled = 0
    for layout, goal in cases:
        planner = field_planner(layout)
        key = (layout_key(layout), planner.config)
        cell = planner._free_cell(np.array(goal))
        dist = dijkstra(planner._graph, indices=cell).reshape(planner.nx, planner.ny)
        reached = np.isfinite(dist)
        filled += int((~reached).sum())
        gap, (jx, jy) = ndimage.distance_transform_edt(~reached, return_indices=True)
        static = _static_coefficients(key, planner)
        values = np.empty((planner.nx, planner.ny, 2))
        coefficients = np.empty(static.shape[:2] + (2,))
        clearance = planner.clearance_grid
        goal_arrays(dist, gap, jx, jy, 2.0, 0.1, clearance, static, values, coefficients)
        want_values, want_coefficients = goal_arrays_numpy(
            dist, gap, jx, jy, 2.0, 0.1, clearance, static
        )
        assert values.tobytes() == want_values.tobytes()
        assert coefficients.tobytes() == want_coefficients.tobytes()
        fields = planning_fields(layout, np.array(goal)).field
        assert fields.values.tobytes() == want_values.tobytes()
        assert fields.coefficients.tobytes() == want_coefficients.tobytes()
    assert filled > 1000


def test_route_checks_keep_the_candidates_numpy_keeps() -> None:
    """Random candidate routes in the built-in layout against its obstacle edges and a
    crowd at the start: the first ``need`` valid ones, for several ``need`` (all, a few,
    none), with and without people."""
    from envs.sampling_kernels import first_valid_routes, valid_routes_numpy
    from thor_sim.world.static_map import static_map

    layout = get_layout(None, None)
    statics = static_map(layout)
    e0, e1 = statics.obstacle_starts, statics.obstacle_ends
    xmin, ymin, xmax, ymax = layout.bounds
    rng = np.random.default_rng(4)
    kept = 0
    for trial in range(40):
        starts = rng.uniform((xmin, ymin), (xmax, ymax), (256, 2))
        goals = rng.uniform((xmin, ymin), (xmax, ymax), (256, 2))
        chosen = np.flatnonzero(rng.random(256) < 0.6)
        present = rng.uniform((xmin, ymin), (xmax, ymax), (int(rng.integers(0, 300)), 2))
        if trial % 5 == 0:
            present = np.zeros((0, 2))
        for need in (256, 16, 3, 0):
            got = first_valid_routes(starts, goals, chosen, present, 1.6, e0, e1, 0.35, need)
            want = valid_routes_numpy(starts, goals, chosen, present, 1.6, e0, e1, 0.35, need)
            assert got.tolist() == want.tolist(), (trial, need)
            kept += len(got) if need == 256 else 0
    assert 0 < kept < 40 * 150  # some kept, some refused
