"""Bad map files, layouts and recordings for the room of a recording: each one is refused by
`thor-sim data recordings --layout` with exit code 2 and a message naming the file and the
problem (never a traceback)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from thor_sim.cli.main import app

RUNS_FILE = Path(__file__).parent / "fixtures" / "lhmp_runs.csv"
runner = CliRunner()
FREE = np.full((4, 6), 254, dtype=np.uint8)


def _pgm(path: Path, pixels: np.ndarray = FREE) -> None:
    h, w = pixels.shape
    path.write_bytes(b"P5\n%d %d\n255\n" % (w, h) + pixels.tobytes())


def _ros(tmp: Path, body: str, image: bytes | None = None) -> Path:
    if image is None:
        _pgm(tmp / "m.pgm")
    else:
        (tmp / "m.pgm").write_bytes(image)
    path = tmp / "map.yaml"
    path.write_text(body)
    return path


BASE = "image: m.pgm\nresolution: 0.5\norigin: [-10, -6, 0]\n"
CASES: dict[str, tuple[Callable[[Path], Path], str]] = {
    "yaw": (lambda t: _ros(t, BASE.replace("0]", "1.57]")), "yaw 1.57 rad is not supported"),
    "origin_short": (
        lambda t: _ros(t, BASE.replace("[-10, -6, 0]", "[-10, -6]")),
        "'origin' must be a list of 3 finite numbers",
    ),
    "origin_text": (
        lambda t: _ros(t, BASE.replace("[-10, -6, 0]", "here")),
        "'origin' must be a list of 3 finite numbers",
    ),
    "resolution_negative": (
        lambda t: _ros(t, BASE.replace("0.5", "-0.5")),
        "'resolution' must be >= 0.001 metres per pixel",
    ),
    "resolution_text": (
        lambda t: _ros(t, BASE.replace("0.5", "fine")),
        "'resolution' must be a finite number",
    ),
    "negate": (lambda t: _ros(t, BASE + "negate: 3\n"), "'negate' must be 0 or 1"),
    "thresholds": (
        lambda t: _ros(t, BASE + "occupied_thresh: 0.1\nfree_thresh: 0.5\n"),
        "0 <= free_thresh <= occupied_thresh <= 1",
    ),
    "mode_raw": (lambda t: _ros(t, BASE + "mode: raw\n"), "'mode' 'raw' is not supported"),
    "unknown_key": (lambda t: _ros(t, BASE + "colour: red\n"), "unknown keys ['colour']"),
    "image_missing": (
        lambda t: _ros(t, BASE.replace("m.pgm", "gone.pgm")),
        "map image 'gone.pgm' not found",
    ),
    "image_not_text": (
        lambda t: _ros(t, BASE.replace("m.pgm", "[1, 2]")),
        "'image' must be a file name",
    ),
    "pgm_truncated": (
        lambda t: _ros(t, BASE, b"P5\n6 4\n255\n" + bytes(5)),
        "PGM image truncated: 6x4 needs 24 bytes",
    ),
    "pgm_bad_header": (lambda t: _ros(t, BASE, b"P5\nsix 4\n255\n"), "PGM header: expected"),
    "pgm_p2_count": (
        lambda t: _ros(t, BASE, b"P2\n2 2\n255\n1 2 3\n"),
        "has 3 pixel values, expected 2x2 = 4",
    ),
    "pgm_over_maxval": (
        lambda t: _ros(t, BASE, b"P2\n2 1\n100\n1 200\n"),
        "pixel value 200 exceeds maxval 100",
    ),
    "not_an_image": (
        lambda t: (
            _ros(t, BASE.replace("m.pgm", "m.png"), b"P5\n1 1\n255\n\x00")
            if (t / "m.png").write_bytes(b"not a png")
            else t
        ),
        "cannot read map image",
    ),
    "all_occupied": (
        lambda t: _ros(t, BASE, b"P5\n2 2\n255\n" + bytes(4)),
        "has no free cell",
    ),
    "magni_offset": (
        lambda t: _ros(t, "image: m.pgm\nresolution: 0.01\noffset: [-860]\n"),
        "'offset' must be a list of 2 finite numbers",
    ),
    "magni_unknown_key": (
        lambda t: _ros(t, "image: m.pgm\nresolution: 0.01\noffset: [0, 0]\norigin_px: 1\n"),
        "unknown keys ['origin_px'] in a THÖR-MAGNI map YAML",
    ),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_bad_map_refused_with_exit_2(name: str, tmp_path: Path) -> None:
    builder, phrase = CASES[name]
    path = builder(tmp_path)
    result = runner.invoke(app, ["data", "recordings", str(RUNS_FILE), "--layout", str(path)])
    assert result.exit_code == 2, (result.exit_code, result.output)
    message = result.stderr
    assert phrase in message, message
    assert str(path) in message, message
    assert "Traceback" not in message and message.count("\n") == 1


def test_layout_outside_the_data_is_still_refused_by_the_env(tmp_path: Path) -> None:
    """An explicit map far from the data: the env refuses (auto applies only without one)."""
    import gymnasium as gym

    import envs
    from thor_sim.data.errors import DataError

    path = _ros(tmp_path, "image: m.pgm\nresolution: 0.5\norigin: [100, 100, 0]\n")
    with pytest.raises(DataError, match="lie more than 1 m outside layout 'map'"):
        gym.make(envs.ENV_ID, data=str(RUNS_FILE), layout=str(path), predictor="cvm")


def test_too_short_recording_refused_with_its_length(tmp_path: Path) -> None:
    """A run shorter than the 8-step history used to fail with 'has step 0.0000 s'."""
    import gymnasium as gym

    import envs
    from thor_sim.data.errors import DataError

    run = tmp_path / "THOR-Magni_120522_SC3A_R1.csv"
    lines = ["Time,frame_id,x,y,z,ag_id,data_label"]
    lines += [f"{k / 100:.2f},{k + 1},{k / 100:.3f},0.0,1.7,Helmet_1,Carrier-Box" for k in range(5)]
    run.write_text("\n".join(lines) + "\n")
    with pytest.raises(DataError) as info:
        gym.make(envs.ENV_ID, data=str(tmp_path), predictor="cvm")
    message = str(info.value)
    assert "has 1 samples on the 0.4 s grid (0 s); the environment needs at least 9" in message
    assert str(run) in message
