"""A shipped default checkpoint is used only for the built-in data it was trained on."""

from __future__ import annotations

from pathlib import Path

import pytest
from predictor_walkers import walkers

from predictors import registry
from predictors.checkpoint import data_hash, save_predictor
from predictors.training import TrainConfig, train_predictor
from thor_sim.data.errors import DataError


@pytest.fixture
def shipped_tf(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A shipped-dir with a tiny ``tf.pt`` recording data hash ``"trained-on"``, no cache."""
    data = walkers(32, seed=1)
    result = train_predictor("tf", data, TrainConfig(epochs=1, patience=1))
    shipped = tmp_path / "shipped"
    save_predictor(result.predictor, shipped / "tf.pt", extra={"data_hash": "trained-on"})
    monkeypatch.setattr(registry, "SHIPPED_DIR", shipped)
    monkeypatch.setattr(registry, "builtin_cache_dir", lambda: tmp_path / "no-cache")
    return shipped / "tf.pt"


def test_shipped_checkpoint_of_current_data_is_used(shipped_tf, monkeypatch):
    monkeypatch.setattr(registry, "_builtin_data_hash", lambda: "trained-on")
    assert registry.default_checkpoint_path("tf") == shipped_tf
    assert registry.get_predictor("tf").name is not None


def test_shipped_checkpoint_of_other_data_is_refused(shipped_tf, monkeypatch):
    monkeypatch.setattr(registry, "_builtin_data_hash", lambda: "0123456789abcdef")
    with pytest.raises(DataError) as err:
        registry.default_checkpoint_path("tf")
    message = str(err.value)
    assert "trained-on" in message and "0123456789abcdef" in message
    assert "thor-sim predictors defaults --models tf" in message


def test_cached_checkpoint_wins_without_hashing(shipped_tf, tmp_path, monkeypatch):
    cached_dir = tmp_path / "cache"
    cached_dir.mkdir()
    (cached_dir / "tf.pt").write_bytes(shipped_tf.read_bytes())
    monkeypatch.setattr(registry, "builtin_cache_dir", lambda: cached_dir)

    def boom() -> str:
        raise AssertionError("the cached checkpoint needs no data hash")

    monkeypatch.setattr(registry, "_builtin_data_hash", boom)
    assert registry.default_checkpoint_path("tf") == cached_dir / "tf.pt"


def test_data_hash_is_content_based():
    assert data_hash(walkers(16, seed=3)) == data_hash(walkers(16, seed=3))
    assert data_hash(walkers(16, seed=3)) != data_hash(walkers(16, seed=4))


def test_every_shipped_checkpoint_is_for_the_current_builtin_data():
    """The packaged checkpoints are used as they are (no retraining on a fresh clone)."""
    from predictors.checkpoint import read_checkpoint
    from predictors.defaults import data_hash as tracklets_hash
    from thor_sim.data.builtin import default_tracklets

    current = tracklets_hash(default_tracklets("train"))  # what the defaults train on
    recorded = {
        path.name: read_checkpoint(path).get("extra", {}).get("data_hash")
        for path in sorted(registry.SHIPPED_DIR.glob("*.pt"))
    }
    assert len(recorded) == 8
    assert recorded == dict.fromkeys(recorded, current)
