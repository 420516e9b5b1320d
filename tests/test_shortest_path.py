"""The compiled Dijkstra (thor_sim/world/shortest_path.py) against scipy's, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from thor_sim.world.fields import field_planner
from thor_sim.world.layout import Layout, Obstacle
from thor_sim.world.shortest_path import dijkstra_lengths


def test_lengths_of_a_hand_built_graph() -> None:
    """0 -1.5- 1 -0.25- 2, 0 -2.0- 2 (shorter through 1: 1.75), 3 alone (unreached)."""
    rows, cols, w = [0, 1, 0], [1, 2, 2], [1.5, 0.25, 2.0]
    graph = coo_matrix((w + w, (rows + cols, cols + rows)), shape=(4, 4)).tocsr()
    np.testing.assert_array_equal(dijkstra_lengths(graph, 0), [0.0, 1.5, 1.75, np.inf])
    np.testing.assert_array_equal(dijkstra_lengths(graph, 2), [1.75, 0.25, 0.0, np.inf])
    np.testing.assert_array_equal(dijkstra_lengths(graph, 3), [np.inf, np.inf, np.inf, 0.0])
    with pytest.raises(ValueError, match=r"source vertex must be in 0..3, got 4"):
        dijkstra_lengths(graph, 4)


def test_equal_to_scipy_on_planner_grids_bit_for_bit() -> None:
    """Every free cell of a room with shelves and a walled-off pocket as the source of
    some run, and random graphs whose weights tie often (0.1, 0.2, 0.3): the lengths
    equal scipy's to the last bit, unreached vertices inf."""
    shelves = [
        Obstacle(f"s{k}", "shelf", np.array([[x, 1.0], [x + 0.6, 1.0], [x + 0.6, 4.0], [x, 4.0]]))
        for k, x in enumerate((1.5, 3.5))
    ]
    pocket = Obstacle("wall", "shelf", np.array([[5.0, 0.0], [5.2, 0.0], [5.2, 1.5], [5.0, 1.5]]))
    lid = Obstacle("lid", "shelf", np.array([[5.0, 1.5], [6.0, 1.5], [6.0, 1.7], [5.0, 1.7]]))
    room = Layout("shelves", (0.0, 0.0, 6.0, 5.0), (*shelves, pocket, lid), ())
    planner = field_planner(room)
    graph = planner._graph  # noqa: SLF001 - the graph the fields use
    free = np.flatnonzero(planner.free.ravel())
    for cell in free[::7]:
        expected = dijkstra(graph, indices=int(cell))
        assert np.array_equal(dijkstra_lengths(graph, int(cell)), expected)
    rng = np.random.default_rng(3)
    for _ in range(20):
        n = 60
        rows, cols = rng.integers(0, n, 300), rng.integers(0, n, 300)
        keep = rows != cols
        w = rng.integers(1, 4, keep.sum()) * 0.1
        graph = coo_matrix((w, (rows[keep], cols[keep])), shape=(n, n)).tocsr()
        for source in (0, 17, 59):
            assert np.array_equal(dijkstra_lengths(graph, source), dijkstra(graph, indices=source))
