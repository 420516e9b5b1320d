"""Which metrics the report's tables and figures show, and their labels, read from the
metric registry (:mod:`thor_sim.metrics.registry`) when a report is written, so a metric
registered with ``headline=True`` or ``paired=True`` appears by declaring itself."""

from __future__ import annotations

from typing import Final

from thor_sim.metrics.registry import METRIC_INFO, METRICS, headline_metrics, paired_metrics


def main_metrics() -> tuple[tuple[str, str], ...]:
    """(metric, label) of report.md's main table: the registered headline metrics
    (:func:`thor_sim.metrics.registry.headline_metrics`), labelled as means over episodes."""
    return tuple((name, METRIC_INFO[name].summary_label) for name in headline_metrics())


SHOWN_BUILTIN_PAIRED: Final[frozenset[str]] = frozenset(
    {"collision", "avoidable_collision", "success", "min_distance_to_human", "time_to_goal", "ade"}
)
"""The built-in paired metrics of the paired table and the forest plot (paired.csv has all)."""


def paired_shown() -> tuple[tuple[str, str], ...]:
    """(metric, label) of the paired table and the forest plot, in paired order: the
    built-ins of :data:`SHOWN_BUILTIN_PAIRED` and every paired metric registered outside
    thor-sim (labels from the registry)."""
    return tuple(
        (name, METRIC_INFO[name].short_label)
        for name in paired_metrics()
        if name in SHOWN_BUILTIN_PAIRED or not is_builtin_metric(METRICS[name])
    )


def is_builtin_metric(fn: object) -> bool:
    """True for a metric function defined by thor-sim (``thor_sim.*``)."""
    return str(getattr(fn, "__module__", "")).startswith("thor_sim.")
