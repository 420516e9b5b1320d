"""The fused forward (and the BLAS reference forward) equal the torch forward (1e-5) for
every model kind; the fused one is used for forecasts; the registry never trains or
generates data."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from predictor_walkers import walkers

from predictors import ObservedBatch, get_predictor
from predictors.checkpoint import load_predictor
from predictors.learned import Scaler, TransformerPredictor
from predictors.registry import SHIPPED_DIR, default_checkpoint_path
from predictors.specs import MODEL_SPECS, ModelConfig
from predictors.transformer import TrackletTransformer
from thor_sim.data.errors import DataError
from thor_sim.data.vocab import Vocabulary


def random_model(name: str, seed: int) -> TransformerPredictor:
    torch.manual_seed(seed)
    network = TrackletTransformer(ModelConfig(name=name))
    with torch.no_grad():  # larger than the default init, so attention is not uniform
        for p in network.parameters():
            p.mul_(2.0)
    ts = walkers(50, seed=seed)
    return TransformerPredictor(
        network,
        Vocabulary(),
        Scaler.fit(np.concatenate([ts.positions[:, 1:8], ts.velocities[:, 1:8]], axis=-1)),
        Scaler(np.array([0.1, -0.1]), np.array([0.7, 0.9])),
    )


def batch(b: int, seed: int) -> ObservedBatch:
    ts = walkers(b, seed=seed)
    return ObservedBatch.from_tracklets(ts[np.arange(b)])


def assert_same(predictor: TransformerPredictor, obs: ObservedBatch) -> None:
    fast, ref = predictor.predict(obs), predictor.predict_torch(obs)
    if predictor.predicts_trajectory:
        np.testing.assert_allclose(fast.positions, ref.positions, rtol=0, atol=1e-5)
        assert np.isfinite(fast.positions).all()
    else:
        assert np.isnan(fast.positions).all() and np.isnan(ref.positions).all()
    assert (fast.action_probs is None) == (ref.action_probs is None)
    if fast.action_probs is not None:
        np.testing.assert_allclose(fast.action_probs, ref.action_probs, rtol=0, atol=1e-5)


@pytest.mark.parametrize("name", list(MODEL_SPECS))
def test_numpy_forward_equals_torch_random_weights(name: str) -> None:
    predictor = random_model(name, seed=3)
    for b in (1, 5, 16, 64):
        assert_same(predictor, batch(b, seed=b))


@pytest.mark.parametrize("name", list(MODEL_SPECS))
def test_numpy_forward_equals_torch_shipped_checkpoints(name: str) -> None:
    predictor = load_predictor(SHIPPED_DIR / f"{name}.pt")
    assert_same(predictor, batch(16, seed=11))
    # the raw network outputs too, before decoding
    state, actions, classes = predictor.encode(*_arrays(batch(7, seed=2)))
    with torch.inference_mode():
        ref = predictor.network(
            torch.from_numpy(state), torch.from_numpy(actions), torch.from_numpy(classes)
        )
    for forward in (predictor._forward.forward, predictor._forward.forward_reference):
        for a, r in zip(forward(state, actions, classes), ref, strict=True):
            assert (a is None) == (r is None)
            if a is not None:
                assert a.dtype == np.float32
                np.testing.assert_allclose(a, r.numpy(), rtol=0, atol=1e-5)


def _arrays(obs: ObservedBatch) -> tuple[np.ndarray, ...]:
    return obs.positions, obs.velocities, obs.actions, obs.agent_class


def test_forecasts_do_not_run_torch(monkeypatch) -> None:
    predictor = random_model("mtl-agent-action", seed=1)
    obs = batch(4, seed=4)
    expected = predictor.predict(obs)

    def forbidden(*args, **kwargs):
        raise AssertionError("the torch forward ran")

    monkeypatch.setattr(predictor.network, "forward", forbidden)
    again = predictor.predict(obs)
    np.testing.assert_array_equal(again.positions, expected.positions)
    np.testing.assert_array_equal(again.action_probs, expected.action_probs)


def test_weights_are_a_snapshot() -> None:
    predictor = random_model("tf", seed=2)
    obs = batch(3, seed=3)
    before = predictor.predict(obs).positions
    with torch.no_grad():
        predictor.network.trajectory_decoder[2].bias.add_(1.0)
    np.testing.assert_array_equal(predictor.predict(obs).positions, before)


# ---------------------------------------------------------------- registry never trains
@pytest.fixture
def no_training(monkeypatch, tmp_path: Path):
    """Any training or data generation fails the test; empty cache."""
    import predictors.training
    import thor_sim.data.builtin

    def forbidden(*args, **kwargs):
        raise AssertionError("resolving a predictor trained a model or generated data")

    # the hash of the built-in data the shipped checkpoints are checked against is computed
    # once per process (from the real cache): warm it, so the test does not depend on
    # whether an earlier test did
    import predictors.registry

    predictors.registry._builtin_data_hash()

    monkeypatch.setenv("THOR_SIM_CACHE", str(tmp_path / "cache"))
    monkeypatch.setattr(predictors.training, "train_predictor", forbidden)
    monkeypatch.setattr(thor_sim.data.builtin, "default_tracklets", forbidden)
    monkeypatch.setattr(thor_sim.data.builtin, "default_data_dir", forbidden)
    return tmp_path


def test_named_model_loads_the_shipped_checkpoint_without_data(no_training) -> None:
    predictor = get_predictor("tf-agent-action")
    assert predictor.name == "tf-agent-action"
    assert default_checkpoint_path("tf-agent-action") == SHIPPED_DIR / "tf-agent-action.pt"


def test_missing_default_checkpoint_names_the_command(no_training, monkeypatch) -> None:
    import predictors.registry

    monkeypatch.setattr(predictors.registry, "SHIPPED_DIR", no_training / "nothing-shipped")
    with pytest.raises(DataError) as err:
        get_predictor("mtl-action")
    message = str(err.value)
    assert "no default checkpoint for 'mtl-action'" in message
    assert "`thor-sim predictors defaults --models mtl-action`" in message
    assert "thor-sim demo" in message


def test_cached_default_wins_over_shipped(no_training) -> None:
    import shutil

    from predictors.registry import builtin_cache_dir

    cached = builtin_cache_dir() / "tf.pt"
    cached.parent.mkdir(parents=True)
    shutil.copyfile(SHIPPED_DIR / "act.pt", cached)  # recognisable: a different model
    assert default_checkpoint_path("tf") == cached
    assert get_predictor("tf").name == "act"


def test_env_with_a_named_model_never_trains(no_training, monkeypatch) -> None:
    from conftest import room_layout, two_people_recording

    import predictors.registry
    from envs.warehouse_nav import WarehouseNavEnv

    monkeypatch.setattr(predictors.registry, "SHIPPED_DIR", no_training / "nothing-shipped")
    with pytest.raises(DataError, match="thor-sim predictors defaults --models tf-agent-action"):
        WarehouseNavEnv(
            scene_layout=room_layout(),
            scene_recordings=[two_people_recording()],
            predictor="tf-agent-action",
        )


def test_a_forecast_does_not_depend_on_the_rest_of_the_batch() -> None:
    """Per-tracklet products: env (one env's people) and vec env (all envs' people in one
    call) give bit-identical forecasts for the same person."""
    predictor = load_predictor(SHIPPED_DIR / "mtl-agent-action.pt")
    obs = batch(16, seed=9)
    together = predictor.predict(obs)
    for i in (0, 7, 15):
        alone = predictor.predict(ObservedBatch.from_tracklets(walkers(16, seed=9)[[i]]))
        np.testing.assert_array_equal(alone.positions[0], together.positions[i])
        np.testing.assert_array_equal(alone.action_probs[0], together.action_probs[i])
