"""Precomputed static geometry of a layout: boundary edges, clearance grid, range readings.

:func:`static_map` builds one :class:`StaticMap` per layout and process (cached by
identity, like :func:`thor_sim.world.index.recording_index` for recordings); episode
sampling, the replay world and the observation all read it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from thor_sim.world.cache import by_identity
from thor_sim.world.geometry import cast_rays, polygon_edges, ray_terms, rectangle
from thor_sim.world.layout import Layout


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


@dataclass(frozen=True, eq=False)
class StaticMap:
    """What the walls and obstacles of one layout look like to a robot.

    Attributes:
        layout: the layout.
        edge_starts, edge_ends: (E, 2) [m] boundary segments: the walls' inner faces, then
            every obstacle edge (the same geometry as the physics' static shapes).
        obstacle_starts, obstacle_ends: (O, 2) [m] the obstacle edges only.
        ray_terms: :func:`~thor_sim.world.geometry.ray_terms` of the boundary segments.
    """

    layout: Layout
    edge_starts: np.ndarray
    edge_ends: np.ndarray
    obstacle_starts: np.ndarray
    obstacle_ends: np.ndarray
    ray_terms: tuple[np.ndarray, np.ndarray]
    _grid: list[ClearanceGrid] = field(default_factory=list, repr=False)

    @staticmethod
    def build(layout: Layout) -> StaticMap:
        polygons = [np.asarray(o.polygon, dtype=np.float64) for o in layout.obstacles]
        starts, ends = polygon_edges([rectangle(layout.bounds), *polygons])
        obstacle_starts, obstacle_ends = polygon_edges(polygons)
        terms = ray_terms(starts, ends)
        return StaticMap(layout, starts, ends, obstacle_starts, obstacle_ends, terms)

    @property
    def clearance_grid(self) -> ClearanceGrid:
        """The 5 cm :class:`ClearanceGrid` (built on first use)."""
        if not self._grid:
            self._grid.append(ClearanceGrid.build(self.layout))
        return self._grid[0]

    def ray_distances(self, origin: np.ndarray, angles: np.ndarray, max_range: float) -> np.ndarray:
        """Distance (R,) [m] along each world-frame ray ``angles`` (R,) [rad] from ``origin``
        (2,) to the first wall/obstacle boundary; ``max_range`` where nothing is hit."""
        return cast_rays(origin, angles, self.edge_starts, self.ray_terms, max_range)


@by_identity
def static_map(layout: Layout) -> StaticMap:
    """The :class:`StaticMap` of ``layout`` (one per layout and process)."""
    return StaticMap.build(layout)
