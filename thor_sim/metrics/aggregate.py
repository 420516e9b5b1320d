"""Aggregate per-episode metric dicts into means with confidence intervals."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from scipy import stats

from thor_sim.metrics.registry import EPISODE_LABELS, metric_bounds


def wilson_interval(successes: int, n: int, *, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval for a binomial proportion ``successes / n`` (n >= 1).

    The bounds lie in [0, 1] and bracket the rate: the lower bound is exactly 0 at 0
    successes and the upper bound exactly 1 at ``n`` (where the formula gives them only to
    rounding, e.g. 3.5e-18 at 0 of 100).
    """
    if not 0 <= successes <= n:
        raise ValueError(f"successes must lie in [0, n={n}], got {successes}")
    z = float(stats.norm.ppf(0.5 + confidence / 2.0))
    p = successes / n
    denominator = 1.0 + z * z / n
    centre = (p + z * z / (2.0 * n)) / denominator
    half = z / denominator * math.sqrt(p * (1.0 - p) / n + z * z / (4.0 * n * n))
    low = 0.0 if successes == 0 else min(max(0.0, centre - half), p)
    high = 1.0 if successes == n else max(min(1.0, centre + half), p)
    return low, high


def t_interval(values: np.ndarray, *, confidence: float = 0.95) -> tuple[float, float] | None:
    """Student-t interval for the mean of ``values`` (N,); None when N < 2."""
    n = len(values)
    if n < 2:
        return None
    mean = float(values.mean())
    half = (
        float(stats.t.ppf(0.5 + confidence / 2.0, n - 1)) * float(values.std(ddof=1)) / math.sqrt(n)
    )
    return mean - half, mean + half


def _is_bool(value: Any) -> bool:
    return isinstance(value, bool | np.bool_)


def aggregate(
    metric_dicts: Sequence[Mapping[str, Any]], *, confidence: float = 0.95
) -> dict[str, dict[str, float | int | None]]:
    """Mean and confidence interval of every scalar metric across episodes.

    For each key seen in any dict (first-seen order), the values that are not None and
    not NaN are pooled (n of them). Boolean metrics (e.g. ``success``, ``collision``) give
    the rate with a Wilson score interval; numeric metrics (ints and floats, including
    per-episode fractions such as ``intrusion_ratio_*``) give the mean with a Student-t
    interval (None when n < 2), clipped to the metric's registered ``bounds``
    (:func:`thor_sim.metrics.registry.metric_bounds`).
    Breakdown metrics (dict values) and the episode labels
    (:data:`thor_sim.metrics.registry.EPISODE_LABELS`, e.g. ``recording``) are skipped.

    Returns:
        name → {"mean", "ci_low", "ci_high", "n"}; mean and bounds are None when n == 0.
    """
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must lie in (0, 1), got {confidence}")
    keys: dict[str, None] = {}
    for i, metrics in enumerate(metric_dicts):
        if not isinstance(metrics, Mapping):
            raise ValueError(f"metric_dicts[{i}] is {type(metrics).__name__}, expected a dict")
        keys.update(dict.fromkeys(metrics))
    result: dict[str, dict[str, float | int | None]] = {}
    for key in keys:
        if key in EPISODE_LABELS:
            continue
        values = [m.get(key) for m in metric_dicts]
        if any(isinstance(v, Mapping) for v in values):
            if not all(v is None or isinstance(v, Mapping) for v in values):
                raise ValueError(f"metric {key!r} mixes breakdown dicts and scalars")
            continue
        for v in values:
            if v is not None and not isinstance(v, bool | int | float | np.bool_ | np.number):
                raise ValueError(f"metric {key!r} has non-numeric value {v!r}")
        present = [v for v in values if v is not None and not (not _is_bool(v) and np.isnan(v))]
        kinds = {_is_bool(v) for v in present}
        if len(kinds) > 1:
            raise ValueError(f"metric {key!r} mixes booleans and numbers")
        n = len(present)
        entry: dict[str, float | int | None] = {
            "mean": None,
            "ci_low": None,
            "ci_high": None,
            "n": n,
        }
        if n and kinds == {True}:
            successes = sum(bool(v) for v in present)
            entry["mean"] = successes / n
            entry["ci_low"], entry["ci_high"] = wilson_interval(successes, n, confidence=confidence)
        elif n:
            array = np.asarray(present, dtype=np.float64)
            if not np.all(np.isfinite(array)):
                raise ValueError(f"metric {key!r} has infinite values")
            entry["mean"] = float(array.mean())
            interval = t_interval(array, confidence=confidence)
            if interval is not None:
                low, high = metric_bounds(key)
                entry["ci_low"] = max(interval[0], low)
                entry["ci_high"] = min(interval[1], high)
        result[key] = entry
    return result
