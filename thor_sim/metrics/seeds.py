"""Statistics over training seeds: the run (one training seed) is the sample.

Following Agarwal et al. (2021), "Deep reinforcement learning at the edge of the
statistical precipice" (the ``rliable`` library's definitions, implemented here on numpy):

- :func:`iqm`: the interquartile mean, the mean of the middle 50 % of all scores (scipy's
  ``trim_mean`` with 25 % cut from each end: ``floor(0.25 n)`` scores each side);
- :func:`stratified_bootstrap_ci`: percentile bootstrap that resamples runs with
  replacement within each task (stratum) independently;
- :func:`probability_of_improvement`: ``P(X > Y) + ½ P(X = Y)`` over all pairs of a run of X
  and a run of Y (the Mann-Whitney U statistic / (n_x n_y)), averaged over tasks.

Besides them :func:`welch_interval` (the difference of two settings' seed means) and
:func:`seed_summary` (one setting's seeds).

Scores are arrays of shape (n_runs,) (one task) or (n_runs, n_tasks). With fewer than
:data:`MIN_SEEDS_FOR_AGGREGATES` runs only the Student-t interval of the seed mean is
reported (:func:`seed_summary`): with 2-4 seeds it is wide, and a bootstrap over so few
runs has too few distinct resamples to mean much.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Final

import numpy as np
from scipy import stats

from thor_sim.metrics.aggregate import t_interval

N_RESAMPLES: Final[int] = 10_000
"""Bootstrap resamples of :func:`stratified_bootstrap_ci`."""
CONFIDENCE: Final[float] = 0.95
MIN_SEEDS_FOR_AGGREGATES: Final[int] = 5
"""Seeds from which :func:`seed_summary` adds the IQM and its bootstrap interval."""
BOOTSTRAP_SEED: Final[int] = 0
"""Seed of the bootstrap's generator (intervals are reproducible bit for bit)."""


def _scores(values: Sequence[float] | np.ndarray, name: str) -> np.ndarray:
    """``values`` as a float (n_runs, n_tasks) array: finite, at least one run."""
    array = np.asarray(values, dtype=np.float64)
    if array.ndim == 1:
        array = array[:, None]
    if array.ndim != 2 or array.shape[0] < 1 or array.shape[1] < 1:
        raise ValueError(f"{name} must be (n_runs,) or (n_runs, n_tasks), got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be finite, got {array.tolist()}")
    return array


def iqm(scores: Sequence[float] | np.ndarray) -> float:
    """Interquartile mean of all scores (runs × tasks pooled): 25 % trimmed each end."""
    return float(stats.trim_mean(_scores(scores, "scores"), 0.25, axis=None))


def probability_of_improvement(
    x: Sequence[float] | np.ndarray, y: Sequence[float] | np.ndarray
) -> float:
    """P(X > Y) + ½ P(X = Y) over all (run of x, run of y) pairs, averaged over tasks.

    Higher scores are better; pass negated scores for a metric where lower is better
    (collision rate). x is (n_x,) or (n_x, n_tasks), y (n_y,) or (n_y, n_tasks).
    """
    a, b = _scores(x, "x"), _scores(y, "y")
    if a.shape[1] != b.shape[1]:
        raise ValueError(f"x and y need the same tasks, got {a.shape[1]} and {b.shape[1]}")
    return float(np.mean(_poi_per_task(a[None], b[None])[0]))


def _poi_per_task(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(R, n_x, T) and (R, n_y, T) → (R, T) probabilities of improvement."""
    diff = a[:, :, None, :] - b[:, None, :, :]  # (R, n_x, n_y, T)
    wins = (diff > 0).mean(axis=(1, 2)) + 0.5 * (diff == 0).mean(axis=(1, 2))
    return wins


def _resample(scores: np.ndarray, rng: np.random.Generator, n: int) -> np.ndarray:
    """``n`` stratified resamples of ``scores`` (runs, tasks): (n, runs, tasks)."""
    runs, tasks = scores.shape
    idx = rng.integers(0, runs, size=(n, runs, tasks))
    return np.take_along_axis(np.broadcast_to(scores, (n, runs, tasks)), idx, axis=1)


def _percentile(samples: np.ndarray, confidence: float) -> tuple[float, float]:
    tail = 100.0 * (1.0 - confidence) / 2.0
    low, high = np.percentile(samples, [tail, 100.0 - tail])
    return float(low), float(high)


def stratified_bootstrap_ci(
    scores: Sequence[float] | np.ndarray,
    statistic: Callable[[np.ndarray], float] = iqm,
    *,
    n_resamples: int = N_RESAMPLES,
    confidence: float = CONFIDENCE,
    seed: int = BOOTSTRAP_SEED,
) -> tuple[float, float]:
    """Percentile bootstrap interval of ``statistic`` (of a (runs, tasks) array): each
    resample draws the runs of every task with replacement, task by task."""
    array = _scores(scores, "scores")
    _check(n_resamples, confidence)
    rng = np.random.default_rng(seed)
    samples = np.array([statistic(s) for s in _resample(array, rng, n_resamples)])
    return _percentile(samples, confidence)


def probability_of_improvement_ci(
    x: Sequence[float] | np.ndarray,
    y: Sequence[float] | np.ndarray,
    *,
    n_resamples: int = N_RESAMPLES,
    confidence: float = CONFIDENCE,
    seed: int = BOOTSTRAP_SEED,
) -> tuple[float, float]:
    """Percentile interval of :func:`probability_of_improvement`: x's and y's runs
    resampled independently, each within every task."""
    a, b = _scores(x, "x"), _scores(y, "y")
    if a.shape[1] != b.shape[1]:
        raise ValueError(f"x and y need the same tasks, got {a.shape[1]} and {b.shape[1]}")
    _check(n_resamples, confidence)
    rng = np.random.default_rng(seed)
    ra, rb = _resample(a, rng, n_resamples), _resample(b, rng, n_resamples)
    samples = _poi_per_task(ra, rb).mean(axis=1)
    return _percentile(samples, confidence)


def _check(n_resamples: int, confidence: float) -> None:
    if not isinstance(n_resamples, int) or isinstance(n_resamples, bool) or n_resamples < 1:
        raise ValueError(f"n_resamples must be a positive integer, got {n_resamples!r}")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must lie in (0, 1), got {confidence}")


@dataclass(frozen=True)
class SeedSummary:
    """One metric of one setting over its training seeds.

    Attributes:
        values: the per-seed values (seed order), e.g. collision rates in [0, 1].
        mean: their mean.
        t_low, t_high: Student-t 95 % interval of the mean over seeds (None with 1 seed;
            wide with few seeds: t(0.975, 2) = 4.30 with 3).
        iqm, iqm_low, iqm_high: interquartile mean and its bootstrap 95 % interval (None
            below :data:`MIN_SEEDS_FOR_AGGREGATES` seeds).
    """

    values: tuple[float, ...]
    mean: float
    t_low: float | None
    t_high: float | None
    iqm: float | None = None
    iqm_low: float | None = None
    iqm_high: float | None = None


def seed_summary(
    values: Sequence[float], *, bounds: tuple[float, float] = (-np.inf, np.inf)
) -> SeedSummary:
    """:class:`SeedSummary` of per-seed ``values`` (n,); the t interval is cut to the
    metric's ``bounds`` (a rate's [0, 1])."""
    array = _scores(values, "values")[:, 0]
    interval = t_interval(array)
    low = high = None
    if interval is not None:
        low, high = max(interval[0], bounds[0]), min(interval[1], bounds[1])
    summary = SeedSummary(tuple(float(v) for v in array), float(array.mean()), low, high)
    if len(array) < MIN_SEEDS_FOR_AGGREGATES:
        return summary
    iqm_low, iqm_high = stratified_bootstrap_ci(array)
    return replace(summary, iqm=iqm(array), iqm_low=iqm_low, iqm_high=iqm_high)


def welch_interval(
    x: Sequence[float] | np.ndarray,
    y: Sequence[float] | np.ndarray,
    *,
    confidence: float = CONFIDENCE,
) -> tuple[float, float] | None:
    """Welch's t interval of mean(x) − mean(y) (unequal variances; None when either has
    fewer than 2 values). With no spread in either sample it is the difference itself."""
    a, b = _scores(x, "x")[:, 0], _scores(y, "y")[:, 0]
    if len(a) < 2 or len(b) < 2:
        return None
    diff = float(a.mean() - b.mean())
    va, vb = float(a.var(ddof=1)) / len(a), float(b.var(ddof=1)) / len(b)
    if va + vb == 0.0:
        return diff, diff
    df = (va + vb) ** 2 / (va**2 / (len(a) - 1) + vb**2 / (len(b) - 1))
    half = float(stats.t.ppf(0.5 + confidence / 2.0, df)) * float(np.sqrt(va + vb))
    return diff - half, diff + half
