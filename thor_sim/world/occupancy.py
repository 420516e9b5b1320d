"""Layouts from occupancy-grid maps (ROS ``map_server``, THÖR-MAGNI map images) and ``auto``.

Two map formats, each a small YAML file next to an image (PGM, binary ``P5`` or ascii
``P2``, or anything Pillow reads, e.g. PNG):

ROS ``map_server``::

    image: lab.pgm            # relative to the YAML file
    resolution: 0.05          # metres per pixel
    origin: [-10.0, -5.0, 0.0]  # x, y [m] of the lower-left corner of the image, yaw [rad]
    negate: 0                 # 0/1
    occupied_thresh: 0.65     # occupancy probability above which a cell is occupied
    free_thresh: 0.196        # occupancy probability below which a cell is free
    mode: trinary             # optional: trinary (default) | scale; raw is refused

  A pixel of grey value v (0..255; colour pixels are the mean of their colour channels)
  has occupancy ``p = (255 - v) / 255`` (``v / 255`` when ``negate`` is 1). Image rows run
  top to bottom: the image's last row is the one at ``origin.y``; pixel (row r, column c)
  of an H-row image covers x in ``[ox + c·res, ox + (c+1)·res]``, y in
  ``[oy + (H-1-r)·res, oy + (H-r)·res]``. A non-zero yaw is refused (rotate the image).

THÖR-MAGNI map images::

    image: 1205_SC1A_map.png
    resolution: 0.01          # metres per pixel
    offset: [-860, -1050]     # pixels
    # optional, as for ROS: negate, occupied_thresh, free_thresh

  The dataset's tools convert with ``world = (pixel + offset) * resolution`` on the image
  flipped upside down (``np.flipud``), with integer pixel coordinates at pixel centres (as
  matplotlib's ``imshow`` draws them). So pixel (u, v) is column ``u`` and row ``v``
  counted from the image's **bottom** row (``v = H - 1 - r`` for file row r, y points up),
  and its cell is centred on ``((u + offset_x) · res, (v + offset_y) · res)`` and spans
  ±res/2 around it.

Both: occupied cells *and unknown cells* (occupancy between the thresholds, and fully
transparent pixels) are obstacles — a planner must not route through space nobody mapped.
Horizontal runs of blocked cells are merged with identical runs in the rows below into
axis-aligned rectangles (one :class:`~thor_sim.world.layout.Obstacle` each). The layout's
walls are the map's bounding box; it has no stations or areas.

``auto`` (:func:`auto_layout`): a walled box around the recordings' logged positions plus a
margin, with no inner obstacles — for data whose room is not known.

This module parses the map YAMLs; :mod:`thor_sim.world.map_image` reads the image,
:mod:`thor_sim.world.occupancy_grid` builds the rectangles and the :class:`GridLayout`, and
:mod:`thor_sim.world.from_data` holds ``auto`` and the obstacle-overlap check. Their names
are importable from here too.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Final

from thor_sim.data.errors import DataError, fmt_num
from thor_sim.limits import MIN_MAP_RESOLUTION
from thor_sim.world.from_data import (
    AUTO_LAYOUT,
    AUTO_MARGIN,
    AUTO_MIN_SIZE,
    ObstacleOverlap,
    auto_layout,
    data_extent,
    obstacle_overlap,
    warn_obstacle_overlap,
)
from thor_sim.world.layout_checks import check_extent
from thor_sim.world.map_image import blocked_cells, image_size, read_map_image, read_pgm
from thor_sim.world.occupancy_grid import GridFrame, GridLayout, cell_rectangles, grid_layout
from thor_sim.yaml_io import read_yaml

__all__ = [
    "AUTO_LAYOUT",
    "AUTO_MARGIN",
    "AUTO_MIN_SIZE",
    "DEFAULT_FREE_THRESH",
    "DEFAULT_OCCUPIED_THRESH",
    "MAGNI_KEYS",
    "ROS_KEYS",
    "GridFrame",
    "GridLayout",
    "ObstacleOverlap",
    "auto_layout",
    "blocked_cells",
    "cell_rectangles",
    "data_extent",
    "grid_layout",
    "layout_files",
    "map_kind",
    "map_layout",
    "obstacle_overlap",
    "read_map_image",
    "read_pgm",
    "warn_obstacle_overlap",
]

ROS_KEYS: Final[frozenset[str]] = frozenset(
    {"image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh", "mode", "name"}
)
MAGNI_KEYS: Final[frozenset[str]] = frozenset(
    {"image", "resolution", "offset", "negate", "occupied_thresh", "free_thresh", "name"}
)
DEFAULT_OCCUPIED_THRESH: Final[float] = 0.65
DEFAULT_FREE_THRESH: Final[float] = 0.196


def map_kind(doc: Any) -> str | None:
    """``"ros"`` or ``"magni"`` when a parsed YAML document is a map description (it has
    ``image`` and ``resolution``, plus ``origin`` or ``offset``), else None."""
    if not isinstance(doc, dict) or "image" not in doc or "walls" in doc:
        return None
    if "origin" in doc:
        return "ros"
    if "offset" in doc:
        return "magni"
    return "ros" if "resolution" in doc else None


def _number(doc: dict[str, Any], key: str, default: float | None = None) -> float:
    if key not in doc:
        if default is None:
            raise DataError(f"missing {key!r}")
        return default
    value = doc[key]
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise DataError(f"{key!r} must be a finite number, got {value!r}")
    return float(value)


def _numbers(doc: dict[str, Any], key: str, n: int, what: str) -> list[float]:
    value = doc.get(key)
    if (
        not isinstance(value, list)
        or len(value) != n
        or any(isinstance(v, bool) or not isinstance(v, int | float) for v in value)
        or not all(math.isfinite(v) for v in value)
    ):
        raise DataError(f"{key!r} must be a list of {n} finite numbers {what}, got {value!r}")
    return [float(v) for v in value]


def _thresholds(doc: dict[str, Any]) -> tuple[bool, float, float]:
    negate = doc.get("negate", 0)
    if negate not in (0, 1) or isinstance(negate, float):
        raise DataError(f"'negate' must be 0 or 1, got {negate!r}")
    occupied = _number(doc, "occupied_thresh", DEFAULT_OCCUPIED_THRESH)
    free = _number(doc, "free_thresh", DEFAULT_FREE_THRESH)
    if not 0.0 <= free <= occupied <= 1.0:
        raise DataError(
            f"thresholds must satisfy 0 <= free_thresh <= occupied_thresh <= 1, got "
            f"free_thresh {fmt_num(free)}, occupied_thresh {fmt_num(occupied)}"
        )
    return bool(negate), occupied, free


def map_layout(doc: dict[str, Any], path: str | Path) -> GridLayout:
    """The :class:`GridLayout` of a ROS or THÖR-MAGNI map YAML ``doc`` read from ``path``
    (the image is resolved relative to it). Errors name the file and the key."""
    path = Path(path)
    kind = map_kind(doc)
    if kind is None:
        raise DataError("not a map description (needs 'image', 'resolution', 'origin'|'offset')")
    allowed = ROS_KEYS if kind == "ros" else MAGNI_KEYS
    unknown = sorted(set(doc) - allowed)
    if unknown:
        label = "ROS map_server" if kind == "ros" else "THÖR-MAGNI map"
        raise DataError(
            f"unknown keys {unknown} in a {label} YAML; expected some of {sorted(allowed)}"
        )
    image = doc["image"]
    if not isinstance(image, str) or not image.strip():
        raise DataError(f"'image' must be a file name, got {image!r}")
    resolution = _number(doc, "resolution")
    if not resolution >= MIN_MAP_RESOLUTION:
        raise DataError(
            f"'resolution' must be >= {fmt_num(MIN_MAP_RESOLUTION)} metres per pixel "
            f"(thor_sim.limits.MIN_MAP_RESOLUTION), got {fmt_num(resolution)}"
        )
    negate, occupied, free = _thresholds(doc)
    image_path = Path(image) if Path(image).is_absolute() else path.parent / image
    if kind == "ros":
        mode = doc.get("mode", "trinary")
        if mode not in ("trinary", "scale"):
            raise DataError(
                f"'mode' {mode!r} is not supported; expected 'trinary' or 'scale' (both are "
                "thresholded with occupied_thresh / free_thresh)"
            )
        ox, oy, yaw = _numbers(doc, "origin", 3, "(x [m], y [m], yaw [rad])")
        if yaw != 0.0:
            raise DataError(
                f"'origin' yaw {fmt_num(yaw)} rad is not supported: only axis-aligned maps "
                "(yaw 0) load; rotate the image and set yaw to 0"
            )
    else:
        offset = _numbers(doc, "offset", 2, "(x, y) in pixels")
    if not image_path.is_file():
        raise FileNotFoundError(f"{path}: map image {image!r} not found (looked for {image_path})")
    width, height = image_size(image_path)  # the limits, before any pixel is decoded
    check_extent(
        width * resolution,
        height * resolution,
        f"map image {image!r} ({width} x {height} pixels at 'resolution' {fmt_num(resolution)})",
    )
    grey, transparent = read_map_image(image_path)
    blocked = blocked_cells(
        grey, transparent, negate=negate, occupied_thresh=occupied, free_thresh=free
    )
    if kind == "magni":
        # Pixel (u, v) centred on ((u + offset) * res); its cell starts half a pixel lower.
        ox, oy = ((offset[0] - 0.5) * resolution, (offset[1] - 0.5) * resolution)
    if blocked.all():
        raise DataError(
            f"map image {image!r} has no free cell (occupied_thresh {fmt_num(occupied)}, "
            f"free_thresh {fmt_num(free)}, negate {int(negate)})"
        )
    name = str(doc.get("name", path.stem))
    frame = GridFrame(x0=ox, y0=oy, resolution=resolution, blocked=blocked)
    frame.blocked.setflags(write=False)
    return grid_layout(name, frame)


def layout_files(path: str | Path) -> list[Path]:
    """The files a layout file reads: the file itself, plus the image of a map YAML
    (for fingerprints: a changed image changes the layout)."""
    path = Path(path)
    files = [path]
    try:
        doc = read_yaml(path)
    except DataError:
        return files
    if map_kind(doc) is not None and isinstance(doc.get("image"), str):
        image = Path(doc["image"])
        image = image if image.is_absolute() else path.parent / image
        if image.is_file():
            files.append(image)
    return files
