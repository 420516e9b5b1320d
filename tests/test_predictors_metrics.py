"""ADE/FDE, accuracy and weighted F1 on hand-computed cases; evaluate() breakdowns."""

from __future__ import annotations

import numpy as np
import pytest
from predictor_walkers import walkers

from predictors import get_predictor
from predictors.metrics import accuracy, ade, evaluate, fde, per_label_scores, weighted_f1
from thor_sim.data.errors import DataError
from thor_sim.data.vocab import NO_ACTION


def test_ade_fde_hand_computed() -> None:
    predicted = np.zeros((2, 2, 2))
    true = np.array([[[3.0, 4.0], [0.0, 1.0]], [[0.0, 0.0], [6.0, 8.0]]])
    # errors: tracklet 0: 5, 1; tracklet 1: 0, 10
    assert ade(predicted, true) == pytest.approx(4.0)
    assert fde(predicted, true) == pytest.approx(5.5)
    with pytest.raises(ValueError, match="shapes differ"):
        ade(predicted, true[:1])


def test_accuracy_and_weighted_f1_hand_computed() -> None:
    true = np.array([[0, 0, 1, 1, 2, NO_ACTION]])
    predicted = np.array([[0, 1, 1, 1, 0, 2]])
    assert accuracy(predicted, true) == pytest.approx(0.6)
    # label 0: P 1/2 R 1/2 F1 .5; label 1: P 2/3 R 1 F1 .8; label 2: F1 0; supports 2, 2, 1
    assert weighted_f1(predicted, true) == pytest.approx((2 * 0.5 + 2 * 0.8) / 5)
    scores = per_label_scores(predicted, true)
    assert scores[1] == {
        "precision": pytest.approx(2 / 3),
        "recall": 1.0,
        "f1": pytest.approx(0.8),
        "support": 2,
    }
    assert scores[2]["support"] == 1 and scores[2]["f1"] == 0.0


def test_predicted_only_label_has_zero_weight() -> None:
    true = np.array([0, 0])
    predicted = np.array([0, 3])
    # label 0: P 1, R .5, F1 2/3, support 2; label 3 support 0
    assert weighted_f1(predicted, true) == pytest.approx(2 / 3)
    assert per_label_scores(predicted, true)[3]["support"] == 0


def test_no_labels_gives_nan() -> None:
    none = np.full(3, NO_ACTION)
    assert np.isnan(accuracy(none, none)) and np.isnan(weighted_f1(none, none))


def test_evaluate_cvm_exact_on_straight_walkers() -> None:
    result = evaluate(get_predictor("cvm"), walkers(10))
    assert result["n"] == 10 and result["ade"] == pytest.approx(0.0, abs=1e-12)
    assert result["fde"] == pytest.approx(0.0, abs=1e-12)
    assert "acc" not in result
    assert set(result["per_class"]) == {"Visitors-Alone", "Visitors-Group"}
    assert sum(r["n"] for r in result["per_class"].values()) == 10
    assert set(result["per_action"]) == {"Walk", "DrawCard"}
    assert sum(r["n_tracklets"] for r in result["per_action"].values()) == 10


def test_evaluate_oracle_and_none() -> None:
    ts = walkers(6)
    oracle = evaluate(get_predictor("oracle"), ts)
    assert oracle["ade"] == 0.0 and oracle["acc"] == 1.0 and oracle["f1"] == 1.0
    assert oracle["per_action"]["Walk"]["recall"] == 1.0
    none = evaluate(get_predictor("none"), ts)
    assert set(none) == {"predictor", "n", "per_class", "per_action"}


def test_evaluate_unlabelled_data_and_errors() -> None:
    ts = walkers(6, labelled=False)
    result = evaluate(get_predictor("cvm-mean"), ts)
    assert result["per_action"] == {}
    with pytest.raises(DataError, match="tracklets of 16 steps"):
        evaluate(get_predictor("cvm"), walkers(4, length=16))
