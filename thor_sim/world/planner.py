"""Paths around the obstacles of a layout: grid Dijkstra with clearance, then string pulling.

The room is rasterised at ``resolution`` [m]; a cell is free when its centre keeps
``clearance`` [m] from every wall and obstacle (exact polygon distances). Edge costs grow
near obstacles so paths keep to the middle of corridors. Shortest-path trees are computed
per goal cell with ``scipy.sparse.csgraph.dijkstra`` and cached, so repeated queries to
the same station cost one tree walk. The cell path is shortened by greedy line-of-sight
string pulling, checked conservatively on the exact clearance grid, so every point of a
returned polyline keeps at least ``clearance`` from obstacles.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.sparse import coo_matrix, csr_matrix
from scipy.sparse.csgraph import dijkstra

from thor_sim.world.layout import Layout

MAX_TREES = 64
"""Shortest-path trees a planner keeps, one per goal cell (about 1 MB each on a
warehouse-sized grid; a planner cached for a process, e.g. the reachability check of
pinned episodes, would otherwise keep one per goal it was ever asked about)."""

_NEIGHBOURS = np.array([(1, 0), (0, 1), (1, 1), (1, -1)])  # half of the 8-neighbourhood


@dataclass(frozen=True)
class PlannerConfig:
    """Planner parameters.

    Attributes:
        resolution: grid cell size [m].
        clearance: minimum distance of path points from walls/obstacles [m].
        comfort: distance [m] below which edge costs rise (people avoid brushing shelves).
        comfort_weight: relative extra cost at zero margin above ``clearance``.
    """

    resolution: float = 0.1
    clearance: float = 0.35
    comfort: float = 0.8
    comfort_weight: float = 1.5

    def __post_init__(self) -> None:
        if not self.resolution > 0:
            raise ValueError(f"PlannerConfig.resolution must be > 0, got {self.resolution}")
        if self.clearance < 0:
            raise ValueError(f"PlannerConfig.clearance must be >= 0, got {self.clearance}")
        if self.comfort < 0 or self.comfort_weight < 0:
            raise ValueError("PlannerConfig.comfort and comfort_weight must be >= 0")


@dataclass
class Planner:
    """Shortest collision-free polylines on a layout.

    Attributes:
        layout: the warehouse.
        config: grid and clearance parameters.
    """

    layout: Layout
    config: PlannerConfig = field(default_factory=PlannerConfig)

    def __post_init__(self) -> None:
        res = self.config.resolution
        x0, y0, x1, y1 = self.layout.bounds
        self.nx = int(np.ceil((x1 - x0) / res))
        self.ny = int(np.ceil((y1 - y0) / res))
        self.origin = np.array([x0, y0])
        ix, iy = np.meshgrid(np.arange(self.nx), np.arange(self.ny), indexing="ij")
        centres = self.origin + (np.stack([ix, iy], axis=-1) + 0.5) * res
        # (nx, ny) exact signed clearance at cell centres [m]
        self.clearance_grid = self.layout.clearance(centres.reshape(-1, 2)).reshape(
            self.nx, self.ny
        )
        self.free = self.clearance_grid >= self.config.clearance
        self._graph = self._build_graph()
        self._trees: dict[int, np.ndarray] = {}
        self._paths: dict[tuple[int, bytes], np.ndarray] = {}

    # ------------------------------------------------------------------ grid
    def _build_graph(self) -> csr_matrix:
        cfg = self.config
        n = self.nx * self.ny
        margin = np.clip(self.clearance_grid - cfg.clearance, 0.0, None)
        penalty = 1.0 + cfg.comfort_weight * np.clip(1.0 - margin / max(cfg.comfort, 1e-9), 0, 1)
        rows, cols, costs = [], [], []
        flat = np.arange(n).reshape(self.nx, self.ny)
        for dx, dy in _NEIGHBOURS:
            xs = slice(max(0, -dx), self.nx - max(0, dx))
            ys = slice(max(0, -dy), self.ny - max(0, dy))
            xt = slice(max(0, dx), self.nx - max(0, -dx))
            yt = slice(max(0, dy), self.ny - max(0, -dy))
            a, b = flat[xs, ys], flat[xt, yt]
            ok = self.free[xs, ys] & self.free[xt, yt]
            if dx and dy:  # no diagonal corner cutting
                ok &= self.free[xt, ys] & self.free[xs, yt]
            step = cfg.resolution * np.hypot(dx, dy)
            cost = step * 0.5 * (penalty[xs, ys] + penalty[xt, yt])
            rows.append(a[ok])
            cols.append(b[ok])
            costs.append(cost[ok])
        r, c, w = (np.concatenate(v) for v in (rows, cols, costs))
        return coo_matrix(
            (np.concatenate([w, w]), (np.concatenate([r, c]), np.concatenate([c, r]))),
            shape=(n, n),
        ).tocsr()

    def cell_of(self, point: np.ndarray) -> tuple[int, int]:
        """Grid cell (ix, iy) containing ``point`` (2,) [m], clipped to the grid."""
        idx = np.floor((np.asarray(point, dtype=np.float64) - self.origin) / self.config.resolution)
        return int(np.clip(idx[0], 0, self.nx - 1)), int(np.clip(idx[1], 0, self.ny - 1))

    def cell_centre(self, ix: int | np.ndarray, iy: int | np.ndarray) -> np.ndarray:
        """Centre [m] of cell(s) (ix, iy): (2,) or (N, 2)."""
        return self.origin + (np.stack([ix, iy], axis=-1) + 0.5) * self.config.resolution

    def nearest_free(self, point: np.ndarray) -> np.ndarray:
        """(2,) the point itself if it keeps the clearance, else the nearest free cell centre."""
        p = np.asarray(point, dtype=np.float64)
        if self.segment_free(p, p)[0] or self.layout.is_free(p, self.config.clearance)[0]:
            return p.copy()
        fx, fy = np.nonzero(self.free)
        if not len(fx):
            raise ValueError(
                f"layout {self.layout.name!r} has no cell with clearance {self.config.clearance} m"
            )
        centres = self.cell_centre(fx, fy)
        k = int(np.argmin(np.sum((centres - p) ** 2, axis=1)))
        return centres[k]

    def _free_cell(self, point: np.ndarray) -> int:
        ix, iy = self.cell_of(point)
        if not self.free[ix, iy]:
            ix, iy = self.cell_of(self.nearest_free(self.cell_centre(ix, iy)))
        return ix * self.ny + iy

    def _tree(self, goal_cell: int) -> np.ndarray:
        tree = self._trees.get(goal_cell)
        if tree is None:
            _, tree = dijkstra(self._graph, indices=goal_cell, return_predecessors=True)
            self._trees[goal_cell] = tree
            if len(self._trees) > MAX_TREES:  # the oldest goal's tree goes first
                del self._trees[next(iter(self._trees))]
        return tree

    # ------------------------------------------------------------------ queries
    def segment_free(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Conservative line-of-sight: (N,) bool, segments a (N, 2) → b (N, 2) keep the clearance.

        Samples every cell length h; clearance is 1-Lipschitz, so a sample whose nearest cell
        centre has clearance ≥ ``config.clearance`` + (distance to that centre) + h/2 proves
        the clearance for the whole stretch within h/2 of it.
        """
        res = self.config.resolution
        a, b = np.atleast_2d(a), np.atleast_2d(b)
        longest = np.max(np.linalg.norm(b - a, axis=1), initial=0.0)
        t = np.linspace(0.0, 1.0, int(np.ceil(longest / res)) + 2)[None, :, None]
        pts = a[:, None, :] + t * (b - a)[:, None, :]
        u = (pts - self.origin) / res
        idx = np.floor(u).astype(np.int64)
        ix, iy = idx[..., 0], idx[..., 1]
        inside = (ix >= 0) & (ix < self.nx) & (iy >= 0) & (iy < self.ny)
        ix, iy = np.clip(ix, 0, self.nx - 1), np.clip(iy, 0, self.ny - 1)
        off = (u - idx - 0.5) * res
        to_centre = np.sqrt(off[..., 0] ** 2 + off[..., 1] ** 2)
        bound = self.clearance_grid[ix, iy] - to_centre - 0.5 * res
        return np.all(inside & (bound >= self.config.clearance), axis=1)

    def plan(self, start: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """Polyline (K, 2) [m] from ``start`` to ``goal`` keeping ``config.clearance``.

        Endpoints that violate the clearance are first moved to the nearest free cell
        centre. Raises ValueError when the goal is unreachable from the start.
        """
        start_pt, goal_pt = self.nearest_free(start), self.nearest_free(goal)
        if self.segment_free(start_pt, goal_pt)[0]:
            return np.stack([start_pt, goal_pt])
        s_cell, g_cell = self._free_cell(start_pt), self._free_cell(goal_pt)
        key = (s_cell, goal_pt.tobytes())
        cached = self._paths.get(key)
        if cached is not None and self.segment_free(start_pt, cached[1])[0]:
            return np.concatenate([start_pt[None], cached[1:]])
        tree = self._tree(g_cell)
        cells = [s_cell]
        while cells[-1] != g_cell:
            nxt = int(tree[cells[-1]])
            if nxt < 0:
                raise ValueError(
                    f"no path from {np.round(start_pt, 3).tolist()} to "
                    f"{np.round(goal_pt, 3).tolist()} with clearance {self.config.clearance} m "
                    f"in layout {self.layout.name!r}"
                )
            cells.append(nxt)
        cells_arr = np.array(cells)
        pts = np.concatenate(
            [
                start_pt[None],
                self.cell_centre(cells_arr // self.ny, cells_arr % self.ny),
                goal_pt[None],
            ]
        )
        path = self._string_pull(pts)
        self._paths[key] = path
        return path

    def _string_pull(self, pts: np.ndarray) -> np.ndarray:
        """Greedy shortcutting: from each kept vertex jump to the farthest visible candidate.

        Candidates are the cell path's turning points, every 4th point and the end, which
        keeps the visibility tests few while the shortcuts stay close to optimal.
        """
        turn = np.any(np.diff(pts, n=2, axis=0) != 0, axis=1)
        candidate = np.zeros(len(pts), dtype=bool)
        candidate[1:-1] = turn
        candidate[::4] = True
        candidate[-1] = True
        kept = [0]
        i, last = 0, len(pts) - 1
        while i < last:
            cand = np.nonzero(candidate[i + 1 :])[0] + i + 1
            visible = self.segment_free(np.repeat(pts[i][None], len(cand), axis=0), pts[cand])
            # the next candidate lies on the free cell path; fall back to it when the
            # conservative test rejects even that
            j = int(cand[np.nonzero(visible)[0][-1]]) if np.any(visible) else int(cand[0])
            kept.append(j)
            i = j
        return pts[kept]


def path_length(path: np.ndarray) -> float:
    """Total length [m] of a (K, 2) polyline."""
    return float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1)))


def sample_path(path: np.ndarray, spacing: float) -> np.ndarray:
    """Points (M, 2) every ``spacing`` [m] along a (K, 2) polyline, endpoints included."""
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    s = np.linspace(0.0, cum[-1], max(int(np.ceil(cum[-1] / spacing)), 1) + 1)
    return np.stack([np.interp(s, cum, path[:, 0]), np.interp(s, cum, path[:, 1])], axis=1)
