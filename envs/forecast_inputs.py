"""What the predictor sees each step: the observed batch of the people with enough history.

This is the env's one import point of :mod:`predictors` (``ObservedBatch``, ``Forecast``,
``get_predictor``); other env modules import those names from here.
"""

from __future__ import annotations

import numpy as np

from predictors import Forecast, ObservedBatch, get_predictor
from thor_sim.data.model import PREDICTION_LENGTH, Recording
from thor_sim.data.vocab import NO_ACTION
from thor_sim.world.index import RecordingIndex
from thor_sim.world.reactive import ReactiveCrowd

__all__ = ["Forecast", "ObservedBatch", "forecast_inputs", "get_predictor"]


def forecast_inputs(
    index: RecordingIndex,
    g: int,
    min_history: int,
    needs_future: bool,
    crowd: ReactiveCrowd | None = None,
    cache: dict[int, tuple[ObservedBatch | None, np.ndarray]] | None = None,
) -> tuple[ObservedBatch | None, np.ndarray]:
    """The observed batch at grid step ``g`` of every visible person tracked for at least
    ``min_history`` consecutive steps up to then.

    A person tracked for fewer than the 8 observed steps (just appeared, or back from a
    tracking gap) has the missing early steps padded with their first tracked position
    (velocity 0) and first tracked action (the index's precomputed history windows, shared
    and read-only: predictors must not write into their inputs). With
    ``needs_future`` (the oracle) the batch also holds the logged 12-step future, holding
    the last tracked position where the person is not tracked.

    With ``crowd`` (``human_model: reactive``) the history windows hold the simulated
    positions and velocities; the oracle's future is still the logged one (what the person
    would have done without the robot, so the oracle is no longer exact).

    ``cache`` (grid step → result, for this index and ``min_history``) keeps the results
    that depend on the log only (no ``crowd``, no ``needs_future``): they are immutable
    (read-only arrays) and the same at every visit of a step.

    Returns ``(batch or None when nobody qualifies, person rows (M,))``.
    """
    if cache is not None and crowd is None and not needs_future:
        found = cache.get(g)
        if found is None:
            found = cache[g] = forecast_inputs(index, g, min_history, False)
        return found
    rec = index.recording
    if g >= rec.n_steps:
        return None, np.zeros(0, dtype=np.int64)
    inputs = index.grid.history_batches(min_history)[g]
    if crowd is not None:
        inputs = crowd.history(inputs, g, index.grid, rec.dt)
    rows = inputs.rows
    if len(rows) == 0:
        return None, rows
    future_positions = future_actions = None
    if needs_future:
        future_positions, future_actions = _logged_future(rec, rows, g, inputs.positions[:, -1])
    batch = ObservedBatch(
        positions=inputs.positions,
        velocities=inputs.velocities,
        actions=inputs.actions,
        agent_class=inputs.agent_class,
        dt=rec.dt,
        future_positions=future_positions,
        future_actions=future_actions,
    )
    return batch, rows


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
