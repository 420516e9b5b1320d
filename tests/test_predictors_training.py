"""Tiny training runs: determinism, learning, checkpoints, refusals, CV."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch
from predictor_walkers import walkers

from predictors import ObservedBatch, get_predictor
from predictors.checkpoint import load_predictor, read_checkpoint, save_predictor
from predictors.cv import CVConfig, cross_validate, format_table
from predictors.defaults import data_hash, default_checkpoint
from predictors.metrics import evaluate
from predictors.specs import infer_vocabulary
from predictors.training import TrainConfig, train_predictor, write_history
from thor_sim.data.errors import DataError
from thor_sim.data.vocab import AGENT_CLASS_INDEX, PAPER_ACTIONS, Vocabulary

TINY = TrainConfig(epochs=3, patience=2)


@pytest.fixture(scope="module")
def data():
    return walkers(96)


@pytest.fixture(scope="module")
def trained(data):
    return train_predictor("mtl-agent-action", data, TINY)


def test_training_is_deterministic(data, trained) -> None:
    again = train_predictor("mtl-agent-action", data, TINY)
    for key, value in trained.predictor.network.state_dict().items():
        assert torch.equal(value, again.predictor.network.state_dict()[key]), key
    assert [(e.train_loss, e.val_loss, e.lr) for e in trained.history] == [
        (e.train_loss, e.val_loss, e.lr) for e in again.history
    ]
    other = train_predictor("mtl-agent-action", data, replace(TINY, seed=7))
    assert other.history[0].train_loss != trained.history[0].train_loss


def test_training_restores_torch_global_state(data) -> None:
    torch.manual_seed(123)
    expected = torch.rand(3)
    torch.manual_seed(123)
    threads = torch.get_num_threads()
    train_predictor("tf", data, replace(TINY, epochs=1))
    assert torch.equal(torch.rand(3), expected)
    assert torch.get_num_threads() == threads


def test_training_beats_standing_still() -> None:
    ts = walkers(200, seed=1)
    train, test = ts[np.arange(160)], ts[np.arange(160, 200)]
    result = train_predictor("tf-agent-action", train, TrainConfig(epochs=25, patience=25))
    model_ade = evaluate(result.predictor, test)["ade"]
    still = np.repeat(test.positions[:, 7:8], 12, axis=1)
    still_ade = float(np.linalg.norm(still - test.positions[:, 8:], axis=-1).mean())
    assert model_ade < 0.5 * still_ade


def test_history_and_metrics(trained, tmp_path: Path) -> None:
    assert [e.epoch for e in trained.history] == [1, 2, 3]
    m = trained.metrics()
    assert m["n_train"] + m["n_val"] == 96 and m["n_val"] == 10
    assert m["best_val_loss"] == min(e.val_loss for e in trained.history)
    rows = json.loads(write_history(trained.history, tmp_path / "log.json").read_text())
    assert [r["epoch"] for r in rows] == [1, 2, 3]
    csv_text = write_history(trained.history, tmp_path / "log.csv").read_text().splitlines()
    assert csv_text[0] == "epoch,train_loss,val_loss,lr,seconds" and len(csv_text) == 4
    with pytest.raises(ValueError, match=".csv or .json"):
        write_history(trained.history, tmp_path / "log.txt")


def test_forecast_shapes_and_probabilities(data, trained) -> None:
    f = trained.predictor.predict(ObservedBatch.from_tracklets(data[np.arange(5)]))
    assert f.positions.shape == (5, 12, 2) and f.action_probs.shape == (5, 12, 14)
    np.testing.assert_allclose(f.action_probs.sum(axis=-1), 1.0, rtol=1e-5)
    outside = [i for i, a in enumerate(f.action_probs[0, 0]) if a > 0]
    vocab_globals = infer_vocabulary(data).global_actions()
    assert set(outside) <= set(vocab_globals)
    one = trained.predictor.predict(ObservedBatch.from_tracklets(data[0]))
    np.testing.assert_allclose(one.positions[0], f.positions[0], rtol=1e-5, atol=1e-5)


def test_act_predicts_no_trajectory(data) -> None:
    act = train_predictor("act", data, replace(TINY, epochs=1)).predictor
    f = act.predict(ObservedBatch.from_tracklets(data[np.arange(2)]))
    assert np.all(np.isnan(f.positions)) and f.action_probs is not None
    result = evaluate(act, data)
    assert "ade" not in result and 0.0 <= result["acc"] <= 1.0


def test_checkpoint_round_trip(data, trained, tmp_path: Path) -> None:
    path = save_predictor(trained.predictor, tmp_path / "m.pt", extra={"data_hash": "abc"})
    loaded = load_predictor(path)
    batch = ObservedBatch.from_tracklets(data)
    a, b = trained.predictor.predict(batch), loaded.predict(batch)
    np.testing.assert_array_equal(a.positions, b.positions)
    np.testing.assert_array_equal(a.action_probs, b.action_probs)
    assert loaded.metrics == trained.predictor.metrics
    assert read_checkpoint(path)["extra"] == {"data_hash": "abc"}
    assert get_predictor(str(path)).name == "mtl-agent-action"


def test_mismatched_checkpoint_refused(data, trained, tmp_path: Path) -> None:
    path = save_predictor(trained.predictor, tmp_path / "m.pt")
    loaded = load_predictor(path)
    with pytest.raises(DataError, match="checkpoint does not match.*the data has 16 steps"):
        evaluate(loaded, walkers(5, length=16))
    with pytest.raises(DataError, match="checkpoint does not match.*action labels"):
        evaluate(loaded, walkers(5, labelled=False))
    other_class = replace(
        walkers(5), agent_class=np.full(5, AGENT_CLASS_INDEX["Carrier-Storage Bin HRI"])
    )
    with pytest.raises(DataError, match="outside the model vocabulary"):
        evaluate(loaded, other_class)
    with pytest.raises(DataError, match="outside the model vocabulary"):
        loaded.predict(ObservedBatch.from_tracklets(other_class))
    with pytest.raises(DataError, match="dt=0.4"):
        loaded.predict(replace(ObservedBatch.from_tracklets(data[0]), dt=0.1))
    junk = tmp_path / "junk.pt"
    torch.save({"format": "other"}, junk)
    with pytest.raises(DataError, match="not a thor-sim-predictor checkpoint"):
        load_predictor(junk)
    with pytest.raises(FileNotFoundError):
        load_predictor(tmp_path / "missing.pt")


def test_action_models_refuse_unlabelled_data() -> None:
    for name in ("tf-action", "act", "mtl-agent"):
        with pytest.raises(DataError, match="needs action labels"):
            train_predictor(name, walkers(20, labelled=False), TINY)
    # trajectory-only models train on unlabelled data
    train_predictor("tf-agent", walkers(20, labelled=False), replace(TINY, epochs=1))


def test_vocabulary_inference() -> None:
    assert infer_vocabulary(walkers(10)) == Vocabulary()
    extended = infer_vocabulary(
        replace(walkers(3), agent_class=np.full(3, AGENT_CLASS_INDEX["Visitors-Alone HRI"]))
    )
    assert "Visitors-Alone HRI" in extended.agent_classes and extended.actions == PAPER_ACTIONS


def test_config_validation() -> None:
    with pytest.raises(ValueError, match="epochs"):
        TrainConfig(epochs=0)
    with pytest.raises(ValueError, match="val_fraction"):
        TrainConfig(val_fraction=1.0)
    with pytest.raises(DataError, match="unknown trainable model"):
        train_predictor("cvm", walkers(10), TINY)


def test_cross_validation_small(data) -> None:
    cfg = CVConfig(folds=3, train=replace(TINY, epochs=1))
    result = cross_validate(data, ["cvm", "mtl-agent-action"], cfg)
    assert result["folds"] == 3 and result["n"] == 96
    cvm = result["models"]["cvm"]
    assert cvm["ade_mean"] == pytest.approx(0.0, abs=1e-12) and cvm["params"] == 0
    mtl = result["models"]["mtl-agent-action"]
    assert mtl["params"] == 45484 and len(mtl["per_fold"]) == 3
    assert {
        "ade_mean",
        "ade_std",
        "fde_mean",
        "fde_std",
        "acc_mean",
        "acc_std",
        "f1_mean",
        "f1_std",
    } <= set(mtl)
    again = cross_validate(data, ["mtl-agent-action"], cfg)["models"]["mtl-agent-action"]
    assert again["ade_mean"] == mtl["ade_mean"] and again["f1_mean"] == mtl["f1_mean"]
    table = format_table(result)
    assert "mtl-agent-action" in table and "(0.85 ± 0.01)" in table


def test_cross_validation_errors(data) -> None:
    with pytest.raises(DataError, match="too few"):
        cross_validate(data[np.arange(3)], ["cvm"], CVConfig(folds=5))
    with pytest.raises(DataError, match="needs action labels"):
        cross_validate(walkers(20, labelled=False), ["tf-action"], CVConfig(folds=2))
    with pytest.raises(DataError, match="unknown models"):
        cross_validate(data, ["bogus"])


def test_default_checkpoint_cache(data, tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setenv("THOR_SIM_CACHE", str(tmp_path))
    cfg = replace(TINY, epochs=1)
    path = default_checkpoint("tf", data=data, config=cfg)
    assert path == tmp_path / "checkpoints" / data_hash(data) / "tf.pt"
    stamp = path.stat().st_mtime_ns
    assert default_checkpoint("tf", data=data, config=cfg) == path
    assert path.stat().st_mtime_ns == stamp  # reused, not retrained
    assert data_hash(data) != data_hash(walkers(96, seed=5))


def test_first_step_velocity_is_ignored(trained, data) -> None:
    batch = ObservedBatch.from_tracklets(data[np.arange(4)])
    velocities = batch.velocities.copy()
    velocities[:, 0] = 99.0  # a live track's real first velocity instead of the tracklet's 0
    other = replace(batch, velocities=velocities)
    np.testing.assert_array_equal(
        trained.predictor.predict(batch).positions, trained.predictor.predict(other).positions
    )


def test_garbage_file_is_not_a_checkpoint(tmp_path) -> None:
    from predictors.checkpoint import read_checkpoint
    from thor_sim.data.errors import DataError

    bad = tmp_path / "bad.pt"
    bad.write_text("Time,x,y\n1,2,3\n")
    with pytest.raises(DataError, match=r"bad\.pt: not a thor-sim-predictor checkpoint"):
        read_checkpoint(bad)
