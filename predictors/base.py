"""The predictor protocol: :class:`ObservedBatch` in, :class:`Forecast` out, plus the registry.

Every predictor — constant-velocity baselines, the transformer family, ``oracle`` and
``none`` — answers ``predict(batch) -> Forecast`` for a whole batch in one call. The same
object serves offline evaluation and the simulator.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final, Protocol, runtime_checkable

import numpy as np

from thor_sim.data.errors import DataError
from thor_sim.data.model import OBSERVATION_LENGTH, PREDICTION_LENGTH, TIME_STEP, TrackletSet
from thor_sim.data.vocab import ACTIONS, NO_ACTION

N_GLOBAL_ACTIONS: Final[int] = len(ACTIONS)


@dataclass(frozen=True)
class ObservedBatch:
    """B observed tracklets, the input of every predictor.

    Attributes:
        positions: (B, T_obs, 2) [m].
        velocities: (B, T_obs, 2) [m/s].
        actions: (B, T_obs) int, global ``ACTIONS`` index or ``NO_ACTION`` (-1).
        agent_class: (B,) int, global ``AGENT_CLASSES`` index.
        dt: sampling period [s].
        future_positions: (B, T_pred, 2) logged future [m]; only the ``oracle`` reads it.
        future_actions: (B, T_pred) logged future actions (global index or ``NO_ACTION``);
            only the ``oracle`` reads it.
    """

    positions: np.ndarray
    velocities: np.ndarray
    actions: np.ndarray
    agent_class: np.ndarray
    dt: float = TIME_STEP
    future_positions: np.ndarray | None = None
    future_actions: np.ndarray | None = None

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

    Attributes:
        positions: (B, T_pred, 2) future positions [m]; NaN when the predictor makes no
            trajectory forecast (``none``, ``act``).
        action_probs: (B, T_pred, 14) probabilities over the global ``ACTIONS`` (zeros
            for actions outside the model's vocabulary), or None when the predictor
            forecasts no actions.
    """

    positions: np.ndarray
    action_probs: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.positions.ndim != 3 or self.positions.shape[2] != 2:
            raise ValueError(
                f"Forecast.positions must be (B, T_pred, 2), got {self.positions.shape}"
            )
        if self.action_probs is not None:
            expected = (*self.positions.shape[:2], N_GLOBAL_ACTIONS)
            if self.action_probs.shape != expected:
                raise ValueError(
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


# --------------------------------------------------------------------------- registry
@dataclass(frozen=True)
class NoPredictor:
    """``none``: no forecast at all — positions are NaN (the env masks them out)."""

    pred_len: int = PREDICTION_LENGTH
    name: str = "none"
    predicts_trajectory: bool = False
    predicts_actions: bool = False
    needs_actions: bool = False
    needs_agent_class: bool = False
    needs_future: bool = False

    def __post_init__(self) -> None:
        if self.pred_len < 1:
            raise ValueError(f"pred_len must be >= 1, got {self.pred_len}")

    def predict(self, batch: ObservedBatch) -> Forecast:
        """(B, pred_len, 2) NaN positions, no actions."""
        return Forecast(positions=np.full((len(batch), self.pred_len, 2), np.nan))


@dataclass(frozen=True)
class OraclePredictor:
    """``oracle``: the logged future, with one-hot action probabilities when given.

    Future steps without a label (``NO_ACTION``) get an all-zero probability row.
    """

    pred_len: int = PREDICTION_LENGTH
    name: str = "oracle"
    predicts_trajectory: bool = True
    predicts_actions: bool = True
    needs_actions: bool = False
    needs_agent_class: bool = False
    needs_future: bool = True

    def __post_init__(self) -> None:
        if self.pred_len < 1:
            raise ValueError(f"pred_len must be >= 1, got {self.pred_len}")

    def predict(self, batch: ObservedBatch) -> Forecast:
        """The first ``pred_len`` logged future steps of ``batch``."""
        if batch.future_positions is None:
            raise ValueError("the oracle predictor needs ObservedBatch.future_positions")
        if batch.future_positions.shape[1] < self.pred_len:
            raise ValueError(
                f"the oracle needs {self.pred_len} future steps, "
                f"the batch holds {batch.future_positions.shape[1]}"
            )
        positions = np.array(batch.future_positions[:, : self.pred_len], dtype=np.float64)
        probs = None
        if batch.future_actions is not None:
            future = np.asarray(batch.future_actions[:, : self.pred_len])
            probs = np.zeros((*future.shape, N_GLOBAL_ACTIONS))
            b, t = np.nonzero(future != NO_ACTION)
            probs[b, t, future[b, t]] = 1.0
        return Forecast(positions=positions, action_probs=probs)


def _cvm_factory(kind: str) -> Callable[..., Predictor]:
    def make(**kwargs: Any) -> Predictor:
        from predictors.cvm import ConstantVelocityPredictor

        return ConstantVelocityPredictor(mode=kind, **kwargs)

    return make


BUILTIN_PREDICTORS: Final[dict[str, Callable[..., Predictor]]] = {
    "cvm": _cvm_factory("last"),
    "cvm-mean": _cvm_factory("mean"),
    "cvm-gauss": _cvm_factory("gauss"),
    "oracle": OraclePredictor,
    "none": NoPredictor,
}
"""Predictors that need no training, by registry name."""


def trained_model_names() -> list[str]:
    """Registry names of the trainable transformer models (the paper's 8)."""
    from predictors.transformer import MODEL_SPECS

    return list(MODEL_SPECS)


def available_predictors() -> list[str]:
    """Every registry name: the untrained baselines, then the trainable models."""
    return [*BUILTIN_PREDICTORS, *trained_model_names()]


def get_predictor(spec: str | Path | Predictor, **kwargs: Any) -> Predictor:
    """Resolve a predictor.

    Args:
        spec: a Predictor (returned as is), a registry name, or a checkpoint path. A
            trainable model's name without a path loads its default checkpoint for the
            built-in data (training it once when missing, see :mod:`predictors.defaults`).
        kwargs: constructor arguments of untrained predictors (e.g. ``sigma`` for
            ``cvm-gauss``, ``pred_len``).
    """
    if isinstance(spec, Predictor) and not isinstance(spec, str | Path):
        return spec
    text = str(spec)
    if text in BUILTIN_PREDICTORS:
        return BUILTIN_PREDICTORS[text](**kwargs)
    from predictors.checkpoint import load_predictor

    if text in trained_model_names():
        if kwargs:
            raise ValueError(f"trained model {text!r} takes no keyword arguments, got {kwargs}")
        from predictors.defaults import default_checkpoint

        return load_predictor(default_checkpoint(text))
    path = Path(text)
    if path.suffix in (".pt", ".pth") or path.exists():
        return load_predictor(path)
    raise DataError(
        f"unknown predictor {text!r}; expected a checkpoint path or one of {available_predictors()}"
    )
