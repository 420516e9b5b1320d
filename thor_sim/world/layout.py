"""Warehouse layouts as data: walls, obstacle polygons, stations, goals, robot areas.

A layout is a YAML/JSON file (see ``thor_sim/assets/layouts/thor_magni.yaml``) loaded into
frozen dataclasses. All coordinates are metres in the recording frame.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np


@dataclass(frozen=True)
class Obstacle:
    """A static obstacle polygon.

    Attributes:
        name: unique name, e.g. ``shelf_1``.
        kind: ``shelf`` | ``table`` | ``rack`` | ``wall`` | other free text.
        polygon: (V, 2) vertices [m], counter-clockwise, not closed.
    """

    name: str
    kind: str
    polygon: np.ndarray


@dataclass(frozen=True)
class Station:
    """A named point of interest.

    Attributes:
        name: unique name, e.g. ``box_source_1`` or ``goal_3``.
        kind: ``box_source`` | ``box_target`` | ``bucket_source`` | ``bucket_target`` |
            ``bin_source`` | ``bin_target`` | ``lo_source`` | ``lo_target`` | ``goal`` |
            ``card`` | ``robot_start`` | ``robot_park``.
        position: (2,) [m].
    """

    name: str
    kind: str
    position: np.ndarray


@dataclass(frozen=True)
class Area:
    """An axis-aligned rectangle, e.g. a robot start/parking area: (xmin, ymin, xmax, ymax) [m]."""

    name: str
    kind: str
    bounds: tuple[float, float, float, float]


@dataclass(frozen=True)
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

    def stations_of(self, kind: str) -> tuple[Station, ...]:
        """All stations of one kind, in file order."""
        return tuple(s for s in self.stations if s.kind == kind)

    def station(self, name: str) -> Station:
        """The station called ``name``."""
        for s in self.stations:
            if s.name == name:
                return s
        raise KeyError(f"no station {name!r} in layout {self.name!r}")


def load_layout(path: str | Path) -> Layout:
    """Read and validate a layout YAML/JSON file."""
    raise NotImplementedError  # filled in by the warehouse-world work


def default_layout() -> Layout:
    """The shipped layout modelled on the THÖR-MAGNI lab."""
    raise NotImplementedError  # filled in by the warehouse-world work
