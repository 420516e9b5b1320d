"""How many training seeds a difference needs: power of the t-test over seeds.

With few training seeds an observed difference between two settings is rarely
significant. :func:`seeds_needed` answers the planning question: at the observed effect
and the observed between-seed spread, how many seeds per setting would a two-sided
t-test at 5 % need to detect it with 80 % power. The spread of 3 seeds is itself poorly
known, so :func:`seeds_needed_range` also gives the answer at both ends of the
chi-square 95 % interval of the standard deviation: a range, not a number.

- two settings trained with the same seeds (e.g. two forecast sources): Student's
  two-sample t-test with ``n`` seeds each, pooled standard deviation;
- a trained setting against a deterministic planner (one rate, no training seed): the
  one-sample t-test of the seeds' rates minus the planner's rate.

Units: the effect and the standard deviations in the metric's own units (rates in
[0, 1]).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Final

import numpy as np
from scipy import stats

POWER: Final[float] = 0.8
"""Target power of :func:`seeds_needed`."""
ALPHA: Final[float] = 0.05
"""Two-sided significance level of the t-test."""
MAX_SEEDS: Final[int] = 1000
"""Above this many seeds per setting :func:`seeds_needed` gives up (returns None)."""


def t_test_power(
    effect: float, sd: float, n: int, *, two_sample: bool, alpha: float = ALPHA
) -> float:
    """Power of the two-sided t-test at level ``alpha`` with ``n`` seeds (per setting
    when ``two_sample``) for a true difference ``effect`` and per-seed standard
    deviation ``sd`` (noncentral t)."""
    if n < 2:
        raise ValueError(f"n must be at least 2 seeds, got {n}")
    if sd < 0 or not math.isfinite(sd) or not math.isfinite(effect):
        raise ValueError(f"effect and sd must be finite, sd >= 0; got {effect}, {sd}")
    df = 2 * n - 2 if two_sample else n - 1
    if sd == 0.0:
        return 1.0 if effect != 0.0 else alpha
    standard_error = sd * math.sqrt((2.0 if two_sample else 1.0) / n)
    ncp = abs(effect) / standard_error
    critical = float(stats.t.ppf(1.0 - alpha / 2.0, df))
    upper = float(stats.nct.sf(critical, df, ncp))
    # P(T < -c) as the upper tail of T with -ncp: scipy's cdf returns nan there for a
    # large ncp, the mirrored sf does not
    lower = float(stats.nct.sf(critical, df, -ncp))
    power = upper + lower
    if not math.isfinite(power):
        raise ArithmeticError(f"t-test power not finite (df {df}, ncp {ncp})")
    return power


def seeds_needed(
    effect: float,
    sd: float,
    *,
    two_sample: bool,
    power: float = POWER,
    alpha: float = ALPHA,
    max_seeds: int = MAX_SEEDS,
) -> int | None:
    """The smallest number of seeds (per setting when ``two_sample``, at least 2) whose
    t-test reaches ``power``; None for no effect or beyond ``max_seeds``."""
    if not 0.0 < power < 1.0:
        raise ValueError(f"power must lie in (0, 1), got {power}")
    if effect == 0.0:
        return None
    if t_test_power(effect, sd, max_seeds, two_sample=two_sample, alpha=alpha) < power:
        return None
    low, high = 2, max_seeds  # power rises with n: bisect for the first n reaching it
    while low < high:
        mid = (low + high) // 2
        if t_test_power(effect, sd, mid, two_sample=two_sample, alpha=alpha) >= power:
            high = mid
        else:
            low = mid + 1
    return low


def sd_interval(sd: float, df: int, *, confidence: float = 0.95) -> tuple[float, float]:
    """Chi-square ``confidence`` interval of a standard deviation estimated as ``sd``
    with ``df`` degrees of freedom (normal per-seed values)."""
    if df < 1:
        raise ValueError(f"df must be at least 1, got {df}")
    tail = (1.0 - confidence) / 2.0
    low = sd * math.sqrt(df / float(stats.chi2.ppf(1.0 - tail, df)))
    high = sd * math.sqrt(df / float(stats.chi2.ppf(tail, df)))
    return low, high


@dataclass(frozen=True)
class SeedsNeeded:
    """The seeds a difference needs at the observed spread.

    Attributes:
        effect: the observed difference of the seed means.
        sd: the between-seed standard deviation (pooled over both settings when two
            trained settings are compared), with its 95 % interval ``sd_low``–``sd_high``.
        df: its degrees of freedom.
        seeds: seeds per setting for 80 % power at ``sd`` (None: no effect, no spread
            observed — equal values on every seed say nothing about the spread of further
            seeds —, or more than :data:`MAX_SEEDS`); ``seeds_low`` / ``seeds_high`` the
            same at ``sd_low`` / ``sd_high`` (the fewest and the most).
    """

    effect: float
    sd: float
    sd_low: float
    sd_high: float
    df: int
    seeds: int | None
    seeds_low: int | None
    seeds_high: int | None


def seeds_needed_range(
    cell: Sequence[float], reference: Sequence[float] | None
) -> SeedsNeeded | None:
    """:class:`SeedsNeeded` for ``cell``'s per-seed values against ``reference``'s (a
    trained setting; the two-sample test) or against None (a constant: pass the cell's
    values minus it; the one-sample test). None when there are too few seeds to
    estimate a spread (fewer than 2 in the cell, and than 2 in the reference)."""
    a = np.asarray(cell, dtype=float)
    if reference is None:
        if len(a) < 2:
            return None
        effect, df = float(a.mean()), len(a) - 1
        sd = float(a.std(ddof=1))
        two_sample = False
    else:
        b = np.asarray(reference, dtype=float)
        if len(a) < 2 or len(b) < 2:
            return None
        effect, df = float(a.mean() - b.mean()), len(a) + len(b) - 2
        pooled = ((len(a) - 1) * a.var(ddof=1) + (len(b) - 1) * b.var(ddof=1)) / df
        sd = float(math.sqrt(pooled))
        two_sample = True
    sd_low, sd_high = sd_interval(sd, df)
    if sd == 0.0:  # every seed gave the same value: the spread is unknown, not zero
        return SeedsNeeded(effect, sd, sd_low, sd_high, df, None, None, None)
    return SeedsNeeded(
        effect=effect,
        sd=sd,
        sd_low=sd_low,
        sd_high=sd_high,
        df=df,
        seeds=seeds_needed(effect, sd, two_sample=two_sample),
        seeds_low=seeds_needed(effect, sd_low, two_sample=two_sample),
        seeds_high=seeds_needed(effect, sd_high, two_sample=two_sample),
    )
