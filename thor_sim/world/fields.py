"""Precomputed fields of a layout for planners: static clearance and cost-to-go to a goal.

Both live on the grid of :class:`thor_sim.world.planner.Planner` (cell centres every
``resolution`` metres) and are read with bilinear interpolation by one compiled kernel
(:func:`locate` and :func:`cell_value`; :meth:`GridField.lookup_cells` over many points,
the planners' kernels per point):

- the **distance field**: the exact signed clearance [m] of each cell centre to the walls
  and obstacles (``Layout.clearance``: negative inside an obstacle or outside the walls);
- the **cost-to-go field** to a goal: grid Dijkstra (compiled:
  :mod:`thor_sim.world.shortest_path`) on the planner's 8-connected graph of free cells
  (cells whose centre keeps ``clearance`` from obstacles), so values grow
  around shelves, not through them. Edge costs are lengths [m] times the planner's comfort
  penalty (1 in open space). Cells that are not free, or free but not connected to the
  goal, get the value of the nearest connected cell plus ``outside_slope`` times the
  distance to it, so the field stays finite and slopes back towards free space.

Points beyond the outermost cell centres read the value at the nearest centre, minus
(clearance) or plus (cost-to-go) the distance beyond it. Fields are cached per layout
*content* (bounds and obstacle polygons, not object identity), configuration and goal cell:
:func:`distance_field`, :func:`cost_to_go_field`, :func:`planning_fields`.
"""

from __future__ import annotations

import hashlib
import math
from collections import OrderedDict
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from numba import njit
from scipy import ndimage

from thor_sim.world.goal_field import goal_arrays
from thor_sim.world.layout import Layout
from thor_sim.world.planner import Planner, PlannerConfig
from thor_sim.world.shortest_path import dijkstra_lengths

DEFAULT_FIELD_CONFIG = PlannerConfig(
    resolution=0.1, clearance=0.32, comfort=0.5, comfort_weight=0.5
)
"""Grid of the planning fields: 10 cm cells, free where a 0.3 m robot (+2 cm) fits."""

_MAX_GOAL_FIELDS = 64
"""Goals whose fields :func:`planning_fields` keeps (least recently used dropped; about
1.2 MB each on the built-in layout): a bound that lets new fields reuse freed memory
(a training worker draws a new goal every episode) instead of touching fresh pages."""


def _two_rows(v: np.ndarray) -> np.ndarray:
    """A grid of one row or column duplicated, so every point has a cell."""
    if v.shape[0] == 1:
        v = np.concatenate([v, v])
    if v.shape[1] == 1:
        v = np.concatenate([v, v], axis=1)
    return v


def bilinear_coefficients(values: np.ndarray) -> np.ndarray:
    """(cells, 4, C) per cell (flat index ix · cells_y + iy) and channel: a, b, c, d of
    value = a + b fx + c fy + d fx fy, from cell-centre values (NX, NY, C) (NX, NY >= 2).
    Channels are independent: the coefficients of a stack of channels are the stack of
    each channel's."""
    v = values
    v00, v10, v01, v11 = v[:-1, :-1], v[1:, :-1], v[:-1, 1:], v[1:, 1:]
    coeffs = np.stack([v00, v10 - v00, v01 - v00, v11 - v10 - v01 + v00], axis=2)
    return coeffs.reshape(-1, 4, v.shape[2])


class CellField(NamedTuple):
    """A :class:`GridField` as the compiled field kernel reads it (:attr:`GridField.kernel`).

    Attributes:
        coefficients: (cells, 4, C) the bilinear coefficients (:attr:`GridField.coefficients`).
        cells_x, cells_y: cells between the centres (:attr:`GridField.cells`).
        outside: (C,) value change per cell length beyond the outermost centres.
        origin_x, origin_y: [m] the centre of cell (0, 0).
        inverse_resolution: [1/m] cells per metre.
    """

    coefficients: np.ndarray
    cells_x: int
    cells_y: int
    outside: np.ndarray
    origin_x: float
    origin_y: float
    inverse_resolution: float


@njit(cache=True)
def locate(field: CellField, gx: float, gy: float) -> tuple[int, float, float, float]:
    """The cell (flat index ix · cells_y + iy) of the cell coordinates (gx, gy), the
    fractions (fx, fy) inside it and the distance [cells] beyond the outermost centres
    (0 inside them: the point is clamped onto the grid)."""
    cx, cy = field.cells_x, field.cells_y
    ux = min(max(gx, 0.0), float(cx))
    uy = min(max(gy, 0.0), float(cy))
    ix = min(int(ux), cx - 1)
    iy = min(int(uy), cy - 1)
    beyond = 0.0
    if ux != gx or uy != gy:
        beyond = math.hypot(gx - ux, gy - uy)
    return ix * cy + iy, ux - ix, uy - iy, beyond


@njit(cache=True)
def cell_value(
    field: CellField, k: int, fx: float, fy: float, beyond: float, channel: int
) -> float:
    """Channel ``channel`` at a point :func:`locate` found: a + b fx + fy (c + d fx),
    plus ``outside`` times the distance beyond the grid."""
    c = field.coefficients
    value = ((c[k, 3, channel] * fx + c[k, 2, channel]) * fy + c[k, 0, channel]) + (
        c[k, 1, channel] * fx
    )
    if beyond > 0.0:
        value += beyond * field.outside[channel]
    return value


@njit(cache=True)
def field_at(field: CellField, x: float, y: float, channel: int) -> float:
    """Channel ``channel`` at the world point (x, y) [m]."""
    inv = field.inverse_resolution
    k, fx, fy, beyond = locate(field, (x - field.origin_x) * inv, (y - field.origin_y) * inv)
    return cell_value(field, k, fx, fy, beyond, channel)


@njit(cache=True)
def lookup_kernel(field: CellField, gx: np.ndarray, gy: np.ndarray, out: np.ndarray) -> None:
    """Every channel at P points in cell coordinates gx, gy (P,) into ``out`` (C, P)."""
    for p in range(gx.shape[0]):
        k, fx, fy, beyond = locate(field, gx[p], gy[p])
        for ch in range(out.shape[0]):
            out[ch, p] = cell_value(field, k, fx, fy, beyond, ch)


@dataclass(frozen=True, eq=False)
class GridField:
    """Values on a regular grid of cell centres, read by bilinear interpolation.

    Attributes:
        origin: (2,) [m] centre of cell (0, 0).
        resolution: cell size [m].
        values: (NX, NY, C) C channels per cell.
        outside: (C,) value change per metre beyond the outermost centres (e.g. -1 for a
            clearance, +1 for a cost-to-go).
        coefficients_hint: (cells, 4, C) the :func:`bilinear_coefficients` of ``values``
            when the caller already has them (they are not recomputed).
    """

    origin: np.ndarray
    resolution: float
    values: np.ndarray
    outside: np.ndarray
    coefficients_hint: np.ndarray | None = field(default=None, repr=False, compare=False)

    def __post_init__(self) -> None:
        v = _two_rows(np.asarray(self.values, dtype=np.float64))
        hint = self.coefficients_hint
        expected = ((v.shape[0] - 1) * (v.shape[1] - 1), 4, v.shape[2])
        if hint is not None and hint.shape != expected:
            raise ValueError(f"coefficients_hint has shape {hint.shape}, expected {expected}")
        object.__setattr__(self, "_coeffs", bilinear_coefficients(v) if hint is None else hint)
        object.__setattr__(self, "_cells", (v.shape[0] - 1, v.shape[1] - 1))
        origin = np.asarray(self.origin, dtype=np.float64).reshape(2)
        object.__setattr__(self, "_ox", float(origin[0]))
        object.__setattr__(self, "_oy", float(origin[1]))
        object.__setattr__(self, "_inverse_resolution", 1.0 / self.resolution)
        outside = np.asarray(self.outside, dtype=np.float64) * self.resolution
        object.__setattr__(self, "_outside_per_cell", outside)
        kernel = CellField(
            self._coeffs,
            v.shape[0] - 1,
            v.shape[1] - 1,
            outside,
            self._ox,
            self._oy,
            self._inverse_resolution,
        )
        object.__setattr__(self, "_kernel", kernel)

    @property
    def coefficients(self) -> np.ndarray:
        """(cells, 4, C) per cell (flat index ix · cells_y + iy) and channel the bilinear
        coefficients a, b, c, d of value = a + b fx + c fy + d fx fy."""
        return self._coeffs

    @property
    def cells(self) -> tuple[int, int]:
        """(cells_x, cells_y): cells between the centres (centres − 1, at least 1)."""
        return self._cells

    @property
    def outside_per_cell(self) -> np.ndarray:
        """(C,) value change per cell length beyond the outermost centres."""
        return self._outside_per_cell

    @property
    def kernel(self) -> CellField:
        """This field as the compiled kernels read it (:func:`field_at`, :func:`locate`)."""
        return self._kernel

    def __call__(self, points: np.ndarray) -> np.ndarray:
        """(N, C) interpolated values at points (N, 2) [m]."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        return self.lookup(pts[:, 0], pts[:, 1]).T

    def lookup(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """(C, *S) interpolated values at the points (x, y) [m], two arrays of one shape S."""
        inv = self._inverse_resolution
        gx = (np.asarray(x, dtype=np.float64) - self._ox) * inv
        gy = (np.asarray(y, dtype=np.float64) - self._oy) * inv
        z = np.empty(np.broadcast_shapes(gx.shape, gy.shape), dtype=np.complex128)
        z.real, z.imag = gx, gy
        return self.lookup_cells(z)

    def value_at(self, x: float, y: float) -> list[float]:
        """The C interpolated values at one point (x, y) [m] (for a few points this beats
        the vectorised :meth:`lookup`; the same arithmetic)."""
        return [self.channel_at(x, y, k) for k in range(len(self.outside))]

    def channel_at(self, x: float, y: float, channel: int) -> float:
        """Channel ``channel`` of :meth:`value_at` at (x, y) [m] (only that one computed)."""
        return field_at(self._kernel, float(x), float(y), int(channel))

    def lookup_cells(self, points: np.ndarray) -> np.ndarray:
        """(C, *S) interpolated values at complex points (*S) in cell coordinates,
        ``(x − origin_x) / resolution + i (y − origin_y) / resolution``: bilinear inside
        the outermost cell centres, else the value at the nearest point on the grid plus
        ``outside`` times the distance beyond (the compiled :func:`lookup_kernel`).
        """
        z = np.asarray(points, dtype=np.complex128)
        flat = z.reshape(-1)
        out = np.empty((len(self.outside), flat.size))
        lookup_kernel(
            self._kernel, np.ascontiguousarray(flat.real), np.ascontiguousarray(flat.imag), out
        )
        return out.reshape(out.shape[:1] + z.shape)


@dataclass(frozen=True, eq=False)
class PlanningFields:
    """The static distance field and one goal's cost-to-go, stacked for one lookup.

    Attributes:
        field: :class:`GridField` with channels (clearance [m], cost-to-go [m]).
        goal: (2,) [m] the centre of the goal cell the cost-to-go leads to.
    """

    field: GridField
    goal: np.ndarray

    def clearance(self, points: np.ndarray) -> np.ndarray:
        """(N,) signed clearance [m] at points (N, 2)."""
        return self.field(points)[:, 0]

    def cost_to_go(self, points: np.ndarray) -> np.ndarray:
        """(N,) cost-to-go [m] at points (N, 2)."""
        return self.field(points)[:, 1]


def layout_key(layout: Layout) -> str:
    """A digest of what the fields depend on: bounds and obstacle polygons."""
    h = hashlib.sha256(np.asarray(layout.bounds, dtype=np.float64).tobytes())
    for obstacle in layout.obstacles:
        poly = np.ascontiguousarray(obstacle.polygon, dtype=np.float64)
        h.update(np.int64(len(poly)).tobytes())
        h.update(poly.tobytes())
    return h.hexdigest()


_PLANNERS: OrderedDict[tuple[str, PlannerConfig], Planner] = OrderedDict()
_GOALS: OrderedDict[tuple[str, PlannerConfig, int, float], PlanningFields] = OrderedDict()


def _remember(cache: OrderedDict, key: object, value: object, size: int) -> None:
    cache[key] = value
    cache.move_to_end(key)
    while len(cache) > size:
        cache.popitem(last=False)


def field_planner(layout: Layout, config: PlannerConfig = DEFAULT_FIELD_CONFIG) -> Planner:
    """The grid planner the fields are built on (cached per layout content and config)."""
    return _planner_for((layout_key(layout), config), layout)


def _planner_for(key: tuple[str, PlannerConfig], layout: Layout) -> Planner:
    planner = _PLANNERS.get(key)
    if planner is None:
        planner = Planner(layout, key[1])
        _remember(_PLANNERS, key, planner, 16)
    return planner


def _grid(
    planner: Planner,
    values: np.ndarray,
    outside: tuple[float, ...],
    coefficients: np.ndarray | None = None,
) -> GridField:
    """The field of ``values`` (NX, NY, C) on the planner's cell centres; ``coefficients``:
    their bilinear coefficients when already known (:attr:`GridField.coefficients_hint`)."""
    res = planner.config.resolution
    return GridField(
        planner.origin + 0.5 * res, res, values, np.asarray(outside, dtype=np.float64), coefficients
    )


def distance_field(layout: Layout, config: PlannerConfig = DEFAULT_FIELD_CONFIG) -> GridField:
    """Signed clearance [m] to walls and obstacles (one channel)."""
    key = (layout_key(layout), config)
    planner = _planner_for(key, layout)
    clearance = planner.clearance_grid[..., None]
    return _grid(planner, clearance, (-1.0,), _static_coefficients(key, planner))


def goal_cell(
    layout: Layout, goal: np.ndarray, config: PlannerConfig = DEFAULT_FIELD_CONFIG
) -> int:
    """Flat index of the free cell the cost-to-go to ``goal`` (2,) [m] leads to: the goal's
    own cell when free, else the free cell nearest to it."""
    return field_planner(layout, config)._free_cell(np.asarray(goal, dtype=np.float64))


def _cost_to_go(
    planner: Planner, cell: int, outside_slope: float, key: tuple[str, PlannerConfig]
) -> np.ndarray:
    """(NX, NY) cost-to-go [m] to flat cell ``cell``; see the module docstring. ``key``:
    the planner's cache key (layout content, config), to reuse its distance transforms."""
    dist = dijkstra_lengths(planner._graph, cell).reshape(planner.nx, planner.ny)
    reached = np.isfinite(dist)
    if reached.all():
        return dist
    gap, jx, jy = _nearest_reached(key, reached)
    return np.where(reached, dist, dist[jx, jy] + outside_slope * gap * planner.config.resolution)


_NEAREST: OrderedDict[tuple, tuple[np.ndarray, np.ndarray, np.ndarray]] = OrderedDict()
_NO_GAP = (np.zeros((1, 1)), np.zeros((1, 1), dtype=np.int32), np.zeros((1, 1), dtype=np.int32))
"""_nearest_reached's arrays when every cell is reached (not read)."""
_STATIC_COEFFS: OrderedDict[tuple[str, PlannerConfig], np.ndarray] = OrderedDict()


def _nearest_reached(
    key: tuple[str, PlannerConfig], reached: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Distance [cells] from every cell to the nearest reached one and that cell's indices
    (exact Euclidean distance transform), cached per planner and reached set: every goal in
    one connected part of the free space reaches the same cells."""
    full = (*key, reached.shape, np.packbits(reached).tobytes())
    found = _NEAREST.get(full)
    if found is None:
        gap, (jx, jy) = ndimage.distance_transform_edt(~reached, return_indices=True)
        found = (gap, jx, jy)
        _remember(_NEAREST, full, found, 16)
    return found


def _static_coefficients(key: tuple[str, PlannerConfig], planner: Planner) -> np.ndarray:
    """(cells, 4, 1) the bilinear coefficients of the planner's clearance grid (cached)."""
    found = _STATIC_COEFFS.get(key)
    if found is None:
        found = bilinear_coefficients(_two_rows(planner.clearance_grid[..., None]))
        found.flags.writeable = False  # shared by every field of this planner
        _remember(_STATIC_COEFFS, key, found, 16)
    return found


def planning_fields(
    layout: Layout,
    goal: np.ndarray,
    config: PlannerConfig = DEFAULT_FIELD_CONFIG,
    outside_slope: float = 2.0,
) -> PlanningFields:
    """Clearance and cost-to-go to ``goal`` (2,) [m] of ``layout``, cached per layout
    content, config, goal cell and ``outside_slope`` (the cost-to-go leads to the goal cell's centre)."""
    planner_key = (layout_key(layout), config)
    planner = _planner_for(planner_key, layout)
    cell = planner._free_cell(np.asarray(goal, dtype=np.float64))
    key = (*planner_key, cell, outside_slope)
    found = _GOALS.get(key)
    if found is not None:
        _GOALS.move_to_end(key)
        return found
    # the channels' coefficients are independent: the clearance's are the planner's
    static = _static_coefficients(planner_key, planner)
    coeffs = np.empty(static.shape[:2] + (2,))
    if planner.nx < 2 or planner.ny < 2:  # a grid of one row or column
        ctg = _cost_to_go(planner, cell, outside_slope, planner_key)
        values = np.stack([planner.clearance_grid, ctg], axis=-1)
        coeffs[:, :, :1] = static
        coeffs[:, :, 1:] = bilinear_coefficients(_two_rows(ctg[..., None]))
    else:  # the same arrays in one compiled pass (thor_sim/world/goal_field.py)
        dist = dijkstra_lengths(planner._graph, cell).reshape(planner.nx, planner.ny)
        reached = np.isfinite(dist)
        gap, jx, jy = _NO_GAP if reached.all() else _nearest_reached(planner_key, reached)
        values = np.empty((planner.nx, planner.ny, 2))
        resolution = planner.config.resolution
        clearance = planner.clearance_grid
        goal_arrays(dist, gap, jx, jy, outside_slope, resolution, clearance, static, values, coeffs)
    centre = planner.cell_centre(cell // planner.ny, cell % planner.ny)
    fields = PlanningFields(_grid(planner, values, (-1.0, outside_slope), coeffs), centre)
    _remember(_GOALS, key, fields, _MAX_GOAL_FIELDS)
    return fields


def cost_to_go_field(
    layout: Layout,
    goal: np.ndarray,
    config: PlannerConfig = DEFAULT_FIELD_CONFIG,
    outside_slope: float = 2.0,
) -> GridField:
    """Cost-to-go [m] to ``goal`` (one channel); see :func:`planning_fields`."""
    f = planning_fields(layout, goal, config, outside_slope).field
    return GridField(f.origin, f.resolution, f.values[..., 1:], f.outside[1:])
