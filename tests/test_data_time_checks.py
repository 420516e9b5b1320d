"""Time and runs checked: spans with nobody tracked split a run, memory follows the data not
its time stamps, LHMP runs split the same whatever the row order, duplicate tracklets,
resampling at rates that do not divide 0.4 s, implausible speeds, off-grid times, snapped
start times and empty ids."""

from __future__ import annotations

import json
import logging
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from envs.sources import get_recordings
from envs.warehouse_nav import WarehouseNavEnv
from thor_sim.data import DataError
from thor_sim.data.formats._recordings import MAX_GAP
from thor_sim.data.loaders import load_recordings

ROOT = Path(__file__).resolve().parents[1]
FIXTURES = Path(__file__).parent / "fixtures"
RUNS_FILE = FIXTURES / "lhmp_runs.csv"  # format B, three concatenated runs
HEADER = "Time,x,y,ag_id,agent_type,action,file_name,dataset_name,tracklet_id"


def _window(agent: str, start: float, tracklet: int, y: float = 0.0) -> list[str]:
    """20 format-A rows of one agent walking 1 m/s along x from ``start`` [s]."""
    return [
        f"{start + 0.4 * k!r},{0.4 * k:.1f},{y},{agent},Visitors-Alone,Walk,run.csv,"
        f"Scenario_2,{tracklet}"
        for k in range(20)
    ]


def _act(path: Path, rows: list[str]) -> Path:
    path.write_text("\n".join([HEADER, *rows]) + "\n")
    return path


def _gap_file(path: Path, gap_start: float) -> Path:
    """Two people tracked 0..7.6 s, then nobody until ``gap_start``, then 8 s again."""
    return _act(
        path,
        [
            *_window("Helmet_1", 0.0, 1),
            *_window("Helmet_2", 0.0, 2, y=1.0),
            *_window("Helmet_1", gap_start, 3),
            *_window("Helmet_2", gap_start, 4, y=1.0),
        ],
    )


# ------------------------------------------------------------------ gaps inside a run
def test_an_hour_with_nobody_splits_the_run(tmp_path, caplog) -> None:
    """Before: one recording of 9020 samples, every episode inside the empty hour."""
    path = _gap_file(tmp_path / "gap.csv", 3600.0)
    with caplog.at_level(logging.WARNING):
        recordings = get_recordings(str(path))
    assert [r.name for r in recordings] == ["run.csv~1", "run.csv~2"]
    for rec, start in zip(recordings, (0.0, 3600.0), strict=True):
        np.testing.assert_array_equal(rec.times, np.round(start + 0.4 * np.arange(20), 6))
        assert rec.valid.all()
    assert (
        f"{path}: recording 'run.csv' has 1 spans of more than {MAX_GAP:g} s with nobody "
        "tracked (longest 3592.4 s, from 7.6 to 3600 s): split into 2 recordings "
        "run.csv~1..run.csv~2"
    ) in caplog.text


def test_a_gap_at_the_bound_does_not_split(tmp_path) -> None:
    (rec,) = load_recordings(_gap_file(tmp_path / "gap.csv", 7.6 + MAX_GAP))
    # 0..7.6 s, nobody for exactly 10 s, 17.6..25.2 s: one recording of 64 samples
    assert rec.name == "run.csv" and rec.n_steps == 64


_LIMITED = """
import resource, sys
resource.setrlimit(resource.RLIMIT_AS, (2 << 30, 2 << 30))
from thor_sim.cli.main import app
sys.argv = ["thor-sim", "data", "recordings", sys.argv[1], "--json"]
app()
"""


def test_a_4e7_second_gap_stays_within_2_gb(tmp_path) -> None:
    """Memory follows the rows, not the time stamps (before: 3.2 GB of grid for a 7 kB
    file, MemoryError, exit 70)."""
    path = _gap_file(tmp_path / "gap.csv", 4e7)
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OPENBLAS_NUM_THREADS": "1"}
    proc = subprocess.run(
        [sys.executable, "-c", _LIMITED, str(path)],
        capture_output=True,
        text=True,
        env=env,
        timeout=180,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    summary = json.loads(proc.stdout)
    assert [r["name"] for r in summary["recordings"]] == ["run.csv~1", "run.csv~2"]
    assert [r["n_steps"] for r in summary["recordings"]] == [20, 20]


def test_an_episode_with_nobody_in_it_is_reported(tmp_path, caplog) -> None:
    """A window shorter than the bound with nobody tracked: the episode is warned about and
    its record has no distance to a person."""
    path = _act(
        tmp_path / "empty.csv",
        [*_window("Helmet_1", 0.0, 1), *_window("Helmet_1", 7.6 + MAX_GAP, 2)],
    )
    env = WarehouseNavEnv(data=str(path), predictor="none", time_limit=2.0, layout="auto")
    with caplog.at_level(logging.WARNING):
        env.reset(seed=0, options={"start_time": 8.4, "robot_start": [0.5, 0.5, 0.0]})
    assert "episode on recording 'run.csv' from t = 8.4 s: nobody is tracked in its 2 s" in (
        caplog.text
    )
    done = False
    while not done:
        _, _, terminated, truncated, info = env.step(np.array([0.0, 0.0], np.float32))
        done = terminated or truncated
    assert info["episode_metrics"]["min_distance_to_human"] is None
    assert info["episode_metrics"]["n_people_present"] == 0
    assert info["episode_metrics"]["empty_episode"] is True
    env.close()


# ------------------------------------------------------------------ LHMP runs and row order
def _names_and_arrays(path: Path) -> list[tuple]:
    return [
        (r.name, r.ag_ids, r.times.tolist(), r.positions.tobytes(), r.valid.tobytes())
        for r in load_recordings(path)
    ]


@pytest.mark.parametrize("sort_by", ["ag_id", "Time"])
def test_lhmp_run_split_does_not_depend_on_row_order(tmp_path, sort_by: str) -> None:
    """Before: sorted by agent, the three runs became 5 recordings mixing runs."""
    frame = pd.read_csv(RUNS_FILE, dtype=str, keep_default_na=False)
    key = frame[sort_by] if sort_by == "ag_id" else frame[sort_by].astype(float)
    order = np.argsort(key.to_numpy(), kind="stable")
    sorted_path = tmp_path / f"by_{sort_by}.csv"
    frame.iloc[order].to_csv(sorted_path, index=False, lineterminator="\n")
    assert sorted_path.read_text() != RUNS_FILE.read_text()
    assert _names_and_arrays(sorted_path) == _names_and_arrays(RUNS_FILE)


def _with_copy(tmp_path: Path, *, dy: float, after_original: bool) -> Path:
    """The LHMP fixture plus tracklet 2 (Helmet_3, 8.01..15.61 s) again as tracklet 99,
    ``dy`` [m] away, at the end of the file or right after the original (id 2.5 → sorted
    between 2 and 3: the rows carry id 99 but sit after tracklet 2 in file order)."""
    frame = pd.read_csv(RUNS_FILE, dtype=str, keep_default_na=False)
    copy = frame[frame["tracklet_id"] == "2"].copy()
    copy["y"] = (copy["y"].astype(float) + dy).map(repr)
    copy["tracklet_id"] = "99" if not after_original else "3"
    if after_original:  # renumber the later tracklets so the copy is id 3
        later = frame["tracklet_id"].astype(int) >= 3
        frame.loc[later, "tracklet_id"] = (frame.loc[later, "tracklet_id"].astype(int) + 1).map(str)
        cut = int(np.flatnonzero(frame["tracklet_id"] == "4")[0])
        frame = pd.concat([frame.iloc[:cut], copy, frame.iloc[cut:]])
    else:
        frame = pd.concat([frame, copy])
    path = tmp_path / "dup.csv"
    frame.to_csv(path, index=False, lineterminator="\n")
    return path


@pytest.mark.parametrize("after_original", [False, True], ids=["at_end", "after_original"])
def test_the_same_agent_at_the_same_times_elsewhere_is_an_error(
    tmp_path, after_original: bool
) -> None:
    """Before: silently an extra run (4 recordings)."""
    path = _with_copy(tmp_path, dy=0.3, after_original=after_original)
    with pytest.raises(DataError) as info:
        load_recordings(path)
    copy_id, line = ("3", 42) if after_original else ("99", 222)
    assert str(info.value) == (
        f"{path}, line {line}, column 'tracklet_id': duplicate tracklet: tracklet {copy_id} "
        "gives agent 'Helmet_3' the same 20 times (8.01..15.61 s) as its tracklet 2 (line 22), "
        "up to 0.3 m apart; one agent is at one place at a time: remove one of them"
    )


def test_an_exact_copy_is_still_refused_as_a_copy(tmp_path) -> None:
    path = _with_copy(tmp_path, dy=0.0, after_original=False)
    with pytest.raises(DataError, match="tracklet 99 repeats tracklet 2"):
        load_recordings(path)


# ------------------------------------------------------------------ resampling rates
def _format_c(path: Path, hz: int, seconds: float = 20.0) -> Path:
    lines = ["Time,frame_id,x,y,z,ag_id,data_label"]
    for k in range(int(seconds * hz) + 1):
        t = k / hz
        lines.append(f"{t!r},{k + 1},{-8 + t!r},0.5,1.7,Helmet_1,Visitors-Alone")
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.mark.parametrize("hz", [3, 7])
def test_a_rate_not_dividing_the_step_is_interpolated_and_said(tmp_path, hz: int, caplog) -> None:
    """A 1 m/s walker replays at 1 m/s (before at 3 Hz: 0.83 and 1.67 m/s, nearest sample)."""
    path = _format_c(tmp_path / f"THOR-Magni_SC2_R{hz}.csv", hz)
    with caplog.at_level(logging.WARNING):
        (rec,) = get_recordings(str(path))
    positions = rec.positions[0][rec.valid[0]]
    speeds = np.hypot(*np.diff(positions, axis=0).T) / 0.4
    assert len(speeds) >= 40
    # (the input grid is kept to 1e-6 s, hence 1e-5)
    np.testing.assert_allclose(speeds, 1.0, rtol=0, atol=1e-5)
    assert "which does not divide the 0.4 s step: its smoothed positions are interpolated" in (
        caplog.text
    )


def test_a_rate_dividing_the_step_takes_samples_without_a_warning(tmp_path, caplog) -> None:
    path = _format_c(tmp_path / "THOR-Magni_SC2_R1.csv", 10)
    with caplog.at_level(logging.WARNING):
        (rec,) = get_recordings(str(path))
    assert "does not divide" not in caplog.text
    np.testing.assert_allclose(rec.positions[0, rec.valid[0], 0], -8 + rec.times[rec.valid[0]])


# ------------------------------------------------------------------ rows
def test_one_sample_50_m_away_is_refused_naming_its_row(tmp_path) -> None:
    """Before: accepted (125 m/s), and layout auto grew to 58 m."""
    rows = _window("Helmet_1", 0.0, 1)
    fields = rows[10].split(",")
    fields[1] = "53.6"  # 50 m from the sample before, 0.4 s earlier
    rows[10] = ",".join(fields)
    path = _act(tmp_path / "jump.csv", rows)
    with pytest.raises(DataError) as info:
        load_recordings(path)
    assert str(info.value) == (
        f"{path}, line 12: agent 'Helmet_1' moves 125 m/s since its sample at 3.6 s (line 11) "
        "in recording 'run.csv'; people walk below 12 m/s (a tracking error or a wrong unit "
        "or time stamp): fix or remove the row"
    )


def test_a_time_off_the_grid_is_reported(tmp_path, caplog) -> None:
    """Helmet_2 is tracked 0.09 s off Helmet_1's grid: snapped, with a warning (before:
    silently)."""
    rows = [*_window("Helmet_1", 0.0, 1), *_window("Helmet_2", 0.09, 2, y=1.0)]
    path = _act(tmp_path / "off.csv", rows)
    with caplog.at_level(logging.WARNING):
        (rec,) = load_recordings(path)
    assert rec.n_steps == 20 and rec.valid.all()
    assert (
        f"{path}: 20 sample times lie off the 0.4 s grid starting at 0 s, by up to 0.09 s "
        "(first: line 22, 0.09 s snapped to 0 s); they were snapped onto the grid"
    ) in caplog.text


def test_a_snapped_start_time_is_reported(caplog) -> None:
    env = WarehouseNavEnv(data=str(RUNS_FILE), predictor="none", time_limit=2.0)
    with caplog.at_level(logging.WARNING):
        env.reset(seed=0, options={"recording": "magni_1205#1", "start_time": 12.1})
    assert (
        "start_time 12.1 s is not a sample of recording 'magni_1205#1' (every 0.4 s from "
        "0.01 s): the episode starts at the nearest sample, 12.01 s"
    ) in caplog.text
    caplog.clear()
    with caplog.at_level(logging.WARNING):
        env.reset(seed=0, options={"recording": "magni_1205#1", "start_time": 12.01})
    assert "is not a sample" not in caplog.text
    env.close()


@pytest.mark.parametrize("fmt", ["act", "lhmp", "runs"])
def test_an_empty_ag_id_is_an_error_naming_the_row(tmp_path, fmt: str) -> None:
    """Before: an agent named ''."""
    if fmt == "act":
        rows = _window("Helmet_1", 0.0, 1)
        rows[3] = rows[3].replace("Helmet_1", "")
        path, line = _act(tmp_path / "a.csv", rows), 5
    elif fmt == "lhmp":
        frame = pd.read_csv(RUNS_FILE, dtype=str, keep_default_na=False)
        frame.loc[7, "ag_id"] = ""
        path, line = tmp_path / "b.csv", 9
        frame.to_csv(path, index=False, lineterminator="\n")
    else:
        path = _format_c(tmp_path / "THOR-Magni_SC2_R1.csv", 10)
        lines = path.read_text().splitlines()
        lines[4] = lines[4].replace("Helmet_1", "")
        path.write_text("\n".join(lines) + "\n")
        line = 5
    with pytest.raises(DataError) as info:
        load_recordings(path)
    assert (
        str(info.value) == f"{path}, line {line}, column 'ag_id': empty ag_id; every row needs one"
    )


def test_a_format_c_run_split_at_a_gap_keeps_its_actions(tmp_path) -> None:
    """Both pieces of a split run take their actions from the run's event file."""
    run = "THOR-Magni_120522_SC2_R1.csv"
    lines = ["Time,frame_id,x,y,z,ag_id,data_label"]
    for start in (0.0, 100.0):
        for k in range(100):  # 10 s at 10 Hz, then nobody for 90 s
            t = start + k / 10
            lines.append(
                f"{t!r},{int(round(t * 100)) + 1},{-5 + 0.1 * k!r},0.5,1.7,Helmet_1,Carrier-Box"
            )
    (tmp_path / run).write_text("\n".join(lines) + "\n")
    (tmp_path / "QTM_frames_actions.csv").write_text(
        f"file_name,ag_id,qtm_frame_act,action\n{run},Helmet_1,1,WalkBox\n"
        f"{run},Helmet_1,10001,DeliverBox\n"
    )
    first, second = load_recordings(tmp_path)
    assert (first.name, second.name) == (f"{run}~1", f"{run}~2")
    assert (first.n_steps, second.n_steps) == (100, 100)
    assert set(first.actions[0]) == {2} and set(second.actions[0]) == {3}  # WalkBox, DeliverBox
