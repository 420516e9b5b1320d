"""What the predictor sees each step (the observed batch of the people with enough
history) and the check of what it returns (:class:`ForecastGuard`).

This is the env's one import point of :mod:`predictors` (``ObservedBatch``, ``Forecast``,
``get_predictor`` and the forecast contract of :mod:`predictors.contract`); other env
modules import those names from here.
"""

from __future__ import annotations

import logging
from typing import Any, Protocol

import numpy as np

from predictors import Forecast, ObservedBatch, get_predictor
from predictors.contract import (
    MAX_PLAUSIBLE_SPEED,
    ROOM_MARGIN,
    ForecastContract,
    ForecastContractError,
    Plausibility,
    count_implausible,
)
from thor_sim.data.model import OBSERVATION_LENGTH, PREDICTION_LENGTH, Recording
from thor_sim.data.vocab import NO_ACTION
from thor_sim.world.index import HistoryBatch, RecordingIndex
from thor_sim.world.people import PeopleSource

__all__ = [
    "MAX_PLAUSIBLE_SPEED",
    "ROOM_MARGIN",
    "Forecast",
    "ForecastContract",
    "ForecastContractError",
    "ForecastGuard",
    "ObservedBatch",
    "Plausibility",
    "count_implausible",
    "forecast_inputs",
    "get_predictor",
    "predict_error",
]

logger = logging.getLogger(__name__)


def forecast_inputs(
    people: PeopleSource,
    g: int,
    min_history: int,
    needs_future: bool,
    cache: dict[int, tuple[ObservedBatch | None, np.ndarray]] | None = None,
) -> tuple[ObservedBatch | None, np.ndarray]:
    """The observed batch at grid step ``g`` of every visible person tracked for at least
    ``min_history`` consecutive steps up to then (on ``people``'s recording).

    A person tracked for fewer than the 8 observed steps (just appeared, or back from a
    tracking gap) has the missing early steps padded with their first tracked position
    (velocity 0) and first tracked action (the index's precomputed history windows, shared
    and read-only: predictors must not write into their inputs); the batch's ``observed``
    mask (M, 8) is False on those padded steps and on steps filled in a tracking gap
    (``gap_fill``: the window holds their interpolated positions, and the action of the
    tracked sample before them, but they are not observations). With
    ``needs_future`` (the oracle) the batch also holds the logged 12-step future, holding
    the last tracked position where the person is not tracked.

    The history windows are ``people``'s (:meth:`PeopleSource.history`): under
    ``human_model: reactive`` the simulated positions and velocities; the oracle's future
    is still the logged one (what the person would have done without the robot, so the
    oracle is no longer exact).

    ``cache`` (grid step → logged windows and their result, for this index and
    ``min_history``) keeps the results that depend on the log only (no ``needs_future``;
    used where ``people`` keeps the logged windows): they are immutable (read-only
    arrays) and the same at every visit of a step.

    Returns ``(batch or None when nobody qualifies, person rows (M,))``.
    """
    index = people.index
    if cache is not None and not needs_future:
        found = cache.get(g)
        if found is None:
            found = cache[g] = _logged_inputs(index, g, min_history)
        logged, result = found
        if logged is None:
            return result
        inputs = people.history(logged, g)
        return result if inputs is logged else _with_history(index, g, result, inputs)
    logged, result = _logged_inputs(index, g, min_history)
    if logged is None:
        return result
    return _observed_batch(index, g, people.history(logged, g), needs_future)


def _logged_inputs(
    index: RecordingIndex, g: int, min_history: int
) -> tuple[HistoryBatch | None, tuple[ObservedBatch | None, np.ndarray]]:
    """The logged history windows at grid step ``g`` and their observed batch (``None``
    and no batch past the recording's end)."""
    if g >= index.n_steps:
        return None, (None, np.zeros(0, dtype=np.int64))
    logged = index.grid.history_batches(min_history)[g]
    return logged, _observed_batch(index, g, logged, False)


def _observed_batch(
    index: RecordingIndex, g: int, inputs: HistoryBatch, needs_future: bool
) -> tuple[ObservedBatch | None, np.ndarray]:
    """The :class:`ObservedBatch` of history windows ``inputs`` at grid step ``g``."""
    rec = index.recording
    rows = inputs.rows
    if len(rows) == 0:
        return None, rows
    future_positions = future_actions = None
    if needs_future:
        future_positions, future_actions = _logged_future(rec, rows, g, inputs.positions[:, -1])
    first = OBSERVATION_LENGTH - index.grid.run[g, rows]  # (M,) first tracked window step
    observed = np.arange(OBSERVATION_LENGTH)[None, :] >= first[:, None]  # (M, 8)
    observed &= ~index.grid.history_interpolated[g, rows]  # filled steps: not observed
    observed.flags.writeable = False
    batch = ObservedBatch(
        observed=observed,
        positions=inputs.positions,
        velocities=inputs.velocities,
        actions=inputs.actions,
        agent_class=inputs.agent_class,
        dt=rec.dt,
        future_positions=future_positions,
        future_actions=future_actions,
    )
    return batch, rows


def _with_history(
    index: RecordingIndex,
    g: int,
    logged: tuple[ObservedBatch | None, np.ndarray],
    inputs: HistoryBatch,
) -> tuple[ObservedBatch | None, np.ndarray]:
    """:func:`_observed_batch` of history windows ``inputs`` at grid step ``g`` (no
    future), from ``logged``, the logged windows' result: for the same people (rows,
    actions, classes) it is that batch with the positions and velocities of ``inputs``
    (the ``observed`` mask depends on the log only)."""
    batch, rows = logged
    if (
        batch is None
        or inputs.rows is not rows
        or inputs.actions is not batch.actions
        or inputs.agent_class is not batch.agent_class
        or inputs.positions.shape != batch.positions.shape
        or inputs.velocities.shape != batch.velocities.shape
    ):
        return _observed_batch(index, g, inputs, False)
    # The checked batch with other windows of the same shapes: its fields copied, not
    # checked again (ObservedBatch.__post_init__ would check the same shapes).
    shared = object.__new__(ObservedBatch)
    vars(shared).update(vars(batch), positions=inputs.positions, velocities=inputs.velocities)
    return shared, rows


def _logged_future(
    rec: Recording, rows: np.ndarray, g: int, current: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Logged positions (M, 12, 2) and actions (M, 12) after grid step ``g``; untracked
    steps hold the last tracked position (``current`` (M, 2) at first), NO_ACTION."""
    h = PREDICTION_LENGTH
    n = max(0, min(h, rec.n_steps - (g + 1)))
    fut = np.full((len(rows), h, 2), np.nan)
    fut_a = np.full((len(rows), h), NO_ACTION, dtype=np.int64)
    fut[:, :n] = rec.positions[rows, g + 1 : g + 1 + n]
    fut_a[:, :n] = rec.actions[rows, g + 1 : g + 1 + n]
    # Forward-fill along time from a frame whose column 0 is the current position.
    filled = np.concatenate([current[:, None], fut], axis=1)  # (M, 1 + H, 2)
    tracked = ~np.isnan(filled[..., 0])
    last = np.maximum.accumulate(np.where(tracked, np.arange(h + 1), 0), axis=1)
    return np.take_along_axis(filled, last[..., None], axis=1)[:, 1:], fut_a


def predict_error(name: str, exc: Exception) -> ForecastContractError:
    """The one-line error of predictor ``name`` whose ``predict`` raised ``exc``."""
    if isinstance(exc, ForecastContractError):  # e.g. a Forecast built with a list
        return ForecastContractError(f"predictor {name!r}: {exc}")
    return ForecastContractError(f"predictor {name!r}: predict raised {type(exc).__name__}: {exc}")


class ForecastCounts(Protocol):
    """Per-episode forecast counters (:class:`envs.episode_log.EpisodeRecorder`)."""

    n_forecasts_expected: int
    n_forecasts_implausible: int


_WARNED: set[str] = set()
"""Predictors already warned about implausible forecasts in this process."""


class ForecastGuard:
    """Where a forecast meets an env: the contract of one env's predictor
    (:class:`predictors.contract.ForecastContract`).

    Built with the env (a ``pred_len`` other than the env's 12 steps is refused then), it
    remembers the batch the env last asked a forecast for (:meth:`inputs`) and checks
    every forecast the env observes (:meth:`check`): the env's ``reset`` and ``step`` and
    :class:`agents.training.vec.BatchedForecastVecEnv` (one env's slice at a time) all pass
    through it. A broken contract raises ``ForecastContractError`` naming the predictor;
    implausible forecasts are counted per episode (``n_forecasts_implausible``) and
    warned about once per predictor and process, never changed.

    Args:
        predictor: the env's predictor (its ``pred_len`` must be the env's horizon).
        room: the layout's walls (xmin, ymin, xmax, ymax) [m], for the plausibility count.
        dt: the env's step [s] (forecast steps are this far apart).
    """

    def __init__(self, predictor: Any, room: tuple[float, float, float, float], dt: float) -> None:
        self.contract = ForecastContract.of(predictor, PREDICTION_LENGTH)
        self.plausibility = Plausibility(room, dt)
        self._batch: ObservedBatch | None = None

    def inputs(self, *args: Any, **kwargs: Any) -> tuple[ObservedBatch | None, np.ndarray]:
        """:func:`forecast_inputs` of these arguments, remembered as the env's next
        forecast request."""
        found = forecast_inputs(*args, **kwargs)
        self._batch = found[0]
        return found

    def predict(self, predictor: Any, batch: ObservedBatch | None) -> Any:
        """``predictor.predict(batch)`` (None without a batch). An exception raised by a
        predictor from outside thor-sim (a plugin) becomes a ``ForecastContractError``
        naming it; thor-sim's own predictors' exceptions pass unchanged (bugs stay bugs)."""
        if batch is None:
            return None
        try:
            return predictor.predict(batch)
        except Exception as exc:
            if type(predictor).__module__.split(".")[0] == "predictors":
                raise
            raise predict_error(self.contract.name, exc) from exc

    def check(self, forecast: Any, rows: np.ndarray, recorder: ForecastCounts) -> Forecast | None:
        """``forecast`` for recording ``rows`` (M,) checked (float64 arrays), or None when
        nobody was to be forecast; counts the expected and implausible forecasts in
        ``recorder``. Raises :class:`~predictors.protocol.ForecastContractError`."""
        n = len(rows)
        if n == 0 and forecast is None:
            return None
        checked = self.contract.check(forecast, n)
        recorder.n_forecasts_expected += n
        if not self.contract.predicts_trajectory or n == 0:
            return checked
        batch = self._batch
        # The first step is measured from the last observed position (the batch the env
        # asked about); without it, from the forecast's own first position.
        positions = checked.positions
        history = batch.positions if batch is not None and len(batch) == n else positions[:, :1]
        k = self.plausibility.count(positions, history)
        if k:
            recorder.n_forecasts_implausible += k
            name = self.contract.name
            if name not in _WARNED:
                _WARNED.add(name)
                logger.warning(
                    "predictor %r: %d of %d forecasts imply a step faster than %g m/s or "
                    "leave the room by more than %g m; they are used as given and counted "
                    "in the episode metric n_forecasts_implausible (the observation clips "
                    "forecast positions to +-50 m around the robot; metrics use them "
                    "unclipped); warned once per predictor",
                    name,
                    k,
                    n,
                    MAX_PLAUSIBLE_SPEED,
                    ROOM_MARGIN,
                )
        return checked
