"""Plane geometry on numpy arrays: polygons, segments, rays (the one geometry module).

Polygons are (V, 2) vertex arrays, not closed (edge i runs from vertex i to vertex
(i + 1) mod V). Segments are given as start and end arrays (E, 2). Units: metres.
Nothing here knows about layouts or recordings; :mod:`thor_sim.world.layout` and
:mod:`thor_sim.world.static_map` build on it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numba import njit


def signed_area(polygon: np.ndarray) -> float:
    """Shoelace signed area of a (V, 2) polygon [m²]; positive when counter-clockwise."""
    x, y = polygon[:, 0], polygon[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def is_convex(polygon: np.ndarray) -> bool:
    """True when every corner of the (V, 2) polygon turns the same way (collinear allowed)."""
    edges = np.roll(polygon, -1, axis=0) - polygon
    cross = edges[:, 0] * np.roll(edges[:, 1], -1) - edges[:, 1] * np.roll(edges[:, 0], -1)
    return bool(np.all(cross >= 0) or np.all(cross <= 0))


def convex_parts(polygon: np.ndarray) -> list[np.ndarray]:
    """Split a simple polygon (V, 2) into convex pieces: itself if convex, else ear-clipped triangles."""
    poly = np.asarray(polygon, dtype=np.float64)
    if is_convex(poly):
        return [poly]
    if signed_area(poly) < 0:
        poly = poly[::-1]
    remaining = list(range(len(poly)))
    triangles: list[np.ndarray] = []

    def cross(o: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
        return float((a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]))

    while len(remaining) > 3:
        n = len(remaining)
        for i in range(n):
            ia, ib, ic = remaining[i - 1], remaining[i], remaining[(i + 1) % n]
            a, b, c = poly[ia], poly[ib], poly[ic]
            if cross(a, b, c) <= 0:
                continue  # reflex or degenerate corner
            inside = any(
                cross(a, b, poly[j]) >= 0
                and cross(b, c, poly[j]) >= 0
                and cross(c, a, poly[j]) >= 0
                for j in remaining
                if j not in (ia, ib, ic)
            )
            if not inside:
                triangles.append(poly[[ia, ib, ic]])
                del remaining[i]
                break
        else:
            raise ValueError("polygon is not simple: no ear found while triangulating")
    triangles.append(poly[remaining])
    return triangles


def rectangle(bounds: tuple[float, float, float, float]) -> np.ndarray:
    """The (4, 2) counter-clockwise corners of the box (xmin, ymin, xmax, ymax)."""
    x0, y0, x1, y1 = bounds
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=np.float64)


def polygon_edges(polygons: Sequence[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Start and end points (E, 2) of every edge of the polygons, in order [m]."""
    if not polygons:
        return np.zeros((0, 2)), np.zeros((0, 2))
    polys = [np.asarray(p, dtype=np.float64) for p in polygons]
    return np.concatenate(polys), np.concatenate([np.roll(p, -1, axis=0) for p in polys])


def _cross(o: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """z of (a - o) × (b - o), broadcasting over leading axes of (..., 2)."""
    return (a[..., 0] - o[..., 0]) * (b[..., 1] - o[..., 1]) - (a[..., 1] - o[..., 1]) * (
        b[..., 0] - o[..., 0]
    )


def segments_intersect(
    p1: np.ndarray, p2: np.ndarray, q1: np.ndarray, q2: np.ndarray
) -> np.ndarray:
    """Do segments p1-p2 and q1-q2 touch or cross? Broadcasts over leading axes of (..., 2)."""

    def on_segment(o: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        return (
            (np.minimum(o[..., 0], a[..., 0]) <= b[..., 0] + 1e-12)
            & (b[..., 0] <= np.maximum(o[..., 0], a[..., 0]) + 1e-12)
            & (np.minimum(o[..., 1], a[..., 1]) <= b[..., 1] + 1e-12)
            & (b[..., 1] <= np.maximum(o[..., 1], a[..., 1]) + 1e-12)
        )

    d1, d2 = _cross(q1, q2, p1), _cross(q1, q2, p2)
    d3, d4 = _cross(p1, p2, q1), _cross(p1, p2, q2)
    eps = 1e-12
    proper = (d1 * d2 < -eps) & (d3 * d4 < -eps)
    touch = (
        ((np.abs(d1) <= eps) & on_segment(q1, q2, p1))
        | ((np.abs(d2) <= eps) & on_segment(q1, q2, p2))
        | ((np.abs(d3) <= eps) & on_segment(p1, p2, q1))
        | ((np.abs(d4) <= eps) & on_segment(p1, p2, q2))
    )
    return proper | touch


def self_intersection(polygon: np.ndarray) -> tuple[int, int] | None:
    """The first pair of non-adjacent crossing edges (i, j) of a (V, 2) polygon, or None."""
    v = len(polygon)
    a, b = polygon, np.roll(polygon, -1, axis=0)
    i, j = np.triu_indices(v, k=1)
    adjacent = (j == i + 1) | ((i == 0) & (j == v - 1))
    i, j = i[~adjacent], j[~adjacent]
    hits = segments_intersect(a[i], b[i], a[j], b[j])
    if not np.any(hits):
        return None
    k = int(np.argmax(hits))
    return int(i[k]), int(j[k])


def points_in_polygon(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """Even-odd test: (N,) bool, True for points strictly inside the (V, 2) polygon."""
    pts = np.atleast_2d(points)
    x, y = pts[:, 0:1], pts[:, 1:2]
    ax, ay = polygon[:, 0], polygon[:, 1]
    bx, by = np.roll(ax, -1), np.roll(ay, -1)
    straddle = (ay > y) != (by > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_cross = ax + (y - ay) * (bx - ax) / (by - ay)
    return np.count_nonzero(straddle & (x < x_cross), axis=1) % 2 == 1


def polygons_overlap(a: np.ndarray, b: np.ndarray) -> bool:
    """Do two simple polygons share interior points or cross (touching edges count)?"""
    if np.any(points_in_polygon(a, b)) or np.any(points_in_polygon(b, a)):
        return True
    a1, a2 = a[:, None], np.roll(a, -1, axis=0)[:, None]
    b1, b2 = b[None], np.roll(b, -1, axis=0)[None]
    return bool(np.any(segments_intersect(a1, a2, b1, b2)))


def point_segment_distances(points: np.ndarray, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """(N, S) distance [m] from each point (N, 2) to each segment starts→ends (S, 2)."""
    # x and y components as separate (N, S) arrays: the same products and sums in the
    # same order as the (N, S, 2) einsum form, two to three times faster.
    seg = ends - starts  # (S, 2)
    sx, sy = seg[:, 0], seg[:, 1]
    length2 = np.maximum(sx * sx + sy * sy, 1e-18)
    rx = points[:, 0, None] - starts[:, 0]  # (N, S)
    ry = points[:, 1, None] - starts[:, 1]
    t = np.minimum(np.maximum((rx * sx + ry * sy) / length2, 0.0), 1.0)
    dx = rx - t * sx
    dy = ry - t * sy
    return np.sqrt(dx * dx + dy * dy)


@njit(cache=True)
def segments_near_points(
    points: np.ndarray, starts: np.ndarray, ends: np.ndarray, radius: float
) -> np.ndarray:
    """(S,) bool: does any point (N, 2) lie closer than ``radius`` [m] to segment
    starts→ends (S, 2)? ``(point_segment_distances(points, starts, ends) < radius).any(0)``
    with the same arithmetic, compiled, stopping at the first near point."""
    out = np.zeros(starts.shape[0], dtype=np.bool_)
    for j in range(starts.shape[0]):
        sx, sy = ends[j, 0] - starts[j, 0], ends[j, 1] - starts[j, 1]
        length2 = max(sx * sx + sy * sy, 1e-18)
        for i in range(points.shape[0]):
            rx, ry = points[i, 0] - starts[j, 0], points[i, 1] - starts[j, 1]
            t = min(max((rx * sx + ry * sy) / length2, 0.0), 1.0)
            dx, dy = rx - t * sx, ry - t * sy
            if math.sqrt(dx * dx + dy * dy) < radius:
                out[j] = True
                break
    return out


def distance_to_segments(points: np.ndarray, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """(N,) distance [m] from each of (N, 2) points to the nearest of E segments (E, 2)-(E, 2)."""
    return point_segment_distances(np.atleast_2d(points), starts, ends).min(axis=1)


def segment_distances(a0: np.ndarray, a1: np.ndarray, b0: np.ndarray, b1: np.ndarray) -> np.ndarray:
    """(C, E) distance [m] between segments a0→a1 (C, 2) and b0→b1 (E, 2); 0 where they cross."""
    # The four point-to-segment distances in two calls (both ends of each side stacked):
    # the same values, half the array operations.
    c, e = len(a0), len(b0)
    ends_a = point_segment_distances(np.concatenate([a0, a1]), b0, b1)  # (2C, E)
    ends_b = point_segment_distances(np.concatenate([b0, b1]), a0, a1)  # (2E, C)
    d = np.minimum(np.minimum(ends_a[:c], ends_a[c:]), np.minimum(ends_b[:e], ends_b[e:]).T)
    A0, A1 = a0[:, None], a1[:, None]
    B0, B1 = b0[None], b1[None]
    crosses = (_cross(A0, A1, B0) * _cross(A0, A1, B1) < 0) & (
        _cross(B0, B1, A0) * _cross(B0, B1, A1) < 0
    )
    return np.where(crosses, 0.0, d)


def ray_terms(starts: np.ndarray, ends: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-segment terms of :func:`cast_rays`: normals (2, E) with v·n = v × e, and
    offsets (E,) = start × e, for segments starts→ends (E, 2)."""
    e = ends - starts
    return np.stack([e[:, 1], -e[:, 0]]), starts[:, 0] * e[:, 1] - starts[:, 1] * e[:, 0]


@njit(cache=True)
def cast_fan(
    ox: float,
    oy: float,
    angles: np.ndarray,
    heading: float,
    nx: np.ndarray,
    ny: np.ndarray,
    offset: np.ndarray,
    sx: np.ndarray,
    sy: np.ndarray,
    max_range: float,
    out: np.ndarray,
) -> None:
    """Compiled ray casting: ``out[i]`` = distance [m] along ray ``angles[i] + heading``
    [rad] from ``(ox, oy)`` [m] to the first of E segments (starts ``sx``, ``sy``, normals
    ``nx``, ``ny`` and offsets of :func:`ray_terms`, each (E,) float64), ``max_range``
    where nothing is hit. ``out`` (R,) may be float32 (the distance is rounded once)."""
    for i in range(angles.shape[0]):
        a = angles[i] + heading
        dx = math.cos(a)
        dy = math.sin(a)
        best = max_range
        # Ray o + t d meets edge s + u e where t = (s × e - o × e) / (d × e) and
        # u = ((s - o) × d) / (d × e); a hit needs t >= 0 and 0 <= u <= 1.
        for j in range(nx.shape[0]):
            denom = dx * nx[j] + dy * ny[j]  # d × e
            if denom == 0.0:  # parallel: no hit
                continue
            t = (offset[j] - (ox * nx[j] + oy * ny[j])) / denom
            if t >= 0.0 and t < best:
                u = (dy * (sx[j] - ox) - dx * (sy[j] - oy)) / denom
                if abs(u - 0.5) <= 0.5:
                    best = t
        out[i] = best


def cast_rays(
    origin: np.ndarray,
    angles: np.ndarray,
    starts: np.ndarray,
    terms: tuple[np.ndarray, np.ndarray],
    max_range: float,
) -> np.ndarray:
    """Distance (R,) [m] along each ray ``angles`` (R,) [rad] from ``origin`` (2,) to the
    first segment (``starts`` (E, 2) and their :func:`ray_terms`); ``max_range`` where
    nothing is hit. Exact ray–segment intersection (:func:`cast_fan`)."""
    caster = RayCaster(starts, terms, np.asarray(angles, dtype=np.float64), max_range)
    x, y = np.asarray(origin, dtype=np.float64).tolist()
    out = np.empty(len(caster.angles))
    caster.cast_into(x, y, 0.0, out)
    return out


class RayCaster:
    """A fixed fan of rays ``angles`` (R,) [rad] (relative to a heading) against fixed
    segments ``starts`` (E, 2) with their :func:`ray_terms`, cast by :func:`cast_fan`."""

    def __init__(
        self,
        starts: np.ndarray,
        terms: tuple[np.ndarray, np.ndarray],
        angles: np.ndarray,
        max_range: float,
    ) -> None:
        normal, offset = terms
        self._nx = np.ascontiguousarray(normal[0], dtype=np.float64)
        self._ny = np.ascontiguousarray(normal[1], dtype=np.float64)
        self._offset = np.ascontiguousarray(offset, dtype=np.float64)
        self._sx = np.ascontiguousarray(starts[:, 0], dtype=np.float64)
        self._sy = np.ascontiguousarray(starts[:, 1], dtype=np.float64)
        self.angles = np.ascontiguousarray(angles, dtype=np.float64)
        self.max_range = float(max_range)
        self.walls = np.stack([self._nx, self._ny, self._offset, self._sx, self._sy])
        """(5, E) the segments as one array for kernels calling :func:`cast_fan`: normals
        x, y, offsets, starts x, y."""

    def cast(self, origin: np.ndarray, heading: float) -> np.ndarray:
        """Distance (R,) [m] along each ray from ``origin`` (2,) [m] with the fan turned
        by ``heading`` [rad]: ``cast_rays(origin, angles + heading, ...)``."""
        out = np.empty(len(self.angles))
        x, y = np.asarray(origin, dtype=np.float64).tolist()
        self.cast_into(x, y, float(heading), out)
        return out

    def cast_into(self, x: float, y: float, heading: float, out: np.ndarray) -> None:
        """:meth:`cast` from ``(x, y)`` [m] into ``out`` (R,) (float64 or float32)."""
        cast_fan(
            x,
            y,
            self.angles,
            heading,
            self._nx,
            self._ny,
            self._offset,
            self._sx,
            self._sy,
            self.max_range,
            out,
        )
