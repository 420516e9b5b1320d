"""Warehouse layout files: loading, validation errors, geometry helpers."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
import yaml

from thor_sim.data.errors import DataError
from thor_sim.world.geometry import points_in_polygon, self_intersection, signed_area
from thor_sim.world.layout import (
    Area,
    Layout,
    Obstacle,
    Station,
    default_layout,
    layout_path,
)
from thor_sim.world.layout_io import load_layout

GOALS_MM = [
    (8868, 2755),
    (9268, -95),
    (-1006, -3815),
    (-7476, -3024),
    (-8652, -716),
    (-6972, 2657),
    (-408, 3117),
]


def _doc(**changes: object) -> dict:
    doc = {
        "name": "tiny",
        "walls": [0, 0, 10, 5],
        "obstacles": [
            {"name": "box", "kind": "shelf", "polygon": [[2, 2], [4, 2], [4, 3], [2, 3]]}
        ],
        "stations": [{"name": "goal_1", "kind": "goal", "position": [1, 1]}],
        "areas": [{"name": "park", "kind": "robot_park", "bounds": [6, 1, 7, 2]}],
    }
    doc.update(changes)
    return doc


def _write(tmp_path: Path, doc: dict, name: str = "layout.yaml") -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(doc))
    return path


def _raises(path: Path, message: str) -> None:
    with pytest.raises(DataError, match=re.escape(f"{path}: {message}")):
        load_layout(path)


def test_tiny_layout_loads_exactly(tmp_path: Path) -> None:
    layout = load_layout(_write(tmp_path, _doc()))
    assert layout.name == "tiny"
    assert layout.bounds == (0.0, 0.0, 10.0, 5.0)
    assert [o.name for o in layout.obstacles] == ["box"]
    np.testing.assert_array_equal(layout.obstacles[0].polygon, [[2, 2], [4, 2], [4, 3], [2, 3]])
    np.testing.assert_array_equal(layout.station("goal_1").position, [1.0, 1.0])
    assert layout.area("park").bounds == (6.0, 1.0, 7.0, 2.0)
    np.testing.assert_array_equal(layout.area("park").center, [6.5, 1.5])
    assert layout.stations_of("goal") == (layout.station("goal_1"),)
    assert layout.size == (10.0, 5.0)


def test_json_and_millimetre_units(tmp_path: Path) -> None:
    doc = _doc(
        units="mm",
        walls=[0, 0, 10000, 5000],
        obstacles=[
            {"name": "box", "kind": "shelf", "polygon": [[2000, 2000], [4000, 2000], [3000, 3000]]}
        ],
        stations=[{"name": "goal_1", "kind": "goal", "position": [1000, 1500]}],
        areas=[],
    )
    path = tmp_path / "layout.json"
    path.write_text(json.dumps(doc))
    layout = load_layout(path)
    assert layout.bounds == (0.0, 0.0, 10.0, 5.0)
    np.testing.assert_allclose(layout.station("goal_1").position, [1.0, 1.5])
    np.testing.assert_allclose(layout.obstacles[0].polygon, [[2, 2], [4, 2], [3, 3]])


def test_clockwise_polygon_is_reversed_and_closing_vertex_dropped() -> None:
    obs = Obstacle("o", "table", np.array([[0, 0], [0, 1], [1, 1], [1, 0], [0, 0]], dtype=float))
    assert len(obs.polygon) == 4
    assert signed_area(obs.polygon) == pytest.approx(1.0)
    assert not obs.polygon.flags.writeable


def test_geometry_helpers(tmp_path: Path) -> None:
    layout = load_layout(_write(tmp_path, _doc()))
    pts = np.array([[3.0, 2.5], [1.0, 1.0], [11.0, 1.0], [4.5, 2.5]])
    np.testing.assert_array_equal(layout.contains_point(pts), [True, True, False, True])
    np.testing.assert_array_equal(layout.inside_obstacle(pts), [True, False, False, False])
    np.testing.assert_allclose(layout.clearance(pts), [-0.5, 1.0, -1.0, 0.5])
    np.testing.assert_array_equal(layout.is_free(pts, 0.5), [False, True, False, True])
    np.testing.assert_array_equal(layout.is_free(pts, 0.6), [False, True, False, False])
    assert layout.is_free(np.array([1.0, 1.0]))[0]


def test_points_in_polygon_and_self_intersection() -> None:
    square = np.array([[0, 0], [2, 0], [2, 2], [0, 2]], dtype=float)
    np.testing.assert_array_equal(
        points_in_polygon(np.array([[1, 1], [3, 1], [1, -0.1]]), square), [True, False, False]
    )
    assert self_intersection(square) is None
    bowtie = np.array([[0, 0], [2, 2], [2, 0], [0, 2]], dtype=float)
    assert self_intersection(bowtie) == (0, 2)


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        (
            {"obstacles": [{"name": "far", "kind": "rack", "polygon": [[8, 1], [11, 1], [9, 2]]}]},
            "obstacle 'far' lies outside the walls: vertex 1 (11.000, 1.000) is not within "
            "x 0.0..10.0, y 0.0..5.0",
        ),
        (
            {"stations": [{"name": "goal_9", "kind": "goal", "position": [3, 2.5]}]},
            "station 'goal_9' at (3.000, 2.500) lies inside obstacle 'box'",
        ),
        (
            {"stations": [{"name": "goal_9", "kind": "goal", "position": [12, 2]}]},
            "station 'goal_9' at (12.000, 2.000) lies outside the walls (x 0.0..10.0, y 0.0..5.0)",
        ),
        (
            {
                "obstacles": [
                    {"name": "bow", "kind": "table", "polygon": [[1, 1], [3, 3], [3, 1], [1, 3]]}
                ]
            },
            "obstacle 'bow': polygon is self-intersecting (edges 0 and 2 cross)",
        ),
        (
            {"obstacles": [{"name": "flat", "kind": "table", "polygon": [[1, 1], [2, 1]]}]},
            "obstacle 'flat': polygon needs at least 3 vertices, got 2",
        ),
        (
            {"obstacles": [{"name": "bad", "kind": "table", "polygon": [1, 2, 3]}]},
            "obstacle 'bad': polygon must have shape (V, 2), got (3,)",
        ),
        (
            {
                "obstacles": [
                    {"name": "txt", "kind": "table", "polygon": [["a", 1], [2, 1], [2, 2]]}
                ]
            },
            "obstacle 'txt': polygon must be numbers of shape (V, 2)",
        ),
        (
            {"obstacles": [{"name": "line", "kind": "table", "polygon": [[1, 1], [2, 1], [3, 1]]}]},
            "obstacle 'line': polygon has zero area",
        ),
        (
            {"stations": [{"name": "box", "kind": "goal", "position": [1, 1]}]},
            "duplicate name 'box' (obstacle and station)",
        ),
        (
            {"stations": [{"name": "s", "kind": "teleporter", "position": [1, 1]}]},
            "station 's': unknown kind 'teleporter'",
        ),
        (
            {"stations": [{"name": "s", "kind": "goal", "position": [1, 1, 1]}]},
            "station 's': position must have shape (2), got (3,)",
        ),
        (
            {"areas": [{"name": "park", "kind": "robot_park", "bounds": [3, 2.5, 5, 4]}]},
            "area 'park' overlaps obstacle 'box'",
        ),
        (
            {"areas": [{"name": "park", "kind": "robot_park", "bounds": [7, 1, 6, 2]}]},
            "area 'park': bounds must satisfy xmin < xmax and ymin < ymax, got [7, 1, 6, 2]",
        ),
        (
            {"walls": [0, 0, 10]},
            "walls must be 4 finite numbers (xmin, ymin, xmax, ymax), got [0, 0, 10]",
        ),
        ({"colour": "red"}, "unknown top-level keys ['colour']"),
        (
            {"stations": [{"name": "s", "kind": "goal"}]},
            "stations[0] ('s') is missing ['position']",
        ),
        ({"units": "ft"}, "'units' must be one of ['m', 'mm'], got 'ft'"),
    ],
)
def test_validation_errors_name_file_and_element(
    tmp_path: Path, changes: dict, message: str
) -> None:
    _raises(_write(tmp_path, _doc(**changes)), message)


def test_unparsable_and_missing_files(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("walls: [0, 0\n")
    with pytest.raises(DataError, match=re.escape(f"{bad}: cannot parse layout")):
        load_layout(bad)
    not_mapping = tmp_path / "list.yaml"
    not_mapping.write_text("- 1\n- 2\n")
    _raises(not_mapping, "a layout file must hold a mapping, got list")
    with pytest.raises(FileNotFoundError):
        load_layout(tmp_path / "nope.yaml")


def test_hand_built_layout_is_validated_too() -> None:
    with pytest.raises(
        DataError, match="station 'g' at \\(1.500, 1.500\\) lies inside obstacle 'o'"
    ):
        Layout(
            name="x",
            bounds=(0, 0, 5, 5),
            obstacles=(
                Obstacle("o", "shelf", np.array([[1, 1], [2, 1], [2, 2], [1, 2]], dtype=float)),
            ),
            stations=(Station("g", "goal", np.array([1.5, 1.5])),),
            areas=(Area("a", "robot_start", (3, 3, 4, 4)),),
        )


def test_default_layout_matches_the_lab() -> None:
    layout = default_layout()
    assert layout_path().name == "thor_magni.yaml"
    assert layout.bounds == (-9.5, -4.0, 9.5, 4.0)
    goals = np.array([s.position for s in layout.stations_of("goal")])
    np.testing.assert_allclose(goals, np.array(GOALS_MM) / 1000.0, atol=1e-12)
    assert len(layout.stations_of("card")) == 7
    assert len(layout.obstacles) >= 4
    for kind in (
        "box_source",
        "box_target",
        "bucket_source",
        "bucket_target",
        "lo_source",
        "lo_target",
        "bin_source",
        "bin_target",
        "hri",
    ):
        assert layout.stations_of(kind), kind
    assert layout.areas_of("robot_start") and layout.areas_of("robot_park")
    # every station a person walks to keeps a person's clearance
    walk_to = [s.position for s in layout.stations if s.kind != "goal"]
    assert layout.clearance(np.array(walk_to)).min() >= 0.5
    # obstacles are in the middle of the room
    for obs in layout.obstacles:
        assert np.all(np.abs(obs.polygon[:, 0]) < 8.0) and np.all(np.abs(obs.polygon[:, 1]) < 3.0)
