"""Format D, plain continuous tracks (``time, id, x, y`` + optional ``action``, ``class``):
exact recordings and tracklets of tiny hand-built files, the same recordings as format C,
every refusal naming file, line and column."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pytest

from thor_sim.data.errors import DataError
from thor_sim.data.formats import tracks
from thor_sim.data.loaders import detect_format, load, load_recordings
from thor_sim.data.vocab import ACTION_INDEX, AGENT_CLASS_INDEX, NO_ACTION


def _write(path: Path, header: str, rows: list[str]) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join([header, *rows]) + "\n", encoding="utf-8")
    return path


def _walker(n: int, *, step: float = 0.4, speed: float = 1.0, ag: str = "p1") -> list[str]:
    """``n`` rows of one agent walking along x at ``speed`` [m/s], labelled Walk."""
    return [f"{k * step:.6g},{ag},{k * step * speed:.6g},0.5,Walk,Visitors-Alone" for k in range(n)]


HEADER = "time,id,x,y,action,class"


def test_detected_and_read_exactly(tmp_path: Path) -> None:
    path = _write(
        tmp_path / "run1.csv",
        HEADER,
        [
            "0.0,p1,0.0,0.0,Walk,Visitors-Alone",
            "0.4,p1,0.4,0.0,Walk,Visitors-Alone",
            "1.2,p1,1.2,0.0,,Visitors-Alone",  # 0.8 s untracked, 1.2 s unlabelled
            "1.6,p1,1.6,0.0,Walk,Visitors-Alone",
            "0.4,p2,1.0,1.0,DrawCard,Carrier-Box",
        ],
    )
    assert detect_format(path) == "tracks"
    (rec,) = load_recordings(path)
    assert rec.name == "run1.csv" and rec.scenario == "" and rec.source == str(path)
    assert rec.ag_ids == ("p1", "p2")
    np.testing.assert_array_equal(rec.times, [0.0, 0.4, 0.8, 1.2, 1.6])
    assert rec.agent_class.tolist() == [
        AGENT_CLASS_INDEX["Visitors-Alone"],
        AGENT_CLASS_INDEX["Carrier-Box"],
    ]
    nan = np.nan
    np.testing.assert_array_equal(
        rec.positions,
        [
            [[0.0, 0.0], [0.4, 0.0], [nan, nan], [1.2, 0.0], [1.6, 0.0]],
            [[nan, nan], [1.0, 1.0], [nan, nan], [nan, nan], [nan, nan]],
        ],
    )
    assert rec.valid.tolist() == [
        [True, True, False, True, True],
        [False, True, False, False, False],
    ]
    walk, card = ACTION_INDEX["Walk"], ACTION_INDEX["DrawCard"]
    assert rec.actions.tolist() == [
        [walk, walk, NO_ACTION, NO_ACTION, walk],
        [NO_ACTION, card, NO_ACTION, NO_ACTION, NO_ACTION],
    ]


def test_any_length_gives_20_row_tracklets_with_actions(tmp_path: Path) -> None:
    rows = _walker(45)  # 45 samples: two 20-step windows, a 5-step tail
    rows[30] = rows[30].replace("Walk", "DrawCard")
    path = _write(tmp_path / "long.csv", HEADER, rows)
    result = load(path)
    assert result.format == "tracks" and result.n_rows == 45
    sets = result.tracklets
    assert len(sets) == 2 and sets.length == 20
    np.testing.assert_allclose(sets.positions[1, :, 0], 0.4 * np.arange(20, 40), atol=1e-12)
    np.testing.assert_array_equal(sets.positions[:, :, 1], 0.5)
    np.testing.assert_allclose(sets.times[1], 0.4 * np.arange(20, 40), atol=1e-9)
    expected = np.full((2, 20), ACTION_INDEX["Walk"])
    expected[1, 10] = ACTION_INDEX["DrawCard"]
    np.testing.assert_array_equal(sets.actions, expected)
    assert result.extraction is not None
    assert result.extraction.n_tracklets == 2 and result.extraction.n_steps_unused_tail == 5
    assert sets.recording.tolist() == ["long.csv", "long.csv"]


def test_same_tracks_as_format_c_give_identical_recordings(tmp_path: Path) -> None:
    """Two people at 0.4 s (one with a gap, one appearing later), actions per row in D and
    as events in C's QTM_frames_actions.csv: the same recordings (actions where tracked)."""
    samples = [  # time, agent, x, y, action
        *[(0.4 * k, "Helmet_1", 0.3 * k, 0.1, "Walk" if k < 6 else "DrawCard") for k in range(12)],
        *[(0.4 * k, "Helmet_2", -1.0, 0.2 * k, "WalkBox") for k in range(3, 12) if k != 7],
    ]
    d_rows = [f"{t:.6g},{a},{x:.6g},{y:.6g},{act},Carrier-Box" for t, a, x, y, act in samples]
    d_path = _write(tmp_path / "d" / "run_1.csv", HEADER, d_rows)
    c_rows = [
        f"{t:.6g},{round(t * 100)},{x:.6g},{y:.6g},,{a},Carrier-Box" for t, a, x, y, _ in samples
    ]
    c_path = _write(tmp_path / "c" / "run_1.csv", "Time,frame_id,x,y,z,ag_id,data_label", c_rows)
    _write(
        tmp_path / "c" / "QTM_frames_actions.csv",
        "file_name,ag_id,qtm_frame_act,action",
        [
            "run_1.csv,Helmet_1,0,Walk",
            "run_1.csv,Helmet_1,240,DrawCard",
            "run_1.csv,Helmet_2,120,WalkBox",
        ],
    )
    assert detect_format(c_path.parent) == "runs"
    (c,) = load_recordings(c_path.parent)
    (d,) = load_recordings(d_path)
    assert (d.name, d.scenario, d.ag_ids) == (c.name, c.scenario, c.ag_ids)
    for field in ("times", "agent_class", "positions", "valid"):
        np.testing.assert_array_equal(getattr(d, field), getattr(c, field), err_msg=field)
    # C's events hold through an untracked step; D has no row there, so no label
    np.testing.assert_array_equal(d.actions[d.valid], c.actions[c.valid])
    assert d.actions[1, 7] == NO_ACTION
    assert d.actions[0].tolist() == [ACTION_INDEX["Walk"]] * 6 + [ACTION_INDEX["DrawCard"]] * 6
    assert not d.valid[1, 7] and d.valid[1, 3:7].all()


def test_replays_in_the_environment(tmp_path: Path) -> None:
    from envs.sources import get_recordings

    path = _write(tmp_path / "env.csv", HEADER, _walker(12) + _walker(12, ag="p2", speed=0.5))
    (rec,) = get_recordings(str(path))
    assert rec.n_steps == 12 and rec.dt == pytest.approx(0.4)
    assert rec.ag_ids == ("p1", "p2")


def test_a_finer_dividing_step_takes_every_kth_sample(tmp_path: Path) -> None:
    path = _write(tmp_path / "fine.csv", HEADER, _walker(9, step=0.2))
    (rec,) = load_recordings(path)
    np.testing.assert_allclose(rec.times, [0.0, 0.4, 0.8, 1.2, 1.6])
    np.testing.assert_allclose(rec.positions[0, :, 0], [0.0, 0.4, 0.8, 1.2, 1.6], atol=1e-12)


def test_a_non_dividing_step_is_interpolated_with_a_warning(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    rows = [f"{0.3 * k:.6g},p1,{(0.3 * k) ** 2:.6g},0.0,,Visitors-Alone" for k in range(9)]
    path = _write(tmp_path / "odd.csv", HEADER, rows)
    with caplog.at_level(logging.WARNING):
        (rec,) = load_recordings(path)
    assert "does not divide the 0.4 s step: its positions are interpolated" in caplog.text
    np.testing.assert_allclose(rec.times, [0.0, 0.4, 0.8, 1.2, 1.6, 2.0, 2.4])
    # x = t² sampled at 0.3 s: at 0.4 s, between 0.3 (0.09) and 0.6 (0.36), one third of the way
    assert rec.positions[0, 1, 0] == pytest.approx(0.09 + (0.36 - 0.09) / 3, abs=1e-12)
    assert rec.positions[0, 4, 0] == pytest.approx(1.5**2 + (1.8**2 - 1.5**2) / 3, abs=1e-12)


def test_without_class_column_every_agent_is_the_default_class(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    path = _write(tmp_path / "plain.csv", "time,id,x,y", ["0,a,0,0", "0.4,a,0.4,0", "0,b,1,1"])
    with caplog.at_level(logging.WARNING):
        (rec,) = load_recordings(path)
    assert "no 'class' column" in caplog.text and tracks.DEFAULT_CLASS in caplog.text
    assert rec.agent_class.tolist() == [AGENT_CLASS_INDEX[tracks.DEFAULT_CLASS]] * 2
    assert (rec.actions == NO_ACTION).all()
    (other,) = load_recordings(path, unknown_class="Carrier-Box")
    assert other.agent_class.tolist() == [AGENT_CLASS_INDEX["Carrier-Box"]] * 2


@pytest.mark.parametrize(
    ("rows", "expected"),
    [
        (
            [
                "0,p1,0,0,Walk,Visitors-Alone",
                "0.4,p1,0.4,0,Walk,Visitors-Alone",
                "0.4,p1,0.5,0,,Visitors-Alone",
            ],
            "line 4, column 'time': duplicate row: id 'p1' already has a sample at time 0.4 s (line 3)",
        ),
        (
            [
                "0,p1,0,0,,Visitors-Alone",
                "0.8,p1,0.8,0,,Visitors-Alone",
                "0.4,p1,0.4,0,,Visitors-Alone",
            ],
            "line 4, column 'time': time 0.4 s of id 'p1' is before its previous sample at 0.8 s "
            "(line 3); each id's rows must be in increasing time",
        ),
        (
            ["0,p1,0,0,,Visitors-Alone", "0.4,p1,NaN,0,,Visitors-Alone"],
            "line 3, column 'x': missing value; expected a number",
        ),
        (
            ["0,p1,0,0,,Visitors-Alone", "0.4,p1,0.4,,,Visitors-Alone"],
            "line 3, column 'y': missing value; expected a number",
        ),
        (
            ["0,p1,0,0,,Visitors-Alone", "nan,p1,0.4,0,,Visitors-Alone"],
            "line 3, column 'time': missing value; expected a number",
        ),
        (
            ["0,p1,0,0,,Visitors-Alone", "0.4,p1,8,0,,Visitors-Alone"],
            "line 3: agent 'p1' moves 20 m/s since its sample at 0 s (line 2) in recording "
            "'bad.csv'; people walk below 12 m/s",
        ),
        (
            ["0,p1,0,0,Run,Visitors-Alone"],
            "line 2, column 'action': unknown action 'Run'",
        ),
        (
            ["0,p1,0,0,Walk,Robot"],
            "line 2, column 'class': unknown agent class 'Robot'",
        ),
        (
            ["0,p1,0,0,Walk,"],
            "line 2, column 'class': unknown agent class ''",
        ),
        (
            ["0,,0,0,Walk,Visitors-Alone"],
            "line 2, column 'id': empty id; every row needs one",
        ),
        (
            [
                "0,p1,0,0,,Visitors-Alone",
                "0.4,p1,0.1,0,,Visitors-Alone",
                "0.95,p1,0.2,0,,Visitors-Alone",
                "1.2,p1,0.3,0,,Visitors-Alone",
                "1.6,p1,0.4,0,,Visitors-Alone",
            ],
            "line 4, column 'time': time 0.95 s is 0.15 s off the 0.4 s grid starting at 0 s "
            "(tolerance 0.1 s)",
        ),
        (
            [
                "0,p1,0,0,,Visitors-Alone",
                "0.8,p1,0.1,0,,Visitors-Alone",
                "1.6,p1,0.2,0,,Visitors-Alone",
            ],
            "recording 'bad.csv' is sampled every 0.8 s, coarser than the 0.4 s step",
        ),
        (
            ["0,p1,0,0,,Visitors-Alone"],
            "cannot infer the sampling period: no id has two samples",
        ),
    ],
    ids=[
        "duplicate",
        "time-back",
        "nan-x",
        "empty-y",
        "nan-time",
        "speed",
        "action",
        "class",
        "empty-class",
        "empty-id",
        "off-grid",
        "coarse",
        "one-time",
    ],
)
def test_refusals_name_file_line_and_column(tmp_path: Path, rows: list[str], expected: str) -> None:
    path = _write(tmp_path / "bad.csv", HEADER, rows)
    with pytest.raises(DataError) as info:
        load_recordings(path)
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith(str(path)), message
    assert expected in message, message
    with pytest.raises(DataError, match="^" + str(path)):
        load(path)  # tracklets refused the same way


def test_missing_column_names_the_format(tmp_path: Path) -> None:
    path = _write(tmp_path / "m.csv", "time,id,x,y", ["0,p1,0,0"])
    with pytest.raises(DataError, match=r"missing columns \['x'\]"):
        load_recordings(_write(tmp_path / "n.csv", "time,id,X,y", ["0,p1,0,0"]), format="tracks")
    assert detect_format(path) == "tracks"


def test_two_files_are_two_recordings_and_a_copy_is_refused(tmp_path: Path) -> None:
    _write(tmp_path / "set" / "r1.csv", HEADER, _walker(10))
    _write(tmp_path / "set" / "r2.csv", HEADER, _walker(10, speed=0.5))
    names = [r.name for r in load_recordings(tmp_path / "set")]
    assert names == ["r1.csv", "r2.csv"]
    _write(tmp_path / "set" / "r3.csv", HEADER, _walker(10))
    with pytest.raises(DataError, match="same content as"):
        load_recordings(tmp_path / "set")


def test_data_stats_reads_format_d(tmp_path: Path) -> None:
    import json

    from typer.testing import CliRunner

    from thor_sim.cli.main import app

    path = _write(tmp_path / "walk.csv", HEADER, _walker(41))
    out = CliRunner().invoke(app, ["data", "stats", str(path), "--format", "tracks", "--json"])
    assert out.exit_code == 0, out.output
    summary = json.loads(out.stdout)
    assert (summary["format"], summary["n_tracklets"], summary["n_rows"]) == ("tracks", 2, 41)
    assert summary["speed_mean"] == pytest.approx(1.0, abs=1e-9)
