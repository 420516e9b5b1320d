"""Bad-input corpus for the data layer: each malformed file makes `thor-sim data stats`
exit 2 with a message naming the file (and line/column where there is one); the cases
marked ``replay`` are refused by the environment with the same message, so the data
commands and the env accept exactly the same files."""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import gymnasium as gym
import pandas as pd
import pytest
from typer.testing import CliRunner

import envs
from thor_sim.cli.main import app
from thor_sim.data import DataError
from thor_sim.world.layout import layout_path

FIXTURES = Path(__file__).parent / "fixtures"
ACT = FIXTURES / "act_tiny.csv"
LHMP = FIXTURES / "lhmp_tiny.csv"
runner = CliRunner()


def _act() -> pd.DataFrame:
    return pd.read_csv(ACT, dtype=str, keep_default_na=False)


def _lhmp() -> pd.DataFrame:
    """The format-B fixture with y halved, so that it lies inside the lab layout."""
    frame = pd.read_csv(LHMP, dtype=str, keep_default_na=False)
    frame["y"] = (frame["y"].astype(float) / 2).map(repr)
    return frame


def _write(frame: pd.DataFrame, path: Path) -> Path:
    frame.to_csv(path, index=False, lineterminator="\n")
    return path


def binary(tmp: Path) -> Path:
    path = tmp / "binary.csv"
    path.write_bytes(b"PK\x03\x04\x14\x00\x00\x00\x08\x00\xff\xfe" + bytes(range(256)))
    return path


def latin1(tmp: Path) -> Path:
    path = tmp / "latin1.csv"
    text = ACT.read_text(encoding="utf-8").replace("Helmet_2", "Helmet_é")
    path.write_bytes(text.encode("latin-1"))
    return path


def spaced_header(tmp: Path) -> Path:
    lines = ACT.read_text().splitlines()
    path = tmp / "spaced.csv"
    path.write_text("\n".join([", ".join(lines[0].split(",")), *lines[1:]]) + "\n")
    return path


def inf_value(tmp: Path) -> Path:
    frame = _act()
    frame.loc[4, "x"] = "inf"
    return _write(frame, tmp / "inf.csv")


def minus_inf_time(tmp: Path) -> Path:
    frame = _act()
    frame.loc[6, "Time"] = "-inf"
    return _write(frame, tmp / "minf.csv")


def nan_value(tmp: Path) -> Path:
    frame = _act()
    frame.loc[9, "y"] = "NaN"
    return _write(frame, tmp / "nan.csv")


def millimetres(tmp: Path) -> Path:
    frame = _act()
    for c in ("x", "y"):
        frame[c] = (frame[c].astype(float) * 1000).map(repr)
    return _write(frame, tmp / "mm.csv")


def symlink_loop(tmp: Path) -> Path:
    path = tmp / "loop.csv"
    os.symlink(path, path)
    return path


def symlink_loop_in_dir(tmp: Path) -> Path:
    folder = tmp / "dir"
    folder.mkdir()
    (folder / "a.csv").write_text(ACT.read_text())
    os.symlink(folder / "b.csv", folder / "b.csv")
    return folder


def broken_symlink(tmp: Path) -> Path:
    path = tmp / "broken.csv"
    os.symlink(tmp / "gone.csv", path)
    return path


def duplicate_file(tmp: Path) -> Path:
    folder = tmp / "dir"
    folder.mkdir()
    (folder / "a.csv").write_text(ACT.read_text())
    (folder / "copy.csv").write_text(ACT.read_text())
    return folder


def same_run_two_files(tmp: Path) -> Path:
    folder = tmp / "dir"
    folder.mkdir()
    (folder / "a.csv").write_text(ACT.read_text())
    frame = _act()
    frame["dataset_name"] = "Scenario_2"  # different bytes, same run (file_name)
    _write(frame, folder / "b.csv")
    return folder


def repeated_tracklet(tmp: Path) -> Path:
    frame = _act()
    copy = frame.iloc[:20].copy()
    copy["tracklet_id"] = "9"
    return _write(pd.concat([frame, copy], ignore_index=True), tmp / "repeat.csv")


def repeated_tracklet_other_agent(tmp: Path) -> Path:
    frame = _act()
    copy = frame.iloc[:20].copy()
    copy["tracklet_id"], copy["ag_id"] = "9", "Helmet_7"
    return _write(pd.concat([frame, copy], ignore_index=True), tmp / "repeat2.csv")


def repeated_tracklet_lhmp(tmp: Path) -> Path:
    frame = _lhmp()
    copy = frame.iloc[:20].copy()
    copy["tracklet_id"] = "99"
    return _write(pd.concat([frame, copy], ignore_index=True), tmp / "repeat_b.csv")


def half_second_step(tmp: Path) -> Path:
    frame = _act()
    frame["Time"] = (frame["Time"].astype(float) * 1.25).round(6).map(repr)
    return _write(frame, tmp / "step05.csv")


def irregular_step(tmp: Path) -> Path:
    frame = _act()
    frame.loc[5, "Time"] = "2.1"
    return _write(frame, tmp / "irregular.csv")


def extra_cells(tmp: Path) -> Path:
    lines = ACT.read_text().splitlines()
    lines[12] += ",1.0,extra"
    path = tmp / "extra.csv"
    path.write_text("\n".join(lines) + "\n")
    return path


def missing_cells(tmp: Path) -> Path:
    lines = ACT.read_text().splitlines()
    lines[30] = ",".join(lines[30].split(",")[:-3])
    path = tmp / "short.csv"
    path.write_text("\n".join(lines) + "\n")
    return path


def missing_column(tmp: Path) -> Path:
    return _write(_act().drop(columns=["file_name"]), tmp / "nocol.csv")


def unknown_action(tmp: Path) -> Path:
    frame = _act()
    frame.loc[3, "action"] = "Dance"
    return _write(frame, tmp / "action.csv")


def unknown_class(tmp: Path) -> Path:
    frame = _lhmp()
    frame.loc[21, "data_label"] = "Robot Operator"
    return _write(frame, tmp / "class.csv")


def duplicate_in_run(tmp: Path) -> Path:
    """Format B: Helmet_3's second tracklet starts at its first one's last time."""
    frame = _lhmp()
    second = frame.iloc[:20].copy()
    times = frame["Time"].astype(float).iloc[:20]
    second["Time"] = (times + 7.6).round(6).map(repr)
    second["x"] = (second["x"].astype(float) + 0.05).round(6).map(repr)
    second["tracklet_id"] = "9"
    return _write(pd.concat([frame, second], ignore_index=True), tmp / "dup_run.csv")


def empty(tmp: Path) -> Path:
    path = tmp / "empty.csv"
    path.write_text("")
    return path


def header_only(tmp: Path) -> Path:
    path = tmp / "header.csv"
    path.write_text(ACT.read_text().splitlines()[0] + "\n")
    return path


def not_a_tracklet_file(tmp: Path) -> Path:
    path = tmp / "odd.csv"
    path.write_text("a,b\n1,2\n")
    return path


# (builder, phrase, expected line or None, replayed by the env too)
CASES: dict[str, tuple[Callable[[Path], Path], str, int | None, bool]] = {
    "binary": (binary, "binary file, not CSV text", 1, False),
    "latin1": (latin1, "not UTF-8 text: byte 0xe9", 22, False),
    "spaced_header": (spaced_header, "header names with spaces around them", 1, False),
    "inf": (inf_value, "value inf is not finite", 6, True),
    "minus_inf_time": (minus_inf_time, "value -inf is not finite", 8, False),
    "nan": (nan_value, "position is missing (NaN)", 11, True),
    "millimetres": (millimetres, "coordinate 400 is beyond ±100 m", 3, False),
    "symlink_loop": (symlink_loop, "symlink loop", None, True),
    "symlink_loop_in_dir": (symlink_loop_in_dir, "symlink loop", None, False),
    "broken_symlink": (broken_symlink, "broken symlink", None, False),
    "duplicate_file": (duplicate_file, "same content as", None, True),
    "same_run_two_files": (same_run_two_files, "also comes from", None, True),
    "repeated_tracklet": (repeated_tracklet, "tracklet 9 repeats tracklet 1", 42, True),
    "repeated_tracklet_other_agent": (
        repeated_tracklet_other_agent,
        "tracklet 9 repeats tracklet 1",
        42,
        False,
    ),
    "repeated_tracklet_lhmp": (repeated_tracklet_lhmp, "tracklet 99 repeats tracklet 7", 42, True),
    "half_second_step": (half_second_step, "tracklet 1 is sampled every 0.5 s", 3, True),
    "irregular_step": (irregular_step, "irregular time step", 7, False),
    "extra_cells": (
        extra_cells,
        "extra cells: the row has 15 cells but the header has 13 columns",
        13,
        True,
    ),
    "missing_cells": (missing_cells, "missing cells: the row has 10 cells", 31, False),
    "missing_column": (missing_column, "missing columns ['file_name']; format A", 1, False),
    "unknown_action": (unknown_action, "unknown action 'Dance'", 5, False),
    "unknown_class": (unknown_class, "unknown agent class 'Robot Operator'", 23, False),
    "duplicate_in_run": (
        duplicate_in_run,
        "agent 'Helmet_3' already has a sample at time 107.6 s (line 21) in run 1",
        42,
        True,
    ),
    "empty": (empty, "file is empty", 1, False),
    "header_only": (header_only, "no data rows", None, False),
    "unknown_format": (not_a_tracklet_file, "cannot tell the format", None, False),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_data_stats_refuses(name: str, tmp_path: Path) -> None:
    builder, phrase, line, _ = CASES[name]
    path = builder(tmp_path)
    result = runner.invoke(app, ["data", "stats", str(path)])
    assert result.exit_code == 2, (result.exit_code, result.output)
    message = result.stderr
    assert message.startswith(f"error: {path}"), message
    assert phrase in message, message
    if line is not None:
        assert f"line {line}" in message, message
    assert "Traceback" not in message and "np.float64" not in message
    assert message.count("\n") == 1  # one line, no traceback


@pytest.mark.parametrize("name", sorted(n for n, case in CASES.items() if case[3]))
def test_env_refuses_the_same_files(name: str, tmp_path: Path) -> None:
    builder, phrase, _, _ = CASES[name]
    path = builder(tmp_path)
    with pytest.raises(DataError) as info:
        gym.make(envs.ENV_ID, data=str(path), predictor="none")
    assert phrase in str(info.value)


def test_people_outside_the_layout_refused_by_the_env(tmp_path: Path) -> None:
    """A file 80 m off the room: metres (stats accepts it), but it cannot be replayed in
    the lab layout, so the env refuses with a count instead of replaying an empty room.
    (Without a layout, external data replays in layout auto, a box around the data.)"""
    frame = _act()
    frame["x"] = (frame["x"].astype(float) + 89.0).map(repr)
    path = _write(frame, tmp_path / "far.csv")
    assert runner.invoke(app, ["data", "stats", str(path)]).exit_code == 0
    lab = str(layout_path())
    with pytest.raises(DataError) as info:
        gym.make(envs.ENV_ID, data=str(path), layout=lab, predictor="none")
    message = str(info.value)
    assert message.startswith(str(path)), message
    assert "40 logged positions of 2 agents in 1 recordings lie more than 1 m outside" in message
    assert "agent 'Helmet_1' at t = 0 s, (89, 0) m" in message


def test_subprocess_exit_code_and_no_traceback(tmp_path: Path) -> None:
    path = binary(tmp_path)
    root = Path(__file__).resolve().parents[1]
    env = {**os.environ, "PYTHONPATH": str(root)}
    proc = subprocess.run(
        [sys.executable, "-m", "thor_sim.cli.main", "data", "stats", str(path)],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
    )
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.strip() == (
        f"error: {path}, line 1: binary file, not CSV text (NUL byte at byte offset 5); "
        "expected a UTF-8 CSV text file"
    )


def test_scene_recordings_outside_the_layout_warn_with_a_count(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    """Scenes built in code (scene_recordings=) are the caller's explicit choice: the
    same check is logged as a counted warning instead of refusing."""
    from thor_sim.data.loaders import load_recordings

    frame = _act()
    frame["x"] = (frame["x"].astype(float) + 89.0).map(repr)
    recordings = load_recordings(_write(frame, tmp_path / "far.csv"))
    with caplog.at_level("WARNING", logger="envs.sources"):
        gym.make(envs.ENV_ID, scene_recordings=recordings, predictor="none")
    assert "40 logged positions of 2 agents in 1 recordings" in caplog.text
