"""A trained transformer behind the :class:`~predictors.protocol.Predictor` protocol.

:class:`TransformerPredictor` encodes an :class:`~predictors.protocol.ObservedBatch`
(scaling, vocabulary lookups), runs the network and decodes the outputs (velocity
integration, action probabilities over the global vocabulary). Inference runs through the
fused forward of :mod:`predictors.inference` — the one forward used everywhere (env,
offline evaluation, cross-validation) — from a snapshot of the torch network's weights
taken at construction; training (:mod:`predictors.training`) uses the torch module.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from predictors import forward_kernels as kernels
from predictors.forecast_memo import ForecastMemo
from predictors.fused_forward import predict_batch
from predictors.inference import NumpyTransformer
from predictors.protocol import N_GLOBAL_ACTIONS, Forecast, ObservedBatch
from predictors.specs import ModelConfig, check_model_data
from predictors.transformer import TrackletTransformer, count_parameters
from thor_sim.data.errors import DataError
from thor_sim.data.model import TIME_STEP, TrackletSet
from thor_sim.data.provenance import RecordingRef
from thor_sim.data.vocab import ACTIONS, AGENT_CLASSES, NO_ACTION, Vocabulary


@dataclass(frozen=True)
class Scaler:
    """Standard scaler: ``(x - mean) / std`` over the last axis."""

    mean: np.ndarray
    std: np.ndarray

    def __post_init__(self) -> None:
        if self.mean.shape != self.std.shape or self.mean.ndim != 1:
            raise ValueError(
                f"Scaler mean/std shapes differ: {self.mean.shape} vs {self.std.shape}"
            )
        if not np.all(self.std > 0):
            raise ValueError(f"Scaler std must be > 0, got {self.std}")

    @staticmethod
    def fit(x: np.ndarray) -> Scaler:
        """Fit on (..., D) data; a constant feature gets std 1."""
        flat = np.asarray(x, dtype=np.float64).reshape(-1, x.shape[-1])
        std = flat.std(axis=0)
        return Scaler(mean=flat.mean(axis=0), std=np.where(std > 1e-8, std, 1.0))

    def transform(self, x: np.ndarray) -> np.ndarray:
        return (x - self.mean) / self.std

    def inverse(self, x: np.ndarray) -> np.ndarray:
        return x * self.std + self.mean

    def to_dict(self) -> dict[str, list[float]]:
        return {"mean": self.mean.tolist(), "std": self.std.tolist()}

    @staticmethod
    def from_dict(d: dict[str, list[float]]) -> Scaler:
        return Scaler(
            mean=np.asarray(d["mean"], dtype=np.float64), std=np.asarray(d["std"], dtype=np.float64)
        )


def future_velocities(positions: np.ndarray, obs_len: int, dt: float) -> np.ndarray:
    """(N, L-obs_len, 2) future per-step velocities [m/s] of tracklets (N, L, 2): the
    differences that integrate from the last observed position back to the logged future."""
    return np.diff(positions[:, obs_len - 1 :], axis=1) / dt


@dataclass(eq=False)
class TransformerPredictor:
    """A trained transformer behind the :class:`~predictors.protocol.Predictor` protocol.

    The network's weights are copied into the fused forward at construction: build a new
    predictor after changing them (training does).

    Attributes:
        network: the torch module (kept in eval mode).
        vocabulary: the actions / agent classes the model was trained on.
        state_scaler: scaler of (x, y, ẋ, ẏ) inputs.
        velocity_scaler: scaler of (ẋ, ẏ) future-velocity outputs.
        dt: sampling period the model was trained at [s].
        metrics: training metrics carried by the checkpoint.
        training_recordings: the recordings it was trained on (names + content hashes),
            or None when unknown (a checkpoint saved before they were recorded).
        memo: the exact memo of per-person outputs :meth:`predict` reuses
            (:class:`~predictors.forecast_memo.ForecastMemo`; set to None to compute every
            row); not a constructor argument, empty in a copy sent to another process.
    """

    network: TrackletTransformer
    vocabulary: Vocabulary
    state_scaler: Scaler
    velocity_scaler: Scaler
    dt: float = TIME_STEP
    metrics: dict[str, Any] = field(default_factory=dict)
    training_recordings: tuple[RecordingRef, ...] | None = None
    memo: ForecastMemo | None = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self.network.eval()
        cfg = self.network.config
        if (cfg.n_actions, cfg.n_agent_classes) != (
            self.vocabulary.n_actions,
            self.vocabulary.n_agent_classes,
        ):
            raise DataError(
                f"model sizes ({cfg.n_actions} actions, {cfg.n_agent_classes} classes) do not "
                f"match the vocabulary ({self.vocabulary.n_actions}, "
                f"{self.vocabulary.n_agent_classes})"
            )
        # (global action - NO_ACTION) → local index; NO_ACTION → the "unknown" token
        # n_actions, actions outside the vocabulary → -1.
        self._action_lookup = np.array([cfg.n_actions, *self.vocabulary.action_lookup()])
        self._class_lookup = np.array(self.vocabulary.class_lookup())
        self._global_actions = np.array(self.vocabulary.global_actions())
        self._state_mean = self.state_scaler.mean.astype(np.float32)
        self._state_inv_std = (1.0 / self.state_scaler.std).astype(np.float32)
        self._vel_mean = self.velocity_scaler.mean
        self._vel_std = self.velocity_scaler.std
        self._forward = NumpyTransformer.from_module(self.network)
        # what predict() reads at every call, looked up once
        spec = cfg.spec
        self._encoding = (
            self._state_mean,
            self._state_inv_std,
            self._action_lookup,
            self._class_lookup,
            NO_ACTION,
            spec.uses_actions,
            spec.uses_agent_class,
        )
        self._sizes = (cfg.obs_len, cfg.pred_len, cfg.n_actions, cfg.n_heads)
        self._heads = (spec.predicts_trajectory, spec.predicts_actions)
        self.memo = ForecastMemo(
            cfg.obs_len,
            cfg.pred_len if spec.predicts_trajectory else 0,
            cfg.pred_len * cfg.n_actions if spec.predicts_actions else 0,
        )

    # protocol attributes
    @property
    def config(self) -> ModelConfig:
        return self.network.config

    @property
    def name(self) -> str:
        return self.config.name

    @property
    def pred_len(self) -> int:
        return self.config.pred_len

    @property
    def obs_len(self) -> int:
        return self.config.obs_len

    @property
    def predicts_trajectory(self) -> bool:
        return self.config.spec.predicts_trajectory

    @property
    def predicts_actions(self) -> bool:
        return self.config.spec.predicts_actions

    @property
    def needs_actions(self) -> bool:
        return self.config.spec.uses_actions

    @property
    def needs_agent_class(self) -> bool:
        return self.config.spec.uses_agent_class

    @property
    def needs_future(self) -> bool:
        return False

    @property
    def n_params(self) -> int:
        return count_parameters(self.network)

    def encode(
        self,
        positions: np.ndarray,
        velocities: np.ndarray,
        actions: np.ndarray,
        agent_class: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Scaled state (B, T, 4) float32, local actions (B, T) int64, local classes (B,) int64.

        The first step's velocity is replaced by the second's (tracklets hold 0 there).
        Observed ``NO_ACTION`` steps become the "unknown" token; an action or class outside
        the vocabulary, or an index that is no global action or class, raises
        :class:`DataError`.
        """
        state = np.concatenate([positions, velocities], axis=-1).astype(np.float32)
        # Tracklets carry velocity 0 at their first step while a live track has a real one:
        # the model sees the second step's velocity there in both cases.
        state[:, 0, 2:] = state[:, 1, 2:]
        state -= self._state_mean
        state *= self._state_inv_std
        actions, agent_class = np.asarray(actions), np.asarray(agent_class)
        outside = (actions < NO_ACTION) | (actions >= len(ACTIONS))
        if np.any(outside):
            raise DataError(
                f"{self.name}: observed action indices {sorted(set(actions[outside].tolist()))} "
                f"are not global action indices (0..{len(ACTIONS) - 1}, or {NO_ACTION} for none)"
            )
        if np.any((agent_class < 0) | (agent_class >= len(AGENT_CLASSES))):
            bad = agent_class[(agent_class < 0) | (agent_class >= len(AGENT_CLASSES))]
            raise DataError(
                f"{self.name}: agent class indices {sorted(set(bad.tolist()))} are not global "
                f"class indices (0..{len(AGENT_CLASSES) - 1})"
            )
        local_actions = self._action_lookup[actions - NO_ACTION]
        if self.needs_actions and np.any(local_actions < 0):
            bad = sorted({ACTIONS[a] for a in np.unique(actions[local_actions < 0])})
            raise DataError(
                f"{self.name}: observed actions {bad} are outside the model vocabulary "
                f"{list(self.vocabulary.actions)}"
            )
        local_classes = self._class_lookup[agent_class]
        if self.needs_agent_class and np.any(local_classes < 0):
            bad = sorted({AGENT_CLASSES[c] for c in np.unique(agent_class[local_classes < 0])})
            raise DataError(
                f"{self.name}: agent classes {bad} are outside the model vocabulary "
                f"{list(self.vocabulary.agent_classes)}"
            )
        return state, np.maximum(local_actions, 0), np.maximum(local_classes, 0)

    def check_data(self, ts: TrackletSet) -> None:
        """Refuse tracklets whose length, action labels or vocabulary do not fit the model."""
        try:
            check_model_data(self.name, ts, self.vocabulary, self.obs_len, self.pred_len)
        except DataError as exc:
            raise DataError(f"checkpoint does not match the data: {exc}") from None

    def _check(self, batch: ObservedBatch) -> None:
        if batch.obs_len != self.obs_len:
            raise DataError(
                f"{self.name} observes {self.obs_len} steps, the batch holds {batch.obs_len}"
            )
        if abs(batch.dt - self.dt) > 1e-6:
            raise DataError(
                f"{self.name} was trained at dt={self.dt} s, the batch has {batch.dt} s"
            )
        if self.needs_actions and not batch.has_actions:
            raise DataError(
                f"{self.name} needs observed action labels; the batch has NO_ACTION steps"
            )

    def _decode(
        self, batch: ObservedBatch, velocities: np.ndarray | None, probs: np.ndarray | None
    ) -> Forecast:
        """Scaled velocities (B, P, 2) → positions [m]; local probs → global (B, P, 14)."""
        b = len(batch)
        if velocities is not None:
            # last[:, None] + cumsum(v * std + mean, axis=1) * dt, compiled
            positions = np.empty((b, self.pred_len, 2))
            kernels.integrate_velocities(
                velocities,
                self._vel_std,
                self._vel_mean,
                batch.positions[:, -1],
                self.dt,
                positions,
            )
        else:
            positions = np.full((b, self.pred_len, 2), np.nan)
        action_probs = None if probs is None else self._global_probs(probs)
        return Forecast(positions=positions, action_probs=action_probs)

    def predict(self, batch: ObservedBatch) -> Forecast:
        """Forecast (B, P, 2) positions [m] (NaN for ``act``) and (B, P, 14) action
        probabilities for the action models, through the fused forward.

        A batch that needs no error message goes through one compiled call (encoding,
        forward, velocity integration: :func:`~predictors.fused_forward.predict_batch`);
        any other through the same steps one by one, which raise the errors. Both give
        the same bits. Rows whose inputs :attr:`memo` has seen bit for bit are copied
        from it instead of computed (the same bits: a row never depends on the others)."""
        obs_len, pred_len, n_actions, heads = self._sizes
        trajectory, action_head = self._heads
        if batch.positions.shape[1] == obs_len and abs(batch.dt - self.dt) <= 1e-6:
            b = len(batch.agent_class)
            future = np.empty((b, pred_len if trajectory else 0, 2))
            logits = np.empty((b, pred_len * n_actions if action_head else 0), np.float32)
            args = (
                batch.positions,
                batch.velocities,
                batch.actions,
                batch.agent_class,
                self._encoding,
                self._vel_std,
                self._vel_mean,
                self.dt,
                future,
                logits,
            )
            memo = self.memo
            done = None if memo is None else memo.predict(self._forward.packed, heads, *args)
            if done is None:
                done = predict_batch(*self._forward.packed, heads, *args)
            if done:
                if not trajectory:
                    future = np.full((b, pred_len, 2), np.nan)
                probs = None
                if action_head:
                    probs = self._global_probs(
                        NumpyTransformer.softmax(logits.reshape(b, pred_len, n_actions))
                    )
                return Forecast(positions=future, action_probs=probs)
        velocities, logits = self._forward.forward(*self._encode_checked(batch))
        probs = None if logits is None else NumpyTransformer.softmax(logits)
        return self._decode(batch, velocities, probs)

    def _global_probs(self, probs: np.ndarray) -> np.ndarray:
        """Local probabilities (B, P, A) → (B, P, 14) over the global actions."""
        action_probs = np.zeros((*probs.shape[:2], N_GLOBAL_ACTIONS))
        action_probs[..., self._global_actions] = probs
        return action_probs

    def _encode_checked(self, batch: ObservedBatch) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`_check`, then :meth:`encode`: one compiled pass when the batch needs no
        error message (bit-identical to the numpy code, which runs otherwise)."""
        if batch.obs_len == self.obs_len and abs(batch.dt - self.dt) <= 1e-6:
            b, t = batch.actions.shape
            state = np.empty((b, t, 4), np.float32)
            actions = np.empty((b, t), np.int64)
            classes = np.empty(b, np.int64)
            complete = kernels.encode_batch(
                batch.positions,
                batch.velocities,
                batch.actions,
                batch.agent_class,
                self._state_mean,
                self._state_inv_std,
                self._action_lookup,
                self._class_lookup,
                NO_ACTION,
                self.needs_actions,
                self.needs_agent_class,
                state,
                actions,
                classes,
            )
            if complete:
                return state, actions, classes
        self._check(batch)
        return self.encode(batch.positions, batch.velocities, batch.actions, batch.agent_class)

    def predict_torch(self, batch: ObservedBatch) -> Forecast:
        """The same forecast through the torch module: the reference :meth:`predict` is
        checked against (to 1e-5). Not used for forecasts anywhere else."""
        import torch

        self._check(batch)
        state, actions, classes = self.encode(
            batch.positions, batch.velocities, batch.actions, batch.agent_class
        )
        with torch.inference_mode():
            velocities, logits = self.network(
                torch.from_numpy(state), torch.from_numpy(actions), torch.from_numpy(classes)
            )
            probs = None if logits is None else torch.softmax(logits, dim=-1).numpy()
            vel = None if velocities is None else velocities.numpy()
        return self._decode(batch, vel, probs)
