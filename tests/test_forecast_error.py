"""The one ADE/FDE/accuracy/F1 core (thor_sim.metrics.forecast_error), shared by the
offline predictor evaluation and the closed-loop episode metrics: hand-computed values and
the two callers giving its numbers."""

from __future__ import annotations

import numpy as np
import pytest
from test_metrics_registry import random_log

from predictors import metrics as offline
from thor_sim.data.vocab import ACTIONS, NO_ACTION
from thor_sim.metrics import forecast_error as core
from thor_sim.metrics.prediction import _action_pairs, action_acc, action_f1, ade, fde


def test_hand_computed_f1_and_accuracy() -> None:
    true, predicted = np.array([0, 0, 1, 1, 1]), np.array([0, 1, 1, 1, 0])
    # label 0: TP 1, support 2, predicted 2 -> 0.5; label 1: TP 2, 3, 3 -> 2/3
    tp, support, n_predicted = core.label_counts(true, predicted, 3)
    assert tp.tolist() == [1, 2, 0] and support.tolist() == [2, 3, 0]
    assert n_predicted.tolist() == [2, 3, 0]
    assert core.f1_scores(tp, support, n_predicted).tolist() == [0.5, 2 / 3, 0.0]
    assert core.weighted_f1(true, predicted, 3) == 0.6  # (0.5·2 + 2/3·3) / 5
    assert core.accuracy(true, predicted) == 0.6
    empty = np.array([], dtype=np.int64)
    assert core.weighted_f1(empty, empty, 3) is None and core.accuracy(empty, empty) is None
    with pytest.raises(ValueError, match=r"predicted action labels must lie in \[0, 3\)"):
        core.weighted_f1(true, np.array([0, 1, 1, 1, 3]), 3)


def test_displacement_errors_and_overflow() -> None:
    predicted = np.zeros((2, 2, 2))
    true = np.array([[[3.0, 4.0], [0.0, 1.0]], [[0.0, 0.0], [6.0, 8.0]]])
    errors = core.displacement_errors(predicted, true)
    assert errors.tolist() == [[5.0, 1.0], [0.0, 10.0]]
    assert core.ade(errors) == 4.0 and core.fde(errors) == 5.5
    absurd = np.array([[[1e200, 1e200]]])
    assert core.displacement_errors(absurd, np.zeros((1, 1, 2)))[0, 0] == pytest.approx(
        np.sqrt(2) * 1e200
    )


def test_offline_evaluation_scores_with_the_core() -> None:
    rng = np.random.default_rng(5)
    true = rng.integers(-1, len(ACTIONS), (40, 12))
    predicted = rng.integers(0, len(ACTIONS), (40, 12))
    labelled = true != NO_ACTION
    t, p = true[labelled], predicted[labelled]
    assert offline.weighted_f1(predicted, true) == core.weighted_f1(t, p, len(ACTIONS))
    assert offline.accuracy(predicted, true) == core.accuracy(t, p)
    scores = offline.per_label_scores(predicted, true)
    tp, support, n_predicted = core.label_counts(t, p, len(ACTIONS))
    f1 = core.f1_scores(tp, support, n_predicted)
    assert {k: s["f1"] for k, s in scores.items()} == {k: float(f1[k]) for k in scores}
    # an absurd forecast has a finite error offline too (np.linalg.norm gave inf)
    assert offline.ade(np.full((1, 2, 2), 1e200), np.zeros((1, 2, 2))) < np.inf


def test_episode_metrics_score_with_the_core() -> None:
    log = random_log(3)
    true, predicted = _action_pairs(log)
    assert action_f1(log) == core.weighted_f1(true, predicted, len(ACTIONS))
    assert action_acc(log) == core.accuracy(true, predicted)
    fc = log.forecasts
    target = fc.step[:, None] + np.arange(1, fc.horizon + 1)
    inside = (target < log.n_steps).all(axis=1)
    truth = log.people_positions[np.minimum(target, log.n_steps - 1), fc.person[:, None]]
    realised = inside & np.isfinite(truth[..., 0]).all(axis=1)
    errors = core.displacement_errors(fc.positions[realised], truth[realised])
    assert ade(log) == float(errors.mean(axis=1).mean())
    assert fde(log) == float(errors[:, -1].mean())
