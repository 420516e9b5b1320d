"""Occupancy-grid layouts (ROS map_server, THÖR-MAGNI map images) and layout ``auto``."""

from __future__ import annotations

import logging
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from PIL import Image

import envs
from thor_sim.data.errors import DataError
from thor_sim.data.loaders import load_recordings
from thor_sim.world.layout_io import load_layout
from thor_sim.world.occupancy import (
    GridLayout,
    auto_layout,
    cell_rectangles,
    obstacle_overlap,
    read_pgm,
)
from thor_sim.world.planner import Planner, PlannerConfig
from thor_sim.world.render import replay_frames

RUNS_FILE = Path(__file__).parent / "fixtures" / "lhmp_runs.csv"

# 10 columns x 6 rows; 0 = occupied (black), 254 = free, 205 = unknown (ROS map_saver's grey).
#   row 0: a wall along the top
#   rows 2-3, columns 2-4: a 3x2 block; row 4, column 7: unknown
GRID = np.full((6, 10), 254, dtype=np.uint8)
GRID[0, :] = 0
GRID[2:4, 2:5] = 0
GRID[4, 7] = 205


def _pgm_p5(path: Path, pixels: np.ndarray) -> Path:
    h, w = pixels.shape
    path.write_bytes(b"P5\n# written by a test\n%d %d\n255\n" % (w, h) + pixels.tobytes())
    return path


def _pgm_p2(path: Path, pixels: np.ndarray) -> Path:
    h, w = pixels.shape
    rows = "\n".join(" ".join(str(v) for v in row) for row in pixels)
    path.write_text(f"P2\n{w} {h}\n255\n{rows}\n")
    return path


def _ros_yaml(tmp_path: Path, image: str, **overrides: object) -> Path:
    doc = {
        "image": image,
        "resolution": 0.5,
        "origin": [-2.0, -1.0, 0.0],
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
        **overrides,
    }
    lines = [f"{k}: {v}" for k, v in doc.items()]
    path = tmp_path / "map.yaml"
    path.write_text("\n".join(lines) + "\n")
    return path


def _rects(layout: GridLayout) -> list[list[float]]:
    return [[float(v) for v in r] for r in layout.rectangles]


# ROS: the image's last row (row 5) is at origin.y = -1; rows go up 0.5 m each, so row r
# spans y in [-1 + (5 - r) * 0.5, -1 + (6 - r) * 0.5]; column c spans x in [-2 + 0.5c, ...].
ROS_RECTS = [
    [-2.0, 1.5, 3.0, 2.0],  # row 0, columns 0-9
    [-1.0, 0.0, 0.5, 1.0],  # rows 2-3, columns 2-4
    [1.5, -0.5, 2.0, 0.0],  # row 4, column 7 (unknown counts as occupied)
]


@pytest.mark.parametrize("writer", [_pgm_p5, _pgm_p2])
def test_ros_map_pgm_gives_exact_rectangles(tmp_path: Path, writer) -> None:
    writer(tmp_path / "lab.pgm", GRID)
    layout = load_layout(_ros_yaml(tmp_path, "lab.pgm"))
    assert isinstance(layout, GridLayout)
    assert layout.name == "map"
    assert layout.bounds == (-2.0, -1.0, 3.0, 2.0)
    assert _rects(layout) == ROS_RECTS
    assert [o.name for o in layout.obstacles] == ["occupied_0", "occupied_1", "occupied_2"]
    # A point in the block, one in the unknown cell, one free.
    inside = layout.inside_obstacle(np.array([[-0.5, 0.5], [1.75, -0.25], [2.5, -0.75]]))
    assert inside.tolist() == [True, True, False]


def test_ros_map_png_negate_and_thresholds(tmp_path: Path) -> None:
    # Negated: occupancy = value / 255, so the inverted image gives the same map.
    Image.fromarray(255 - GRID).save(tmp_path / "lab.png")
    layout = load_layout(_ros_yaml(tmp_path, "lab.png", negate=1))
    assert _rects(layout) == ROS_RECTS
    # Raising free_thresh above the unknown grey (p = 50/255 = 0.196..) frees that cell.
    Image.fromarray(GRID).save(tmp_path / "lab.png")
    layout = load_layout(_ros_yaml(tmp_path, "lab.png", free_thresh=0.25))
    assert _rects(layout) == ROS_RECTS[:2]


def test_ros_map_clearance_is_exact(tmp_path: Path) -> None:
    _pgm_p5(tmp_path / "lab.pgm", GRID)
    layout = load_layout(_ros_yaml(tmp_path, "lab.pgm"))
    points = np.array([[1.0, 0.5], [2.5, -0.75], [-0.5, 0.5]])
    # (1.0, 0.5): 0.5 m right of the block; (2.5, -0.75): wall at y -1 is 0.25 m away;
    # (-0.5, 0.5): inside the block, 0.5 m deep.
    np.testing.assert_allclose(layout.clearance(points), [0.5, 0.25, -0.5])


def test_cell_rectangles_merge_rows() -> None:
    blocked = np.zeros((4, 5), dtype=bool)
    blocked[0:3, 1:3] = True  # one 3x2 block
    blocked[1, 4] = True
    blocked[3, :] = True
    assert cell_rectangles(blocked) == [(0, 1, 3, 3), (1, 4, 2, 5), (3, 0, 4, 5)]


def test_a_400x200_map_gives_few_rectangles(tmp_path: Path) -> None:
    grid = np.full((200, 400), 254, dtype=np.uint8)
    grid[:4, :] = grid[-4:, :] = 0
    grid[:, :4] = grid[:, -4:] = 0
    for k in range(8):  # eight shelves of 60 x 10 cells
        r, c = 30 + 20 * (k % 4) + 40 * (k // 4), 60 + 160 * (k // 4)
        grid[r : r + 10, c : c + 60] = 0
    _pgm_p5(tmp_path / "big.pgm", grid)
    layout = load_layout(_ros_yaml(tmp_path, "big.pgm", resolution=0.05, origin=[0, 0, 0]))
    assert len(layout.obstacles) == 2 + 2 + 8  # top/bottom bands, left/right side runs, shelves
    assert layout.bounds == (0.0, 0.0, 20.0, 10.0)


def test_magni_map_axis_convention(tmp_path: Path) -> None:
    """world = (pixel + offset) * resolution on the image flipped upside down: pixel
    (u, v) is column u, row v counted from the bottom, centred on that world point."""
    img = np.full((4, 6, 3), 255, dtype=np.uint8)
    img[0, 5] = 0  # file row 0 (top), column 5 -> u = 5, v = 3
    Image.fromarray(img).save(tmp_path / "1205_map.png")
    (tmp_path / "1205_map.yaml").write_text(
        "image: 1205_map.png\nresolution: 0.5\noffset: [-2, -1]\n"
    )
    layout = load_layout(tmp_path / "1205_map.yaml")
    # centre ((5 - 2) * 0.5, (3 - 1) * 0.5) = (1.5, 1.0), the cell spans +-0.25 m
    assert _rects(layout) == [[1.25, 0.75, 1.75, 1.25]]
    assert layout.bounds == (-1.25, -0.75, 1.75, 1.25)
    assert layout.inside_obstacle(np.array([[1.5, 1.0], [1.5, -0.5]])).tolist() == [True, False]


def test_magni_map_real_offsets_put_the_origin_on_pixel_860_1050(tmp_path: Path) -> None:
    # The dataset's May maps: 1 cm pixels, offset (-860, -1050): world (0, 0) is pixel
    # (860, 1050) counted from the bottom-left.
    h, w = 1100, 900
    img = np.full((h, w), 255, dtype=np.uint8)
    img[h - 1 - 1050, 860] = 0
    Image.fromarray(img).save(tmp_path / "may.png")
    (tmp_path / "may.yaml").write_text("image: may.png\nresolution: 0.01\noffset: [-860, -1050]\n")
    layout = load_layout(tmp_path / "may.yaml")
    np.testing.assert_allclose(layout.rectangles, [[-0.005, -0.005, 0.005, 0.005]], atol=1e-12)


@pytest.mark.parametrize(
    ("overrides", "phrase"),
    [
        ({"origin": [0, 0, 0.5]}, "yaw 0.5 rad is not supported"),
        ({"origin": [0, 0]}, "'origin' must be a list of 3 finite numbers"),
        ({"resolution": 0}, "'resolution' must be >= 0.001"),
        ({"negate": 2}, "'negate' must be 0 or 1"),
        ({"free_thresh": 0.9}, "0 <= free_thresh <= occupied_thresh <= 1"),
        ({"mode": "raw"}, "'mode' 'raw' is not supported"),
        ({"colour": 1}, "unknown keys ['colour']"),
        ({"image": "nope.pgm"}, "map image 'nope.pgm' not found"),
    ],
)
def test_bad_ros_maps_are_refused(tmp_path: Path, overrides: dict, phrase: str) -> None:
    _pgm_p5(tmp_path / "lab.pgm", GRID)
    path = _ros_yaml(tmp_path, overrides.pop("image", "lab.pgm"), **overrides)
    with pytest.raises((DataError, FileNotFoundError)) as info:
        load_layout(path)
    assert phrase in str(info.value) and str(path) in str(info.value)


def test_truncated_pgm_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "t.pgm"
    path.write_bytes(b"P5 4 4 255\n" + bytes(10))
    with pytest.raises(DataError, match="truncated: 4x4 needs 16 bytes of pixels, the file has 10"):
        read_pgm(path)


def test_auto_layout_boxes_the_data() -> None:
    recs = load_recordings(RUNS_FILE)
    layout = auto_layout(recs)
    # Logged positions span x -8..8, y -3.5..3.3 (see the fixture): +2 m each side.
    assert layout.bounds == (-10.0, -5.5, 10.0, 5.34)
    assert layout.obstacles == () and layout.name == "auto"
    assert load_layout("auto", recordings=recs).bounds == layout.bounds
    with pytest.raises(DataError, match="built around recordings"):
        load_layout("auto")


def test_samples_inside_obstacles_are_counted_and_warned(tmp_path: Path, caplog) -> None:
    # A map whose single obstacle covers x -8..-7, y 0.5..1.5: run 1's first agent starts
    # at (-8, 1) and walks +x by 0.32 m per 0.4 s step.
    grid = np.full((20, 40), 254, dtype=np.uint8)
    grid[7:9, 4:6] = 0  # x -8..-7, y 0.5..1.5 at 0.5 m cells from (-10, -5)
    _pgm_p5(tmp_path / "m.pgm", grid)
    path = _ros_yaml(tmp_path, "m.pgm", origin=[-10.0, -5.0, 0.0])
    layout = load_layout(path)
    assert _rects(layout) == [[-8.0, 0.5, -7.0, 1.5]]
    overlap = obstacle_overlap(load_recordings(RUNS_FILE), layout)
    assert (overlap.n_inside, overlap.first[:3]) == (4, ("magni_1205#1", "Helmet_3", 0.01))
    with caplog.at_level(logging.WARNING):
        env = gym.make(envs.ENV_ID, data=str(RUNS_FILE), layout=str(path), predictor="cvm")
    env.close()
    assert "4 of " in caplog.text and "lie inside obstacles of layout 'map'" in caplog.text


def _corridor_map(tmp_path: Path) -> Path:
    """A 20 x 10 m room (0.25 m cells) around the fixture's data with one wall block."""
    grid = np.full((44, 84), 254, dtype=np.uint8)
    grid[30:40, 40:44] = 0  # x 0..1, y -4.5..-2
    _pgm_p5(tmp_path / "room.pgm", grid)
    return _ros_yaml(tmp_path, "room.pgm", resolution=0.25, origin=[-10.0, -5.5, 0.0])


@pytest.mark.parametrize("which", ["map", "auto"])
def test_planner_sampling_and_rendering_on_every_layout(tmp_path: Path, which: str) -> None:
    recs = load_recordings(RUNS_FILE)
    layout = load_layout(_corridor_map(tmp_path) if which == "map" else "auto", recordings=recs)
    planner = Planner(layout, PlannerConfig(resolution=0.25, clearance=0.3))
    path = planner.plan(np.array([-1.0, -3.5]), np.array([2.0, -3.5]))
    assert np.allclose(path[0], [-1.0, -3.5]) and np.allclose(path[-1], [2.0, -3.5])
    assert layout.is_free(path, 0.3 - 1e-9).all()
    if which == "map":  # the wall block is in the way: the path goes around it
        assert len(path) > 2 and path[:, 1].max() > -2.0
    frame = next(iter(replay_frames(layout, recs[0], start=4.0, duration=0.0, fps=5.0, width=320)))
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.std() > 0
    env = gym.make(
        envs.ENV_ID,
        data=str(RUNS_FILE),
        layout=str(_corridor_map(tmp_path)) if which == "map" else "auto",
        predictor="cvm",
    )
    for seed in range(3):
        _, info = env.reset(seed=seed)
        x, y, _ = info["robot_pose"]
        assert env.unwrapped.layout.is_free(np.array([[x, y]]), 0.3).all()
        assert env.unwrapped.layout.is_free(env.unwrapped.goal[None], 0.0).all()
        done = False
        while not done:
            _, _, terminated, truncated, info = env.step(np.array([0.5, 0.0], np.float32))
            done = terminated or truncated
        assert "episode_metrics" in info
    env.close()
