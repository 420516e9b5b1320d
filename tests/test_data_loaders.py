"""Loaders of formats A, B, C on hand-made fixtures: exact arrays and every error path."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from thor_sim.data import DataError, TrackletSet, velocities_from_positions
from thor_sim.data.formats import write_act
from thor_sim.data.loaders import detect_format, load, load_recordings, load_tracklets
from thor_sim.data.vocab import ACTION_INDEX, AGENT_CLASS_INDEX, NO_ACTION

FIXTURES = Path(__file__).parent / "fixtures"
ACT = FIXTURES / "act_tiny.csv"
LHMP = FIXTURES / "lhmp_tiny.csv"
RUNS = FIXTURES / "runs"
RUN_FILE = RUNS / "THOR-Magni_120522_SC3A_R1.csv"
A, W, WB, DC = (ACTION_INDEX[n] for n in ("Walk", "Walk", "WalkBox", "DrawCard"))


def _act_frame() -> pd.DataFrame:
    return pd.read_csv(ACT, dtype=str, keep_default_na=False)


def _write(frame: pd.DataFrame, path: Path) -> Path:
    frame.to_csv(path, index=False)
    return path


def _raises(path: Path, **where: object) -> DataError:
    with pytest.raises(DataError) as info:
        load_recordings(path) if where.pop("recordings", False) else load_tracklets(path)
    error = info.value
    for name, value in where.items():
        assert getattr(error, name) == value, (name, str(error))
    assert str(path) in str(error)
    return error


# ------------------------------------------------------------------ detection
def test_detect_format() -> None:
    assert detect_format(ACT) == "act"
    assert detect_format(LHMP) == "lhmp"
    assert detect_format(RUN_FILE) == "runs"
    assert detect_format(RUNS) == "runs"  # the action event file is not a track file


def test_detect_format_errors(tmp_path: Path) -> None:
    odd = tmp_path / "odd.csv"
    odd.write_text("a,b\n1,2\n")
    with pytest.raises(DataError, match="cannot tell the format"):
        detect_format(odd)
    mixed = tmp_path / "mixed"
    mixed.mkdir()
    (mixed / "a.csv").write_text(ACT.read_text())
    (mixed / "b.csv").write_text(LHMP.read_text())
    with pytest.raises(DataError, match="different formats"):
        detect_format(mixed)
    (tmp_path / "none").mkdir()
    with pytest.raises(DataError, match="no CSV track files"):
        detect_format(tmp_path / "none")
    with pytest.raises(DataError, match="action event file"):
        load_tracklets(RUNS / "QTM_frames_actions.csv")
    with pytest.raises(FileNotFoundError):
        load_tracklets(tmp_path / "missing.csv")
    with pytest.raises(DataError, match="unknown format 'xyz'"):
        load_tracklets(ACT, format="xyz")


# ------------------------------------------------------------------ format A
def test_format_a_tracklets_exact() -> None:
    result = load(ACT)
    t = result.tracklets
    assert (result.format, result.n_rows, result.extraction) == ("act", 40, None)
    assert len(t) == 2 and t.length == 20
    k = np.arange(20)
    np.testing.assert_array_equal(t.times[0], np.round(0.4 * k, 1))
    np.testing.assert_array_equal(t.times[1], np.round(8.0 + 0.4 * k, 1))
    np.testing.assert_array_equal(t.positions[0, :, 0], np.round(0.4 * k, 1))
    np.testing.assert_array_equal(t.positions[0, :, 1], np.zeros(20))
    np.testing.assert_array_equal(t.positions[1, :, 0], np.ones(20))
    np.testing.assert_array_equal(
        t.positions[1, :, 1], np.where(k < 10, 0.0, np.round(0.2 * (k - 9), 1))
    )
    np.testing.assert_array_equal(t.velocities, velocities_from_positions(t.positions, t.times))
    np.testing.assert_array_equal(t.velocities[:, 0], np.zeros((2, 2)))
    np.testing.assert_allclose(t.velocities[0, 1:, 0], 1.0)
    np.testing.assert_array_equal(t.actions[0], np.where(k < 10, W, WB))
    np.testing.assert_array_equal(t.actions[1], np.where(k < 10, DC, A))
    np.testing.assert_array_equal(
        t.agent_class, [AGENT_CLASS_INDEX["Carrier-Box"], AGENT_CLASS_INDEX["Visitors-Group"]]
    )
    assert list(t.ag_id) == ["Helmet_1", "Helmet_2"]
    assert list(t.recording) == ["THOR-Magni_120522_SC3A_R1.csv"] * 2
    assert list(t.scenario) == ["Scenario_3"] * 2
    np.testing.assert_array_equal(t.tracklet_id, [1, 2])


def test_format_a_floats_are_parsed_exactly(tmp_path: Path) -> None:
    """Every written float (shortest round-trip repr) reads back bit-identically: the
    built-in data's hash, and every checkpoint keyed to it, must not depend on a parser."""
    frame = _act_frame()
    rng = np.random.default_rng(0)
    x = frame["x"].astype(float).to_numpy() + rng.uniform(0.0, 0.01, len(frame))
    y = frame["y"].astype(float).to_numpy() + rng.uniform(0.0, 0.01, len(frame))
    frame["x"], frame["y"] = [repr(float(v)) for v in x], [repr(float(v)) for v in y]
    t = load_tracklets(_write(frame, tmp_path / "floats.csv"))
    np.testing.assert_array_equal(t.positions[..., 0].ravel(), x)
    np.testing.assert_array_equal(t.positions[..., 1].ravel(), y)


def test_format_a_recordings() -> None:
    (rec,) = load_recordings(ACT)
    assert rec.name == "THOR-Magni_120522_SC3A_R1.csv" and rec.scenario == "Scenario_3"
    assert rec.ag_ids == ("Helmet_1", "Helmet_2")
    np.testing.assert_array_equal(rec.times, np.round(0.4 * np.arange(40), 6))
    np.testing.assert_array_equal(rec.valid[0], np.arange(40) < 20)
    np.testing.assert_array_equal(rec.valid[1], np.arange(40) >= 20)
    assert np.isnan(rec.positions[0, 20:]).all() and np.isnan(rec.positions[1, :20]).all()
    np.testing.assert_array_equal(rec.positions[0, :20, 0], np.round(0.4 * np.arange(20), 1))
    assert (rec.actions[0, 20:] == NO_ACTION).all()
    np.testing.assert_array_equal(rec.actions[1, 20:30], np.full(10, DC))


def test_directory_of_act_files_renumbers_repeated_ids(tmp_path: Path) -> None:
    (tmp_path / "a.csv").write_text(ACT.read_text())
    frame = _act_frame()
    frame["dataset_name"] = "Scenario_2"
    _write(frame, tmp_path / "b.csv")
    # The same run (file_name) in two files is refused: its rows would count twice.
    with pytest.raises(DataError, match="'THOR-Magni_120522_SC3A_R1.csv' also comes from"):
        load(tmp_path)
    frame["file_name"] = "THOR-Magni_130522_SC2_R1.csv"
    _write(frame, tmp_path / "b.csv")
    result = load(tmp_path)
    assert result.n_rows == 80 and len(result.files) == 2
    np.testing.assert_array_equal(result.tracklets.tracklet_id, np.arange(4))
    assert list(result.tracklets.scenario) == ["Scenario_3"] * 2 + ["Scenario_2"] * 2


def test_unknown_agent_class_and_mapping(tmp_path: Path) -> None:
    frame = _act_frame()
    frame.loc[25, "agent_type"] = "Robot Operator"
    path = _write(frame, tmp_path / "a.csv")
    error = _raises(path, line=27, column="agent_type")
    assert "'Robot Operator'" in str(error) and "Visitors-Alone" in str(error)
    frame.loc[20:39, "agent_type"] = "Robot Operator"
    path = _write(frame, tmp_path / "b.csv")
    t = load_tracklets(path, unknown_class="Visitors-Alone")
    assert t.agent_class[1] == AGENT_CLASS_INDEX["Visitors-Alone"]


def test_unknown_action(tmp_path: Path) -> None:
    frame = _act_frame()
    frame.loc[3, "action"] = "Dance"
    error = _raises(_write(frame, tmp_path / "a.csv"), line=5, column="action")
    assert "'Dance'" in str(error) and "WalkBox" in str(error)


def test_missing_columns(tmp_path: Path) -> None:
    path = _write(_act_frame().drop(columns=["action", "file_name"]), tmp_path / "a.csv")
    with pytest.raises(DataError) as info:
        load_tracklets(path, format="act")
    assert "['action', 'file_name']" in str(info.value) and "format A" in str(info.value)
    assert info.value.file == str(path)


def test_non_numeric_value(tmp_path: Path) -> None:
    frame = _act_frame()
    frame.loc[5, "x"] = "1,2m"
    error = _raises(_write(frame, tmp_path / "a.csv"), line=7, column="x")
    assert "'1,2m'" in str(error)


def test_nan_position(tmp_path: Path) -> None:
    frame = _act_frame()
    frame.loc[7, "y"] = ""
    _raises(_write(frame, tmp_path / "a.csv"), line=9, column="y")


def test_wrong_length(tmp_path: Path) -> None:
    path = _write(_act_frame().drop(index=25), tmp_path / "a.csv")
    error = _raises(path, line=22, column="tracklet_id")
    assert "tracklet 2 has 19 rows, expected 20" in str(error)


def test_backward_time(tmp_path: Path) -> None:
    frame = _act_frame()
    frame.loc[[3, 4], "Time"] = frame.loc[[4, 3], "Time"].to_numpy()
    error = _raises(_write(frame, tmp_path / "a.csv"), line=6, column="Time")
    assert "backward" in str(error)


def test_irregular_time(tmp_path: Path) -> None:
    frame = _act_frame()
    frame.loc[5, "Time"] = "2.1"
    error = _raises(_write(frame, tmp_path / "a.csv"), line=7, column="Time")
    assert "irregular time step" in str(error)


def test_duplicate_row(tmp_path: Path) -> None:
    frame = _act_frame()
    frame = pd.concat([frame.iloc[:4], frame.iloc[[3]], frame.iloc[4:]], ignore_index=True)
    error = _raises(_write(frame, tmp_path / "a.csv"), line=6, column="Time")
    assert "duplicate row" in str(error) and "line 5" in str(error)


def test_millimetres(tmp_path: Path) -> None:
    frame = _act_frame()
    frame["x"] = (frame["x"].astype(float) * 1000).astype(str)
    error = _raises(_write(frame, tmp_path / "a.csv"), line=3, column="x")
    assert "millimetres" in str(error) and "1000" in str(error)


def test_empty_and_header_only(tmp_path: Path) -> None:
    empty = tmp_path / "empty.csv"
    empty.write_text("")
    with pytest.raises(DataError, match="empty") as info:
        load_tracklets(empty)
    assert info.value.file == str(empty)
    header = tmp_path / "header.csv"
    header.write_text(ACT.read_text().splitlines()[0] + "\n")
    with pytest.raises(DataError, match="no data rows"):
        load_tracklets(header)


def test_tracklet_changes_agent(tmp_path: Path) -> None:
    frame = _act_frame()
    frame.loc[6, "ag_id"] = "Helmet_9"
    error = _raises(_write(frame, tmp_path / "a.csv"), line=8)
    assert "changes ag_id" in str(error)


def test_non_integer_tracklet_id(tmp_path: Path) -> None:
    frame = _act_frame()
    frame.loc[2, "tracklet_id"] = "1.5"
    _raises(_write(frame, tmp_path / "a.csv"), line=4, column="tracklet_id")


def test_recordings_off_grid(tmp_path: Path) -> None:
    frame = _act_frame()
    frame.loc[20:, "Time"] = (frame.loc[20:, "Time"].astype(float) + 0.15).round(2).astype(str)
    error = _raises(_write(frame, tmp_path / "a.csv"), recordings=True, line=22, column="Time")
    assert "off the 0.4 s grid" in str(error)


def test_recordings_duplicate_sample(tmp_path: Path) -> None:
    frame = _act_frame()
    frame.loc[20:, "Time"] = frame.loc[:19, "Time"].to_numpy()
    frame.loc[20:, "ag_id"] = "Helmet_1"
    frame.loc[20:, "agent_type"] = "Carrier-Box"
    error = _raises(_write(frame, tmp_path / "a.csv"), recordings=True, line=22, column="Time")
    assert "duplicate row" in str(error)


def test_recordings_agent_changes_class(tmp_path: Path) -> None:
    frame = _act_frame()
    frame.loc[20:, "ag_id"] = "Helmet_1"
    error = _raises(_write(frame, tmp_path / "a.csv"), recordings=True, line=22)
    assert "changes class" in str(error)


# ------------------------------------------------------------------ format B
def test_format_b_tracklets_exact() -> None:
    t = load_tracklets(LHMP)
    k = np.arange(20)
    np.testing.assert_array_equal(t.times[0], np.round(100.0 + 0.4 * k, 1))
    np.testing.assert_array_equal(t.positions[0, :, 0], np.round(-2.0 + 0.3 * k, 1))
    np.testing.assert_array_equal(t.positions[0, :, 1], np.round(1.0 + 0.4 * k, 1))
    np.testing.assert_array_equal(t.positions[1], np.tile([5.5, -3.5], (20, 1)))
    assert (t.actions == NO_ACTION).all() and not t.any_actions
    np.testing.assert_array_equal(
        t.agent_class,
        [AGENT_CLASS_INDEX["Carrier-Large Object"], AGENT_CLASS_INDEX["Visitors-Alone"]],
    )
    np.testing.assert_array_equal(t.tracklet_id, [7, 8])
    assert list(t.recording) == ["SC2#1", "SC2#1"] and list(t.scenario) == ["lhmp_tiny"] * 2


def test_format_b_recordings() -> None:
    (rec,) = load_recordings(LHMP)
    assert rec.name == "SC2#1" and rec.ag_ids == ("Helmet_3", "Helmet_4")
    np.testing.assert_array_equal(rec.times, np.round(100.0 + 0.4 * np.arange(20), 6))
    assert rec.valid.all() and (rec.actions == NO_ACTION).all()


def test_format_b_missing_column(tmp_path: Path) -> None:
    frame = pd.read_csv(LHMP, dtype=str).drop(columns=["data_label"])
    path = _write(frame, tmp_path / "b.csv")
    with pytest.raises(DataError, match=r"\['data_label'\].*format B"):
        load_tracklets(path, format="lhmp")


# ------------------------------------------------------------------ format C
def test_format_c_recording_exact() -> None:
    (rec,) = load_recordings(RUNS)
    assert rec.name == RUN_FILE.name and rec.scenario == "Scenario_3"
    assert rec.ag_ids == ("Helmet_1", "Helmet_5")  # the robot is skipped
    np.testing.assert_array_equal(rec.times, [0.0, 0.01, 0.02, 0.03, 0.04, 0.05])
    np.testing.assert_array_equal(
        rec.agent_class,
        [AGENT_CLASS_INDEX["Carrier-Bucket"], AGENT_CLASS_INDEX["Visitors-Alone HRI"]],
    )
    np.testing.assert_array_equal(rec.valid, [[1, 1, 1, 0, 1, 1], [1] * 6])
    np.testing.assert_array_equal(rec.positions[0, :, 0], [0.0, 0.01, 0.02, np.nan, 0.04, 0.05])
    np.testing.assert_array_equal(rec.positions[1, :, 1], [0.0, -0.02, -0.04, -0.06, -0.08, -0.1])
    walk, pick, hri = ACTION_INDEX["Walk"], ACTION_INDEX["PickBucket"], ACTION_INDEX["HRI"]
    # Helmet_1: Walk at frame 999 (→ frame 1000), PickBucket at 1003.4 (→ 1003), holding.
    np.testing.assert_array_equal(rec.actions[0], [walk, walk, walk, pick, pick, pick])
    np.testing.assert_array_equal(rec.actions[1], [NO_ACTION, NO_ACTION, hri, hri, hri, hri])


def test_format_c_without_action_file(tmp_path: Path) -> None:
    (tmp_path / RUN_FILE.name).write_text(RUN_FILE.read_text())
    (rec,) = load_recordings(tmp_path / RUN_FILE.name)
    assert (rec.actions == NO_ACTION).all()


def _write_run(folder: Path, seconds: float, speed: float) -> Path:
    """A 100 Hz run of one walker at constant ``speed`` [m/s] along x."""
    t = np.round(np.arange(int(round(seconds * 100))) * 0.01, 2)
    frame = pd.DataFrame(
        {
            "Time": t,
            "frame_id": np.arange(len(t)),
            "x": -5.0 + speed * t,
            "y": 1.0,
            "z": 1.7,
            "ag_id": "Helmet_2",
            "data_label": "Visitors-Alone",
        }
    )
    path = folder / "THOR-Magni_170522_SC2_R2.csv"
    frame.to_csv(path, index=False)
    return path


def test_format_c_tracklets_pipeline(tmp_path: Path) -> None:
    path = _write_run(tmp_path, seconds=9.0, speed=1.0)
    result = load(path)
    assert result.format == "runs" and result.n_rows == 900
    t = result.tracklets
    report = result.extraction
    assert report is not None and report.n_tracklets == len(t) == 1
    # Resampled grid 0, 0.4, ..., 8.8 s: steps 0 and 22 hold partial smoothing windows.
    assert report.n_segments == 1 and report.n_steps_untracked == 2
    assert report.n_steps_unused_tail == 1 and report.n_dropped_speed == 0
    np.testing.assert_allclose(t.times[0], 0.4 + 0.4 * np.arange(20), atol=1e-9)
    np.testing.assert_allclose(t.positions[0, :, 0], -5.0 + t.times[0], atol=1e-9)
    np.testing.assert_allclose(t.velocities[0, 1:, 0], 1.0, atol=1e-9)
    assert list(t.scenario) == ["Scenario_2"] and (t.actions == NO_ACTION).all()


def test_format_c_speed_filter_counted(tmp_path: Path) -> None:
    result = load(_write_run(tmp_path, seconds=9.0, speed=3.0))  # 3 m/s > 2.5 m/s
    assert len(result.tracklets) == 0 and result.extraction.n_dropped_speed == 1


def test_format_c_errors(tmp_path: Path) -> None:
    frame = pd.read_csv(RUN_FILE, dtype=str)
    only_robot = _write(frame[frame.ag_id == "DARKO_Robot"], tmp_path / "robot.csv")
    with pytest.raises(DataError, match="no tracked people"):
        load_recordings(only_robot)
    duplicated = _write(pd.concat([frame, frame.iloc[[3]]]), tmp_path / "dup.csv")
    error = _raises(duplicated, recordings=True, line=14, column="Time")
    assert "duplicate row" in str(error) and "line 5" in str(error)
    folder = tmp_path / "noframes"
    folder.mkdir()
    _write(frame.drop(columns=["frame_id"]), folder / RUN_FILE.name)
    (folder / "QTM_frames_actions.csv").write_text((RUNS / "QTM_frames_actions.csv").read_text())
    with pytest.raises(DataError, match="'frame_id' is needed"):
        load_recordings(folder)
    bad_events = tmp_path / "badevents"
    bad_events.mkdir()
    (bad_events / RUN_FILE.name).write_text(RUN_FILE.read_text())
    (bad_events / "QTM_frames_actions.csv").write_text(
        "file_name,ag_id,qtm_frame_act,action\nx.csv,Helmet_1,12,Juggle\n"
    )
    with pytest.raises(DataError, match="'Juggle'") as info:
        load_recordings(bad_events)
    assert (info.value.line, info.value.column) == (2, "action")
    assert info.value.file.endswith("QTM_frames_actions.csv")


# ------------------------------------------------------------------ writer
def test_write_act_reads_back_and_is_deterministic(tmp_path: Path) -> None:
    t = load_tracklets(ACT)
    first, second = tmp_path / "one.csv", tmp_path / "two.csv"
    write_act(t, first)
    write_act(load_tracklets(first), second)
    assert first.read_bytes() == second.read_bytes()
    assert load_tracklets(first).equals(t)
    header = first.read_text().splitlines()[0].split(",")
    assert header[:11] == [
        "Time",
        "frame_id",
        "x",
        "y",
        "z",
        "ag_id",
        "agent_type",
        "action",
        "file_name",
        "dataset_name",
        "tracklet_id",
    ]
    assert header[11:] == [
        "x_delta",
        "y_delta",
        "x_speed",
        "y_speed",
        "2D_speed",
        "x_acc",
        "y_acc",
        "2D_acc",
    ]
    written = pd.read_csv(first)
    assert written["x_delta"].isna().to_numpy()[[0, 20]].all()
    assert written["2D_acc"].isna().to_numpy()[[0, 1, 20, 21]].all()
    assert written["2D_speed"].iloc[1] == pytest.approx(1.0)
    assert written["frame_id"].iloc[21] == 840
    assert written["agent_type"].iloc[20] == "Visitors-Group"


def test_write_act_errors(tmp_path: Path) -> None:
    t = load_tracklets(ACT)
    with pytest.raises(DataError, match="20-step"):
        write_act(t.observed(), tmp_path / "a.csv")
    twice = TrackletSet.concatenate([t, t])
    with pytest.raises(DataError, match="appears twice"):
        write_act(twice, tmp_path / "a.csv")
    positions = np.array(t.positions)
    positions[0, 3, 0] = np.nan
    broken = TrackletSet(**{**_fields(t), "positions": positions})
    with pytest.raises(DataError, match="NaN"):
        write_act(broken, tmp_path / "a.csv")


def _fields(t: TrackletSet) -> dict[str, np.ndarray]:
    names = (
        "positions",
        "velocities",
        "times",
        "actions",
        "agent_class",
        "ag_id",
        "recording",
        "tracklet_id",
        "scenario",
    )
    return {n: np.array(getattr(t, n)) for n in names}
