"""Resource limits (thor_sim.limits): oversized maps, layouts, images, sample and people
counts are refused before anything they size is allocated, in a few seconds, with a
one-line error naming the file and key.

Each case runs in a child process under a 3 GiB address-space limit (``RLIMIT_AS``) and a
timeout, so a regression (an allocation before the check, a slow refusal) fails the test
instead of exhausting the machine. The child measures the time from the call to the
refusal (imports excluded).
"""

from __future__ import annotations

import json
import resource
import struct
import subprocess
import sys
import zlib
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from thor_sim import limits

REPO = Path(__file__).resolve().parents[1]
MEMORY: int = 3 << 30  # [bytes] address space of the child
TIMEOUT: float = 120.0  # [s] the child's whole run, imports included
REFUSE_WITHIN: float = 10.0  # [s] from the call to the refusal


def _limit_memory() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY, MEMORY))


def refused(call: str, setup: str = "") -> dict:
    """Run ``call`` (an expression) in a memory-limited child; the exception it raised
    (type, message) and the seconds it took. Fails when it returned or ran out of memory."""
    code = "\n".join(
        [
            "import json, time",
            setup,
            "start = time.perf_counter()",
            "try:",
            f"    {call}",
            "    out = {'type': None}",
            "except BaseException as exc:",
            "    out = {'type': type(exc).__name__, 'message': str(exc)}",
            "out['seconds'] = time.perf_counter() - start",
            "print(json.dumps(out))",
        ]
    )
    proc = subprocess.run(
        [sys.executable, "-c", code],
        preexec_fn=_limit_memory,
        capture_output=True,
        text=True,
        timeout=TIMEOUT,
        cwd=REPO,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["type"] not in (None, "MemoryError"), out
    assert out["seconds"] < REFUSE_WITHIN, out
    assert "\n" not in out["message"]
    return out


def load(path: Path) -> dict:
    return refused(
        f"load_layout({str(path)!r})", "from thor_sim.world.layout_io import load_layout"
    )


def _png_header_only(path: Path, width: int, height: int) -> Path:
    """A PNG whose header claims ``width`` x ``height`` 8-bit grey pixels (no pixel data):
    enough for the header check, which must refuse it before decoding."""

    def chunk(kind: bytes, body: bytes) -> bytes:
        return (
            struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))
        )

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    path.write_bytes(
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", ihdr)
        + chunk(b"IDAT", zlib.compress(b""))
        + chunk(b"IEND", b"")
    )
    return path


def _ros_map(tmp_path: Path, image: str, resolution: float | str) -> Path:
    path = tmp_path / "map.yaml"
    path.write_text(f"image: {image}\nresolution: {resolution}\norigin: [0, 0, 0]\n")
    return path


def test_map_spanning_kilometres_refused_before_the_clearance_grid(tmp_path: Path) -> None:
    # 360 x 180 pixels at 10 m per pixel: 3.6 km x 1.8 km (asked for 19.3 GiB before)
    pixels = np.full((180, 360), 255, dtype=np.uint8)
    pixels[0, :] = 0
    Image.fromarray(pixels).save(tmp_path / "big.png")
    path = _ros_map(tmp_path, "big.png", 10)
    out = refused(
        f"static_map(load_layout({str(path)!r})).clearance_grid",
        "from thor_sim.world.layout_io import load_layout\n"
        "from thor_sim.world.static_map import static_map",
    )
    assert out["message"] == (
        f"{path}: map image 'big.png' (360 x 180 pixels at 'resolution' 10) span 3600 m x "
        "1800 m; a layout may be at most 200 m on a side and 10000 m² in area "
        "(thor_sim.limits.MAX_LAYOUT_SIDE, MAX_LAYOUT_AREA)"
    )


def test_layout_with_kilometre_walls_refused(tmp_path: Path) -> None:
    path = tmp_path / "huge.yaml"
    path.write_text("walls: [0, 0, 1200, 1200]\n")  # asked for 4.3 GiB before
    assert load(path)["message"] == (
        f"{path}: walls span 1200 m x 1200 m; a layout may be at most 200 m on a side and "
        "10000 m² in area (thor_sim.limits.MAX_LAYOUT_SIDE, MAX_LAYOUT_AREA)"
    )
    path.write_text("units: mm\nwalls: [0, 0, 150000, 100000]\n")  # 150 m x 100 m
    assert "walls span 150 m x 100 m" in load(path)["message"]


def test_decompression_bomb_png_refused_from_its_header(tmp_path: Path) -> None:
    # a 20,000 x 20,000 one-bit PNG: a few hundred kB on disk (Pillow raised
    # DecompressionBombError before, exit 70)
    Image.new("1", (20_000, 20_000), 1).save(tmp_path / "bomb.png", optimize=True)
    assert (tmp_path / "bomb.png").stat().st_size < 1_000_000
    path = _ros_map(tmp_path, "bomb.png", 0.001)
    out = load(path)
    assert out["type"] == "DataError"
    assert out["message"] == (
        f"{path}: {tmp_path / 'bomb.png'}: map image has more than "
        f"{2 * Image.MAX_IMAGE_PIXELS} pixels; at most 16000000 are allowed "
        "(thor_sim.limits.MAX_MAP_PIXELS)"
    )


def test_image_over_the_pixel_limit_refused_from_its_header(tmp_path: Path) -> None:
    # 6000 x 5000 = 30 M pixels: over our limit, under Pillow's; the file has no pixel data
    _png_header_only(tmp_path / "wide.png", 6000, 5000)
    path = _ros_map(tmp_path, "wide.png", 0.01)
    assert load(path)["message"] == (
        f"{path}: {tmp_path / 'wide.png'}: map image is 6000 x 5000 = 30000000 pixels; at most "
        "16000000 are allowed (thor_sim.limits.MAX_MAP_PIXELS): crop it or lower its resolution"
    )
    # a PGM header claiming 100,000 x 100,000 pixels, and nothing else
    (tmp_path / "huge.pgm").write_bytes(b"P5\n100000 100000\n255\n")
    path = _ros_map(tmp_path, "huge.pgm", 0.01)
    assert "map image is 100000 x 100000 = 10000000000 pixels" in load(path)["message"]


def test_checkerboard_map_refused_in_seconds(tmp_path: Path) -> None:
    # 256 x 256 alternating cells: 32,768 one-cell rectangles (took 66-103 s before)
    pixels = ((np.indices((256, 256)).sum(axis=0) % 2) * 255).astype(np.uint8)
    Image.fromarray(pixels).save(tmp_path / "checker.png")
    path = _ros_map(tmp_path, "checker.png", 0.05)
    assert load(path)["message"] == (
        f"{path}: map 'map': its 256 x 256 cells (32768 blocked) make 32768 obstacle "
        "rectangles; at most 5000 are allowed (thor_sim.limits.MAX_OBSTACLES): clean the map "
        "(isolated or noisy cells) or lower its resolution"
    )


def test_rectangles_counted_block_by_block_match_the_built_ones(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import thor_sim.world.occupancy_grid as grid

    monkeypatch.setattr(grid, "_CHUNK", 30)  # blocks of a few rows: every boundary case
    rng = np.random.default_rng(1)
    for _ in range(300):
        height, width = rng.integers(1, 14, 2)
        blocked = rng.random((height, width)) < rng.random()
        assert grid.count_rectangles(blocked) == (len(grid.cell_rectangles(blocked)), True)
    checker = np.indices((40, 8)).sum(axis=0) % 2 == 1  # 4 cells per row, 3 rows per block
    assert grid.count_rectangles(checker) == (160, True)
    assert grid.count_rectangles(checker, stop_above=10) == (12, False)


def test_auto_layout_around_far_apart_data_names_the_data() -> None:
    from thor_sim.data.errors import DataError
    from thor_sim.data.model import Recording
    from thor_sim.world.from_data import auto_layout

    n = 3  # two people 250 m apart: the box around them would be 254 m wide
    positions = np.array([[[0.0, 0.0]] * n, [[250.0, 1.0]] * n])
    rec = Recording(
        name="r",
        scenario="s",
        source="<test>",
        times=np.round(0.4 * np.arange(n), 6),
        ag_ids=("a", "b"),
        agent_class=np.zeros(2, dtype=np.int64),
        positions=positions,
        valid=np.ones((2, n), dtype=bool),
        actions=np.zeros((2, n), dtype=np.int64),
    )
    with pytest.raises(DataError) as info:
        auto_layout([rec])
    assert str(info.value) == (
        "layout 'auto' around the recordings: walls span 254 m x 8 m; a layout may be at most "
        "200 m on a side and 10000 m² in area (thor_sim.limits.MAX_LAYOUT_SIDE, "
        "MAX_LAYOUT_AREA) (the logged positions span x 0..250 m, y 0..1 m, plus 2 m margins)"
    )


def test_tiny_resolution_names_the_key_and_bound(tmp_path: Path) -> None:
    Image.fromarray(np.full((4, 6), 255, dtype=np.uint8)).save(tmp_path / "m.png")
    path = _ros_map(tmp_path, "m.png", "0.000001")  # gave "polygon has zero area" before
    assert load(path)["message"] == (
        f"{path}: 'resolution' must be >= 0.001 metres per pixel "
        "(thor_sim.limits.MIN_MAP_RESOLUTION), got 1e-06"
    )


def test_layout_obstacle_and_vertex_counts_refused(tmp_path: Path) -> None:
    path = tmp_path / "many.yaml"
    square = "[[1, 1], [2, 1], [2, 2], [1, 2]]"
    rows = "".join(f"  - {{name: o{i}, kind: shelf, polygon: {square}}}\n" for i in range(5001))
    path.write_text("walls: [0, 0, 10, 10]\nobstacles:\n" + rows)
    assert load(path)["message"] == (
        f"{path}: 5001 obstacles; a layout may have at most 5000 (thor_sim.limits.MAX_OBSTACLES)"
    )
    angles = np.linspace(0, 2 * np.pi, 20_000, endpoint=False)
    ring = [[round(5 + 4 * np.cos(a), 6), round(5 + 4 * np.sin(a), 6)] for a in angles]
    path.write_text(
        "walls: [0, 0, 10, 10]\nobstacles:\n"
        f"  - {{name: round, kind: table, polygon: {json.dumps(ring)}}}\n"
    )
    assert load(path)["message"] == (
        f"{path}: obstacle 'round': polygon has 20000 vertices; at most 1000 are allowed per "
        "polygon (thor_sim.limits.MAX_POLYGON_VERTICES)"
    )


def test_yaml_alias_bomb_refused(tmp_path: Path) -> None:
    # nine levels of ten aliases each: 10^9 values once expanded, in a 300-byte file
    lines = ["a0: &a0 [0, 0, 0, 0, 0, 0, 0, 0, 0, 0]"]
    lines += [f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 10)}]" for i in range(1, 9)]
    path = tmp_path / "bomb.yaml"
    path.write_text("\n".join(["walls: [0, 0, 10, 10]", *lines]) + "\n")
    assert load(path)["message"] == (
        f"{path}: cannot parse layout: the document holds more than 1000000 values once its "
        "aliases are expanded at line 1"
    )


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("n_people", 10_000_000, "n_people must be at most 256 (thor_sim.limits.MAX_N_PEOPLE)"),
        ("n_rays", 10_000_000, "n_rays must be at most 4096 (thor_sim.limits.MAX_N_RAYS)"),
    ],
)
def test_env_people_and_rays_limits(key: str, value: int, message: str) -> None:
    out = refused(f"EnvConfig({key}={value})", "from envs.config import EnvConfig")
    assert out["message"] == f"{message}, got {value}"


def test_planner_sample_limits() -> None:
    setup = (
        "from agents.planners.mpc.planner import PredictiveMPC\n"
        "from agents.planners.sampler.planner import PredictiveSampler\n"
        "from thor_sim.world.layout import default_layout"
    )
    out = refused("PredictiveMPC(layout=default_layout(), n_samples=100_000_000)", setup)
    assert out["message"] == (
        "PredictiveMPC.n_samples must be at most 10000 (thor_sim.limits.MAX_PLANNER_SAMPLES), "
        "got 100000000"
    )
    out = refused("PredictiveMPC(layout=default_layout(), iterations=1_000_000)", setup)
    assert "PredictiveMPC.iterations must be at most 100" in out["message"]
    out = refused("PredictiveSampler(n_random=100_000_000)", setup)
    assert out["message"] == (
        "speed_levels, turn_levels and n_random give 100000054 candidate commands; at most "
        "10000 are allowed (thor_sim.limits.MAX_PLANNER_SAMPLES)"
    )


def test_generator_run_count_and_length_limits() -> None:
    out = refused(
        "GeneratorConfig(runs=10_000_000)",
        "from thor_sim.synthetic.generator import GeneratorConfig",
    )
    assert out["message"] == (
        "GeneratorConfig.runs must be at most 1000 (thor_sim.limits.MAX_GENERATED_RUNS), got 10000000"
    )
    out = refused(
        "GeneratorConfig(duration=(10.0, 1e9))",
        "from thor_sim.synthetic.generator import GeneratorConfig",
    )
    assert out["message"] == (
        "GeneratorConfig.duration must be at most 3600 s "
        "(thor_sim.limits.MAX_GENERATED_DURATION), got 1e+09"
    )


def test_limits_leave_room_for_real_use() -> None:
    # the THÖR-MAGNI lab at 1 cm per pixel, its layout, and the defaults all fit
    assert limits.MAX_MAP_PIXELS >= 2000 * 800
    assert limits.MAX_LAYOUT_AREA >= 20 * 8 and limits.MAX_LAYOUT_SIDE >= 20
    assert limits.MIN_MAP_RESOLUTION <= 0.01
    assert limits.MAX_N_PEOPLE >= 8 and limits.MAX_PLANNER_SAMPLES >= 32


def test_oversized_map_is_a_user_error_on_the_command_line(tmp_path: Path) -> None:
    _png_header_only(tmp_path / "wide.png", 6000, 5000)
    path = _ros_map(tmp_path, "wide.png", 0.01)
    runs = REPO / "tests" / "fixtures" / "lhmp_runs.csv"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "thor_sim.cli.main",
            "data",
            "recordings",
            str(runs),
            "--layout",
            str(path),
        ],
        preexec_fn=_limit_memory,
        capture_output=True,
        text=True,
        timeout=TIMEOUT,
        cwd=REPO,
    )
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr
    assert "map image is 6000 x 5000 = 30000000 pixels" in proc.stderr
