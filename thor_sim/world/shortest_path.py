"""Single-source shortest path lengths on a CSR graph, compiled (numba).

:func:`dijkstra_lengths` is Dijkstra's algorithm with an indexed binary heap: the same
lengths, bit for bit, as ``scipy.sparse.csgraph.dijkstra(graph, indices=source)``
(the reference; ``tests/test_shortest_path.py``) for a graph with non-negative weights and
no duplicate entries (a ``tocsr()`` of a ``coo_matrix`` sums duplicates). Both finalise
every vertex at the smallest ``length(u) + weight(u, v)`` over its neighbours ``u``
finalised before it, with the same float64 additions; rounding to nearest is monotone, so
the order in which vertices of equal length are taken does not change a length.

That is also why a bucket queue gives the same lengths: with positive weights,
:func:`_buckets` (Dial's algorithm) takes the vertices in buckets of half the smallest
weight, in any order within a bucket: no vertex can shorten another of its own bucket, so
each is finalised at the same smallest sum, without the heap's ordering work (several
times faster on the planner's grids). :func:`dijkstra_lengths` uses it whenever the
weights allow (all positive, at most :data:`MAX_BUCKETS` buckets in flight) and the
binary heap (:func:`_dijkstra`, its reference in ``tests/test_shortest_path.py``) otherwise.
"""

from __future__ import annotations

import numpy as np
from numba import njit

_DONE = -2  # heap position of a finalised vertex
_OUT = -1  # heap position of a vertex not yet reached
MAX_BUCKETS = 1 << 16
"""Largest weight / bucket width for which the bucket queue is used (its ring of buckets)."""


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


@njit(cache=True)
def _buckets(
    indptr: np.ndarray, indices: np.ndarray, weights: np.ndarray, source: int, width: float
) -> np.ndarray:
    """:func:`_dijkstra` with a ring of buckets of ``width`` (at most half the smallest
    weight, > 0) instead of the heap: bucket ``int(length / width)``; a vertex's entries
    in later buckets after it is finalised are skipped."""
    n = indptr.size - 1
    dist = np.full(n, np.inf)
    done = np.zeros(n, dtype=np.bool_)
    ring = int(weights.max() / width) + 3 if weights.size else 3
    head = np.full(ring, -1, dtype=np.int64)  # first entry of each bucket of the ring
    entry_vertex = np.empty(indices.size + 1, dtype=np.int64)  # one per shortening
    entry_next = np.empty(indices.size + 1, dtype=np.int64)
    dist[source] = 0.0
    entry_vertex[0], entry_next[0], head[0] = source, -1, 0
    used, pending, bucket = 1, 1, 0
    while pending > 0:
        slot = bucket % ring
        e = head[slot]
        head[slot] = -1  # nothing enters the bucket being taken (weights >= 2 widths)
        while e != -1:
            pending -= 1
            v = entry_vertex[e]
            e = entry_next[e]
            if done[v]:
                continue
            done[v] = True
            d = dist[v]
            for j in range(indptr[v], indptr[v + 1]):
                u = indices[j]
                if done[u]:
                    continue
                nd = d + weights[j]
                if not nd < dist[u]:
                    continue
                dist[u] = nd
                target = int(nd / width) % ring
                entry_vertex[used], entry_next[used] = u, head[target]
                head[target] = used
                used += 1
                pending += 1
        bucket += 1
    return dist


def dijkstra_lengths(graph: object, source: int) -> np.ndarray:
    """(V,) float64 shortest path lengths from vertex ``source`` of the CSR matrix
    ``graph`` (V, V) (weights ≥ 0, no duplicate entries), inf where unreached: equal to
    ``scipy.sparse.csgraph.dijkstra(graph, indices=source)``."""
    n = graph.shape[0]  # type: ignore[attr-defined]
    if not 0 <= source < n:
        raise ValueError(f"source vertex must be in 0..{n - 1}, got {source}")
    indptr = np.ascontiguousarray(graph.indptr)  # type: ignore[attr-defined]
    indices = np.ascontiguousarray(graph.indices)  # type: ignore[attr-defined]
    weights = np.ascontiguousarray(graph.data, dtype=np.float64)  # type: ignore[attr-defined]
    if weights.size:
        low, high = float(weights.min()), float(weights.max())
        if low > 0 and high / (0.5 * low) <= MAX_BUCKETS:
            return _buckets(indptr, indices, weights, int(source), 0.5 * low)
    return _dijkstra(indptr, indices, weights, int(source))
