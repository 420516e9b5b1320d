"""Offline prediction metrics: ADE/FDE [m], action accuracy and weighted F1, with breakdowns.

The errors and scores are those of :mod:`thor_sim.metrics.forecast_error` (the closed-loop
episode metrics use the same functions). Action metrics run over all predicted future steps
whose true label is known (``!= NO_ACTION``). Weighted F1 follows scikit-learn's
``average="weighted"``: per-label F1 over the labels present in the truth or the
prediction, weighted by true support (a label with no predictions has precision 0 and F1 0).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from predictors.protocol import Forecast, ObservedBatch, Predictor
from thor_sim.data.errors import DataError
from thor_sim.data.model import OBSERVATION_LENGTH, TrackletSet
from thor_sim.data.vocab import ACTIONS, AGENT_CLASSES, NO_ACTION
from thor_sim.metrics import forecast_error


def displacement_errors(predicted: np.ndarray, true: np.ndarray) -> np.ndarray:
    """(N, P) Euclidean errors [m] between (N, P, 2) predicted and true positions."""
    return forecast_error.displacement_errors(predicted, true)


def ade(predicted: np.ndarray, true: np.ndarray) -> float:
    """Average displacement error [m] over all tracklets and steps."""
    return forecast_error.ade(displacement_errors(predicted, true))


def fde(predicted: np.ndarray, true: np.ndarray) -> float:
    """Final displacement error [m]: mean error at the last predicted step."""
    return forecast_error.fde(displacement_errors(predicted, true))


def _labelled(predicted: np.ndarray, true: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(true, predicted) labels of the labelled steps (true != NO_ACTION), each (N,)."""
    mask = true != NO_ACTION
    return true[mask].astype(np.int64), predicted[mask].astype(np.int64)


def accuracy(predicted: np.ndarray, true: np.ndarray) -> float:
    """Fraction of labelled steps (true != NO_ACTION) predicted right; NaN when none."""
    value = forecast_error.accuracy(*_labelled(predicted, true))
    return float("nan") if value is None else value


def per_label_scores(predicted: np.ndarray, true: np.ndarray) -> dict[int, dict[str, float]]:
    """Precision, recall, F1 and true support per label over labelled steps.

    Labels are those present in the (labelled) truth or prediction.
    """
    t, p = _labelled(predicted, true)
    labels = np.union1d(t, p)
    if not len(labels):
        return {}
    tp, support, n_pred = forecast_error.label_counts(
        t, p, max(len(ACTIONS), int(labels.max()) + 1)
    )
    f1 = forecast_error.f1_scores(tp, support, n_pred)
    with np.errstate(invalid="ignore", divide="ignore"):
        precision = np.where(n_pred > 0, tp / n_pred, 0.0)
        recall = np.where(support > 0, tp / support, 0.0)
    return {
        int(k): {
            "precision": float(precision[k]),
            "recall": float(recall[k]),
            "f1": float(f1[k]),
            "support": int(support[k]),
        }
        for k in labels
    }


def weighted_f1(predicted: np.ndarray, true: np.ndarray) -> float:
    """Support-weighted mean F1 over labelled steps; NaN when none is labelled."""
    t, p = _labelled(predicted, true)
    n_labels = max(len(ACTIONS), int(max(t.max(initial=0), p.max(initial=0))) + 1)
    value = forecast_error.weighted_f1(t, p, n_labels)
    return float("nan") if value is None else value


def predict_tracklets(
    predictor: Predictor, ts: TrackletSet, obs_len: int, chunk: int = 4096
) -> Forecast:
    """Forecast every tracklet of ``ts`` from its first ``obs_len`` steps, ``chunk`` at a time."""
    parts = [
        predictor.predict(
            ObservedBatch.from_tracklets(ts[start : start + chunk], obs_len, predictor.needs_future)
        )
        for start in range(0, len(ts), chunk)
    ]
    probs = [f.action_probs for f in parts]
    return Forecast(
        positions=np.concatenate([f.positions for f in parts]),
        action_probs=None if any(p is None for p in probs) else np.concatenate(probs),
    )


def _scores(
    positions: np.ndarray | None,
    true_pos: np.ndarray,
    actions: np.ndarray | None,
    true_actions: np.ndarray,
) -> dict[str, float]:
    out: dict[str, float] = {"n": len(true_pos)}
    if positions is not None:
        out["ade"], out["fde"] = ade(positions, true_pos), fde(positions, true_pos)
    if actions is not None:
        out["acc"], out["f1"] = accuracy(actions, true_actions), weighted_f1(actions, true_actions)
    return out


def evaluate(
    predictor: Predictor, ts: TrackletSet, *, obs_len: int | None = None
) -> dict[str, Any]:
    """Offline evaluation of ``predictor`` on tracklets ``ts``.

    Returns a JSON-ready dict: ``n``, ``ade``, ``fde`` (when the predictor forecasts
    trajectories), ``acc``, ``f1`` (when it forecasts actions and the data is labelled),
    ``per_class`` {class: same keys} by true agent class, and ``per_action``
    {action: {precision, recall, f1, support}} over future steps plus ``n_tracklets``,
    ``ade``, ``fde`` over tracklets whose last observed step carries that action.
    """
    check_data = getattr(predictor, "check_data", None)  # trained models check their inputs
    if check_data is not None:
        check_data(ts)
    obs_len = obs_len or getattr(predictor, "obs_len", OBSERVATION_LENGTH)
    if obs_len + predictor.pred_len != ts.length:
        raise DataError(
            f"{predictor.name} predicts {predictor.pred_len} steps; tracklets of {ts.length} "
            f"steps observed for {obs_len} leave {ts.length - obs_len}"
        )
    if predictor.needs_actions and not ts.has_actions:
        raise DataError(f"{predictor.name} needs action labels; the data has unlabelled steps")
    if not len(ts):
        raise DataError("no tracklets to evaluate")
    forecast = predict_tracklets(predictor, ts, obs_len)
    true_pos = np.asarray(ts.positions[:, obs_len:])
    true_act = np.asarray(ts.actions[:, obs_len:])
    positions = forecast.positions if predictor.predicts_trajectory else None
    actions = forecast.actions if predictor.predicts_actions and ts.any_actions else None
    result: dict[str, Any] = {
        "predictor": predictor.name,
        **_scores(positions, true_pos, actions, true_act),
    }

    per_class = {}
    for c in np.unique(ts.agent_class):
        m = ts.agent_class == c
        per_class[AGENT_CLASSES[c]] = _scores(
            None if positions is None else positions[m],
            true_pos[m],
            None if actions is None else actions[m],
            true_act[m],
        )
    result["per_class"] = per_class

    per_action: dict[str, dict[str, float]] = {}
    if actions is not None:
        for k, s in per_label_scores(actions, true_act).items():
            per_action[ACTIONS[k]] = dict(s)
    if positions is not None and ts.any_actions:
        last_observed = np.asarray(ts.actions[:, obs_len - 1])
        for a in np.unique(last_observed[last_observed != NO_ACTION]):
            m = last_observed == a
            entry = per_action.setdefault(ACTIONS[a], {})
            entry.update(
                n_tracklets=int(m.sum()),
                ade=ade(positions[m], true_pos[m]),
                fde=fde(positions[m], true_pos[m]),
            )
    result["per_action"] = per_action
    return result
