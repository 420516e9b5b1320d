"""Paired statistics on known values: Holm's adjustment, the exact McNemar test, the
episodes a McNemar test would need and the percentile paired bootstrap (scipy's numbers)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from thor_sim.metrics.paired_stats import (
    holm,
    mcnemar_exact,
    mcnemar_pairs_needed,
    paired_bootstrap_ci,
)


def test_holm_on_known_pvalues():
    # sorted 0.01, 0.02, 0.03, 0.5 -> 4*0.01, 3*0.02, max(2*0.03, .06), 1*0.5
    assert holm([0.03, 0.5, 0.01, 0.02]) == pytest.approx([0.06, 0.5, 0.04, 0.06])
    assert holm([0.4, 0.3]) == pytest.approx([0.6, 0.6])  # monotone: max(0.6, 0.4)
    assert holm([0.9, 0.8]) == [1.0, 1.0]
    assert holm([]) == []
    with pytest.raises(ValueError, match="p-values in"):
        holm([1.5])


def test_mcnemar_exact_values():
    assert mcnemar_exact(0, 0) == 1.0
    assert mcnemar_exact(4, 0) == pytest.approx(2 * 0.5**4)  # 0.125
    assert mcnemar_exact(1, 3) == pytest.approx(2 * (1 + 4) / 16)  # 0.625
    assert mcnemar_exact(2, 2) == 1.0


def test_bootstrap_matches_scipy_exactly():
    rng = np.random.default_rng(3)
    x, y = rng.normal(size=40), rng.normal(size=40)
    ours = paired_bootstrap_ci(x - y, seed=[7, 11])
    ref = stats.bootstrap(
        (x, y),
        lambda a, b, axis=-1: np.mean(a - b, axis=axis),
        paired=True,
        vectorized=True,
        n_resamples=10_000,
        method="percentile",
        random_state=np.random.default_rng([7, 11]),
    ).confidence_interval
    assert ours == pytest.approx((ref.low, ref.high), rel=1e-12, abs=1e-15)


def test_mcnemar_pairs_needed() -> None:
    # p01 = 0.10, p10 = 0.05: (1.95996·√0.15 + 0.84162·√0.1475)² / 0.05² = 468.57
    assert mcnemar_pairs_needed(10, 5, 100) == 469
    # p01 = 0.3, p10 = 0.1 (either order): 76.09
    assert mcnemar_pairs_needed(30, 10, 100) == 77
    assert mcnemar_pairs_needed(10, 30, 100) == 77
    assert mcnemar_pairs_needed(4, 4, 100) is None
    with pytest.raises(ValueError, match="n01 \\+ n10 <= n_pairs"):
        mcnemar_pairs_needed(60, 50, 100)


def test_the_sweep_uses_these_functions():
    from agents.experiments.sweep import paired

    assert paired.holm is holm and paired.mcnemar_exact is mcnemar_exact
    assert paired.paired_bootstrap_ci is paired_bootstrap_ci
