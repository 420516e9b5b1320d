"""The predictor protocol: :class:`ObservedBatch` in, :class:`Forecast` out.

Every predictor — constant-velocity baselines, the transformer family, ``oracle`` and
``none`` — answers ``predict(batch) -> Forecast`` for a whole batch in one call. The same
object serves offline evaluation and the simulator. This module imports no predictor
implementation: the implementations live in :mod:`predictors.baselines` and
:mod:`predictors.learned`, and :mod:`predictors.registry` resolves names to them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final, Protocol, runtime_checkable

import numpy as np

from thor_sim.data.errors import DataError
from thor_sim.data.model import OBSERVATION_LENGTH, TIME_STEP, TrackletSet
from thor_sim.data.vocab import ACTIONS, NO_ACTION
from thor_sim.errors import UserError

N_GLOBAL_ACTIONS: Final[int] = len(ACTIONS)


class ForecastContractError(UserError):
    """A predictor's output breaks the forecast contract (:mod:`predictors.contract`); a
    user error (exit code 2, or a failed episode in a sweep) whose message names the
    predictor where it is known."""


@dataclass(frozen=True)
class ObservedBatch:
    """B observed tracklets, the input of every predictor.

    In the env T_obs is always 8 and nothing is NaN: a person tracked for fewer than 8
    consecutive steps (just appeared, or back from a tracking gap) has the steps before
    the first tracked one padded with that first position, velocity 0 and its action;
    ``observed`` tells the real steps from the padding. The arrays may be read-only:
    predictors must not write into them.

    Attributes:
        positions: (B, T_obs, 2) [m].
        velocities: (B, T_obs, 2) [m/s].
        actions: (B, T_obs) int, global ``ACTIONS`` index or ``NO_ACTION`` (-1).
        agent_class: (B,) int, global ``AGENT_CLASSES`` index.
        dt: sampling period [s].
        future_positions: (B, T_pred, 2) logged future [m]; only the ``oracle`` reads it.
        future_actions: (B, T_pred) logged future actions (global index or ``NO_ACTION``);
            only the ``oracle`` reads it.
        observed: (B, T_obs) bool, True where the step is a real observation, False where
            it is padding (always a run of False before a run of True; the last step is
            always real). Omitted (None): every step is real; it is then filled in.
    """

    positions: np.ndarray
    velocities: np.ndarray
    actions: np.ndarray
    agent_class: np.ndarray
    dt: float = TIME_STEP
    future_positions: np.ndarray | None = None
    future_actions: np.ndarray | None = None
    observed: np.ndarray | None = None

    def __post_init__(self) -> None:
        pos = self.positions
        if pos.ndim != 3 or pos.shape[2] != 2:
            raise ValueError(f"ObservedBatch.positions must be (B, T_obs, 2), got {pos.shape}")
        b, t = pos.shape[:2]
        if self.velocities.shape != (b, t, 2):
            raise ValueError(
                f"ObservedBatch.velocities has shape {self.velocities.shape}, expected {(b, t, 2)}"
            )
        if self.actions.shape != (b, t):
            raise ValueError(
                f"ObservedBatch.actions has shape {self.actions.shape}, expected {(b, t)}"
            )
        if self.agent_class.shape != (b,):
            raise ValueError(
                f"ObservedBatch.agent_class has shape {self.agent_class.shape}, expected {(b,)}"
            )
        if not self.dt > 0:
            raise ValueError(f"ObservedBatch.dt must be > 0 s, got {self.dt}")
        if self.future_positions is not None and (
            self.future_positions.ndim != 3 or self.future_positions.shape[::2] != (b, 2)
        ):
            raise ValueError(
                "ObservedBatch.future_positions must be (B, T_pred, 2), "
                f"got {self.future_positions.shape}"
            )
        if self.future_actions is not None and (
            self.future_actions.ndim != 2 or self.future_actions.shape[0] != b
        ):
            raise ValueError(
                f"ObservedBatch.future_actions must be (B, T_pred), got {self.future_actions.shape}"
            )
        if self.observed is None:
            object.__setattr__(self, "observed", np.ones((b, t), dtype=bool))
        elif self.observed.shape != (b, t) or self.observed.dtype != np.bool_:
            raise ValueError(
                f"ObservedBatch.observed must be a bool array {(b, t)}, got "
                f"{self.observed.dtype} {self.observed.shape}"
            )

    def __len__(self) -> int:
        return len(self.positions)

    @property
    def obs_len(self) -> int:
        """Observed steps T_obs."""
        return self.positions.shape[1]

    @property
    def has_actions(self) -> bool:
        """True when every observed step carries an action label."""
        return bool(np.all(self.actions != NO_ACTION))

    @staticmethod
    def from_tracklets(
        ts: TrackletSet, obs_len: int = OBSERVATION_LENGTH, with_future: bool = False
    ) -> ObservedBatch:
        """The first ``obs_len`` steps of every tracklet (and, with ``with_future``, the rest)."""
        if not 0 < obs_len < ts.length:
            raise DataError(
                f"observation length {obs_len} does not fit tracklets of {ts.length} steps"
            )
        dt = float(np.median(np.diff(ts.times[:, :obs_len], axis=1))) if len(ts) else TIME_STEP
        return ObservedBatch(
            positions=np.asarray(ts.positions[:, :obs_len], dtype=np.float64),
            velocities=np.asarray(ts.velocities[:, :obs_len], dtype=np.float64),
            actions=np.asarray(ts.actions[:, :obs_len], dtype=np.int64),
            agent_class=np.asarray(ts.agent_class, dtype=np.int64),
            dt=dt if dt > 0 else TIME_STEP,
            future_positions=np.asarray(ts.positions[:, obs_len:]) if with_future else None,
            future_actions=np.asarray(ts.actions[:, obs_len:]) if with_future else None,
        )


@dataclass(frozen=True)
class Forecast:
    """A predictor's output for B agents.

    Where a forecast meets an env it must satisfy the contract of
    :mod:`predictors.contract` (T_pred = 12, float32/float64, finite exactly when the
    predictor claims a trajectory, action rows summing to 1 or all zero).

    Attributes:
        positions: (B, T_pred, 2) future positions [m]; NaN when the predictor makes no
            trajectory forecast (``none``, ``act``).
        action_probs: (B, T_pred, 14) probabilities over the global ``ACTIONS`` (zeros
            for actions outside the model's vocabulary; an all-zero row: no label), or
            None when the predictor forecasts no actions.
    """

    positions: np.ndarray
    action_probs: np.ndarray | None = None

    def __post_init__(self) -> None:
        for field, value in (("positions", self.positions), ("action_probs", self.action_probs)):
            if not isinstance(value, np.ndarray) and not (
                field == "action_probs" and value is None
            ):
                raise ForecastContractError(
                    f"Forecast.{field} must be a numpy array, got {type(value).__name__}"
                )
        if self.positions.ndim != 3 or self.positions.shape[2] != 2:
            raise ForecastContractError(
                f"Forecast.positions must be (B, T_pred, 2), got {self.positions.shape}"
            )
        if self.action_probs is not None:
            expected = (*self.positions.shape[:2], N_GLOBAL_ACTIONS)
            if self.action_probs.shape != expected:
                raise ForecastContractError(
                    f"Forecast.action_probs has shape {self.action_probs.shape}, expected {expected}"
                )

    @property
    def actions(self) -> np.ndarray | None:
        """(B, T_pred) most probable global action index, or None."""
        return None if self.action_probs is None else self.action_probs.argmax(axis=-1)


@runtime_checkable
class Predictor(Protocol):
    """Anything that forecasts a batch.

    Attributes:
        name: registry name (``cvm``, ``tf-agent-action``, ...).
        pred_len: predicted steps T_pred.
        predicts_trajectory: False when ``Forecast.positions`` is all NaN (``none``, ``act``).
        predicts_actions: True when ``Forecast.action_probs`` is given.
        needs_actions: the observed actions must be labelled.
        needs_agent_class: the agent class is an input.
        needs_future: the batch must carry the logged future (``oracle``).
    """

    name: str
    pred_len: int
    predicts_trajectory: bool
    predicts_actions: bool
    needs_actions: bool
    needs_agent_class: bool
    needs_future: bool

    def predict(self, batch: ObservedBatch) -> Forecast: ...
