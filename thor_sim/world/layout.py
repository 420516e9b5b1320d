"""Warehouse layouts as data: walls, obstacle polygons, stations, goals, robot areas.

A layout is a YAML/JSON file (see ``thor_sim/assets/layouts/thor_magni.yaml``) loaded into
frozen dataclasses. All coordinates are metres in the recording frame (a file may declare
``units: mm``; it is converted on load).

File format::

    name: thor_magni
    units: m                       # optional: m (default) | mm
    walls: [-9.5, -4.0, 9.5, 4.0]  # xmin, ymin, xmax, ymax
    obstacles:
      - {name: shelf_1, kind: shelf, polygon: [[-5.6, 0.5], [-3.8, 0.5], [-3.8, 1.3], [-5.6, 1.3]]}
    stations:
      - {name: goal_1, kind: goal, position: [8.868, 2.755]}
    areas:
      - {name: robot_start, kind: robot_start, bounds: [-0.6, -1.0, 0.6, -0.2]}

Validation (in the dataclasses' ``__post_init__``, so hand-built layouts are checked too)
raises :class:`~thor_sim.data.errors.DataError` naming the file and the element.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any, Final

import numpy as np

from thor_sim.data.errors import DataError, fmt_value
from thor_sim.world.geometry import (
    distance_to_segments,
    points_in_polygon,
    polygon_edges,
    polygons_overlap,
    rectangle,
    self_intersection,
    signed_area,
)
from thor_sim.world.layout_checks import (
    check_bounds,
    check_counts,
    check_extent,
    check_name,
    fmt_point,
    vertex_array,
)
from thor_sim.yaml_io import YamlError, parse_json, read_text, read_yaml

STATION_KINDS: Final[frozenset[str]] = frozenset(
    {
        "box_source",
        "box_target",
        "bucket_source",
        "bucket_target",
        "bin_source",
        "bin_target",
        "lo_source",
        "lo_target",
        "goal",
        "card",
        "hri",
        "robot_start",
        "robot_park",
    }
)
"""Allowed ``Station.kind`` values."""

AREA_KINDS: Final[frozenset[str]] = frozenset({"robot_start", "robot_park"})
"""Allowed ``Area.kind`` values."""

DEFAULT_LAYOUT_NAME: Final[str] = "thor_magni"
"""The shipped layout (``thor_sim/assets/layouts/thor_magni.yaml``)."""

_TOP_KEYS: Final[frozenset[str]] = frozenset(
    {"name", "units", "walls", "obstacles", "stations", "areas"}
)
_UNIT_SCALE: Final[dict[str, float]] = {"m": 1.0, "mm": 0.001}


@dataclass(frozen=True, eq=False)
class Obstacle:
    """A static obstacle polygon.

    Attributes:
        name: unique name, e.g. ``shelf_1``.
        kind: ``shelf`` | ``table`` | ``rack`` | ``wall`` | other free text.
        polygon: (V, 2) vertices [m], counter-clockwise, not closed (a clockwise input is
            reversed; a repeated closing vertex is dropped).
    """

    name: str
    kind: str
    polygon: np.ndarray

    def __post_init__(self) -> None:
        check_name(self.name, "obstacle")
        what = f"obstacle {self.name!r}"
        poly = vertex_array(self.polygon, f"{what}: polygon", (None, 2))
        if len(poly) > 1 and np.array_equal(poly[0], poly[-1]):
            poly = poly[:-1]
        if len(poly) < 3:
            raise DataError(f"{what}: polygon needs at least 3 vertices, got {len(poly)}")
        if np.any(np.all(np.diff(poly, axis=0, append=poly[:1]) == 0, axis=1)):
            raise DataError(f"{what}: polygon repeats a vertex consecutively")
        crossing = self_intersection(poly)
        if crossing is not None:
            raise DataError(
                f"{what}: polygon is self-intersecting (edges {crossing[0]} and {crossing[1]} cross)"
            )
        area = signed_area(poly)
        if abs(area) < 1e-9:
            raise DataError(f"{what}: polygon has zero area (|area| < 1e-9 m²)")
        if area < 0:
            poly = poly[::-1].copy()
        poly.setflags(write=False)
        object.__setattr__(self, "polygon", poly)

    def contains(self, points: np.ndarray) -> np.ndarray:
        """(N,) bool: points strictly inside the polygon."""
        return points_in_polygon(points, self.polygon)


@dataclass(frozen=True, eq=False)
class Station:
    """A named point of interest.

    Attributes:
        name: unique name, e.g. ``box_source_1`` or ``goal_3``.
        kind: ``box_source`` | ``box_target`` | ``bucket_source`` | ``bucket_target`` |
            ``bin_source`` | ``bin_target`` | ``lo_source`` | ``lo_target`` | ``goal`` |
            ``card`` | ``hri`` | ``robot_start`` | ``robot_park``.
        position: (2,) [m].
    """

    name: str
    kind: str
    position: np.ndarray

    def __post_init__(self) -> None:
        check_name(self.name, "station")
        what = f"station {self.name!r}"
        if self.kind not in STATION_KINDS:
            raise DataError(
                f"{what}: unknown kind {self.kind!r}; expected one of {sorted(STATION_KINDS)}"
            )
        pos = vertex_array(self.position, f"{what}: position", (2,))
        pos.setflags(write=False)
        object.__setattr__(self, "position", pos)


@dataclass(frozen=True)
class Area:
    """An axis-aligned rectangle, e.g. a robot start/parking area: (xmin, ymin, xmax, ymax) [m]."""

    name: str
    kind: str
    bounds: tuple[float, float, float, float]

    def __post_init__(self) -> None:
        check_name(self.name, "area")
        what = f"area {self.name!r}"
        if self.kind not in AREA_KINDS:
            raise DataError(
                f"{what}: unknown kind {self.kind!r}; expected one of {sorted(AREA_KINDS)}"
            )
        object.__setattr__(self, "bounds", check_bounds(self.bounds, f"{what}: bounds"))

    @property
    def center(self) -> np.ndarray:
        """(2,) centre of the rectangle [m]."""
        x0, y0, x1, y1 = self.bounds
        return np.array([(x0 + x1) / 2, (y0 + y1) / 2])


@dataclass(frozen=True, eq=False)
class Layout:
    """A warehouse layout.

    Attributes:
        name: layout name.
        bounds: outer walls as the rectangle (xmin, ymin, xmax, ymax) [m].
        obstacles: static obstacles.
        stations: named stations and goals.
        areas: robot start/parking areas.
    """

    name: str
    bounds: tuple[float, float, float, float]
    obstacles: tuple[Obstacle, ...]
    stations: tuple[Station, ...]
    areas: tuple[Area, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "bounds", check_bounds(self.bounds, "walls"))
        check_extent(*self.size, "walls")
        object.__setattr__(self, "obstacles", tuple(self.obstacles))
        object.__setattr__(self, "stations", tuple(self.stations))
        object.__setattr__(self, "areas", tuple(self.areas))
        check_counts(len(self.obstacles), len(self.stations) + len(self.areas))
        seen: dict[str, str] = {}
        for kind, items in (
            ("obstacle", self.obstacles),
            ("station", self.stations),
            ("area", self.areas),
        ):
            for item in items:
                if item.name in seen:
                    raise DataError(f"duplicate name {item.name!r} ({seen[item.name]} and {kind})")
                seen[item.name] = kind
        x0, y0, x1, y1 = self.bounds
        for obs in self.obstacles:
            outside = (
                (obs.polygon[:, 0] < x0)
                | (obs.polygon[:, 0] > x1)
                | (obs.polygon[:, 1] < y0)
                | (obs.polygon[:, 1] > y1)
            )
            if np.any(outside):
                k = int(np.argmax(outside))
                raise DataError(
                    f"obstacle {obs.name!r} lies outside the walls: vertex {k} "
                    f"{fmt_point(obs.polygon[k])} is not within x {x0}..{x1}, y {y0}..{y1}"
                )
        positions = np.array([st.position for st in self.stations]).reshape(-1, 2)
        for st, inside in zip(self.stations, self.contains_point(positions), strict=True):
            if not inside:
                raise DataError(
                    f"station {st.name!r} at {fmt_point(st.position)} lies outside the walls "
                    f"(x {x0}..{x1}, y {y0}..{y1})"
                )
        for obs in self.obstacles if len(positions) else ():
            hit = obs.contains(positions)
            if hit.any():
                st = self.stations[int(np.argmax(hit))]
                raise DataError(
                    f"station {st.name!r} at {fmt_point(st.position)} lies inside obstacle {obs.name!r}"
                )
        for area in self.areas:
            a0, b0, a1, b1 = area.bounds
            if a0 < x0 or b0 < y0 or a1 > x1 or b1 > y1:
                raise DataError(f"area {area.name!r} {area.bounds} lies outside the walls")
            rect = rectangle(area.bounds)
            for obs in self.obstacles:
                if polygons_overlap(rect, obs.polygon):
                    raise DataError(f"area {area.name!r} overlaps obstacle {obs.name!r}")
        starts, ends = polygon_edges([o.polygon for o in self.obstacles])
        object.__setattr__(self, "_edge_starts", starts)
        object.__setattr__(self, "_edge_ends", ends)

    # ------------------------------------------------------------------ lookups
    def stations_of(self, kind: str) -> tuple[Station, ...]:
        """All stations of one kind, in file order."""
        return tuple(s for s in self.stations if s.kind == kind)

    def station(self, name: str) -> Station:
        """The station called ``name``."""
        for s in self.stations:
            if s.name == name:
                return s
        raise KeyError(f"no station {name!r} in layout {self.name!r}")

    def area(self, name: str) -> Area:
        """The area called ``name``."""
        for a in self.areas:
            if a.name == name:
                return a
        raise KeyError(f"no area {name!r} in layout {self.name!r}")

    def areas_of(self, kind: str) -> tuple[Area, ...]:
        """All areas of one kind, in file order."""
        return tuple(a for a in self.areas if a.kind == kind)

    # ------------------------------------------------------------------ geometry
    @property
    def size(self) -> tuple[float, float]:
        """Room width and depth [m]."""
        x0, y0, x1, y1 = self.bounds
        return x1 - x0, y1 - y0

    def contains_point(self, points: np.ndarray) -> np.ndarray:
        """(N,) bool: points (N, 2) or (2,) [m] within the outer walls (boundary included)."""
        pts = np.atleast_2d(np.asarray(points, dtype=np.float64))
        x0, y0, x1, y1 = self.bounds
        return (pts[:, 0] >= x0) & (pts[:, 0] <= x1) & (pts[:, 1] >= y0) & (pts[:, 1] <= y1)

    def inside_obstacle(self, points: np.ndarray) -> np.ndarray:
        """(N,) bool: points strictly inside any obstacle."""
        pts = np.atleast_2d(np.asarray(points, dtype=np.float64))
        inside = np.zeros(len(pts), dtype=bool)
        for obs in self.obstacles:
            inside |= obs.contains(pts)
        return inside

    def clearance(self, points: np.ndarray) -> np.ndarray:
        """(N,) signed distance [m] from points (N, 2) to the nearest wall or obstacle edge.

        Negative inside an obstacle or outside the walls.
        """
        pts = np.atleast_2d(np.asarray(points, dtype=np.float64))
        x0, y0, x1, y1 = self.bounds
        wall = np.minimum.reduce([pts[:, 0] - x0, x1 - pts[:, 0], pts[:, 1] - y0, y1 - pts[:, 1]])
        if not len(self._edge_starts):  # type: ignore[attr-defined]
            return wall
        dist = distance_to_segments(pts, self._edge_starts, self._edge_ends)  # type: ignore[attr-defined]
        dist = np.where(self.inside_obstacle(pts), -dist, dist)
        return np.minimum(wall, dist)

    def is_free(self, points: np.ndarray, clearance: float = 0.0) -> np.ndarray:
        """(N,) bool: points at least ``clearance`` [m] from every wall and obstacle."""
        return self.clearance(points) >= clearance


def _expect_list(doc: dict[str, Any], key: str) -> list[Any]:
    value = doc.get(key, [])
    if value is None:
        return []
    if not isinstance(value, list):
        raise DataError(f"{key!r} must be a list, got {type(value).__name__}")
    return value


def _element(item: Any, index: int, section: str, keys: tuple[str, ...]) -> dict[str, Any]:
    label = f"{section}[{index}]"
    if not isinstance(item, dict):
        raise DataError(f"{label} must be a mapping with keys {list(keys)}, got {fmt_value(item)}")
    name = item.get("name", f"#{index}")
    missing = [k for k in keys if k not in item]
    if missing:
        raise DataError(f"{label} ({name!r}) is missing {missing}")
    extra = sorted(set(item) - set(keys))
    if extra:
        raise DataError(f"{label} ({name!r}) has unknown keys {extra}; expected {list(keys)}")
    return item


def layout_from_dict(doc: Any) -> Layout:
    """Build and validate a :class:`Layout` from a parsed YAML/JSON document."""
    if not isinstance(doc, dict):
        raise DataError(f"a layout file must hold a mapping, got {type(doc).__name__}")
    unknown = sorted(set(doc) - _TOP_KEYS)
    if unknown:
        raise DataError(f"unknown top-level keys {unknown}; expected some of {sorted(_TOP_KEYS)}")
    if "walls" not in doc:
        raise DataError("missing 'walls' (xmin, ymin, xmax, ymax)")
    units = doc.get("units", "m")
    if units not in _UNIT_SCALE:
        raise DataError(f"'units' must be one of {sorted(_UNIT_SCALE)}, got {fmt_value(units)}")
    scale = _UNIT_SCALE[units]
    walls = check_bounds(doc["walls"], "walls")
    check_extent((walls[2] - walls[0]) * scale, (walls[3] - walls[1]) * scale, "walls")
    check_counts(
        len(_expect_list(doc, "obstacles")),
        len(_expect_list(doc, "stations")) + len(_expect_list(doc, "areas")),
    )
    obstacles = []
    for i, item in enumerate(_expect_list(doc, "obstacles")):
        item = _element(item, i, "obstacles", ("name", "kind", "polygon"))
        poly = vertex_array(item["polygon"], f"obstacle {item['name']!r}: polygon", (None, 2))
        obstacles.append(Obstacle(name=item["name"], kind=str(item["kind"]), polygon=poly * scale))
    stations = []
    for i, item in enumerate(_expect_list(doc, "stations")):
        item = _element(item, i, "stations", ("name", "kind", "position"))
        pos = vertex_array(item["position"], f"station {item['name']!r}: position", (2,))
        stations.append(Station(name=item["name"], kind=str(item["kind"]), position=pos * scale))
    areas = []
    for i, item in enumerate(_expect_list(doc, "areas")):
        item = _element(item, i, "areas", ("name", "kind", "bounds"))
        bounds = check_bounds(item["bounds"], f"area {item['name']!r}: bounds")
        areas.append(
            Area(name=item["name"], kind=str(item["kind"]), bounds=tuple(b * scale for b in bounds))
        )
    return Layout(
        name=str(doc.get("name", "layout")),
        bounds=tuple(b * scale for b in walls),  # type: ignore[arg-type]
        obstacles=tuple(obstacles),
        stations=tuple(stations),
        areas=tuple(areas),
    )


def read_layout_document(path: str | Path) -> Any:
    """The parsed YAML/JSON document of a layout or map file (FileNotFoundError when
    missing, :class:`DataError` naming the file when it does not parse)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"layout file not found: {path}")
    try:
        if path.suffix.lower() == ".json":
            return parse_json(read_text(path), str(path))
        return read_yaml(path)
    except YamlError as exc:
        what = "cannot read layout" if exc.not_text else "cannot parse layout"
        raise DataError(f"{what}: {exc.reason}", file=str(path)) from None


def layout_path(name: str = DEFAULT_LAYOUT_NAME) -> Path:
    """Path of a shipped layout file ``thor_sim/assets/layouts/<name>.yaml``."""
    ref = resources.files("thor_sim").joinpath("assets", "layouts", f"{name}.yaml")
    with resources.as_file(ref) as p:
        return Path(p)


def default_layout() -> Layout:
    """The shipped layout modelled on the THÖR-MAGNI lab (a plain layout file; any file,
    occupancy maps and ``auto`` included: :func:`thor_sim.world.layout_io.load_layout`)."""
    path = layout_path(DEFAULT_LAYOUT_NAME)
    try:
        return layout_from_dict(read_layout_document(path))
    except DataError as exc:
        raise DataError(str(exc), file=str(path)) from None
