"""An occupancy grid placed in the world and the :class:`GridLayout` built from it.

Horizontal runs of blocked cells are merged with identical runs in the rows below into
axis-aligned rectangles (one :class:`~thor_sim.world.layout.Obstacle` each); the layout's
walls are the map's bounding box.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Final

import numpy as np

from thor_sim.data.errors import DataError, fmt_num
from thor_sim.limits import MAX_OBSTACLES
from thor_sim.world.layout import Layout, Obstacle

logger = logging.getLogger(__name__)

_CHUNK: Final[int] = 2_000_000
"""Largest (points x rectangles) block evaluated at once by the grid clearance."""


def cell_rectangles(blocked: np.ndarray) -> list[tuple[int, int, int, int]]:
    """Cover the True cells of ``blocked`` (H, W) with disjoint rectangles.

    Each row's maximal horizontal runs are extended down through the following rows while
    the same run (same first and last column) is there. Returns ``(row0, col0, row1, col1)``
    half-open in image indices (row 0 = the image's top row), ordered by (row0, col0).
    """
    blocked = np.asarray(blocked, dtype=bool)
    height, width = blocked.shape
    padded = np.zeros((height, width + 2), dtype=np.int8)
    padded[:, 1:-1] = blocked
    change = np.diff(padded, axis=1)  # +1 at a run start, -1 one past its end
    open_runs: dict[tuple[int, int], int] = {}  # (c0, c1) -> first row
    done: list[tuple[int, int, int, int]] = []
    for r in range(height):
        starts = np.flatnonzero(change[r] == 1)
        ends = np.flatnonzero(change[r] == -1)
        runs = set(zip(starts.tolist(), ends.tolist(), strict=True))
        for run in [k for k in open_runs if k not in runs]:
            done.append((open_runs.pop(run), run[0], r, run[1]))
        for run in runs:
            open_runs.setdefault(run, r)
    done.extend((r0, c0, height, c1) for (c0, c1), r0 in open_runs.items())
    return sorted(done)


def count_rectangles(blocked: np.ndarray, stop_above: int | None = None) -> tuple[int, bool]:
    """How many rectangles :func:`cell_rectangles` gives for ``blocked`` (H, W), counted
    without building them (vectorised, O(H·W), a block of rows at a time): a row's run
    starts a new rectangle unless the row above holds the same run, i.e. the two rows
    agree from the cell before the run to the cell after it.

    Returns ``(count, complete)``; with ``stop_above`` the count stops after the first
    block of rows that takes it past that number (``complete`` False: a lower bound).
    """
    blocked = np.asarray(blocked, dtype=bool)
    height, width = blocked.shape
    total = 0
    step = max(1, _CHUNK // (width + 2))
    for a in range(0, height, step):
        b = min(height, a + step)
        first = max(a - 1, 0)  # the row above the block, when there is one
        padded = np.zeros((b - first, width + 2), dtype=np.int8)
        padded[:, 1:-1] = blocked[first:b]
        change = np.diff(padded, axis=1)
        rows, c0 = np.nonzero(change == 1)  # run of row r covers padded columns c0+1..c1
        _, c1 = np.nonzero(change == -1)
        differs = np.zeros((len(padded), width + 3), dtype=np.int32)
        np.cumsum(padded[1:] != padded[:-1], axis=1, out=differs[1:, 1:])
        own = rows >= a - first  # the block's rows (not the row above it)
        later = own & (rows > 0)
        r, lo, hi = rows[later], c0[later], c1[later]
        same_above = differs[r, hi + 2] == differs[r, lo]  # padded columns lo..hi+1 agree
        total += int(np.count_nonzero(own) - np.count_nonzero(same_above))
        if stop_above is not None and total > stop_above and b < height:
            return total, False
    return total, True


# --------------------------------------------------------------------------- grid layout
@dataclass(frozen=True)
class GridFrame:
    """Where an occupancy grid lies in the world.

    Attributes:
        x0, y0: world position [m] of the lower-left corner of the image's bottom-left cell.
        resolution: cell size [m].
        blocked: (H, W) bool, row 0 = the image's top row; True = occupied or unknown.
    """

    x0: float
    y0: float
    resolution: float
    blocked: np.ndarray

    def cell_bounds(self, row0: int, col0: int, row1: int, col1: int) -> tuple[float, ...]:
        """World rectangle (xmin, ymin, xmax, ymax) [m] of image cells rows row0..row1-1,
        columns col0..col1-1."""
        h, res = self.blocked.shape[0], self.resolution
        return (
            self.x0 + col0 * res,
            self.y0 + (h - row1) * res,
            self.x0 + col1 * res,
            self.y0 + (h - row0) * res,
        )

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """The map's bounding box (xmin, ymin, xmax, ymax) [m]."""
        h, w = self.blocked.shape
        return self.cell_bounds(0, 0, h, w)  # type: ignore[return-value]

    def cell_of(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(row, col, inside-map) (N,) of world points (N, 2) [m]."""
        h, w = self.blocked.shape
        col = np.floor((points[:, 0] - self.x0) / self.resolution)
        up = np.floor((points[:, 1] - self.y0) / self.resolution)
        inside = (col >= 0) & (col < w) & (up >= 0) & (up < h)
        col = np.clip(col, 0, w - 1).astype(np.int64)
        row = (h - 1 - np.clip(up, 0, h - 1)).astype(np.int64)
        return row, col, inside


@dataclass(frozen=True, eq=False)
class GridLayout(Layout):
    """A :class:`Layout` whose obstacles are the merged rectangles of an occupancy grid.

    Geometry queries use the rectangles directly (vectorised) instead of the general
    polygon code: ``clearance`` is the signed distance to the nearest rectangle or wall
    (exact outside obstacles; inside, minus the depth in the deepest containing
    rectangle) and ``inside_obstacle`` a cell lookup (True for points in a blocked cell).
    """

    frame: GridFrame | None = None

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.frame is None:
            raise DataError(f"GridLayout {self.name!r} needs its grid frame")
        rects = np.array(
            [
                [
                    o.polygon[:, 0].min(),
                    o.polygon[:, 1].min(),
                    o.polygon[:, 0].max(),
                    o.polygon[:, 1].max(),
                ]
                for o in self.obstacles
            ],
            dtype=np.float64,
        ).reshape(-1, 4)
        object.__setattr__(self, "_rects", rects)

    @property
    def rectangles(self) -> np.ndarray:
        """(R, 4) obstacle rectangles (xmin, ymin, xmax, ymax) [m]."""
        return self._rects  # type: ignore[attr-defined,no-any-return]

    def inside_obstacle(self, points: np.ndarray) -> np.ndarray:
        pts = np.atleast_2d(np.asarray(points, dtype=np.float64))
        assert self.frame is not None
        row, col, inside = self.frame.cell_of(pts)
        return inside & self.frame.blocked[row, col]

    def clearance(self, points: np.ndarray) -> np.ndarray:
        pts = np.atleast_2d(np.asarray(points, dtype=np.float64))
        x0, y0, x1, y1 = self.bounds
        wall = np.minimum.reduce([pts[:, 0] - x0, x1 - pts[:, 0], pts[:, 1] - y0, y1 - pts[:, 1]])
        rects = self.rectangles
        if not len(rects):
            return wall
        out = np.empty(len(pts))
        step = max(1, _CHUNK // len(rects))
        for a in range(0, len(pts), step):
            p = pts[a : a + step]
            dx = np.maximum(rects[None, :, 0] - p[:, None, 0], p[:, None, 0] - rects[None, :, 2])
            dy = np.maximum(rects[None, :, 1] - p[:, None, 1], p[:, None, 1] - rects[None, :, 3])
            outside = np.hypot(np.maximum(dx, 0.0), np.maximum(dy, 0.0))
            sdf = outside + np.minimum(np.maximum(dx, dy), 0.0)
            out[a : a + step] = sdf.min(axis=1)
        return np.minimum(wall, out)


def grid_layout(name: str, frame: GridFrame) -> GridLayout:
    """The layout of an occupancy grid: walls = the map's bounding box, one rectangle
    obstacle ``occupied_<k>`` per merged block of blocked cells (at most
    :data:`~thor_sim.limits.MAX_OBSTACLES`, counted before they are built)."""
    n_rects, complete = count_rectangles(frame.blocked, stop_above=MAX_OBSTACLES)
    if n_rects > MAX_OBSTACLES:
        h, w = frame.blocked.shape
        raise DataError(
            f"map {name!r}: its {w} x {h} cells ({int(frame.blocked.sum())} blocked) make "
            f"{'' if complete else 'more than '}{n_rects if complete else MAX_OBSTACLES} "
            f"obstacle rectangles; at most {MAX_OBSTACLES} are allowed "
            "(thor_sim.limits.MAX_OBSTACLES): clean the map (isolated or noisy cells) or lower "
            "its resolution"
        )
    rects = cell_rectangles(frame.blocked)
    obstacles = []
    for k, (r0, c0, r1, c1) in enumerate(rects):
        xa, ya, xb, yb = frame.cell_bounds(r0, c0, r1, c1)
        polygon = np.array([[xa, ya], [xb, ya], [xb, yb], [xa, yb]], dtype=np.float64)
        obstacles.append(Obstacle(name=f"occupied_{k}", kind="occupied", polygon=polygon))
    logger.info(
        "map %r: %dx%d cells of %s m, %d blocked, %d obstacle rectangles",
        name,
        frame.blocked.shape[1],
        frame.blocked.shape[0],
        fmt_num(frame.resolution),
        int(frame.blocked.sum()),
        len(obstacles),
    )
    return GridLayout(
        name=name, bounds=frame.bounds, obstacles=tuple(obstacles), stations=(), frame=frame
    )
