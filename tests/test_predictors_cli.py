"""`thor-sim predictors` commands: --json shapes and clean errors."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from predictor_walkers import walkers
from typer.testing import CliRunner

from thor_sim.cli.main import app
from thor_sim.data.formats.act import write_act

runner = CliRunner()


@pytest.fixture(scope="module")
def csv_paths(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("cli")
    paths = {"labelled": root / "labelled.csv", "unlabelled": root / "unlabelled.csv"}
    write_act(walkers(60), paths["labelled"])
    write_act(walkers(30, labelled=False), paths["unlabelled"])
    return paths


def run_json(*args: str) -> dict:
    result = runner.invoke(app, ["predictors", *args, "--json"])
    assert result.exit_code == 0, result.output
    return json.loads(result.stdout)


def test_list_json() -> None:
    models = run_json("list")["models"]
    assert models["tf-agent-action"]["params"] == 38530
    assert models["mtl-agent-action"]["predicts_actions"] is True
    assert models["cvm"] == {
        "params": 0,
        "trainable": False,
        "predicts_trajectory": True,
        "predicts_actions": False,
        "needs_actions": False,
        "needs_agent_class": False,
        "needs_future": False,
    }
    assert len(models) == 13


def test_eval_cvm_json(csv_paths) -> None:
    out = run_json("eval", "--predictor", "cvm", "--data", str(csv_paths["unlabelled"]))
    assert out["n"] == 30 and out["ade"] < 1e-9 and "acc" not in out


def test_train_then_eval(csv_paths, tmp_path: Path) -> None:
    ckpt = tmp_path / "m.pt"
    log = tmp_path / "log.csv"
    out = run_json(
        "train",
        "--model",
        "mtl-agent-action",
        "--data",
        str(csv_paths["labelled"]),
        "--out",
        str(ckpt),
        "--epochs",
        "2",
        "--log",
        str(log),
        "--no-progress",
    )
    assert out["model"] == "mtl-agent-action" and out["epochs_run"] == 2 and out["params"] == 45484
    assert ckpt.is_file() and len(log.read_text().splitlines()) == 3
    ev = run_json("eval", "--predictor", str(ckpt), "--data", str(csv_paths["labelled"]))
    assert {"ade", "fde", "acc", "f1", "n", "per_class", "per_action"} <= set(ev)
    # the action-conditioned checkpoint refuses unlabelled data, without a traceback
    bad = runner.invoke(
        app,
        ["predictors", "eval", "--predictor", str(ckpt), "--data", str(csv_paths["unlabelled"])],
    )
    assert bad.exit_code == 2 and "action labels" in bad.stderr and "Traceback" not in bad.output


def test_cv_json_and_table(csv_paths) -> None:
    data = str(csv_paths["labelled"])
    out = run_json("cv", "--data", data, "--models", "cvm,tf", "--folds", "2", "--epochs", "1")
    assert out["folds"] == 2 and set(out["models"]) == {"cvm", "tf"}
    assert {"ade_mean", "ade_std", "fde_mean", "fde_std", "params"} <= set(out["models"]["tf"])
    text = runner.invoke(
        app, ["predictors", "cv", "--data", data, "--models", "cvm", "--folds", "2"]
    )
    assert text.exit_code == 0 and "2-fold CV on 60 tracklets" in text.stdout


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (
            ["train", "--model", "tf-action", "--out", "x.pt", "--data", "unlabelled"],
            "action labels",
        ),
        (["cv", "--models", "cvm", "--folds", "50", "--data", "unlabelled"], "too few"),
        (["eval", "--predictor", "nope", "--data", "unlabelled"], "unknown predictor"),
        (["eval", "--predictor", "missing.pt", "--data", "unlabelled"], "does not exist"),
        (
            ["train", "--model", "tf", "--out", "x.pt", "--epochs", "0", "--data", "unlabelled"],
            "epochs",
        ),
    ],
)
def test_errors_exit_2(csv_paths, tmp_path: Path, args: list[str], message: str) -> None:
    args = [str(csv_paths["unlabelled"]) if a == "unlabelled" else a for a in args]
    args = [str(tmp_path / a) if a.endswith(".pt") else a for a in args]
    result = runner.invoke(app, ["predictors", *args])
    assert result.exit_code == 2, result.output
    assert message in result.stderr and "Traceback" not in result.output


def test_defaults_command_and_named_model(tmp_path: Path, monkeypatch) -> None:
    import thor_sim.data.builtin
    from predictors import defaults, registry
    from predictors.training import TrainConfig

    monkeypatch.setenv("THOR_SIM_CACHE", str(tmp_path))
    monkeypatch.setattr(
        thor_sim.data.builtin, "default_tracklets", lambda split="eval": walkers(20)
    )
    monkeypatch.setattr(thor_sim.data.builtin, "default_recordings", lambda split="eval": [])
    monkeypatch.setattr(defaults, "TrainConfig", lambda: TrainConfig(epochs=1))
    monkeypatch.setattr(registry, "SHIPPED_DIR", tmp_path / "none")
    out = run_json("defaults", "--models", "tf")
    path = Path(out["checkpoints"]["tf"]["path"])
    assert path.is_file() and path.is_relative_to(tmp_path)
    ev = run_json("eval", "--predictor", "tf")  # trained name → the cached default checkpoint
    assert ev["predictor"] == "tf" and ev["n"] == 20
