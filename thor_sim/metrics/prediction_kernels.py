"""The per-forecast scores of an episode in one compiled pass (numba).

:func:`score_forecasts` gives what the numpy formulation of
:func:`thor_sim.metrics.prediction.forecast_scores_numpy` gives (each forecast's targets
clipped to the episode, its truth, realised flag, displacement errors, true and
predicted actions), element for element: the errors are ``sqrt(dx·dx + dy·dy)`` in
IEEE double arithmetic (numba, no fused multiply-add), as
:func:`thor_sim.metrics.forecast_error.displacement_errors` computes them where nothing
overflows (the caller falls back to numpy when something does); the argmax takes the
first index on ties, as ``np.argmax``. ``tests/test_metrics_prediction.py`` compares the
two on episodes and on hand-made logs.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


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
    true_actions: np.ndarray,
    predicted: np.ndarray,
) -> bool:
    """Scores of F forecasts made at states ``step`` (F,) for people ``person`` (F,),
    positions (F, H, 2) [m], against ``people_positions`` (T, P, 2) [m] (NaN: not
    visible), ``interpolated`` (T, P) bool (filled: no truth; (0, 0) when nothing was
    filled) and ``actions`` (T, P) int; ``probs`` (F, H, A) (``(0, 0, 0)``: no action
    probabilities).

    Writes ``realised`` (F,), ``error`` (F, H) [m], ``true_actions`` (F, H) (-1 past the
    episode) and, with probabilities, ``predicted`` (F, H) (argmax, first on ties).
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
    return overflow
