"""The batched core: N ``WarehouseNavEnv`` stepped together with ONE predictor call per step.

``WarehouseNavEnv.step`` is three public phases (``advance``, ``forecast_inputs``,
``finish_step``). :class:`BatchedCore` runs phase 1 in every stepped env, concatenates their
observed batches into one :class:`~predictors.protocol.ObservedBatch`, calls the shared
predictor once, checks the :class:`~predictors.protocol.Forecast` against the predictor's
contract, splits it back and runs phase 3 in every env, which takes its slice of the
checked forecast (:class:`envs.forecast_inputs.ForecastGuard`; an output that breaks the
contract is checked env by env, so the env whose slice breaks it raises, as alone). With a
predictor whose forecast of a person does not depend on the other rows of the batch (every
built-in one), each env's step is exactly the step it takes alone.

The core is what the Gymnasium vector env (:mod:`envs.vector_env`), the training VecEnv
(``agents.training.vec``) and batched sweep episodes (``agents.episodes``) step.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from itertools import accumulate
from typing import Any

import gymnasium as gym
import numpy as np

from envs.warehouse_nav import WarehouseNavEnv
from predictors import Forecast, ObservedBatch

logger = logging.getLogger(__name__)

StepResult = tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]
"""``(observation, reward, terminated, truncated, info)`` of one env's step (inner obs)."""

_TRANSPARENT_WRAPPERS: tuple[type, ...] = (
    gym.wrappers.OrderEnforcing,
    gym.wrappers.PassiveEnvChecker,
)


def concat_batches(batches: Sequence[ObservedBatch]) -> tuple[ObservedBatch, np.ndarray]:
    """One batch of all rows, and offsets (len + 1,) delimiting each input batch.

    Of batches that are all :class:`ObservedBatch` (checked when they were made), the
    result is a :class:`JoinedBatch`: ``velocities``, ``actions``, ``agent_class`` and
    ``observed`` are joined when first read (a predictor that reads only the positions,
    e.g. ``cvm``, never pays for the others), with the same values."""
    if not batches:
        raise ValueError("concat_batches needs at least one batch")
    dts = {b.dt for b in batches}
    if len(dts) != 1:
        raise ValueError(f"cannot batch observations with different dt {sorted(dts)}")
    has_future = [b.future_positions is not None for b in batches]
    if any(has_future) and not all(has_future):
        raise ValueError("either every batch or none carries the logged future")
    offsets = np.array([0, *accumulate(len(b.positions) for b in batches)])
    future = all(has_future)
    fields = {
        "positions": np.concatenate([b.positions for b in batches]),
        "dt": batches[0].dt,
        "future_positions": (
            np.concatenate([b.future_positions for b in batches]) if future else None
        ),
        "future_actions": np.concatenate([b.future_actions for b in batches]) if future else None,
    }
    if all(type(b) is ObservedBatch for b in batches):
        # Rows of checked batches joined along axis 0 (np.concatenate refused other
        # trailing shapes): ObservedBatch.__post_init__ would check the same shapes, and
        # the fields joined later have each batch's rows of its positions.
        batch = object.__new__(JoinedBatch)
        vars(batch).update(fields, _parts=tuple(batches))
        return batch, offsets
    rest = {name: np.concatenate([getattr(b, name) for b in batches]) for name in _JOINED}
    return ObservedBatch(**fields, **rest), offsets


class _Joined:
    """A field of :class:`JoinedBatch`: its parts' arrays concatenated at the first read,
    then kept in the instance (a non-data descriptor: the instance's value wins)."""

    def __set_name__(self, owner: type, name: str) -> None:
        self.name = name

    def __get__(self, batch: Any, owner: type | None = None) -> Any:
        if batch is None:
            return self
        value = np.concatenate([getattr(part, self.name) for part in vars(batch)["_parts"]])
        vars(batch)[self.name] = value
        return value


class JoinedBatch(ObservedBatch):
    """The :class:`ObservedBatch` of :func:`concat_batches`: positions, dt and the logged
    future joined at once, the other fields when first read (equal to joining them at
    once; ``dataclasses.replace``, copies and pickles work as on any batch)."""

    velocities = _Joined()
    actions = _Joined()
    agent_class = _Joined()
    observed = _Joined()


_JOINED: tuple[str, ...] = ("velocities", "actions", "agent_class", "observed")


def split_forecast(forecast: Forecast, offsets: np.ndarray) -> list[Forecast]:
    """Inverse of :func:`concat_batches` on the predictor's output."""
    probs = forecast.action_probs
    return [
        Forecast(
            positions=forecast.positions[lo:hi],
            action_probs=None if probs is None else probs[lo:hi],
        )
        for lo, hi in zip(offsets[:-1], offsets[1:], strict=True)
    ]


def _split_checked(forecast: Forecast, offsets: list[int]) -> list[Forecast]:
    """:func:`split_forecast` of a forecast that passed the contract: the slices of its
    (B, 12, 2) and (B, 12, 14) arrays are valid Forecasts (the checks of
    ``Forecast.__post_init__`` hold for them), built without checking again."""
    positions, probs = forecast.positions, forecast.action_probs
    parts = []
    for lo, hi in zip(offsets[:-1], offsets[1:], strict=True):
        part = object.__new__(Forecast)
        vars(part).update(
            positions=positions[lo:hi], action_probs=None if probs is None else probs[lo:hi]
        )
        parts.append(part)
    return parts


def observation_wrappers(
    env: gym.Env, who: str = "the batched core"
) -> list[gym.ObservationWrapper]:
    """Observation wrappers between ``env`` and its WarehouseNavEnv, outermost first.

    Raises:
        ValueError: a wrapper that is not an observation wrapper (it could change the
            step), or an env that is not a WarehouseNavEnv; ``who`` names the caller.
    """
    chain: list[gym.ObservationWrapper] = []
    current: gym.Env = env
    while isinstance(current, gym.Wrapper):
        if isinstance(current, gym.ObservationWrapper):
            chain.append(current)
        elif not isinstance(current, _TRANSPARENT_WRAPPERS):
            raise ValueError(
                f"{who} supports only observation wrappers, got {type(current).__name__}"
            )
        current = current.env
    if not isinstance(current, WarehouseNavEnv):
        raise ValueError(f"{who} needs WarehouseNavEnv envs, got {type(current).__name__}")
    return chain


class BatchedCore:
    """The steps of N WarehouseNavEnvs with one predictor call for all of them.

    Args:
        bases: the envs (unwrapped); the predictor and forecast guard of ``bases[0]``
            forecast for all of them, so they should share one predictor instance.

    ``n_predictor_calls`` counts the batched calls (not the per-env reset calls).
    """

    def __init__(self, bases: Sequence[WarehouseNavEnv]) -> None:
        if not bases:
            raise ValueError("BatchedCore needs at least one env")
        self.bases: list[WarehouseNavEnv] = list(bases)
        self.n_predictor_calls = 0

    @property
    def predictor(self) -> Any:
        """The shared predictor (that of env 0)."""
        return self.bases[0].predictor

    def replace(self, index: int, base: WarehouseNavEnv) -> None:
        """Put ``base`` in slot ``index`` (a fresh env for the slot's next episode)."""
        self.bases[index] = base

    def step(self, actions: Sequence[np.ndarray] | np.ndarray) -> list[StepResult]:
        """Step every env with its action (row i for env i); errors propagate."""
        out = self.step_slots(dict(enumerate(actions)), isolate=False)
        return [out[i] for i in range(len(self.bases))]  # type: ignore[misc]

    def step_slots(
        self, actions: Mapping[int, np.ndarray], *, isolate: bool
    ) -> dict[int, StepResult | BaseException]:
        """Step the envs named by ``actions`` (slot → action) with one predictor call.

        With ``isolate`` an exception (any ``BaseException``: plugin code may exit) of one
        env (its action, its slice of the forecast) is that env's result instead of being
        raised, and a batched predictor call that raises is retried env by env, so only
        the env whose input fails gets the error; the other envs' steps are those they
        take alone. Without ``isolate`` the first exception is raised (phase 3 runs from
        the last env to the first). The results are in the order of ``actions``.
        """
        results: dict[int, StepResult | BaseException] = {}
        inputs: dict[int, tuple[ObservedBatch | None, np.ndarray]] = {}
        for i, action in actions.items():
            try:
                self.bases[i].advance(action)
                inputs[i] = self.bases[i].forecast_inputs()
            except BaseException as exc:  # noqa: BLE001 - the env's result (isolate)
                if not isolate:
                    raise
                results[i] = exc
        present = [i for i, (batch, _) in inputs.items() if batch is not None]
        forecasts: dict[int, Forecast | BaseException | None] = dict.fromkeys(inputs)
        if present:
            forecasts.update(self._forecast(present, inputs, isolate=isolate))
        # Phase 3 in the reverse order of phase 1: the env that advanced last (its world
        # still in the CPU's caches) finishes first, and the first to advance next step
        # is the one that finished last.
        for i, (_, rows) in reversed(inputs.items()):
            forecast = forecasts[i]
            if isinstance(forecast, BaseException):
                results[i] = forecast
                continue
            try:
                results[i] = self.bases[i].finish_step(forecast, rows)
            except BaseException as exc:  # noqa: BLE001 - the env's result (isolate)
                if not isolate:
                    raise
                results[i] = exc
        return {i: results[i] for i in actions}

    def _forecast(
        self,
        present: list[int],
        inputs: Mapping[int, tuple[ObservedBatch | None, np.ndarray]],
        *,
        isolate: bool,
    ) -> dict[int, Forecast | BaseException]:
        """One predictor call for the envs ``present``; env by env when it fails and
        ``isolate``.

        The whole output is checked against the contract once: every rule holds for a
        batch exactly when it holds for each env's rows, so when it passes each env gets
        its slice of the checked forecast, accepted by its guard without a second check
        (:meth:`~envs.forecast_inputs.ForecastGuard.accept`; the same float64 arrays).
        When it fails, each env checks its own slice as it does alone: the same error,
        raised by the same env, as without the batch."""
        guard = self.bases[0].forecast_guard
        batches = [inputs[i][0] for i in present]
        batch, offsets = concat_batches(batches)  # type: ignore[arg-type]
        self.n_predictor_calls += 1
        contract = guard.contract
        try:
            # Rows checked on the whole output so it splits safely.
            output = contract.check_rows(guard.predict(self.predictor, batch), len(batch))
        except BaseException as exc:  # noqa: BLE001 - retried env by env (isolate)
            if not isolate:
                raise
            logger.warning("batched forecast failed (%s); forecasting env by env", exc)
            return {i: self._forecast_one(i, inputs[i][0]) for i in present}  # type: ignore[arg-type]
        try:
            checked = contract.check(output, len(batch))
        except Exception:  # noqa: BLE001 - each env's finish_step raises its own error
            return dict(zip(present, split_forecast(output, offsets), strict=True))
        parts = _split_checked(checked, offsets.tolist())
        for i, part in zip(present, parts, strict=True):
            own = self.bases[i].forecast_guard
            if own.contract == contract:
                own.accept(part)
        return dict(zip(present, parts, strict=True))

    def _forecast_one(self, index: int, batch: ObservedBatch) -> Forecast | BaseException:
        """The forecast of one env's batch alone, or the exception it raised."""
        guard = self.bases[0].forecast_guard
        try:
            return guard.contract.check_rows(guard.predict(self.predictor, batch), len(batch))
        except BaseException as exc:  # noqa: BLE001 - the env's result (isolate)
            return exc
