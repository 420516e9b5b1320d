"""A trained policy records the recordings its training env drew from (``policy.json``
``training_recordings``, as in predictor checkpoints); policies saved before load and are
"training recordings unknown"; a malformed value is refused in one line."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from policy_files import build_policy_dir, tiny_train_config
from typer.testing import CliRunner

from agents.policy_files.files import PolicyFileError
from agents.policy_files.metadata import policy_training_recordings, read_metadata
from agents.registry import get_policy
from thor_sim.cli.main import app
from thor_sim.data.builtin import default_recordings
from thor_sim.data.provenance import RecordingRef, recording_refs

runner = CliRunner()
FORMER = Path(__file__).parent / "fixtures" / "former_policy"
UNKNOWN = "training recordings unknown (saved before thor-sim recorded them)"


def _train_refs(*names: str) -> tuple[RecordingRef, ...]:
    recs = default_recordings("train")
    return recording_refs(r for r in recs if not names or r.name in names)


def test_policy_train_records_its_training_recordings(tmp_path: Path) -> None:
    from agents.training.train import train_policy

    # EASY_ENV: builtin:train, recording THOR-Magni_SYN_SC2_R1.csv
    result = train_policy(tiny_train_config(tmp_path / "run", timesteps=64, n_envs=1))
    expected = _train_refs("THOR-Magni_SYN_SC2_R1.csv")
    raw = json.loads((result.out / "policy.json").read_text())
    assert raw["training_recordings"] == [r.to_dict() for r in expected]
    assert policy_training_recordings(result.out) == expected
    assert policy_training_recordings(result.model_path) == expected
    assert policy_training_recordings(result.out / "policy.json") == expected
    get_policy(str(result.out))  # the safe loader accepts the key


def test_a_policy_trained_on_every_training_run_records_all_nine(tmp_path: Path) -> None:
    from agents.training.train import TrainConfig, training_recordings

    config = TrainConfig(out=tmp_path, env={"n_rays": 8})
    assert training_recordings(config) == _train_refs()
    assert len(training_recordings(config)) == 9


def test_policy_info_shows_the_recordings_and_round_trips(tmp_path: Path) -> None:
    out = build_policy_dir(tmp_path / "p")
    expected = _train_refs("THOR-Magni_SYN_SC2_R1.csv")
    assert read_metadata(out / "policy.json").training_recordings == expected
    result = runner.invoke(app, ["policy", "info", str(out), "--json"])
    assert result.exit_code == 0, result.output
    report = json.loads(result.output)
    assert report["training_recordings"] == [r.to_dict() for r in expected]
    assert report["provenance"] == "trained on 1 recordings: THOR-Magni_SYN_SC2_R1.csv"
    text = runner.invoke(app, ["policy", "info", str(out)])
    assert text.exit_code == 0, text.output
    assert f"  {expected[0].hash}  THOR-Magni_SYN_SC2_R1.csv" in text.output.splitlines()


def test_former_policies_load_as_unknown(tmp_path: Path) -> None:
    assert "training_recordings" not in json.loads((FORMER / "policy.json").read_text())
    assert policy_training_recordings(FORMER) is None
    assert read_metadata(FORMER / "policy.json").training_recordings is None
    result = runner.invoke(app, ["policy", "info", str(FORMER), "--json"])
    assert result.exit_code == 0, result.output
    report = json.loads(result.output)
    assert report["training_recordings"] is None and report["provenance"] == UNKNOWN
    text = runner.invoke(app, ["policy", "info", str(FORMER)])
    assert text.output.splitlines()[1] == UNKNOWN
    # a plain SB3 zip without policy.json: unknown too
    plain = tmp_path / "plain"
    plain.mkdir()
    shutil.copy(FORMER / "model.zip", plain / "model.zip")
    assert policy_training_recordings(plain) is None


@pytest.mark.parametrize(
    ("value", "message"),
    [
        ("all", "'training_recordings' must be a list of {'name', 'hash'} mappings, got str"),
        (
            [{"name": "a.csv"}],
            "'training_recordings' entry 0 must have exactly the keys ['hash', 'name'], "
            "got ['name']",
        ),
        (
            [{"name": "a.csv", "hash": "XYZ"}],
            "'training_recordings' entry 0: 'hash' must be 16 lowercase hex digits, got 'XYZ'",
        ),
    ],
)
def test_a_malformed_value_is_refused_in_one_line(tmp_path: Path, value, message) -> None:
    bad = tmp_path / "bad"
    shutil.copytree(FORMER, bad)
    raw = json.loads((bad / "policy.json").read_text())
    raw["training_recordings"] = value
    (bad / "policy.json").write_text(json.dumps(raw))
    with pytest.raises(PolicyFileError) as err:
        policy_training_recordings(bad)
    assert str(err.value).endswith(message) and str(bad / "policy.json") in str(err.value)
    with pytest.raises(PolicyFileError, match="training_recordings"):
        get_policy(str(bad))
    result = runner.invoke(app, ["policy", "info", str(bad)])
    assert result.exit_code == 2
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].endswith(message), lines
