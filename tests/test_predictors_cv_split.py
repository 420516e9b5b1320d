"""``predictors cv --split recordings``: grouped folds never put one recording run in
train and test; folds > recordings is refused with one line."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from predictors.cv import CVConfig, cross_validate
from thor_sim.cli.main import app
from thor_sim.data.errors import DataError
from thor_sim.data.loaders import load_tracklets
from thor_sim.data.model import run_of


def _run_file(path: Path, n_people: int, speed: float, *, gap_after: int | None = None) -> None:
    """One plain track file: ``n_people`` walkers of 40 samples (two tracklets each); with
    ``gap_after`` everybody is untracked for 12 s after that many samples (two pieces)."""
    rows = []
    for p in range(n_people):
        for k in range(40):
            t = 0.4 * k + (12.0 if gap_after is not None and k >= gap_after else 0.0)
            rows.append(
                f"{t:.6g},p{p},{-8 + speed * 0.4 * k:.6g},{p * 0.7 - 3:.6g},Walk,Visitors-Alone"
            )
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("time,id,x,y,action,class\n" + "\n".join(rows) + "\n", encoding="utf-8")


@pytest.fixture
def runs_dir(tmp_path: Path) -> Path:
    """Five recordings of 1..5 people (2..10 tracklets); run_c.csv is split into two pieces."""
    for i, name in enumerate(["run_a", "run_b", "run_c", "run_d", "run_e"]):
        gap = 20 if name == "run_c" else None
        _run_file(tmp_path / "runs" / f"{name}.csv", i + 1, 0.5 + 0.1 * i, gap_after=gap)
    return tmp_path / "runs"


def test_fixture_has_a_run_in_two_pieces(runs_dir: Path) -> None:
    names = set(load_tracklets(runs_dir).recording)
    assert names == {
        "run_a.csv",
        "run_b.csv",
        "run_c.csv~1",
        "run_c.csv~2",
        "run_d.csv",
        "run_e.csv",
    }
    assert run_of("run_c.csv~2") == "run_c.csv" and run_of("a~b.csv") == "a~b.csv"


@pytest.mark.parametrize("folds", [2, 3, 5])
def test_no_recording_in_train_and_test(runs_dir: Path, folds: int) -> None:
    ts = load_tracklets(runs_dir)
    splits = ts.kfold(folds, seed=3, group_by_recording=True)
    runs = np.array([run_of(r) for r in ts.recording])
    for train, test in splits:
        assert len(test) and not set(runs[train]) & set(runs[test])
    assert sorted(np.concatenate([t for _, t in splits]).tolist()) == list(range(len(ts)))
    if folds == 5:  # leave-one-recording-out: one run per test fold
        assert sorted(len(set(runs[t])) for _, t in splits) == [1] * 5


def test_tracklet_split_shares_recordings(runs_dir: Path) -> None:
    """The default split is today's: random tracklets, so runs land on both sides."""
    ts = load_tracklets(runs_dir)
    shared = [set(ts.recording[tr]) & set(ts.recording[te]) for tr, te in ts.kfold(2, seed=3)]
    assert any(shared)


def test_cross_validate_reports_split_and_test_recordings(runs_dir: Path) -> None:
    ts = load_tracklets(runs_dir)
    result = cross_validate(ts, ["cvm"], CVConfig(folds=5, split="recordings"))
    assert result["split"] == "recordings"
    tests = result["test_recordings"]
    assert sorted({run_of(n) for n in names} == {run_of(names[0])} for names in tests) == [True] * 5
    assert sorted(run_of(names[0]) for names in tests) == [f"run_{c}.csv" for c in "abcde"]
    assert CVConfig(group_by_recording=True).split == "recordings"
    with pytest.raises(ValueError, match="CVConfig.split must be one of"):
        CVConfig(split="runs")


def test_more_folds_than_recordings_is_refused(runs_dir: Path) -> None:
    ts = load_tracklets(runs_dir)
    with pytest.raises(DataError) as info:
        ts.kfold(6, group_by_recording=True)
    assert str(info.value) == (
        "6 folds grouped by recording need at least 6 recordings; the data has 5 "
        "('run_a.csv', 'run_b.csv', 'run_c.csv', 'run_d.csv', 'run_e.csv'): use at most 5 "
        "folds (5 folds = leave-one-recording-out)"
    )


def test_cli_split_recordings(runs_dir: Path) -> None:
    runner = CliRunner()
    args = ["predictors", "cv", "--data", str(runs_dir), "--models", "cvm", "--json"]
    out = runner.invoke(app, [*args, "--folds", "5", "--split", "recordings"])
    assert out.exit_code == 0, out.output
    result = json.loads(out.stdout)
    assert result["split"] == "recordings" and result["folds"] == 5
    assert [len({run_of(n) for n in names}) for names in result["test_recordings"]] == [1] * 5
    default = json.loads(runner.invoke(app, [*args, "--folds", "2"]).stdout)
    assert default["split"] == "tracklets"
    refused = runner.invoke(app, [*args, "--folds", "6", "--split", "recordings"])
    assert refused.exit_code == 2
    lines = refused.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: 6 folds grouped by recording")
    conflict = runner.invoke(app, [*args, "--split", "tracklets", "--group-by-recording"])
    assert conflict.exit_code == 2 and "contradicts" in conflict.output
