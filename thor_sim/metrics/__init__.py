"""Per-episode metrics: pure functions over an :class:`EpisodeLog`, registered by name.

``compute_episode_metrics(log)`` runs every registered metric and returns a JSON-able
dict; ``aggregate(dicts)`` pools episodes into means with confidence intervals and
:mod:`thor_sim.metrics.paired_stats` compares paired samples (bootstrap, McNemar, Holm).
Add a metric with its facts (all optional)::

    @register_metric("my_metric", kind="continuous", unit="m", headline=True, paired=True)
    def my_metric(log: EpisodeLog) -> float | None: ...
"""

from thor_sim.metrics import (  # noqa: F401  (register metrics)
    attribution,
    humans,
    navigation,
    prediction,
    safety,
)
from thor_sim.metrics.aggregate import aggregate, t_interval, wilson_interval
from thor_sim.metrics.episode import (
    INTIMATE_DISTANCE,
    NEAR_MISS_DISTANCE,
    PERSONAL_DISTANCE,
    STATIONARY_SPEED,
    CollisionEvent,
    EpisodeLog,
    ForecastLog,
)
from thor_sim.metrics.paired_stats import (
    holm,
    mcnemar_exact,
    mcnemar_pairs_needed,
    paired_bootstrap_ci,
)
from thor_sim.metrics.registry import (
    METRIC_INFO,
    METRICS,
    MetricInfo,
    binary_metrics,
    compute_episode_metrics,
    headline_metrics,
    paired_metrics,
    register_metric,
    unregister_metric,
)

__all__ = [
    "INTIMATE_DISTANCE",
    "METRICS",
    "METRIC_INFO",
    "NEAR_MISS_DISTANCE",
    "PERSONAL_DISTANCE",
    "STATIONARY_SPEED",
    "CollisionEvent",
    "EpisodeLog",
    "ForecastLog",
    "MetricInfo",
    "aggregate",
    "binary_metrics",
    "compute_episode_metrics",
    "headline_metrics",
    "holm",
    "mcnemar_exact",
    "mcnemar_pairs_needed",
    "paired_bootstrap_ci",
    "paired_metrics",
    "register_metric",
    "t_interval",
    "unregister_metric",
    "wilson_interval",
]
