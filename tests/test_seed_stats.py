"""Statistics over training seeds (thor_sim/metrics/seeds.py) on hand-computed cases."""

from __future__ import annotations

import math

import numpy as np
import pytest

from thor_sim.metrics.seeds import (
    iqm,
    probability_of_improvement,
    probability_of_improvement_ci,
    seed_summary,
    stratified_bootstrap_ci,
)


def test_iqm_trims_a_quarter_of_the_scores_each_side():
    # 5 scores: floor(1.25) = 1 cut each side -> mean(2, 3, 5); 3 scores: none cut
    assert iqm([5, 1, 2, 3, 100]) == pytest.approx(10 / 3)
    assert iqm([1.0, 2.0, 6.0]) == pytest.approx(3.0)
    # 8 scores pooled over 2 tasks: 2 cut each side -> mean(3, 4, 5, 6)
    assert iqm(np.array([[1, 5], [2, 6], [3, 7], [4, 8]])) == pytest.approx(4.5)


def test_probability_of_improvement_counts_wins_and_half_ties():
    assert probability_of_improvement([3, 1], [2, 2]) == pytest.approx(0.5)
    # collision rates (lower is better): negated; 4 wins, 2 ties of 6 pairs
    x, y = np.array([0.1, 0.2, 0.2]), np.array([0.2, 0.3])
    assert probability_of_improvement(-x, -y) == pytest.approx(5 / 6)
    assert probability_of_improvement([1, 2], [1, 2]) == pytest.approx(0.5)
    # two tasks: 1 and 0 -> their mean
    assert probability_of_improvement([[1, 0], [1, 0]], [[0, 1], [0, 1]]) == pytest.approx(0.5)


def test_bootstrap_interval_of_a_mean_matches_the_binomial_percentiles():
    """Resampled mean of [0, 0, 0, 1] is k/4, k ~ Bin(4, 1/4): P(k=0) = 0.316 covers the
    2.5 % point, P(k <= 2) = 0.949 < 0.975 < P(k <= 3) = 0.996 puts the 97.5 % point at 3/4."""
    low, high = stratified_bootstrap_ci([0, 0, 0, 1], lambda s: float(s.mean()))
    assert (low, high) == (0.0, 0.75)


def test_bootstrap_resamples_within_each_task():
    """Task 1 holds only 5s: a stratified resample never brings a 5 into task 0 nor
    anything else into task 1."""
    scores = np.array([[0.0, 5.0], [1.0, 5.0]])
    assert stratified_bootstrap_ci(scores, lambda s: float(np.sum(s[:, 1] == 5))) == (2.0, 2.0)
    assert stratified_bootstrap_ci(scores, lambda s: float(s[:, 0].max())) == (0.0, 1.0)


def test_bootstrap_is_reproducible_and_checks_its_inputs():
    values = [0.1, 0.4, 0.2, 0.3, 0.25]
    assert stratified_bootstrap_ci(values) == stratified_bootstrap_ci(values)
    with pytest.raises(ValueError, match="finite"):
        stratified_bootstrap_ci([0.1, float("nan")])
    with pytest.raises(ValueError, match="confidence"):
        stratified_bootstrap_ci([0.1, 0.2], confidence=1.0)


def test_probability_of_improvement_interval():
    assert probability_of_improvement_ci([1, 1, 1], [0, 0, 0]) == (1.0, 1.0)
    # x resamples: (1,1) -> 1, (0,0) -> 0, mixed -> 0.5; each tail holds 1/4 > 2.5 %
    assert probability_of_improvement_ci([1, 0], [0.5]) == (0.0, 1.0)


def test_seed_summary_t_interval_below_five_seeds_iqm_from_five():
    s = seed_summary([0.1, 0.2, 0.3], bounds=(0.0, 1.0))
    half = 4.302652729911275 * 0.1 / math.sqrt(3)  # t(0.975, 2) * sd / sqrt(n)
    assert s.mean == pytest.approx(0.2)
    assert s.t_low == 0.0  # 0.2 - 0.248 cut to the rate's bound
    assert s.t_high == pytest.approx(0.2 + half)
    assert s.iqm is None and s.iqm_low is None
    five = seed_summary([0.1, 0.2, 0.3, 0.2, 0.6])
    assert five.iqm == pytest.approx((0.2 + 0.2 + 0.3) / 3)
    assert five.iqm_low is not None and five.iqm_low <= five.iqm <= five.iqm_high
    one = seed_summary([0.4])
    assert (one.mean, one.t_low, one.t_high) == (0.4, None, None)


def test_welch_interval_by_hand():
    """x = 1, 2, 3 and y = 2, 4, 6: difference −2, se² = 1/3 + 4/3, Welch's df = 50/17."""
    from scipy import stats

    from thor_sim.metrics.seeds import welch_interval

    low, high = welch_interval([1, 2, 3], [2, 4, 6])
    half = stats.t.ppf(0.975, 50 / 17) * math.sqrt(5 / 3)
    assert (low, high) == (pytest.approx(-2 - half), pytest.approx(-2 + half))
    assert welch_interval([0.2, 0.2], [0.1, 0.1]) == (pytest.approx(0.1), pytest.approx(0.1))
    assert welch_interval([0.2], [0.1, 0.3]) is None
