"""A predictor tried once on a probe batch of the env's own data, before any episode.

:func:`probe_batch` is the observed batch of the busiest grid step (most people to
forecast) of the env's recordings, exactly as an env would build it; :func:`probe_predictor`
calls the predictor on it, times the call and checks the output against the forecast
contract (:mod:`predictors.contract`). Sweep preflight and ``thor-sim predictors check``
use it.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Final

import numpy as np

from envs.config import EnvConfig
from envs.forecast_inputs import (
    ForecastContract,
    ObservedBatch,
    count_implausible,
    forecast_inputs,
    predict_error,
)
from envs.sources import resolve_scene
from thor_sim.world.index import recording_index
from thor_sim.world.people import LogPeople

TIMED_CALLS: Final[int] = 5
"""Calls after the first that the probe times (their median is the per-call time)."""
PROBE_BUDGET_SECONDS: Final[float] = 1.0
"""No further timed call starts once the probe has taken this long [s]."""
SLOW_CALL_SECONDS: Final[float] = 0.05
"""A predictor call slower than this (50 ms) on the probe batch is warned about: the
predictor, not the simulation (about 1 ms per env step), then sets the sweep's time."""


@dataclass(frozen=True)
class Probe:
    """What one call of a predictor on the probe batch showed.

    Attributes:
        name: the predictor's name.
        recording: the probe batch's recording; ``step``: its grid step.
        n_people: people in the probe batch.
        seconds: time of one call [s] (the second call when the first was slow: the first
            may include compiling or loading).
        n_implausible: forecasts of the batch counted implausible (never refused).
    """

    name: str
    recording: str
    step: int
    n_people: int
    seconds: float
    n_implausible: int

    @property
    def slow(self) -> bool:
        """The call took more than :data:`SLOW_CALL_SECONDS`."""
        return self.seconds > SLOW_CALL_SECONDS

    def to_dict(self) -> dict[str, Any]:
        """JSON-able fields (and ``slow``)."""
        return {
            "name": self.name,
            "recording": self.recording,
            "step": self.step,
            "n_people": self.n_people,
            "seconds_per_call": self.seconds,
            "n_implausible": self.n_implausible,
            "slow": self.slow,
        }


def probe_batch(
    config: EnvConfig, needs_future: bool
) -> tuple[ObservedBatch, str, int, tuple[float, float, float, float]]:
    """The observed batch (with the logged future for ``needs_future``) at the grid step
    with the most people to forecast over the env's recordings (of those, the one with
    the most real, unpadded observed steps; the first on ties), its
    recording name and step, and the layout's walls [m]. Raises ValueError when no
    recording has anyone to forecast."""
    recordings, layout = resolve_scene(config)
    best: tuple[int, int, int, int] | None = None  # (people, observed steps, -recording, -step)
    for r, rec in enumerate(recordings):
        grid = recording_index(rec).grid
        for g, b in enumerate(grid.history_batches(config.min_history)):
            key = (len(b.rows), int(grid.run[g, b.rows].sum()), -r, -g)
            if len(b.rows) and (best is None or key > best):
                best = key
    if best is None:
        raise ValueError(
            f"no recording has a person tracked for min_history = {config.min_history} steps: "
            "nothing to probe the predictor with"
        )
    r, g = -best[2], -best[3]
    people = LogPeople(recording_index(recordings[r]))  # the probe reads the log
    batch, _ = forecast_inputs(people, g, config.min_history, needs_future)
    assert batch is not None
    return batch, recordings[r].name, g, layout.bounds


def probe_predictor(
    predictor: Any,
    config: EnvConfig,
    probe: tuple[ObservedBatch, str, int, tuple[float, float, float, float]] | None = None,
) -> Probe:
    """Call ``predictor`` on ``probe`` (default :func:`probe_batch` of ``config``) and
    check the forecast against its contract. The first call pays first-use costs (imports,
    compilation, caches), so the per-call time is the median of up to
    :data:`TIMED_CALLS` further calls, made while the probe has taken less than
    :data:`PROBE_BUDGET_SECONDS` (the first call's time when there is no budget left).

    Raises:
        ForecastContractError: the declared ``pred_len`` is not the env's horizon, the
            output breaks the contract, or ``predict`` raised (the message names the
            predictor and the exception).
    """
    contract = ForecastContract.of(predictor)
    if probe is None:
        probe = probe_batch(config, bool(predictor.needs_future))
    batch, rec, g, room = probe
    times: list[float] = []
    began = time.perf_counter()
    while len(times) <= TIMED_CALLS:
        start = time.perf_counter()
        try:
            forecast = predictor.predict(batch)
        except Exception as exc:  # noqa: BLE001 - the predictor's error, named, one line
            raise predict_error(contract.name, exc) from exc
        times.append(time.perf_counter() - start)
        if len(times) == 1:
            checked = contract.check(forecast, len(batch))
        if time.perf_counter() - began > PROBE_BUDGET_SECONDS:
            break
    seconds = float(np.median(times[1:])) if len(times) > 1 else times[0]
    n_implausible = 0
    if contract.predicts_trajectory:
        n_implausible = count_implausible(checked.positions, batch.positions[:, -1], batch.dt, room)
    return Probe(contract.name, rec, g, len(batch), seconds, n_implausible)
