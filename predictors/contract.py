"""The forecast contract: what a predictor's output must be wherever it meets an env.

Every forecast the env, :class:`agents.training.vec.BatchedForecastVecEnv`, preflight and
``thor-sim predictors check`` use goes through :meth:`ForecastContract.check` (one env's
slice of the output at a time). The rules, each refused with a one-line
:class:`ForecastContractError` naming the predictor:

1. ``pred_len`` equals the env's horizon (12 steps): refused when the env is built
   (:meth:`ForecastContract.of`).
2. ``predict`` returns a :class:`~predictors.protocol.Forecast` (not None, not an array).
3. ``positions`` is a float32 or float64 array of shape (B, 12, 2), B = the batch size.
4. ``positions`` are finite everywhere when ``predicts_trajectory`` (the predictor claims
   a trajectory for every person it is asked about), NaN everywhere otherwise (``none``,
   ``act``: "no trajectory").
5. ``action_probs`` is given exactly when ``predicts_actions``: a float32 or float64 array
   (B, 12, 14), finite, non-negative, each row summing to 1 within
   :data:`ACTION_PROB_TOLERANCE` or all zero (no label: the oracle's untracked steps).

Implausible forecasts (:func:`count_implausible`: a step faster than
:data:`MAX_PLAUSIBLE_SPEED`, or a position more than :data:`ROOM_MARGIN` outside the
room) are counted, never refused nor changed.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Final

import numpy as np
from numba import njit

from predictors.protocol import N_GLOBAL_ACTIONS, Forecast, ForecastContractError
from thor_sim.data.model import PREDICTION_LENGTH

ACTION_PROB_TOLERANCE: Final[float] = 1e-3
"""Largest ``|sum(row) - 1|`` of an action-probability row (float32 softmax is ~1e-6)."""

MAX_PLAUSIBLE_SPEED: Final[float] = 20.0
"""[m/s] a forecast step (from the last observed position, then step to step) faster
than this is implausible: above any person (the fastest sprint is about 12 m/s; the
``oracle`` holding a position through a tracking gap then catching up stays below it on
the built-in data), low enough to catch a forecast in the wrong unit (cm: x100) or scale."""

ROOM_MARGIN: Final[float] = 20.0
"""[m] a forecast position farther than this outside the room's walls is implausible."""

__all__ = [
    "ACTION_PROB_TOLERANCE",
    "MAX_PLAUSIBLE_SPEED",
    "ROOM_MARGIN",
    "ForecastContract",
    "ForecastContractError",
    "Plausibility",
    "check_forecast",
    "count_implausible",
]

_FLOATS: Final[tuple[np.dtype, ...]] = (np.dtype(np.float32), np.dtype(np.float64))


def _kind(value: Any) -> str:
    """How a wrong value is named in a message (``NoneType``, ``ndarray float16 (3, 12, 2)``)."""
    if isinstance(value, np.ndarray):
        return f"an ndarray {value.dtype} {value.shape}"
    return "None" if value is None else type(value).__name__


@njit(cache=True)
def _scan_positions(positions: np.ndarray) -> tuple[int, int]:
    """First row (B,) holding a non-finite value and first row holding a finite one
    (-1 when none) of ``positions`` (B, H, 2)."""
    bad, good = -1, -1
    for i in range(positions.shape[0]):
        row_bad, row_good = False, False
        for t in range(positions.shape[1]):
            for a in range(2):
                if np.isfinite(positions[i, t, a]):
                    row_good = True
                else:
                    row_bad = True
        if row_bad and bad < 0:
            bad = i
        if row_good and good < 0:
            good = i
        if bad >= 0 and good >= 0:
            break
    return bad, good


@njit(cache=True)
def _scan_probs(probs: np.ndarray, tolerance: float) -> tuple[int, int, int, float]:
    """The first broken rule of action probabilities ``probs`` (B, H, A): (0 none, 1 a
    non-finite value, 2 a negative value, 3 a row summing to neither 1 within
    ``tolerance`` nor 0), its person, step and value (the row's sum for 3)."""
    for i in range(probs.shape[0]):
        for t in range(probs.shape[1]):
            total = 0.0
            for a in range(probs.shape[2]):
                v = float(probs[i, t, a])
                if not np.isfinite(v):
                    return 1, i, t, v
                if v < 0.0:
                    return 2, i, t, v
                total += v
            if total != 0.0 and abs(total - 1.0) > tolerance:
                return 3, i, t, total
    return 0, -1, -1, 0.0


@njit(cache=True)
def _count_implausible(
    positions: np.ndarray, observed: np.ndarray, max_step: float, bounds: np.ndarray
) -> int:
    """Rows of ``positions`` (B, H, 2) with a step longer than ``max_step`` [m] (the first
    from the last of ``observed`` (B, T, 2)) or a position outside ``bounds`` (xmin, ymin,
    xmax, ymax)."""
    n = 0
    last = observed.shape[1] - 1
    for i in range(positions.shape[0]):
        px, py = observed[i, last, 0], observed[i, last, 1]
        for t in range(positions.shape[1]):
            x, y = positions[i, t, 0], positions[i, t, 1]
            dx, dy = abs(x - px), abs(y - py)
            outside = x < bounds[0] or y < bounds[1] or x > bounds[2] or y > bounds[3]
            if outside or dx > max_step or dy > max_step or dx * dx + dy * dy > max_step**2:
                n += 1
                break
            px, py = x, y
    return n


@dataclass(frozen=True)
class Plausibility:
    """The implausibility test of forecasts ``dt`` [s] apart in a ``room`` (xmin, ymin,
    xmax, ymax) [m]: a step faster than :data:`MAX_PLAUSIBLE_SPEED` or a position more
    than :data:`ROOM_MARGIN` outside the room."""

    room: tuple[float, float, float, float]
    dt: float

    def __post_init__(self) -> None:
        x0, y0, x1, y1 = self.room
        m = ROOM_MARGIN
        object.__setattr__(self, "_bounds", np.array((x0 - m, y0 - m, x1 + m, y1 + m)))
        object.__setattr__(self, "_max_step", MAX_PLAUSIBLE_SPEED * self.dt)

    def count(self, positions: np.ndarray, observed: np.ndarray) -> int:
        """Implausible rows of float64 forecasts ``positions`` (B, H, 2) [m]; the first
        step is measured from the last step of ``observed`` (B, T, 2) [m] (the observed
        history, or the forecast's own first position as ``positions[:, :1]``)."""
        return int(_count_implausible(positions, observed, self._max_step, self._bounds))


def count_implausible(
    positions: np.ndarray,
    last: np.ndarray,
    dt: float,
    room: tuple[float, float, float, float],
) -> int:
    """Forecasts (rows of ``positions`` (B, H, 2) [m], finite) that imply a speed above
    :data:`MAX_PLAUSIBLE_SPEED` at some step (the first from the last observed position
    ``last`` (B, 2) [m], steps ``dt`` [s] apart) or leave the ``room`` (xmin, ymin, xmax,
    ymax) [m] by more than :data:`ROOM_MARGIN`."""
    pos = np.asarray(positions, dtype=np.float64)
    observed = np.asarray(last, dtype=np.float64)[:, None]
    return Plausibility(room, dt).count(pos, observed)


@dataclass(frozen=True)
class ForecastContract:
    """The contract of one predictor's forecasts (see the module docstring).

    Attributes:
        name: the predictor's name, in every message.
        predicts_trajectory, predicts_actions: the predictor's declared flags.
        horizon: forecast steps the env reads (12).
        n_actions: action classes of ``action_probs`` (14).
    """

    name: str
    predicts_trajectory: bool
    predicts_actions: bool
    horizon: int = PREDICTION_LENGTH
    n_actions: int = N_GLOBAL_ACTIONS

    @staticmethod
    def of(predictor: Any, horizon: int = PREDICTION_LENGTH) -> ForecastContract:
        """The contract of ``predictor``; a declared ``pred_len`` other than ``horizon``
        is refused, naming the predictor."""
        name = getattr(predictor, "name", type(predictor).__name__)
        pred_len = getattr(predictor, "pred_len", None)
        if pred_len != horizon:
            raise ForecastContractError(
                f"predictor {name!r} declares pred_len = {pred_len!r}, but the env forecasts "
                f"{horizon} steps: a predictor must forecast exactly {horizon} steps"
            )
        return ForecastContract(
            name=str(name),
            predicts_trajectory=bool(predictor.predicts_trajectory),
            predicts_actions=bool(predictor.predicts_actions),
            horizon=horizon,
        )

    def _fail(self, message: str) -> ForecastContractError:
        return ForecastContractError(f"predictor {self.name!r}: {message}")

    def check_rows(self, forecast: Any, n_people: int) -> Forecast:
        """Rules 2 and the leading axis of 3 and 5: ``forecast`` is a Forecast whose arrays
        hold ``n_people`` rows (enough to split a batched output by env safely)."""
        if not isinstance(forecast, Forecast):
            hint = " (did predict forget its return?)" if forecast is None else ""
            raise self._fail(
                f"predict returned {_kind(forecast)}, expected a predictors.protocol.Forecast{hint}"
            )
        pos, probs = forecast.positions, forecast.action_probs
        if not isinstance(pos, np.ndarray) or pos.ndim < 1 or len(pos) != n_people:
            got = pos.shape if isinstance(pos, np.ndarray) else _kind(pos)
            raise self._fail(
                f"Forecast.positions must have shape ({n_people}, {self.horizon}, 2) for a "
                f"batch of {n_people} people, got {got}"
            )
        if probs is not None and (
            not isinstance(probs, np.ndarray) or probs.ndim < 1 or len(probs) != n_people
        ):
            got = probs.shape if isinstance(probs, np.ndarray) else _kind(probs)
            raise self._fail(
                f"Forecast.action_probs must have shape ({n_people}, {self.horizon}, "
                f"{self.n_actions}) for a batch of {n_people} people, got {got}"
            )
        return forecast

    def check(self, forecast: Any, n_people: int) -> Forecast:
        """Every rule on one env's forecast of ``n_people`` people; returns it with float64
        arrays (float32 widened exactly; float64 arrays are returned as they are)."""
        forecast = self.check_rows(forecast, n_people)
        pos = forecast.positions
        shape = (n_people, self.horizon, 2)
        if pos.shape != shape:
            raise self._fail(f"Forecast.positions must have shape {shape}, got {pos.shape}")
        if pos.dtype not in _FLOATS:
            raise self._fail(f"Forecast.positions must be float32 or float64, got {pos.dtype}")
        if n_people:
            bad, good = _scan_positions(pos)
            if self.predicts_trajectory and bad >= 0:
                raise self._fail(
                    f"positions of person {bad} of {n_people} are not finite (NaN or inf), but "
                    "the predictor declares predicts_trajectory = True: forecast every person "
                    "it is given"
                )
            if not self.predicts_trajectory and good >= 0:
                raise self._fail(
                    f"positions of person {good} of {n_people} are finite, but the predictor "
                    "declares predicts_trajectory = False: return NaN positions (no "
                    "trajectory) or declare predicts_trajectory = True"
                )
        probs = self._checked_probs(forecast.action_probs, n_people)
        if pos.dtype == np.float64 and probs is forecast.action_probs:
            return forecast
        return Forecast(positions=pos.astype(np.float64), action_probs=probs)

    def _checked_probs(self, probs: np.ndarray | None, n_people: int) -> np.ndarray | None:
        if probs is None:
            if self.predicts_actions:
                raise self._fail("declares predicts_actions = True but returned no action_probs")
            return None
        if not self.predicts_actions:
            raise self._fail(
                "returned action_probs but declares predicts_actions = False: drop them or "
                "declare predicts_actions = True"
            )
        shape = (n_people, self.horizon, self.n_actions)
        if probs.shape != shape:
            raise self._fail(f"Forecast.action_probs must have shape {shape}, got {probs.shape}")
        if probs.dtype not in _FLOATS:
            raise self._fail(f"Forecast.action_probs must be float32 or float64, got {probs.dtype}")
        if not n_people:
            return probs.astype(np.float64, copy=False)
        code, b, t, value = _scan_probs(probs, ACTION_PROB_TOLERANCE)
        if code == 1:
            raise self._fail(f"action_probs of person {b} at step {t + 1} are {value} (NaN or inf)")
        if code == 2:
            raise self._fail(f"action_probs must be >= 0, got {value:g} (person {b}, step {t + 1})")
        if code == 3:
            raise self._fail(
                f"action_probs of person {b} at step {t + 1} sum to {value:.6g}: "
                f"each row must sum to 1 (within {ACTION_PROB_TOLERANCE:g}) or be all zero "
                "(no label)"
            )
        return probs.astype(np.float64, copy=False)


def check_forecast(
    forecast: Any,
    n_people: int,
    horizon: int,
    n_actions: int,
    predicts_actions: bool,
    name: str,
    predicts_trajectory: bool = True,
) -> Forecast:
    """:meth:`ForecastContract.check` of a contract given field by field."""
    contract = ForecastContract(name, predicts_trajectory, predicts_actions, horizon, n_actions)
    return contract.check(forecast, n_people)
