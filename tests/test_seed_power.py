"""Seeds a difference needs: the t-test power over training seeds against textbook values
(Cohen's tables / G*Power: two-sided, alpha 0.05, power 0.8)."""

from __future__ import annotations

import math

import pytest

from thor_sim.metrics.seed_power import (
    MAX_SEEDS,
    sd_interval,
    seeds_needed,
    seeds_needed_range,
    t_test_power,
)


@pytest.mark.parametrize(
    ("effect", "two_sample", "expected"),
    [
        (1.0, True, 17),  # d = 1: 17 per group (power 0.807)
        (0.8, True, 26),  # Cohen's "large" effect: 26 per group
        (0.5, True, 64),  # "medium": 64 per group
        (0.2, True, 394),  # "small": 394 per group
        (1.0, False, 10),  # one-sample d = 1: 10 (power 0.803)
        (0.5, False, 34),  # one-sample d = 0.5: 34
    ],
)
def test_seeds_needed_matches_the_textbook_sample_sizes(effect, two_sample, expected):
    assert seeds_needed(effect, 1.0, two_sample=two_sample) == expected
    # the sign of the effect does not matter; the unit of the metric neither
    assert seeds_needed(-effect * 0.1, 0.1, two_sample=two_sample) == expected
    assert t_test_power(effect, 1.0, expected, two_sample=two_sample) >= 0.8
    assert t_test_power(effect, 1.0, expected - 1, two_sample=two_sample) < 0.8


def test_power_values():
    assert t_test_power(1.0, 1.0, 17, two_sample=True) == pytest.approx(0.8070, abs=1e-4)
    assert t_test_power(1.0, 1.0, 10, two_sample=False) == pytest.approx(0.8031, abs=1e-4)
    # no effect: the test's level; no spread: certain
    assert t_test_power(0.0, 1.0, 5, two_sample=True) == pytest.approx(0.05)
    assert t_test_power(0.1, 0.0, 2, two_sample=False) == 1.0
    # a large noncentrality (scipy's nct.cdf gives nan there) stays finite
    assert t_test_power(20.0, 1.0, 10, two_sample=False) == 1.0


def test_no_difference_or_too_small_is_none():
    assert seeds_needed(0.0, 1.0, two_sample=True) is None
    assert seeds_needed(0.01, 1.0, two_sample=True) is None  # needs ~157 000 per group
    assert seeds_needed(0.3, 0.0, two_sample=True) == 2


def test_sd_interval_chi_square():
    """df = 4: sqrt(4 / 11.143) = 0.5991 and sqrt(4 / 0.4844) = 2.8736 times s."""
    low, high = sd_interval(2.0, 4)
    assert low == pytest.approx(2.0 * 0.59913, abs=1e-4)
    assert high == pytest.approx(2.0 * 2.87356, abs=1e-4)
    with pytest.raises(ValueError, match="df must be at least 1"):
        sd_interval(1.0, 0)


def test_range_two_settings_pooled_sd():
    """Rates 0, .25, .25 vs .25, .5, .5: difference −0.25, both spreads 0.1443 (pooled
    the same, df 4): d = 1.732 → 7 seeds each; at the interval's ends 4 and 45."""
    needed = seeds_needed_range([0.0, 0.25, 0.25], [0.25, 0.5, 0.5])
    assert needed.effect == pytest.approx(-0.25)
    assert needed.sd == pytest.approx(0.25 / math.sqrt(3))
    assert needed.df == 4
    assert (needed.seeds, needed.seeds_low, needed.seeds_high) == (7, 4, 45)


def test_range_against_a_constant_and_too_few_seeds():
    """Seeds' differences −0.25, 0, 0: mean −1/12, sd 0.1443 (df 2): 26 seeds, 9 to 932."""
    needed = seeds_needed_range([-0.25, 0.0, 0.0], None)
    assert needed.effect == pytest.approx(-1 / 12)
    assert needed.df == 2
    assert (needed.seeds, needed.seeds_low, needed.seeds_high) == (26, 9, 932)
    # equal values on every seed: the spread is unknown, so no number of seeds is given
    flat = seeds_needed_range([-0.01, -0.01, -0.01], None)
    assert flat.sd == 0.0 and (flat.seeds, flat.seeds_low, flat.seeds_high) == (None,) * 3
    assert seeds_needed_range([0.1], None) is None
    assert seeds_needed_range([0.1, 0.2], [0.3]) is None
    assert MAX_SEEDS == 1000


def test_bad_arguments_are_refused():
    with pytest.raises(ValueError, match="n must be at least 2"):
        t_test_power(1.0, 1.0, 1, two_sample=True)
    with pytest.raises(ValueError, match="sd >= 0"):
        t_test_power(1.0, -1.0, 3, two_sample=True)
    with pytest.raises(ValueError, match="power must lie in"):
        seeds_needed(1.0, 1.0, two_sample=True, power=1.0)
