"""Untrained baselines (numpy; the plain ``cvm`` extrapolation compiled with numba): ``none``, ``oracle`` and the constant-velocity family.

``none`` forecasts nothing (NaN positions); ``oracle`` returns the logged future. The
constant-velocity models (``cvm``, ``cvm-mean``, ``cvm-gauss``) each extrapolate one
per-step displacement ``d`` from the last observed position:
``p[T_obs + k] = p[T_obs - 1] + (k + 1) * d`` for k = 0..T_pred-1. The displacement is

* ``last``: the last observed displacement ``p[-1] - p[-2]``;
* ``mean``: the mean displacement over the observation ``(p[-1] - p[0]) / (T_obs - 1)``;
* ``gauss``: a Gaussian-weighted mean of the observed displacements, the weight of the
  displacement ``j`` steps before the most recent one being ``exp(-j² / (2 σ²))``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final

import numpy as np
from numba import njit

from predictors.protocol import N_GLOBAL_ACTIONS, Forecast, ObservedBatch
from thor_sim.data.model import PREDICTION_LENGTH
from thor_sim.data.vocab import NO_ACTION

CVM_NAMES: Final[dict[str, str]] = {"last": "cvm", "mean": "cvm-mean", "gauss": "cvm-gauss"}


def gaussian_weights(n_displacements: int, sigma: float) -> np.ndarray:
    """(n,) weights of the displacements oldest→newest, summing to 1; newest weighs most."""
    age = np.arange(n_displacements - 1, -1, -1, dtype=np.float64)
    w = np.exp(-(age**2) / (2.0 * sigma**2))
    return w / w.sum()


@njit(cache=True)
def _extrapolate_last(positions: np.ndarray, pred_len: int) -> np.ndarray:
    """``p[-1] + k * (p[-1] - p[-2])`` for k = 1..pred_len: (B, pred_len, 2) [m] from
    observed positions (B, T_obs >= 2, 2), the same arithmetic as the numpy form."""
    b, t = positions.shape[0], positions.shape[1]
    out = np.empty((b, pred_len, 2))
    for i in range(b):
        for axis in range(2):
            last = positions[i, t - 1, axis]
            step = last - positions[i, t - 2, axis]
            for k in range(pred_len):
                out[i, k, axis] = last + (k + 1.0) * step
    return out


@dataclass(frozen=True)
class ConstantVelocityPredictor:
    """Constant-velocity extrapolation.

    Args:
        mode: ``last``, ``mean`` or ``gauss``.
        sigma: Gaussian width [steps] for ``gauss``.
        pred_len: predicted steps.
    """

    mode: str = "last"
    sigma: float = 2.0
    pred_len: int = PREDICTION_LENGTH
    predicts_trajectory: bool = True
    predicts_actions: bool = False
    needs_actions: bool = False
    needs_agent_class: bool = False
    needs_future: bool = False

    def __post_init__(self) -> None:
        if self.mode not in CVM_NAMES:
            raise ValueError(f"cvm mode must be one of {list(CVM_NAMES)}, got {self.mode!r}")
        if not self.sigma > 0:
            raise ValueError(f"cvm sigma must be > 0 steps, got {self.sigma}")
        if self.pred_len < 1:
            raise ValueError(f"pred_len must be >= 1, got {self.pred_len}")

    @property
    def name(self) -> str:
        return CVM_NAMES[self.mode]

    def displacement(self, positions: np.ndarray) -> np.ndarray:
        """(B, 2) per-step displacement [m] from observed positions (B, T_obs, 2)."""
        if positions.shape[1] < 2:
            raise ValueError("constant-velocity prediction needs at least 2 observed steps")
        if self.mode == "last":
            return positions[:, -1] - positions[:, -2]
        if self.mode == "mean":
            return (positions[:, -1] - positions[:, 0]) / (positions.shape[1] - 1)
        steps = np.diff(positions, axis=1)
        return np.einsum("btd,t->bd", steps, gaussian_weights(steps.shape[1], self.sigma))

    def predict(self, batch: ObservedBatch) -> Forecast:
        """(B, pred_len, 2) extrapolated positions [m]; no actions."""
        if self.mode == "last" and batch.positions.shape[1] >= 2:
            return Forecast(positions=_extrapolate_last(batch.positions, self.pred_len))
        d = self.displacement(batch.positions)
        k = np.arange(1, self.pred_len + 1, dtype=np.float64)
        return Forecast(positions=batch.positions[:, -1, None, :] + k[None, :, None] * d[:, None])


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
