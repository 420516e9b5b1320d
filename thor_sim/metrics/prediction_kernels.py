"""The per-forecast scores of an episode in one compiled pass (numba).

:func:`score_forecasts` gives what the numpy formulation of
:func:`thor_sim.metrics.prediction.forecast_scores_numpy` gives (each forecast's targets
clipped to the episode, its truth, realised flag, displacement errors, true and
predicted actions), element for element: the errors are ``sqrt(dx·dx + dy·dy)`` in
IEEE double arithmetic (numba, no fused multiply-add), as
:func:`thor_sim.metrics.forecast_error.displacement_errors` computes them where nothing
overflows (the caller falls back to numpy when something does); their mean per forecast
is summed in numpy's order (:func:`_row_mean`); the argmax takes the first index on
ties, as ``np.argmax``. ``tests/test_metrics_prediction.py`` compares the
two on episodes and on hand-made logs.
"""

from __future__ import annotations

import math
from typing import Final

import numpy as np
from numba import njit

MAX_SUMMED_HORIZON: Final[int] = 128
"""Up to this horizon the mean error is summed here as numpy sums a row (its pairwise
sum's one block); longer horizons are left to ``error.mean(axis=1)``."""


@njit(cache=True)
def _row_mean(error: np.ndarray, f: int, n: int) -> float:
    """``error[f, :n].mean()`` as numpy computes it for a C-contiguous row of n <= 128:
    from 0.0, a plain sum below 8 terms, else eight running sums added pairwise and the
    tail added in order; then divided by n."""
    if n < 8:
        s = 0.0
        for i in range(n):
            s += error[f, i]
        return s / n
    r0, r1, r2, r3 = error[f, 0], error[f, 1], error[f, 2], error[f, 3]
    r4, r5, r6, r7 = error[f, 4], error[f, 5], error[f, 6], error[f, 7]
    i = 8
    while i < n - n % 8:
        r0 += error[f, i]
        r1 += error[f, i + 1]
        r2 += error[f, i + 2]
        r3 += error[f, i + 3]
        r4 += error[f, i + 4]
        r5 += error[f, i + 5]
        r6 += error[f, i + 6]
        r7 += error[f, i + 7]
        i += 8
    s = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        s += error[f, i]
        i += 1
    return (0.0 + s) / n


@njit(cache=True)
def score_forecasts(
    step: np.ndarray,
    person: np.ndarray,
    positions: np.ndarray,
    people_positions: np.ndarray,
    interpolated: np.ndarray,
    actions: np.ndarray,
    probs: np.ndarray,
    realised: np.ndarray,
    error: np.ndarray,
    ade: np.ndarray,
    true_actions: np.ndarray,
    predicted: np.ndarray,
) -> bool:
    """Scores of F forecasts made at states ``step`` (F,) for people ``person`` (F,),
    positions (F, H, 2) [m], against ``people_positions`` (T, P, 2) [m] (NaN: not
    visible), ``interpolated`` (T, P) bool (filled: no truth; (0, 0) when nothing was
    filled) and ``actions`` (T, P) int; ``probs`` (F, H, A) (``(0, 0, 0)``: no action
    probabilities).

    Writes ``realised`` (F,), ``error`` (F, H) [m] (C-contiguous), their row means
    ``ade`` (F,) [m] (for H <= :data:`MAX_SUMMED_HORIZON`), ``true_actions`` (F, H) (-1
    past the episode) and, with probabilities, ``predicted`` (F, H) (argmax, first on
    ties).
    Returns True when an error overflowed to inf from finite differences (then the
    caller recomputes the errors with ``np.hypot``)."""
    n_steps = people_positions.shape[0]
    horizon = positions.shape[1]
    with_flags = interpolated.shape[0] > 0
    with_probs = probs.shape[0] > 0
    overflow = False
    for f in range(positions.shape[0]):
        s, p = step[f], person[f]
        ok = True
        for h in range(horizon):
            t = s + 1 + h
            if t >= n_steps:
                ok = False
                t = n_steps - 1
                true_actions[f, h] = -1
            else:
                true_actions[f, h] = actions[t, p]
            tx, ty = people_positions[t, p, 0], people_positions[t, p, 1]
            if not math.isfinite(tx):
                ok = False
            if with_flags and interpolated[t, p]:
                ok = False
            dx = positions[f, h, 0] - tx
            dy = positions[f, h, 1] - ty
            e = math.sqrt(dx * dx + dy * dy)
            if e == math.inf and math.isfinite(dx) and math.isfinite(dy):
                overflow = True
            error[f, h] = e
            if with_probs:
                best, arg = probs[f, h, 0], 0
                for a in range(1, probs.shape[2]):
                    v = probs[f, h, a]
                    if v > best:
                        best, arg = v, a
                predicted[f, h] = arg
        realised[f] = ok
        if horizon <= MAX_SUMMED_HORIZON:
            ade[f] = _row_mean(error, f, horizon)
    return overflow
