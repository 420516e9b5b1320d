"""The built-in data's two named, disjoint splits (``builtin:train`` = runs 1-3,
``builtin:eval`` = runs 4-6 of each run tag), resolved in one place; the default split of
each entry point; an unknown ``builtin:`` name refused in one line."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from typer.testing import CliRunner

from envs.config import EnvConfig
from envs.sources import get_layout, get_recordings, layout_source
from thor_sim.cli.main import app
from thor_sim.data.builtin import (
    BUILTIN_EVAL,
    BUILTIN_TRAIN,
    builtin_split,
    data_label,
    default_data_dir,
    default_recordings,
    default_tracklets,
    split_of,
)
from thor_sim.data.errors import DataError
from thor_sim.data.loaders import load_tracklets
from thor_sim.data.provenance import recording_refs
from thor_sim.world.layout import default_layout

runner = CliRunner()
TAGS = ("SC2", "SC3A", "SC3B")
TRAIN_NAMES = {f"THOR-Magni_SYN_{t}_R{k}.csv" for t in TAGS for k in (1, 2, 3)}
EVAL_NAMES = {f"THOR-Magni_SYN_{t}_R{k}.csv" for t in TAGS for k in (4, 5, 6)}
BOGUS = (
    "unknown built-in data 'builtin:bogus': the built-in splits are 'builtin:train' and "
    "'builtin:eval'"
)


def names(split: str) -> set[str]:
    return {r.name for r in default_recordings(split)}


def test_the_splits_are_disjoint_whole_runs_and_together_the_18_runs() -> None:
    assert names("train") == TRAIN_NAMES
    assert names("eval") == EVAL_NAMES
    assert not TRAIN_NAMES & EVAL_NAMES
    assert default_data_dir("train").parent == default_data_dir("eval").parent
    for split, expected in (("train", TRAIN_NAMES), ("eval", EVAL_NAMES)):
        directory = default_data_dir(split)
        manifest = json.loads((directory / "manifest.json").read_text())
        assert manifest["split"]["name"] == f"builtin:{split}"
        assert set(manifest["split"]["train"]) == TRAIN_NAMES
        assert set(manifest["split"]["eval"]) == EVAL_NAMES
        assert set(manifest["recordings"]) == expected
        assert manifest["generator"]["runs"] == 18 and manifest["generator"]["seed"] == 0
        assert {p.name for p in (directory / "recordings").glob("*.npz")} == {
            n.replace(".csv", ".npz") for n in expected
        }
        tracklets = default_tracklets(split)
        assert set(map(str, tracklets.recording)) == expected  # its own runs' tracklets only
        assert manifest["n_tracklets"] == len(tracklets)


def test_split_rule() -> None:
    assert [split_of(f"THOR-Magni_SYN_SC3A_R{k}.csv", 6) for k in range(1, 7)] == [
        "train",
        "train",
        "train",
        "eval",
        "eval",
        "eval",
    ]
    assert split_of("THOR-Magni_SYN_SC2_R1.csv", 2) == "train"
    assert split_of("THOR-Magni_SYN_SC2_R2.csv", 2) == "eval"
    with pytest.raises(ValueError, match="not a built-in run name"):
        split_of("Scenario_5#4", 6)


@pytest.mark.parametrize("split", ["train", "eval"])
def test_a_split_by_path_gives_its_tracklets_and_recordings(split: str) -> None:
    """The split's directory given as a path loads what its name loads (episodes: the
    path-equivalence test in test_data_sets.py, for each split)."""
    directory = default_data_dir(split)
    by_name, by_path = default_tracklets(split), load_tracklets(directory)
    assert len(by_name) == len(by_path)
    for field in ("positions", "velocities", "actions", "agent_class", "times", "tracklet_id"):
        np.testing.assert_array_equal(getattr(by_path, field), getattr(by_name, field))
    assert recording_refs(get_recordings(str(directory))) == recording_refs(
        get_recordings(f"builtin:{split}")
    )


def test_resolution_of_data_arguments() -> None:
    assert builtin_split(None, default="eval") == "eval"
    assert builtin_split(None, default="train") == "train"
    assert builtin_split("builtin:train", default="eval") == "train"
    assert builtin_split(Path("builtin:eval"), default="train") == "eval"
    assert builtin_split("runs/", default="eval") is None
    assert data_label(None, default="train") == BUILTIN_TRAIN
    assert data_label("runs/", default="train") == "runs/"
    with pytest.raises(DataError) as err:
        builtin_split("builtin:bogus", default="eval")
    assert str(err.value) == BOGUS
    with pytest.raises(ValueError, match="default split"):
        builtin_split(None, default="test")


def test_env_defaults_to_the_evaluation_split() -> None:
    assert EnvConfig().data is None
    assert {r.name for r in get_recordings(EnvConfig().data)} == EVAL_NAMES
    assert {r.name for r in get_recordings(BUILTIN_EVAL)} == EVAL_NAMES
    assert {r.name for r in get_recordings(BUILTIN_TRAIN)} == TRAIN_NAMES
    env = gym.make("ThorSim/WarehouseNav-v1", predictor="none", n_rays=8)
    assert {r.name for r in env.unwrapped.recordings} == EVAL_NAMES
    env.close()
    env = gym.make("ThorSim/WarehouseNav-v1", predictor="none", n_rays=8, data=BUILTIN_TRAIN)
    assert {r.name for r in env.unwrapped.recordings} == TRAIN_NAMES
    env.close()
    # both splits replay in the shipped lab; 'auto' is the box around the split's own runs
    for data in (BUILTIN_TRAIN, BUILTIN_EVAL):
        assert layout_source(None, data) == "default"
        assert get_layout(None, data).name == default_layout().name
    assert get_layout("auto", BUILTIN_TRAIN).bounds != get_layout("auto", BUILTIN_EVAL).bounds


def test_an_unknown_builtin_name_is_refused_in_one_line(tmp_path: Path) -> None:
    with pytest.raises(ValueError) as err:
        EnvConfig(data="builtin:bogus")
    assert str(err.value) == f"data: {BOGUS}"
    with pytest.raises(ValueError, match="data: unknown built-in data 'builtin:bogus'"):
        gym.make("ThorSim/WarehouseNav-v1", data="builtin:bogus")
    train = ["predictors", "train", "--model", "tf", "--out", str(tmp_path / "m.pt")]
    for key, args in (
        ("--data: ", ["predictors", "eval", "--predictor", "cvm", "--data", "builtin:bogus"]),
        ("--data: ", [*train, "--data", "builtin:bogus"]),
        ("PATH: ", ["data", "stats", "builtin:bogus"]),
        ("PATH: ", ["data", "recordings", "builtin:bogus"]),
        ("DATA: ", ["data", "render", "builtin:bogus", "--out", str(tmp_path / "a.png")]),
        ("data: ", ["policy", "eval", "--policy", "goal-seeker", "--env", "data=builtin:bogus"]),
    ):
        result = runner.invoke(app, args)
        assert result.exit_code == 2, (args, result.output)
        lines = result.output.strip().splitlines()
        assert len(lines) == 1 and lines[0].endswith(key + BOGUS), (args, lines)
    sweep = tmp_path / "sweep.yaml"
    sweep.write_text(
        "predictors: [none]\npolicies: [goal-seeker]\nn_episodes: 1\nenv: {data: builtin:bogus}\n"
    )
    result = runner.invoke(app, ["evaluate", str(sweep), "--out", str(tmp_path / "out")])
    assert result.exit_code == 2 and "unknown built-in data 'builtin:bogus'" in result.output
    assert len(result.output.strip().splitlines()) == 1, result.output


def test_predictor_commands_default_to_their_split(monkeypatch: pytest.MonkeyPatch) -> None:
    """eval → builtin:eval tracklets; cv → builtin:train tracklets (cross_validate
    intercepted: the tracklets it is given)."""
    result = runner.invoke(app, ["predictors", "eval", "--predictor", "cvm", "--json"])
    assert result.exit_code == 0, result.output
    assert json.loads(result.output)["n"] == len(default_tracklets("eval"))
    by_name = runner.invoke(
        app, ["predictors", "eval", "--predictor", "cvm", "--json", "--data", BUILTIN_TRAIN]
    )
    assert json.loads(by_name.output)["n"] == len(default_tracklets("train"))

    import predictors.cv

    seen = []

    def fake_cv(ts, names, config):  # noqa: ANN001, ANN202 - the CLI's call
        seen.append(ts)
        return {"models": {}}

    monkeypatch.setattr(predictors.cv, "cross_validate", fake_cv)
    monkeypatch.setattr(predictors.cv, "format_table", lambda result: "table")
    for extra in ([], ["--data", BUILTIN_EVAL]):
        result = runner.invoke(app, ["predictors", "cv", "--models", "tf", *extra])
        assert result.exit_code == 0, result.output
    assert seen[0] is default_tracklets("train")
    assert seen[1] is default_tracklets("eval")


def test_predictors_train_defaults_to_the_training_split(tmp_path: Path) -> None:
    out = tmp_path / "tf.pt"
    args = ["predictors", "train", "--model", "tf", "--out", str(out), "--epochs", "1"]
    result = runner.invoke(app, [*args, "--no-progress", "--json"])
    assert result.exit_code == 0, result.output
    report = json.loads(result.output)
    assert report["n_tracklets"] == len(default_tracklets("train"))
    refs = [r.to_dict() for r in recording_refs(default_recordings("train"))]
    assert report["training_recordings"] == refs
    info = runner.invoke(app, ["predictors", "info", str(out), "--json"])
    assert json.loads(info.output)["training_recordings"] == refs


def test_default_checkpoints_train_on_and_record_the_training_split(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import predictors.registry
    from predictors.checkpoint import data_hash, read_checkpoint, training_recordings
    from predictors.defaults import default_checkpoint
    from predictors.training import TrainConfig

    monkeypatch.setattr(predictors.registry, "builtin_cache_dir", lambda: tmp_path)
    monkeypatch.setattr(predictors.registry, "SHIPPED_DIR", tmp_path / "shipped")
    path = default_checkpoint("tf", config=TrainConfig(epochs=1, progress=False))
    assert path == tmp_path / "tf.pt"
    assert training_recordings(path) == recording_refs(default_recordings("train"))
    assert read_checkpoint(path)["extra"]["data_hash"] == data_hash(default_tracklets("train"))
    assert predictors.registry._builtin_data_hash() == data_hash(default_tracklets("train"))


def test_policy_training_and_evaluation_defaults(tmp_path: Path) -> None:
    """policy train / compare-forecasts' training half / policy defaults → builtin:train;
    compare-forecasts' evaluation half, the demo sweep and policy eval → builtin:eval."""
    from agents.experiments.forecast_compare import CompareConfig
    from agents.experiments.sweep import parse_sweep
    from agents.training.train import TrainConfig, training_recordings
    from thor_sim.cli.demo import demo_sweep_path
    from thor_sim.cli.policy import _evaluation_data
    from thor_sim.yaml_io import read_yaml

    config = TrainConfig(out=tmp_path)
    assert config.env_config.data == BUILTIN_TRAIN
    assert TrainConfig(out=tmp_path, env={"data": None}).env_config.data == BUILTIN_TRAIN
    assert TrainConfig(out=tmp_path, env={"data": "d/"}).env_config.data == "d/"
    assert {r.name for r in training_recordings(config)} == TRAIN_NAMES
    picked = TrainConfig(out=tmp_path, env={"recording": "THOR-Magni_SYN_SC2_R2.csv"})
    assert [r.name for r in training_recordings(picked)] == ["THOR-Magni_SYN_SC2_R2.csv"]
    compare = CompareConfig(out=tmp_path, forecasts=("none", "cvm"), train=config)
    assert compare.run_config("cvm", 7).env_config.data == BUILTIN_TRAIN
    assert EnvConfig.from_kwargs(**compare.eval_env).data is None  # builtin:eval
    sweep = parse_sweep(read_yaml(demo_sweep_path()), source=str(demo_sweep_path()))
    assert {r.name for r in get_recordings(sweep.env.data)} == EVAL_NAMES
    recorded = {"data": BUILTIN_TRAIN, "recording": "THOR-Magni_SYN_SC2_R1.csv", "n_rays": 8}
    _evaluation_data(recorded)
    assert recorded == {"n_rays": 8}
    own = {"data": "my/runs", "recording": "a.csv"}
    _evaluation_data(own)
    assert own == {"data": "my/runs", "recording": "a.csv"}


def test_the_sweep_fingerprint_names_the_split(tmp_path: Path) -> None:
    """A sweep's data identity is the split's name and content; changing the split of a run
    directory refuses to resume."""
    from agents.experiments.sweep.preflight import _data_description

    evaluation, _ = _data_description(EnvConfig(), "s.yaml")
    assert evaluation["path"] == BUILTIN_EVAL
    assert _data_description(EnvConfig(data=BUILTIN_EVAL), "s.yaml")[0] == evaluation
    training, _ = _data_description(EnvConfig(data=BUILTIN_TRAIN), "s.yaml")
    assert training["path"] == BUILTIN_TRAIN and training["sha256"] != evaluation["sha256"]

    sweep = tmp_path / "sweep.yaml"
    body = "predictors: [none]\npolicies: [goal-seeker]\nn_episodes: 1\n"
    env = "env: {time_limit: 2.0, n_rays: 8, data: %s}\n"
    sweep.write_text(body + env % BUILTIN_EVAL)
    out = tmp_path / "out"
    first = runner.invoke(app, ["evaluate", str(sweep), "--out", str(out), "--json"])
    assert first.exit_code == 0, first.output
    sweep.write_text(body + env % BUILTIN_TRAIN)
    again = runner.invoke(app, ["evaluate", str(sweep), "--out", str(out), "--json"])
    assert again.exit_code == 2, again.output
    assert "fingerprint" in again.output or "changed" in again.output, again.output
