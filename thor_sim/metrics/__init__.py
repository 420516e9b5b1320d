"""Per-episode metrics: pure functions over an :class:`EpisodeLog`, registered by name.

``compute_episode_metrics(log)`` runs every registered metric and returns a JSON-able
dict; ``aggregate(dicts)`` pools episodes into means with confidence intervals. Add a
metric with::

    @register_metric("my_metric")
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
from thor_sim.metrics.registry import (
    METRICS,
    compute_episode_metrics,
    register_metric,
    unregister_metric,
)

__all__ = [
    "INTIMATE_DISTANCE",
    "METRICS",
    "NEAR_MISS_DISTANCE",
    "PERSONAL_DISTANCE",
    "STATIONARY_SPEED",
    "CollisionEvent",
    "EpisodeLog",
    "ForecastLog",
    "aggregate",
    "compute_episode_metrics",
    "register_metric",
    "t_interval",
    "unregister_metric",
    "wilson_interval",
]
