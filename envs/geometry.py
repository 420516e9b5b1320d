"""Vectorised geometry for episode sampling: clearance lookups and segment distances."""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from thor_sim.world.layout import Layout


def point_segment_distances(points: np.ndarray, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """(N, S) distance [m] from each point (N, 2) to each segment starts→ends (S, 2)."""
    seg = ends - starts  # (S, 2)
    length2 = np.maximum(np.einsum("sk,sk->s", seg, seg), 1e-18)
    rel = points[:, None, :] - starts[None]  # (N, S, 2)
    t = np.clip(np.einsum("nsk,sk->ns", rel, seg) / length2, 0.0, 1.0)
    diff = rel - t[..., None] * seg
    return np.sqrt(np.einsum("nsk,nsk->ns", diff, diff))


def segment_distances(a0: np.ndarray, a1: np.ndarray, b0: np.ndarray, b1: np.ndarray) -> np.ndarray:
    """(C, E) distance [m] between segments a0→a1 (C, 2) and b0→b1 (E, 2); 0 where they cross."""
    d = np.minimum(
        np.minimum(point_segment_distances(a0, b0, b1), point_segment_distances(a1, b0, b1)),
        np.minimum(point_segment_distances(b0, a0, a1).T, point_segment_distances(b1, a0, a1).T),
    )

    def cross(o: np.ndarray, p: np.ndarray, q: np.ndarray) -> np.ndarray:
        return (p[..., 0] - o[..., 0]) * (q[..., 1] - o[..., 1]) - (p[..., 1] - o[..., 1]) * (
            q[..., 0] - o[..., 0]
        )

    A0, A1 = a0[:, None], a1[:, None]
    B0, B1 = b0[None], b1[None]
    crosses = (cross(A0, A1, B0) * cross(A0, A1, B1) < 0) & (
        cross(B0, B1, A0) * cross(B0, B1, A1) < 0
    )
    return np.where(crosses, 0.0, d)


@dataclass(frozen=True, eq=False)
class ClearanceGrid:
    """Signed clearance [m] to walls and obstacles sampled on a regular grid.

    ``free(points, clearance)`` is conservative: a point counts as free only when the
    clearance at its grid cell's centre minus half the cell diagonal reaches ``clearance``
    (clearance is 1-Lipschitz, so the true clearance is at least that).
    """

    origin: np.ndarray  # (2,) [m] centre of cell (0, 0)
    resolution: float  # [m]
    values: np.ndarray  # (NX, NY) [m]

    @staticmethod
    def build(layout: Layout, resolution: float = 0.05) -> ClearanceGrid:
        """Sample ``layout.clearance`` every ``resolution`` metres over the walls' rectangle."""
        xmin, ymin, xmax, ymax = layout.bounds
        xs = np.arange(xmin, xmax + resolution / 2, resolution)
        ys = np.arange(ymin, ymax + resolution / 2, resolution)
        grid = np.stack(np.meshgrid(xs, ys, indexing="ij"), axis=-1).reshape(-1, 2)
        values = np.concatenate(
            [layout.clearance(chunk) for chunk in np.array_split(grid, max(1, len(grid) // 4096))]
        ).reshape(len(xs), len(ys))
        return ClearanceGrid(np.array([xmin, ymin]), float(resolution), values)

    def free(self, points: np.ndarray, clearance: float) -> np.ndarray:
        """(N,) bool: points (N, 2) [m] certainly at least ``clearance`` from walls/obstacles."""
        cells = np.rint((points - self.origin) / self.resolution).astype(np.int64)
        nx, ny = self.values.shape
        inside = (cells[:, 0] >= 0) & (cells[:, 0] < nx) & (cells[:, 1] >= 0) & (cells[:, 1] < ny)
        cx = np.clip(cells[:, 0], 0, nx - 1)
        cy = np.clip(cells[:, 1], 0, ny - 1)
        margin = self.resolution * math.sqrt(0.5)
        return inside & (self.values[cx, cy] - margin >= clearance)


def obstacle_edges(layout: Layout) -> tuple[np.ndarray, np.ndarray]:
    """Start and end points (E, 2) of every obstacle polygon edge [m]."""
    starts, ends = [np.zeros((0, 2))], [np.zeros((0, 2))]
    for obstacle in layout.obstacles:
        poly = np.asarray(obstacle.polygon, dtype=np.float64)
        starts.append(poly)
        ends.append(np.roll(poly, -1, axis=0))
    return np.concatenate(starts), np.concatenate(ends)


@functools.lru_cache(maxsize=16)
def layout_geometry(layout: Layout) -> tuple[ClearanceGrid, np.ndarray, np.ndarray]:
    """Cached (clearance grid, obstacle edge starts, obstacle edge ends) of a layout."""
    return (ClearanceGrid.build(layout), *obstacle_edges(layout))
