"""Registry of per-episode metrics and :func:`compute_episode_metrics`, which runs them all.

A metric is a pure function ``fn(log: EpisodeLog, **params) -> value`` registered under a
name with :func:`register_metric`; its value is a bool, int, float, None (undefined) or a
dict keyed by name of such values or of such dicts (a breakdown). Keyword-only
parameters named like the tuning parameters of :func:`compute_episode_metrics`
(``stationary_speed``, ``near_miss_distance``) receive those values; all others keep
their defaults.

Each metric also carries its facts, a :class:`MetricInfo` (kind, unit, label, value range,
and whether it is a headline metric or compared pair by pair): the report tables, the
paired statistics and the console tables are read from them (:func:`headline_metrics`,
:func:`paired_metrics`, :func:`binary_metrics`).
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, Final

import numpy as np

from thor_sim.metrics.episode import NEAR_MISS_DISTANCE, STATIONARY_SPEED, EpisodeLog

MetricFn = Callable[..., Any]

EPISODE_LABELS: Final[frozenset[str]] = frozenset({"recording"})
"""Keys of an episode report that name the episode instead of measuring it (strings:
``recording``, the name of the episode's recording, added by the env); never metric
names, skipped by :func:`thor_sim.metrics.aggregate.aggregate`."""
KINDS: Final[tuple[str, ...]] = ("binary", "continuous", "breakdown")
"""Declared kinds: ``binary`` (bool per episode: a rate with a Wilson interval, McNemar when
paired), ``continuous`` (a number: a mean with a Student-t interval), ``breakdown`` (a dict,
not aggregated)."""

_UNBOUNDED: Final[tuple[float, float]] = (-math.inf, math.inf)


@dataclass(frozen=True)
class MetricInfo:
    """The facts of one registered metric.

    Attributes:
        name: registry name (the key in episode metric dicts and summary.csv).
        kind: one of :data:`KINDS`, or None when the metric did not declare one (its
            values are then only checked to be JSON-able).
        unit: physical unit of the value (``"m"``, ``"s"``, ``"m/s"``); ``""`` when
            dimensionless (rates, fractions, counts).
        label: short human name for tables (``"min distance"``).
        bounds: (low, high) range of the value; Student-t intervals are clipped to it.
        headline: rank among the headline metrics (the report's main table and the
            console tables; smaller first, ties in registration order); None when not one.
        paired: rank among the metrics compared pair by pair (paired.csv); None when not.
    """

    name: str
    kind: str | None = None
    unit: str = ""
    label: str = ""
    bounds: tuple[float, float] = _UNBOUNDED
    headline: float | None = None
    paired: float | None = None

    @property
    def binary(self) -> bool:
        """True for a ``binary`` metric (a rate; McNemar-tested when paired)."""
        return self.kind == "binary"

    @property
    def short_label(self) -> str:
        """``label [unit]`` (``"min distance [m]"``, ``"collision"``)."""
        return f"{self.label} [{self.unit}]" if self.unit else self.label

    @property
    def summary_label(self) -> str:
        """The label of a mean over episodes: a binary metric's mean is a rate
        (``"collision rate"``, ``"time to goal [s]"``)."""
        label = f"{self.label} rate" if self.binary else self.label
        return f"{label} [{self.unit}]" if self.unit else label


_METRICS: dict[str, MetricFn] = {}
_PARAMETERS: dict[str, frozenset[str]] = {}
_INFO: dict[str, MetricInfo] = {}

METRICS: Mapping[str, MetricFn] = MappingProxyType(_METRICS)
"""Registered metrics by name, in registration order (read-only; add with register_metric)."""
METRIC_INFO: Mapping[str, MetricInfo] = MappingProxyType(_INFO)
"""The :class:`MetricInfo` of every registered metric, in registration order (read-only)."""

TUNING_PARAMETERS: frozenset[str] = frozenset({"stationary_speed", "near_miss_distance"})
"""Keyword parameters that compute_episode_metrics forwards to metrics declaring them."""


def _rank(name: str, key: str, value: bool | float | None) -> float | None:
    """A ``headline`` / ``paired`` argument as a rank: False/None → None, True → last
    (after every numbered rank), a finite number → itself."""
    if value is None or value is False:
        return None
    if value is True:
        return math.inf
    if not isinstance(value, int | float) or not math.isfinite(value):
        raise ValueError(
            f"metric {name!r}: {key} must be True, False or a finite rank, got {value!r}"
        )
    return float(value)


def _info(
    name: str,
    kind: str | None,
    unit: str,
    label: str | None,
    bounds: tuple[float, float],
    headline: bool | float | None,
    paired: bool | float | None,
) -> MetricInfo:
    """Validated :class:`MetricInfo` of a registration (ValueError naming the metric and key)."""
    if kind is not None and kind not in KINDS:
        raise ValueError(
            f"metric {name!r}: kind must be one of {list(KINDS)} or None, got {kind!r}"
        )
    if not isinstance(unit, str):
        raise ValueError(f"metric {name!r}: unit must be a string, got {unit!r}")
    if label is not None and (not isinstance(label, str) or not label):
        raise ValueError(f"metric {name!r}: label must be a non-empty string, got {label!r}")
    try:
        low, high = (float(b) for b in bounds)
    except (TypeError, ValueError):
        raise ValueError(
            f"metric {name!r}: bounds must be (low, high) numbers, got {bounds!r}"
        ) from None
    if math.isnan(low) or math.isnan(high) or not low < high:
        raise ValueError(
            f"metric {name!r}: bounds must be (low, high) with low < high, got {bounds!r}"
        )
    if kind == "breakdown" and (headline or paired):
        raise ValueError(f"metric {name!r}: a breakdown metric cannot be headline or paired")
    return MetricInfo(
        name=name,
        kind=kind,
        unit=unit,
        label=name if label is None else label,
        bounds=(low, high),
        headline=_rank(name, "headline", headline),
        paired=_rank(name, "paired", paired),
    )


def register_metric(
    name: str,
    *,
    overwrite: bool = False,
    kind: str | None = None,
    unit: str = "",
    label: str | None = None,
    bounds: tuple[float, float] = _UNBOUNDED,
    headline: bool | float = False,
    paired: bool | float = False,
) -> Callable[[MetricFn], MetricFn]:
    """Decorator registering ``fn(log, **params)`` as metric ``name`` with its facts.

    Args:
        name: registry name.
        overwrite: replace a metric of that name.
        kind: ``"binary"``, ``"continuous"`` or ``"breakdown"`` (:data:`KINDS`); each
            value the metric returns is checked against it. None: undeclared.
        unit: physical unit (``"m"``, ``"s"``); ``""`` when dimensionless.
        label: short table label (default: ``name``).
        bounds: (low, high) value range; confidence intervals are clipped to it.
        headline: True (or a rank, smaller first) to show the metric in the report's
            main table and the console tables.
        paired: True (or a rank) to compare it pair by pair in paired.csv (a binary one
            with McNemar and Holm).

    Raises ValueError when ``name`` is taken (unless ``overwrite``), a fact is malformed,
    or ``fn`` does not take the log as its first positional parameter.
    """
    if not name or not isinstance(name, str):
        raise ValueError(f"metric name must be a non-empty string, got {name!r}")
    if name in EPISODE_LABELS:
        raise ValueError(
            f"metric name {name!r} is taken by an episode label ({sorted(EPISODE_LABELS)})"
        )
    if name in _METRICS and not overwrite:
        raise ValueError(f"metric {name!r} is already registered (pass overwrite=True)")
    info = _info(name, kind, unit, label, bounds, headline, paired)

    def decorate(fn: MetricFn) -> MetricFn:
        params = inspect.signature(fn).parameters.values()
        positional = [p for p in params if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)]
        if not positional or any(p.default is p.empty for p in positional[1:]):
            raise ValueError(f"metric {name!r}: {fn.__name__} must take exactly one log argument")
        _METRICS[name] = fn
        _PARAMETERS[name] = frozenset(
            p.name for p in params if p.kind == p.KEYWORD_ONLY and p.name in TUNING_PARAMETERS
        )
        _INFO[name] = info
        return fn

    return decorate


def unregister_metric(name: str) -> None:
    """Remove metric ``name`` from the registry (ValueError when unknown)."""
    if name not in _METRICS:
        raise ValueError(f"metric {name!r} is not registered")
    del _METRICS[name], _PARAMETERS[name], _INFO[name]


def _ranked(key: str) -> tuple[str, ...]:
    """Names of the metrics with a ``key`` rank, by rank then registration order."""
    order = {name: i for i, name in enumerate(_INFO)}
    ranked = [
        (getattr(i, key), order[n], n) for n, i in _INFO.items() if getattr(i, key) is not None
    ]
    return tuple(n for _, _, n in sorted(ranked))


def headline_metrics() -> tuple[str, ...]:
    """The headline metrics in table order (the report's main table, console tables)."""
    return _ranked("headline")


def paired_metrics() -> tuple[str, ...]:
    """The metrics compared pair by pair, in paired.csv order."""
    return _ranked("paired")


def binary_metrics() -> frozenset[str]:
    """The registered metrics of kind ``binary``."""
    return frozenset(n for n, i in _INFO.items() if i.binary)


def metric_bounds(name: str) -> tuple[float, float]:
    """The value range of metric ``name``; unbounded for a name not registered."""
    info = _INFO.get(name)
    return _UNBOUNDED if info is None else info.bounds


_KIND_CHECKS: Final[Mapping[str, tuple[str, Callable[[Any], bool]]]] = {
    "binary": ("a bool", lambda v: isinstance(v, bool)),
    "continuous": ("a number", lambda v: isinstance(v, int | float) and not isinstance(v, bool)),
    "breakdown": ("a dict", lambda v: isinstance(v, Mapping)),
}


def _check_kind(name: str, value: Any) -> Any:
    """``value`` (JSON-able) when it fits the declared kind of ``name`` (None always does)."""
    kind = _INFO[name].kind
    if value is None or kind is None:
        return value
    expected, fits = _KIND_CHECKS[kind]
    if not fits(value):
        raise ValueError(
            f"metric {name!r} is declared {kind} and returned {value!r}; expected {expected} or None"
        )
    return value


def _jsonable(value: Any, name: str, keys: tuple[Any, ...] = ()) -> Any:
    """A metric value as JSON-safe Python (non-finite floats → None); ``keys``: where it
    sits in metric ``name``'s breakdown (named only in the error)."""
    kind = type(value)
    if kind is float:  # the common cases first (the same values as below)
        return value if math.isfinite(value) else None
    if value is None or kind is bool or kind is int:
        return value
    if isinstance(value, bool | np.bool_):
        return bool(value)
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        f = float(value)
        return f if math.isfinite(f) else None
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v, name, (*keys, k)) for k, v in value.items()}
    where = name + "".join(f"[{k!r}]" for k in keys)
    raise ValueError(
        f"metric {where!r} returned {type(value).__name__}; expected bool, int, float, None or dict"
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
        params, fn = _PARAMETERS[name], _METRICS[name]
        value = fn(log, **{k: tuning[k] for k in params}) if params else fn(log)
        result[name] = _check_kind(name, _jsonable(value, name))
    return result
