"""Checks shared by the layout dataclasses and the map readers: values, bounds and the
size limits of :mod:`thor_sim.limits` (checked before anything they size is built)."""

from __future__ import annotations

from typing import Any

import numpy as np

from thor_sim.data.errors import DataError, fmt_num, fmt_value
from thor_sim.limits import (
    MAX_LAYOUT_AREA,
    MAX_LAYOUT_SIDE,
    MAX_OBSTACLES,
    MAX_POLYGON_VERTICES,
    MAX_STATIONS,
)


def fmt_point(point: np.ndarray) -> str:
    """``(x, y)`` with three decimals, for messages."""
    return f"({point[0]:.3f}, {point[1]:.3f})"


def vertex_array(value: Any, what: str, shape: tuple[int | None, ...]) -> np.ndarray:
    """``value`` as a finite float array of ``shape`` (None = any length)."""
    text = "(" + ", ".join("V" if n is None else str(n) for n in shape) + ")"
    if shape[0] is None and hasattr(value, "__len__") and len(value) > MAX_POLYGON_VERTICES:
        raise DataError(
            f"{what} has {len(value)} vertices; at most {MAX_POLYGON_VERTICES} are allowed "
            "per polygon (thor_sim.limits.MAX_POLYGON_VERTICES)"
        )
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise DataError(f"{what} must be numbers of shape {text}, got {fmt_value(value)}") from None
    if arr.ndim != len(shape) or any(
        n is not None and m != n for m, n in zip(arr.shape, shape, strict=True)
    ):
        raise DataError(f"{what} must have shape {text}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise DataError(f"{what} holds non-finite values")
    return arr


def check_name(name: Any, what: str) -> None:
    """Raise unless ``name`` is a non-empty string."""
    if not isinstance(name, str) or not name.strip():
        raise DataError(f"{what} needs a non-empty string name, got {fmt_value(name)}")


def check_bounds(bounds: Any, what: str) -> tuple[float, float, float, float]:
    """``(xmin, ymin, xmax, ymax)`` as floats, xmin < xmax and ymin < ymax."""
    try:
        arr = np.array(bounds, dtype=np.float64)
    except (TypeError, ValueError):
        raise DataError(
            f"{what} must be 4 numbers (xmin, ymin, xmax, ymax), got {fmt_value(bounds)}"
        ) from None
    if arr.shape != (4,) or not np.all(np.isfinite(arr)):
        raise DataError(
            f"{what} must be 4 finite numbers (xmin, ymin, xmax, ymax), got {fmt_value(bounds)}"
        )
    x0, y0, x1, y1 = (float(v) for v in arr)
    if not (x0 < x1 and y0 < y1):
        raise DataError(f"{what} must satisfy xmin < xmax and ymin < ymax, got {bounds!r}")
    return x0, y0, x1, y1


def check_extent(width: float, depth: float, what: str) -> None:
    """Refuse a room wider or deeper than :data:`~thor_sim.limits.MAX_LAYOUT_SIDE` or larger
    than :data:`~thor_sim.limits.MAX_LAYOUT_AREA` (``what`` names the key, e.g. ``walls``)."""
    if max(width, depth) > MAX_LAYOUT_SIDE or width * depth > MAX_LAYOUT_AREA:
        raise DataError(
            f"{what} span {fmt_num(width)} m x {fmt_num(depth)} m; a layout may be at most "
            f"{fmt_num(MAX_LAYOUT_SIDE)} m on a side and {fmt_num(MAX_LAYOUT_AREA)} m² in area "
            "(thor_sim.limits.MAX_LAYOUT_SIDE, MAX_LAYOUT_AREA)"
        )


def check_counts(n_obstacles: int, n_stations: int, what: str = "") -> None:
    """Refuse more than :data:`~thor_sim.limits.MAX_OBSTACLES` obstacles or more than
    :data:`~thor_sim.limits.MAX_STATIONS` stations plus areas."""
    if n_obstacles > MAX_OBSTACLES:
        raise DataError(
            f"{what}{n_obstacles} obstacles; a layout may have at most {MAX_OBSTACLES} "
            "(thor_sim.limits.MAX_OBSTACLES)"
        )
    if n_stations > MAX_STATIONS:
        raise DataError(
            f"{n_stations} stations and areas; a layout may have at most {MAX_STATIONS} "
            "(thor_sim.limits.MAX_STATIONS)"
        )
