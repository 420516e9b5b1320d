"""The one definition of the forecast errors: displacement error, ADE/FDE, action accuracy and
support-weighted F1. Used by the closed-loop episode metrics (:mod:`thor_sim.metrics.prediction`)
and by the offline predictor evaluation (``predictors.metrics``).

Action labels are ints in ``[0, n_labels)``; callers pass only the labelled pairs (the true
label known). Weighted F1 follows scikit-learn's ``average="weighted"``: per true label c,
``F1_c = 2·TP_c / (2·TP_c + FP_c + FN_c)`` (= 2·TP_c / (support_c + predicted_c)), averaged
with weights = the true support (a label only ever predicted weighs 0).
"""

from __future__ import annotations

import numpy as np


def displacement_errors(predicted: np.ndarray, true: np.ndarray) -> np.ndarray:
    """Euclidean errors [m] between (..., 2) predicted and true positions, shape (...).

    ``sqrt(dx² + dy²)`` as ``np.linalg.norm(axis=-1)`` computes it, without its slow
    reduction over an axis of length 2; where dx² + dy² overflows (an absurd forecast, e.g.
    1e200 m) ``np.hypot`` gives the finite error instead of inf. NaN where a position is NaN.
    """
    if predicted.shape != true.shape or predicted.shape[-1:] != (2,):
        raise ValueError(
            f"predicted {predicted.shape} and true {true.shape} shapes differ or are not (..., 2)"
        )
    diff = predicted - true
    with np.errstate(over="ignore"):
        error = np.sqrt(diff[..., 0] * diff[..., 0] + diff[..., 1] * diff[..., 1])
    infinite = np.isinf(error)
    if infinite.any():  # (an inf error is an overflow where both differences are finite)
        overflow = infinite & np.isfinite(diff[..., 0]) & np.isfinite(diff[..., 1])
        error[overflow] = np.hypot(diff[..., 0], diff[..., 1])[overflow]
    return error


def ade(errors: np.ndarray) -> float:
    """Average displacement error [m]: the mean of (N, H) errors over every forecast and step."""
    return float(errors.mean())


def fde(errors: np.ndarray) -> float:
    """Final displacement error [m]: the mean of (N, H) errors at the last step H."""
    return float(errors[:, -1].mean())


def _check_labels(true: np.ndarray, predicted: np.ndarray, n_labels: int) -> None:
    if true.shape != predicted.shape or true.ndim != 1:
        raise ValueError(f"true {true.shape} and predicted {predicted.shape}: need equal (N,)")
    for name, labels in (("true", true), ("predicted", predicted)):
        if len(labels) and (labels.min() < 0 or labels.max() >= n_labels):
            raise ValueError(f"{name} action labels must lie in [0, {n_labels}), got {labels}")


def label_counts(
    true: np.ndarray, predicted: np.ndarray, n_labels: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(TP, true support, predicted count) per label, each (n_labels,) int, of the (N,) pairs."""
    _check_labels(true, predicted, n_labels)
    t, p = true.astype(np.int64), predicted.astype(np.int64)
    confusion = np.bincount(t * n_labels + p, minlength=n_labels * n_labels)
    confusion = confusion.reshape(n_labels, n_labels)
    return np.diag(confusion), confusion.sum(axis=1), confusion.sum(axis=0)


def f1_scores(tp: np.ndarray, support: np.ndarray, predicted: np.ndarray) -> np.ndarray:
    """Per-label F1 ``2·TP / (support + predicted)`` (n_labels,); 0 for a label never seen."""
    total = support + predicted
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(total > 0, 2.0 * tp / total, 0.0)


def accuracy(true: np.ndarray, predicted: np.ndarray) -> float | None:
    """Fraction of the (N,) pairs predicted right; None when N is 0."""
    if not len(true):
        return None
    return float(np.count_nonzero(true == predicted) / len(true))


def weighted_f1(true: np.ndarray, predicted: np.ndarray, n_labels: int) -> float | None:
    """Support-weighted mean F1 of the (N,) pairs; None when N is 0."""
    if not len(true):
        return None
    tp, support, n_predicted = label_counts(true, predicted, n_labels)
    has = support > 0
    f1 = 2.0 * tp[has] / (support[has] + n_predicted[has])
    return float(np.sum(f1 * support[has]) / support.sum())
