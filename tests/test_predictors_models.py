"""Protocol, registry, constant-velocity family, oracle/none and transformer sizes."""

from __future__ import annotations

import numpy as np
import pytest
from predictor_walkers import walkers

from predictors import Forecast, ObservedBatch, available_predictors, get_predictor
from predictors.baselines import ConstantVelocityPredictor, gaussian_weights
from predictors.specs import MODEL_SPECS, PAPER_PARAMS
from predictors.transformer import parameter_count
from thor_sim.data.errors import DataError
from thor_sim.data.vocab import ACTION_INDEX, NO_ACTION


def batch_from_positions(positions: np.ndarray, **kw) -> ObservedBatch:
    b, t, _ = positions.shape
    return ObservedBatch(
        positions=positions,
        velocities=np.zeros_like(positions),
        actions=np.zeros((b, t), dtype=np.int64),
        agent_class=np.zeros(b, dtype=np.int64),
        **kw,
    )


@pytest.mark.parametrize("name", list(MODEL_SPECS))
def test_parameter_counts_within_5_percent_of_paper(name: str) -> None:
    count = parameter_count(name, n_actions=10, n_agent_classes=5)
    assert abs(count / PAPER_PARAMS[name] - 1) <= 0.05


def test_parameter_counts_exact() -> None:
    counts = {name: parameter_count(name) for name in MODEL_SPECS}
    assert counts == {
        "tf": 37690,
        "tf-agent": 38314,
        "tf-action": 37906,
        "tf-agent-action": 38530,
        "act": 41890,
        "mtl-agent": 45268,
        "mtl-action": 44316,
        "mtl-agent-action": 45484,
    }


def test_registry_names() -> None:
    names = available_predictors()
    assert names[:5] == ["cvm", "cvm-mean", "cvm-gauss", "oracle", "none"]
    assert names[5:] == list(MODEL_SPECS)
    with pytest.raises(DataError, match="unknown predictor 'nope'"):
        get_predictor("nope")
    cvm = get_predictor("cvm")
    assert get_predictor(cvm) is cvm


def test_cvm_straight_line() -> None:
    # 1 m per step along x from (0, 0): the last observed point is (7, 0).
    positions = np.stack([np.arange(8.0), np.zeros(8)], axis=-1)[None]
    for name in ("cvm", "cvm-mean", "cvm-gauss"):
        f = get_predictor(name).predict(batch_from_positions(positions))
        expected = np.stack([7.0 + np.arange(1, 13), np.zeros(12)], axis=-1)
        np.testing.assert_allclose(f.positions[0], expected, atol=1e-12)
        assert f.action_probs is None


def test_cvm_modes_differ_on_acceleration() -> None:
    # Displacements 1, 2, ..., 7 along x: last = 7, mean = 4.
    x = np.concatenate([[0.0], np.cumsum(np.arange(1.0, 8.0))])
    positions = np.stack([x, np.zeros(8)], axis=-1)[None]
    batch = batch_from_positions(positions)
    last = get_predictor("cvm").predict(batch).positions[0, :, 0]
    mean = get_predictor("cvm-mean").predict(batch).positions[0, :, 0]
    np.testing.assert_allclose(last, 28.0 + 7.0 * np.arange(1, 13))
    np.testing.assert_allclose(mean, 28.0 + 4.0 * np.arange(1, 13))
    # sigma 1: weights exp(-j²/2) for ages j = 6..0.
    w = np.exp(-(np.arange(6, -1, -1) ** 2) / 2.0)
    w /= w.sum()
    np.testing.assert_allclose(gaussian_weights(7, 1.0), w)
    d = float(np.dot(w, np.arange(1.0, 8.0)))
    gauss = get_predictor("cvm-gauss", sigma=1.0).predict(batch).positions[0, :, 0]
    np.testing.assert_allclose(gauss, 28.0 + d * np.arange(1, 13))


def test_cvm_errors() -> None:
    with pytest.raises(ValueError, match="sigma"):
        ConstantVelocityPredictor(mode="gauss", sigma=0.0)
    with pytest.raises(ValueError, match="mode"):
        ConstantVelocityPredictor(mode="fast")
    with pytest.raises(ValueError, match="at least 2"):
        get_predictor("cvm").predict(batch_from_positions(np.zeros((1, 1, 2))))


def test_none_returns_nan() -> None:
    f = get_predictor("none").predict(batch_from_positions(np.zeros((3, 8, 2))))
    assert f.positions.shape == (3, 12, 2) and np.all(np.isnan(f.positions))
    assert f.action_probs is None


def test_oracle_returns_logged_future() -> None:
    ts = walkers(4)
    batch = ObservedBatch.from_tracklets(ts, with_future=True)
    f = get_predictor("oracle").predict(batch)
    np.testing.assert_array_equal(f.positions, ts.positions[:, 8:])
    assert f.action_probs.shape == (4, 12, 14)
    np.testing.assert_array_equal(f.actions, ts.actions[:, 8:])
    np.testing.assert_array_equal(f.action_probs.sum(axis=-1), 1.0)
    with pytest.raises(ValueError, match="future_positions"):
        get_predictor("oracle").predict(ObservedBatch.from_tracklets(ts))


def test_oracle_unlabelled_future_gives_zero_rows() -> None:
    fut_actions = np.full((1, 12), NO_ACTION)
    fut_actions[0, 0] = ACTION_INDEX["HRI"]
    batch = batch_from_positions(
        np.zeros((1, 8, 2)), future_positions=np.ones((1, 12, 2)), future_actions=fut_actions
    )
    probs = get_predictor("oracle").predict(batch).action_probs
    assert probs[0, 0, ACTION_INDEX["HRI"]] == 1.0 and probs[0, 1:].sum() == 0.0


def test_batch_and_forecast_validation() -> None:
    with pytest.raises(ValueError, match="velocities"):
        ObservedBatch(np.zeros((2, 8, 2)), np.zeros((2, 7, 2)), np.zeros((2, 8)), np.zeros(2))
    with pytest.raises(ValueError, match="agent_class"):
        ObservedBatch(np.zeros((2, 8, 2)), np.zeros((2, 8, 2)), np.zeros((2, 8)), np.zeros(3))
    with pytest.raises(ValueError, match="dt"):
        batch_from_positions(np.zeros((1, 8, 2)), dt=0.0)
    with pytest.raises(ValueError, match="action_probs"):
        Forecast(np.zeros((1, 12, 2)), np.zeros((1, 12, 10)))
    with pytest.raises(DataError, match="observation length"):
        ObservedBatch.from_tracklets(walkers(2), obs_len=20)


def test_from_tracklets() -> None:
    ts = walkers(3)
    b = ObservedBatch.from_tracklets(ts)
    assert b.positions.shape == (3, 8, 2) and b.future_positions is None
    assert b.dt == pytest.approx(0.4) and b.has_actions
    np.testing.assert_array_equal(b.agent_class, ts.agent_class)


def test_model_config_validation() -> None:
    from predictors.specs import ModelConfig

    with pytest.raises(ValueError, match="unknown model"):
        ModelConfig(name="cvm")
    with pytest.raises(ValueError, match="obs_len must be >= 2"):
        ModelConfig(name="tf", obs_len=1)
    with pytest.raises(ValueError, match="divisible"):
        ModelConfig(name="tf", n_heads=5)


def test_walkers_are_straight_lines() -> None:
    ts = walkers(5)
    steps = np.diff(ts.positions, axis=1)
    np.testing.assert_allclose(steps, np.repeat(steps[:, :1], 19, axis=1), atol=1e-12)
    assert ts.has_actions and not walkers(5, labelled=False).any_actions
