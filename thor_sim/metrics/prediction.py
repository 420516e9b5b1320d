"""Closed-loop prediction metrics: forecasts scored against what each person actually did.

A forecast made at state ``s`` for person ``p`` with horizon H is *realised* when states
``s+1 .. s+H`` lie within the episode and ``p`` is visible at all of them; only realised
forecasts are scored (positions and actions alike). Ground truth is the log itself:
``people_positions[s+1 .. s+H, p]`` and ``people_actions[s+1 .. s+H, p]``. Positions filled
in a tracking gap (``people_interpolated``) are not ground truth: a forecast with such a
target state is not realised (as when the person was absent there). The errors and
the F1 are those of :mod:`thor_sim.metrics.forecast_error`, as in the offline evaluation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from thor_sim.data.vocab import ACTIONS, AGENT_CLASSES
from thor_sim.metrics.episode import EpisodeLog, per_log_cache
from thor_sim.metrics.forecast_error import accuracy, displacement_errors, weighted_f1
from thor_sim.metrics.prediction_kernels import MAX_SUMMED_HORIZON, score_forecasts
from thor_sim.metrics.registry import register_metric


@dataclass(frozen=True)
class ForecastScores:
    """Per-forecast scores of an episode's forecasts (F forecasts, horizon H).

    Attributes:
        realised: (F,) bool, the forecast's whole future was observed in the episode.
        ade: (F,) mean displacement error over the horizon [m] (meaningful where realised).
        fde: (F,) displacement error at the last horizon step [m] (where realised).
        true_actions: (F, H) int, true action at each target state (NO_ACTION where none
            or outside the episode).
        predicted_actions: (F, H) int, argmax of the action probabilities (first index on
            ties), or None when the predictor forecasts no actions.
    """

    realised: np.ndarray
    ade: np.ndarray
    fde: np.ndarray
    true_actions: np.ndarray
    predicted_actions: np.ndarray | None


_NO_FLAGS = np.zeros((0, 0), dtype=np.bool_)
_NO_PROBS = np.zeros((0, 0, 0))
_NO_PREDICTED = np.zeros((0, 0), dtype=np.int64)


@per_log_cache
def forecast_scores(log: EpisodeLog) -> ForecastScores | None:
    """Scores of ``log.forecasts``; None when the episode has no forecast log. One
    compiled pass (:func:`~thor_sim.metrics.prediction_kernels.score_forecasts`): the
    values of :func:`forecast_scores_numpy`."""
    fc = log.forecasts
    if fc is None:
        return None
    n, horizon = fc.n_forecasts, fc.horizon
    realised = np.empty(n, dtype=np.bool_)
    error = np.empty((n, horizon))
    ade = np.empty(n)
    true_actions = np.empty((n, horizon), dtype=np.int64)
    probs = fc.action_probs
    predicted = None if probs is None else np.empty((n, horizon), dtype=np.int64)
    flags = log.people_interpolated
    overflow = score_forecasts(
        fc.step,
        fc.person,
        fc.positions,
        log.people_positions,
        _NO_FLAGS if flags is None else flags,
        log.people_actions,
        _NO_PROBS if probs is None else probs,
        realised,
        error,
        ade,
        true_actions,
        _NO_PREDICTED if predicted is None else predicted,
    )
    if overflow:  # an absurd forecast: the errors of np.hypot where dx² + dy² overflows
        target = np.minimum(fc.step[:, None] + np.arange(1, horizon + 1), log.n_steps - 1)
        flat = target * log.people_positions.shape[1] + fc.person[:, None]
        truth = log.people_positions.reshape(-1, 2).take(flat, axis=0)
        error = displacement_errors(fc.positions, truth)
    if overflow or horizon > MAX_SUMMED_HORIZON:
        ade = error.mean(axis=1)
    return ForecastScores(  # per forecast first: the breakdowns weigh forecasts, not steps
        realised=realised,
        ade=ade,
        fde=error[:, -1],
        true_actions=true_actions,
        predicted_actions=predicted,
    )


def forecast_scores_numpy(log: EpisodeLog) -> ForecastScores | None:
    """:func:`forecast_scores` in numpy (the reference of the compiled pass)."""
    fc = log.forecasts
    if fc is None:
        return None
    target = fc.step[:, None] + np.arange(1, fc.horizon + 1)  # (F, H) state indices
    inside = target < log.n_steps
    target = np.minimum(target, log.n_steps - 1)
    # (state, person) → one flat index: a single-array take is several times faster
    # than indexing with two broadcast index arrays (the same elements).
    flat = target * log.people_positions.shape[1] + fc.person[:, None]  # (F, H)
    truth = log.people_positions.reshape(-1, 2).take(flat, axis=0)  # (F, H, 2)
    realised = inside.all(axis=1) & np.isfinite(truth[..., 0]).all(axis=1)
    if log.people_interpolated is not None:  # filled positions are not ground truth
        realised &= ~log.people_interpolated.reshape(-1).take(flat).any(axis=1)
    error = displacement_errors(fc.positions, truth)  # (F, H)
    true_actions = np.where(inside, log.people_actions.reshape(-1).take(flat), -1)
    predicted = None
    if fc.action_probs is not None:  # argmax over a 2-D view is ~2x faster than over axis 2
        probs = fc.action_probs.reshape(-1, fc.action_probs.shape[2])
        predicted = np.argmax(probs, axis=1).reshape(fc.n_forecasts, fc.horizon)
    return ForecastScores(  # per forecast first: the breakdowns weigh forecasts, not steps
        realised=realised,
        ade=error.mean(axis=1),
        fde=error[:, -1],
        true_actions=true_actions,
        predicted_actions=predicted,
    )


def _action_pairs(log: EpisodeLog) -> tuple[np.ndarray, np.ndarray] | None:
    """(true, predicted) action labels over realised forecasts' labelled target states, each
    (N,); None when no actions are forecast or no target state carries a label."""
    scores = forecast_scores(log)
    if scores is None or scores.predicted_actions is None:
        return None
    scored = scores.realised[:, None] & (scores.true_actions >= 0)
    if not scored.any():
        return None
    return scores.true_actions[scored], scores.predicted_actions[scored]


@register_metric(
    "n_forecasts_total", kind="continuous", label="forecasts made", bounds=(0.0, math.inf)
)
def n_forecasts_total(log: EpisodeLog) -> int:
    """Number of forecasts made (one per person per forecasting state)."""
    return 0 if log.forecasts is None else log.forecasts.n_forecasts


@register_metric(
    "n_forecasts_expected", kind="continuous", label="forecasts expected", bounds=(0.0, math.inf)
)
def n_forecasts_expected(log: EpisodeLog) -> int | None:
    """Number of forecasts asked of the predictor (one per person with enough history per
    forecasting state); None when the log does not say (built without the env)."""
    return log.n_forecasts_expected


@register_metric(
    "forecast_coverage", kind="continuous", label="forecast coverage", bounds=(0.0, 1.0)
)
def forecast_coverage(log: EpisodeLog) -> float | None:
    """Delivered / expected forecasts: ``n_forecasts_total / n_forecasts_expected`` (1 for
    a trajectory predictor, which must forecast everyone it is asked about; 0 for
    ``none``); None when nothing was expected or the log does not say."""
    expected = log.n_forecasts_expected
    if not expected:
        return None
    return n_forecasts_total(log) / expected


@register_metric(
    "n_forecasts_implausible",
    kind="continuous",
    label="implausible forecasts",
    bounds=(0.0, math.inf),
)
def n_forecasts_implausible(log: EpisodeLog) -> int | None:
    """Number of forecasts implying a step faster than ``predictors.contract.MAX_PLAUSIBLE_SPEED``
    or a position far outside the room (used as given; see ``docs/plugins.md``); None
    when the log does not say."""
    return log.n_forecasts_implausible


@register_metric(
    "n_forecasts", kind="continuous", label="realised forecasts", bounds=(0.0, math.inf)
)
def n_forecasts(log: EpisodeLog) -> int:
    """Number of realised (scored) forecasts."""
    scores = forecast_scores(log)
    return 0 if scores is None else int(np.count_nonzero(scores.realised))


@register_metric(
    "ade", kind="continuous", unit="m", label="ADE", bounds=(0.0, math.inf), headline=8, paired=8
)
def ade(log: EpisodeLog) -> float | None:
    """Average displacement error [m]: mean over realised forecasts of the mean over the
    horizon of ``‖predicted - true position‖``; None without realised forecasts."""
    scores = forecast_scores(log)
    if scores is None or not scores.realised.any():
        return None
    return float(scores.ade[scores.realised].mean())


@register_metric(
    "fde", kind="continuous", unit="m", label="FDE", bounds=(0.0, math.inf), headline=9, paired=9
)
def fde(log: EpisodeLog) -> float | None:
    """Final displacement error [m]: mean over realised forecasts of ``‖predicted - true
    position‖`` at the last horizon step; None without realised forecasts."""
    scores = forecast_scores(log)
    if scores is None or not scores.realised.any():
        return None
    return float(scores.fde[scores.realised].mean())


@register_metric("action_acc", kind="continuous", label="action accuracy", bounds=(0.0, 1.0))
def action_acc(log: EpisodeLog) -> float | None:
    """Action accuracy: fraction of (realised forecast, horizon step) pairs with a true
    action label whose most probable forecast action equals it; None when the predictor
    forecasts no actions or nothing is labelled."""
    pairs = _action_pairs(log)
    return None if pairs is None else accuracy(*pairs)


@register_metric(
    "action_f1", kind="continuous", label="action F1", bounds=(0.0, 1.0), headline=10, paired=10
)
def action_f1(log: EpisodeLog) -> float | None:
    """Support-weighted F1 over the same pairs as :func:`action_acc`: per true class c,
    ``F1_c = 2·TP_c / (2·TP_c + FP_c + FN_c)``, averaged with weights = number of true
    labels c (classes only ever predicted weigh 0, as in sklearn's ``average='weighted'``);
    None when undefined like action_acc."""
    pairs = _action_pairs(log)
    return None if pairs is None else weighted_f1(*pairs, len(ACTIONS))


def _breakdown(log: EpisodeLog, labels: np.ndarray, names: tuple[str, ...]) -> dict[str, dict]:
    """name → {ade, fde, n} over realised forecasts grouped by ``labels`` (F,) (negative =
    no group); only groups with at least one realised forecast."""
    scores = forecast_scores(log)
    if scores is None:
        return {}
    keep = scores.realised & (labels >= 0)
    group = labels[keep]
    count = np.bincount(group, minlength=len(names))
    ade_sum = np.bincount(group, weights=scores.ade[keep], minlength=len(names)).tolist()
    fde_sum = np.bincount(group, weights=scores.fde[keep], minlength=len(names)).tolist()
    n = count.tolist()  # (float / int: the float64 division numpy does)
    return {
        names[i]: {"ade": ade_sum[i] / n[i], "fde": fde_sum[i] / n[i], "n": n[i]}
        for i in np.flatnonzero(count).tolist()
    }


@register_metric(
    "prediction_by_agent_class", kind="breakdown", unit="m", label="prediction by agent class"
)
def prediction_by_agent_class(log: EpisodeLog) -> dict[str, dict]:
    """Agent class name → {ade, fde, n} over the realised forecasts of people of that class."""
    if log.forecasts is None:
        return {}
    return _breakdown(log, log.people_agent_class[log.forecasts.person], AGENT_CLASSES)


@register_metric("prediction_by_action", kind="breakdown", unit="m", label="prediction by action")
def prediction_by_action(log: EpisodeLog) -> dict[str, dict]:
    """Action name → {ade, fde, n} over the realised forecasts grouped by the person's
    action at the forecasting state ``s``; forecasts made at an unlabelled state skipped."""
    fc = log.forecasts
    if fc is None:
        return {}
    # (state, person) → one flat index: the same labels as people_actions[fc.step, fc.person]
    labels = log.people_actions.reshape(-1).take(fc.step * log.n_people + fc.person)
    return _breakdown(log, labels, ACTIONS)
