"""Registry of per-episode metrics and :func:`compute_episode_metrics`, which runs them all.

A metric is a pure function ``fn(log: EpisodeLog, **params) -> value`` registered under a
name with :func:`register_metric`; its value is a bool, int, float, None (undefined) or a
dict keyed by name of such values or of such dicts (a breakdown). Keyword-only
parameters named like the tuning parameters of :func:`compute_episode_metrics`
(``stationary_speed``, ``near_miss_distance``) receive those values; all others keep
their defaults.
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Callable, Mapping, Sequence
from types import MappingProxyType
from typing import Any

import numpy as np

from thor_sim.metrics.episode import NEAR_MISS_DISTANCE, STATIONARY_SPEED, EpisodeLog

MetricFn = Callable[..., Any]

_METRICS: dict[str, MetricFn] = {}
_PARAMETERS: dict[str, frozenset[str]] = {}

METRICS: Mapping[str, MetricFn] = MappingProxyType(_METRICS)
"""Registered metrics by name, in registration order (read-only; add with register_metric)."""

TUNING_PARAMETERS: frozenset[str] = frozenset({"stationary_speed", "near_miss_distance"})
"""Keyword parameters that compute_episode_metrics forwards to metrics declaring them."""


def register_metric(name: str, *, overwrite: bool = False) -> Callable[[MetricFn], MetricFn]:
    """Decorator registering ``fn(log, **params)`` as metric ``name``.

    Raises ValueError when ``name`` is taken (unless ``overwrite``) or ``fn`` does not take
    the log as its first positional parameter.
    """
    if not name or not isinstance(name, str):
        raise ValueError(f"metric name must be a non-empty string, got {name!r}")
    if name in _METRICS and not overwrite:
        raise ValueError(f"metric {name!r} is already registered (pass overwrite=True)")

    def decorate(fn: MetricFn) -> MetricFn:
        params = inspect.signature(fn).parameters.values()
        positional = [p for p in params if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)]
        if not positional or any(p.default is p.empty for p in positional[1:]):
            raise ValueError(f"metric {name!r}: {fn.__name__} must take exactly one log argument")
        _METRICS[name] = fn
        _PARAMETERS[name] = frozenset(
            p.name for p in params if p.kind == p.KEYWORD_ONLY and p.name in TUNING_PARAMETERS
        )
        return fn

    return decorate


def unregister_metric(name: str) -> None:
    """Remove metric ``name`` from the registry (ValueError when unknown)."""
    if name not in _METRICS:
        raise ValueError(f"metric {name!r} is not registered")
    del _METRICS[name], _PARAMETERS[name]


def _jsonable(value: Any, name: str) -> Any:
    """A metric value as JSON-safe Python (non-finite floats → None)."""
    if value is None or isinstance(value, bool | np.bool_):
        return None if value is None else bool(value)
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        f = float(value)
        return f if math.isfinite(f) else None
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v, f"{name}[{k!r}]") for k, v in value.items()}
    raise ValueError(
        f"metric {name!r} returned {type(value).__name__}; expected bool, int, float, None or dict"
    )


def compute_episode_metrics(
    log: EpisodeLog,
    *,
    stationary_speed: float = STATIONARY_SPEED,
    near_miss_distance: float = NEAR_MISS_DISTANCE,
    names: Sequence[str] | None = None,
) -> dict[str, Any]:
    """Run the registered metrics (all, or ``names`` in that order) on one episode.

    Args:
        log: the episode.
        stationary_speed: robot speed below which a human collision counts as the person
            walking into a standing robot [m/s].
        near_miss_distance: surface distance that starts a near miss [m].
        names: metrics to compute; default all registered ones in registration order.

    Returns:
        A JSON-able dict name → value (floats, ints, bools, None for undefined; dicts for
        breakdowns); ``json.dumps(result, allow_nan=False)`` always succeeds.
    """
    if not isinstance(log, EpisodeLog):
        raise ValueError(f"compute_episode_metrics needs an EpisodeLog, got {type(log).__name__}")
    if not (math.isfinite(stationary_speed) and stationary_speed >= 0):
        raise ValueError(f"stationary_speed must be a finite number >= 0, got {stationary_speed}")
    if not (math.isfinite(near_miss_distance) and near_miss_distance > 0):
        raise ValueError(
            f"near_miss_distance must be a finite number > 0, got {near_miss_distance}"
        )
    selected = list(_METRICS) if names is None else list(names)
    unknown = [n for n in selected if n not in _METRICS]
    if unknown:
        raise ValueError(f"unknown metrics {unknown}; registered: {list(_METRICS)}")
    tuning = {"stationary_speed": stationary_speed, "near_miss_distance": near_miss_distance}
    result: dict[str, Any] = {}
    for name in selected:
        kwargs = {k: tuning[k] for k in _PARAMETERS[name]}
        result[name] = _jsonable(_METRICS[name](log, **kwargs), name)
    return result
