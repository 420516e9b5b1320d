"""Checkpoints record the recordings they were trained on (names + content hashes):
`predictors train` writes them, `predictors info` and the loaded predictor show them,
checkpoints saved before load as "unknown", malformed entries are refused."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from predictors.checkpoint import describe_checkpoint, load_predictor, save_predictor
from thor_sim.cli.main import app
from thor_sim.data.errors import DataError
from thor_sim.data.loaders import load, load_recordings
from thor_sim.data.model import Recording
from thor_sim.data.provenance import RecordingRef, parse_refs, recording_hash, recording_refs

runner = CliRunner()


def _recording(**changes: object) -> Recording:
    positions = np.array(
        [[[0.0, 0.0], [0.4, 0.0], [np.nan, np.nan]], [[1.0, 1.0], [1.0, 1.2], [1.0, 1.4]]]
    )
    rec = Recording(
        name="r1.csv",
        scenario="",
        source="a/r1.csv",
        times=np.array([0.0, 0.4, 0.8]),
        ag_ids=("p1", "p2"),
        agent_class=np.array([3, 0]),
        positions=positions,
        valid=np.isfinite(positions).all(axis=2),
        actions=np.array([[0, 0, -1], [8, 8, 8]]),
    )
    return replace(rec, **changes)


def test_recording_hash_is_content_only_and_pinned() -> None:
    base = _recording()
    digest = recording_hash(base)
    assert digest == "b995989da074cf6a"  # pinned: the hash of this content must not drift
    assert recording_hash(replace(base, name="other", source="b/x.npz", scenario="S")) == digest
    garbage = np.array(base.positions)
    garbage[0, 2] = [5.0, 5.0]  # an untracked sample's stored value does not count
    assert recording_hash(replace(base, positions=garbage)) == digest
    moved = np.array(base.positions)
    moved[1, 2, 1] += 1e-9
    assert recording_hash(replace(base, positions=moved)) != digest
    assert recording_hash(replace(base, actions=np.array([[0, 0, -1], [8, 8, 0]]))) != digest
    assert recording_hash(replace(base, ag_ids=("p1", "p3"))) != digest


def test_a_raw_rate_run_hashes_as_replayed() -> None:
    """A 0.1 s recording and its 0.4 s resampling (what the environment replays) share a hash."""
    from thor_sim.data.processing import resample_recording

    t = np.round(0.1 * np.arange(41), 6)
    positions = np.stack([0.9 * t, 0.1 * t], axis=-1)[None]
    raw = Recording(
        name="raw.csv",
        scenario="",
        source="raw.csv",
        times=t,
        ag_ids=("Helmet_1",),
        agent_class=np.array([0]),
        positions=positions,
        valid=np.ones((1, 41), dtype=bool),
        actions=np.zeros((1, 41), dtype=np.int64),
    )
    resampled = resample_recording(raw)
    assert resampled.n_steps == 11
    assert recording_hash(raw) == recording_hash(resampled)


def _runs(root: Path) -> Path:
    """Three plain track files, two walkers each (40 samples: two tracklets a walker)."""
    for r in range(3):
        rows = [
            f"{0.4 * k:.6g},p{p},{-8 + (0.6 + 0.1 * r + 0.2 * p) * 0.4 * k:.6g},{p - 1.0 + 0.3 * r:.6g},"
            f"{'Walk' if k < 25 else 'DrawCard'},Visitors-Alone"
            for p in range(2)
            for k in range(40)
        ]
        path = root / "runs" / f"run_{r + 1}.csv"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text("time,id,x,y,action,class\n" + "\n".join(rows) + "\n", encoding="utf-8")
    return root / "runs"


def test_train_records_its_recordings_and_info_shows_them(tmp_path: Path) -> None:
    data = _runs(tmp_path)
    expected = [ref.to_dict() for ref in recording_refs(load_recordings(data))]
    assert [r["name"] for r in expected] == ["run_1.csv", "run_2.csv", "run_3.csv"]
    assert [r.to_dict() for r in recording_refs(load(data).recordings)] == expected
    out = tmp_path / "tf.pt"
    args = ["predictors", "train", "--model", "tf", "--data", str(data), "--out", str(out)]
    trained = runner.invoke(app, [*args, "--epochs", "1", "--no-progress", "--json"])
    assert trained.exit_code == 0, trained.output
    assert json.loads(trained.stdout)["training_recordings"] == expected
    info = runner.invoke(app, ["predictors", "info", str(out), "--json"])
    assert info.exit_code == 0, info.output
    report = json.loads(info.stdout)
    assert report["training_recordings"] == expected and report["model"] == "tf"
    assert report["provenance"] == "trained on 3 recordings: run_1.csv, run_2.csv, run_3.csv"
    text = runner.invoke(app, ["predictors", "info", str(out)]).stdout
    assert f"  {expected[0]['hash']}  run_1.csv" in text
    loaded = load_predictor(out)
    assert loaded.training_recordings == tuple(RecordingRef(**r) for r in expected)
    again = tmp_path / "again.pt"
    save_predictor(loaded, again)  # carried through a re-save
    assert describe_checkpoint(again)["training_recordings"] == expected


def test_checkpoints_saved_before_load_as_unknown(tmp_path: Path) -> None:
    # the shipped tf checkpoint of the version before training recordings were recorded
    shipped = [Path(__file__).parent / "fixtures" / "former_checkpoint" / "tf.pt"]
    report = describe_checkpoint(shipped[0])
    assert report["training_recordings"] is None
    assert report["provenance"].startswith("training recordings unknown")
    assert load_predictor(shipped[0]).training_recordings is None
    text = runner.invoke(app, ["predictors", "info", str(shipped[0])])
    assert text.exit_code == 0 and "training recordings unknown" in text.stdout
    payload = torch.load(shipped[0], weights_only=True)
    assert "training_recordings" not in payload


@pytest.mark.parametrize(
    ("value", "expected"),
    [
        ("run_1.csv", "'training_recordings' must be a list of {'name', 'hash'} mappings, got str"),
        (
            [{"name": "a"}],
            "'training_recordings' entry 0 must have exactly the keys ['hash', 'name'], got ['name']",
        ),
        (
            [{"name": "", "hash": "0" * 16}],
            "'training_recordings' entry 0: 'name' must be a non-empty string",
        ),
        (
            [{"name": "a", "hash": "ABCDEF0123456789"}],
            "'hash' must be 16 lowercase hex digits, got 'ABCDEF0123456789'",
        ),
        ([{"name": "a", "hash": 7}], "'hash' must be 16 lowercase hex digits, got 7"),
        (
            [{"name": "a", "hash": "0" * 16}, {"name": "a", "hash": "1" * 16}],
            "'training_recordings' entry 1: recording 'a' is listed twice",
        ),
    ],
    ids=["not-a-list", "keys", "empty-name", "upper-hex", "not-str", "twice"],
)
def test_malformed_training_recordings_are_refused(
    tmp_path: Path, value: object, expected: str
) -> None:
    shipped = sorted(
        (Path(__file__).resolve().parents[1] / "predictors" / "checkpoints").glob("*.pt")
    )
    payload = torch.load(shipped[0], weights_only=True)
    payload["training_recordings"] = value
    bad = tmp_path / "bad.pt"
    torch.save(payload, bad)
    with pytest.raises(DataError) as info:
        load_predictor(bad)
    assert str(info.value).startswith(f"{bad}: ") and expected in str(info.value)
    out = runner.invoke(app, ["predictors", "info", str(bad)])
    assert out.exit_code == 2 and expected in out.output
    assert len(out.output.strip().splitlines()) == 1


def test_parse_refs_round_trip() -> None:
    refs = recording_refs([_recording(), _recording(name="r2.csv")])
    assert parse_refs([r.to_dict() for r in refs], file="f", key="k") == refs


def test_info_by_model_name_reads_the_default_checkpoint() -> None:
    from predictors.registry import default_checkpoint_path
    from thor_sim.data.builtin import default_recordings
    from thor_sim.data.provenance import recording_refs

    info = runner.invoke(app, ["predictors", "info", "tf-agent-action", "--json"])
    assert info.exit_code == 0, info.output
    report = json.loads(info.stdout)
    assert report["model"] == "tf-agent-action"
    train = [ref.to_dict() for ref in recording_refs(default_recordings("train"))]
    assert report["training_recordings"] == train
    assert Path(default_checkpoint_path("tf-agent-action")).is_file()
    unknown = runner.invoke(app, ["predictors", "info", "no-such-model"])
    assert unknown.exit_code == 2
    assert "no-such-model does not exist" in unknown.output
