"""Statistics of paired samples: Holm's step-down adjustment, the exact McNemar test and
the episodes it would need, and the percentile paired bootstrap of a mean difference.

They sit beside :mod:`thor_sim.metrics.aggregate` (Wilson and Student-t intervals of one
sample); a sweep's paired comparisons (``agents.experiments.sweep.paired``) apply them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Final

import numpy as np

N_RESAMPLES: Final[int] = 10_000
"""Bootstrap resamples of :func:`paired_bootstrap_ci`."""
CONFIDENCE: Final[float] = 0.95
"""Confidence of :func:`paired_bootstrap_ci`."""


def holm(pvalues: Sequence[float]) -> list[float]:
    """Holm step-down adjusted p-values (same order as ``pvalues``).

    With the m p-values sorted ascending, p_(k) (k = 1..m) becomes
    ``max_{j <= k} min(1, (m - j + 1) * p_(j))``.
    """
    p = np.asarray(pvalues, dtype=np.float64)
    if p.ndim != 1 or np.any(~np.isfinite(p)) or np.any((p < 0) | (p > 1)):
        raise ValueError(f"holm needs p-values in [0, 1], got {list(pvalues)}")
    m = len(p)
    order = np.argsort(p, kind="stable")
    scaled = np.minimum(1.0, (m - np.arange(m)) * p[order])
    adjusted = np.empty(m)
    adjusted[order] = np.maximum.accumulate(scaled)
    return [float(x) for x in adjusted]


def mcnemar_exact(n01: int, n10: int) -> float:
    """Two-sided exact McNemar p-value of the discordant counts (1 when both are 0)."""
    from scipy.stats import binomtest

    if n01 < 0 or n10 < 0:
        raise ValueError(f"discordant counts must be >= 0, got n01={n01}, n10={n10}")
    if n01 + n10 == 0:
        return 1.0
    return min(1.0, float(binomtest(n01, n01 + n10, 0.5).pvalue))


def mcnemar_pairs_needed(
    n01: int, n10: int, n_pairs: int, alpha: float = 0.05, power: float = 0.8
) -> int | None:
    """Paired episodes a McNemar test would need to reach ``alpha`` (two-sided) with
    ``power`` if the discordant rates stayed at the observed ``n01 / n_pairs`` and
    ``n10 / n_pairs`` (normal approximation, Connor 1987)::

        n = (z_{1-α/2} √p_d + z_{power} √(p_d − δ²))² / δ²,  p_d = p01 + p10, δ = p01 − p10

    None when the observed rates are equal (no difference to detect).
    """
    from scipy.stats import norm

    if n01 < 0 or n10 < 0 or n_pairs < n01 + n10 or n_pairs <= 0:
        raise ValueError(
            f"need 0 <= n01 + n10 <= n_pairs, n_pairs > 0; got n01={n01}, n10={n10}, "
            f"n_pairs={n_pairs}"
        )
    if not (0 < alpha < 1 and 0 < power < 1):
        raise ValueError(f"alpha and power must be in (0, 1), got {alpha}, {power}")
    p01, p10 = n01 / n_pairs, n10 / n_pairs
    delta, p_d = p01 - p10, p01 + p10
    if delta == 0:
        return None
    z_a, z_b = norm.ppf(1 - alpha / 2), norm.ppf(power)
    n = (z_a * math.sqrt(p_d) + z_b * math.sqrt(p_d - delta * delta)) ** 2 / (delta * delta)
    return int(math.ceil(n - 1e-9))


def paired_bootstrap_ci(
    differences: np.ndarray,
    *,
    seed: int | Sequence[int] | np.random.SeedSequence,
    n_resamples: int = N_RESAMPLES,
    confidence: float = CONFIDENCE,
) -> tuple[float, float]:
    """Percentile bootstrap interval of the mean of the paired ``differences`` (N,).

    The same numbers as ``scipy.stats.bootstrap((cell, reference), mean(a - b),
    paired=True, method='percentile', vectorized=True, random_state=default_rng(seed))``
    (the pairs are resampled with ``rng.integers(0, N, (n_resamples, N))``), about four
    times faster. All-equal differences give the degenerate interval [d, d].
    """
    d = np.asarray(differences, dtype=np.float64)
    if d.ndim != 1 or len(d) == 0:
        raise ValueError("paired_bootstrap_ci needs a non-empty 1-d array of differences")
    if np.all(d == d[0]):
        return float(d[0]), float(d[0])
    rng = np.random.default_rng(seed)
    means = d[rng.integers(0, len(d), (n_resamples, len(d)))].mean(axis=-1)
    alpha = (1.0 - confidence) / 2.0
    low, high = np.percentile(means, [100 * alpha, 100 * (1 - alpha)])
    return float(low), float(high)
