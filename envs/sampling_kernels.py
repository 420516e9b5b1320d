"""The route checks of episode sampling (:mod:`envs.sampling`), compiled.

:func:`first_valid_routes` takes the candidates that passed the cheap checks, in order,
and keeps the first ``need`` whose start keeps ``start_gap`` from every person present and
whose straight line keeps more than ``clearance`` from every obstacle edge, stopping at the
first person or edge that rules a candidate out. Every distance is the one
:func:`valid_routes_numpy` computes (the numpy formulation, the reference of
``tests/test_reset_fast_paths.py``: :func:`numpy.hypot`, whose C ``hypot`` numba calls too,
and :func:`thor_sim.world.geometry.segment_distances`), so the same candidates are kept.

Points and segment ends are (N, 2) float64 [m].
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from thor_sim.world.geometry import segment_distances


@njit(cache=True)
def _point_segment(px: float, py: float, ax: float, ay: float, bx: float, by: float) -> float:
    """Distance [m] from (px, py) to the segment (ax, ay)→(bx, by), as
    :func:`thor_sim.world.geometry.point_segment_distances` computes it."""
    sx, sy = bx - ax, by - ay
    length2 = max(sx * sx + sy * sy, 1e-18)
    rx, ry = px - ax, py - ay
    t = min(max((rx * sx + ry * sy) / length2, 0.0), 1.0)
    dx, dy = rx - t * sx, ry - t * sy
    return math.sqrt(dx * dx + dy * dy)


@njit(cache=True)
def _cross(ox: float, oy: float, ax: float, ay: float, bx: float, by: float) -> float:
    """z of (a − o) × (b − o) (``thor_sim.world.geometry._cross``)."""
    return (ax - ox) * (by - oy) - (ay - oy) * (bx - ox)


@njit(cache=True)
def _clear_of_edges(
    ax: float,
    ay: float,
    bx: float,
    by: float,
    starts: np.ndarray,
    ends: np.ndarray,
    clearance: float,
) -> bool:
    """Is the segment a→b farther than ``clearance`` from every edge starts→ends (E, 2)
    (:func:`~thor_sim.world.geometry.segment_distances`: 0 where they cross)?"""
    for e in range(starts.shape[0]):
        cx, cy, dx, dy = starts[e, 0], starts[e, 1], ends[e, 0], ends[e, 1]
        d = min(
            min(_point_segment(ax, ay, cx, cy, dx, dy), _point_segment(bx, by, cx, cy, dx, dy)),
            min(_point_segment(cx, cy, ax, ay, bx, by), _point_segment(dx, dy, ax, ay, bx, by)),
        )
        crosses = (_cross(ax, ay, bx, by, cx, cy) * _cross(ax, ay, bx, by, dx, dy) < 0) and (
            _cross(cx, cy, dx, dy, ax, ay) * _cross(cx, cy, dx, dy, bx, by) < 0
        )
        if crosses:
            d = 0.0
        if not d > clearance:
            return False
    return True


@njit(cache=True)
def first_valid_routes(
    starts: np.ndarray,
    goals: np.ndarray,
    chosen: np.ndarray,
    present: np.ndarray,
    start_gap: float,
    edge_starts: np.ndarray,
    edge_ends: np.ndarray,
    clearance: float,
    need: int,
) -> np.ndarray:
    """The first ``need`` of the candidate indices ``chosen`` (into ``starts`` and
    ``goals`` (B, 2)) whose start is at least ``start_gap`` [m] from every point of
    ``present`` (M, 2) (M = 0: no check) and whose route is farther than ``clearance`` [m]
    from every edge ``edge_starts`` → ``edge_ends`` (E, 2)."""
    out = np.empty(min(max(need, 0), chosen.size), dtype=np.int64)
    n = 0
    for i in range(chosen.size):
        if n >= need:
            break
        k = chosen[i]
        ax, ay, bx, by = starts[k, 0], starts[k, 1], goals[k, 0], goals[k, 1]
        near = False
        for m in range(present.shape[0]):
            if math.hypot(ax - present[m, 0], ay - present[m, 1]) < start_gap:
                near = True
                break
        if near or not _clear_of_edges(ax, ay, bx, by, edge_starts, edge_ends, clearance):
            continue
        out[n] = k
        n += 1
    return out[:n]


def valid_routes_numpy(
    starts: np.ndarray,
    goals: np.ndarray,
    chosen: np.ndarray,
    present: np.ndarray,
    start_gap: float,
    edge_starts: np.ndarray,
    edge_ends: np.ndarray,
    clearance: float,
    need: int,
) -> np.ndarray:
    """:func:`first_valid_routes` in numpy: every candidate checked against every person
    and edge, then the first ``need`` kept (the reference)."""
    if len(present) and len(chosen):
        diff = starts[chosen, None] - present[None]  # (C, M, 2)
        chosen = chosen[np.hypot(diff[..., 0], diff[..., 1]).min(axis=1) >= start_gap]
    if len(chosen) and len(edge_starts):
        gap = segment_distances(starts[chosen], goals[chosen], edge_starts, edge_ends)
        chosen = chosen[gap.min(axis=1) > clearance]
    return chosen[:need]
