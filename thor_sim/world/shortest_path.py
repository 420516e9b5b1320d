"""Single-source shortest path lengths on a CSR graph, compiled (numba).

:func:`dijkstra_lengths` is Dijkstra's algorithm with an indexed binary heap: the same
lengths, bit for bit, as ``scipy.sparse.csgraph.dijkstra(graph, indices=source)``
(the reference; ``tests/test_shortest_path.py``) for a graph with non-negative weights and
no duplicate entries (a ``tocsr()`` of a ``coo_matrix`` sums duplicates). Both finalise
every vertex at the smallest ``length(u) + weight(u, v)`` over its neighbours ``u``
finalised before it, with the same float64 additions; rounding to nearest is monotone, so
the order in which vertices of equal length are taken does not change a length.
"""

from __future__ import annotations

import numpy as np
from numba import njit

_DONE = -2  # heap position of a finalised vertex
_OUT = -1  # heap position of a vertex not yet reached


@njit(cache=True)
def _dijkstra(
    indptr: np.ndarray, indices: np.ndarray, weights: np.ndarray, source: int
) -> np.ndarray:
    """(V,) shortest path lengths from ``source`` (inf where unreached); see the module
    docstring. ``indptr`` (V + 1,), ``indices`` and ``weights`` (E,) of a CSR matrix."""
    n = indptr.size - 1
    dist = np.full(n, np.inf)
    where = np.full(n, _OUT, dtype=np.int64)  # heap position of each vertex
    heap = np.empty(n, dtype=np.int64)  # vertices, a binary min-heap on key
    key = np.empty(n)
    size = 1
    heap[0] = source
    key[0] = 0.0
    where[source] = 0
    dist[source] = 0.0
    while size > 0:
        v = heap[0]
        d = key[0]
        where[v] = _DONE
        size -= 1
        if size > 0:  # the last vertex sifts down from the root
            last, last_key = heap[size], key[size]
            i = 0
            while True:
                c = 2 * i + 1
                if c >= size:
                    break
                if c + 1 < size and key[c + 1] < key[c]:
                    c += 1
                if not key[c] < last_key:
                    break
                heap[i], key[i] = heap[c], key[c]
                where[heap[i]] = i
                i = c
            heap[i], key[i] = last, last_key
            where[last] = i
        for j in range(indptr[v], indptr[v + 1]):
            u = indices[j]
            at = where[u]
            if at == _DONE:
                continue
            nd = d + weights[j]
            if not nd < dist[u]:
                continue
            dist[u] = nd
            if at == _OUT:
                at = size
                size += 1
            while at > 0:  # sift up to the new key
                parent = (at - 1) >> 1
                if not key[parent] > nd:
                    break
                heap[at], key[at] = heap[parent], key[parent]
                where[heap[at]] = at
                at = parent
            heap[at], key[at] = u, nd
            where[u] = at
    return dist


def dijkstra_lengths(graph: object, source: int) -> np.ndarray:
    """(V,) float64 shortest path lengths from vertex ``source`` of the CSR matrix
    ``graph`` (V, V) (weights ≥ 0, no duplicate entries), inf where unreached: equal to
    ``scipy.sparse.csgraph.dijkstra(graph, indices=source)``."""
    n = graph.shape[0]  # type: ignore[attr-defined]
    if not 0 <= source < n:
        raise ValueError(f"source vertex must be in 0..{n - 1}, got {source}")
    return _dijkstra(
        np.ascontiguousarray(graph.indptr),  # type: ignore[attr-defined]
        np.ascontiguousarray(graph.indices),  # type: ignore[attr-defined]
        np.ascontiguousarray(graph.data, dtype=np.float64),  # type: ignore[attr-defined]
        int(source),
    )
