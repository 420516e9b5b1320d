"""The paper's transformer family: ``tf*`` trajectory models, ``act`` and ``mtl-*``.

Architecture (DESIGN.md §3): per input step the state (x, y, ẋ, ẏ), standard-scaled,
[+ an 8-d action embedding for ``*-action``] → input MLP (in → 16 → ReLU → 64) →
+ sinusoidal positions → one TransformerEncoder layer (d_model 64, 4 heads,
feed-forward 128, dropout 0.1) → mean-pool over time [+ a 16-d agent-class embedding
concatenated for ``*-agent``] → decoders, each a 2-layer MLP (→ 34 → ReLU → out):

* trajectory decoder → 12 future velocities (standard-scaled), integrated from the last
  observed position;
* action decoder → 12 × |A| logits.

``act`` is the action-only baseline: the inputs of ``mtl-agent-action`` with only the
action decoder. The action embedding has one extra row for "unknown" (``NO_ACTION``).
With 5 classes and 10 actions the parameter counts are within 3% of the paper's.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any, Final

import numpy as np
import torch
from torch import nn

from predictors.base import N_GLOBAL_ACTIONS, Forecast, ObservedBatch
from thor_sim.data.errors import DataError
from thor_sim.data.model import OBSERVATION_LENGTH, PREDICTION_LENGTH, TIME_STEP
from thor_sim.data.vocab import ACTIONS, AGENT_CLASSES, NO_ACTION, Vocabulary


@dataclass(frozen=True)
class ModelSpec:
    """Which inputs and heads a model has."""

    uses_agent_class: bool
    uses_actions: bool
    predicts_trajectory: bool
    predicts_actions: bool


MODEL_SPECS: Final[dict[str, ModelSpec]] = {
    "tf": ModelSpec(False, False, True, False),
    "tf-agent": ModelSpec(True, False, True, False),
    "tf-action": ModelSpec(False, True, True, False),
    "tf-agent-action": ModelSpec(True, True, True, False),
    "act": ModelSpec(True, True, False, True),
    "mtl-agent": ModelSpec(True, False, True, True),
    "mtl-action": ModelSpec(False, True, True, True),
    "mtl-agent-action": ModelSpec(True, True, True, True),
}
"""The paper's eight models (Tables I and II), by registry name."""

PAPER_PARAMS: Final[dict[str, int]] = {
    "tf": 36_700,
    "tf-agent": 38_100,
    "tf-action": 37_300,
    "tf-agent-action": 38_700,
    "act": 42_600,
    "mtl-agent": 46_300,
    "mtl-action": 43_300,
    "mtl-agent-action": 46_800,
}
"""Parameter counts reported in the paper (5 classes, 10 actions)."""

STATE_DIM: Final[int] = 4  # (x, y, ẋ, ẏ)


@dataclass(frozen=True)
class ModelConfig:
    """Sizes of one transformer model; ``name`` is a key of :data:`MODEL_SPECS`."""

    name: str
    n_actions: int = 10
    n_agent_classes: int = 5
    obs_len: int = OBSERVATION_LENGTH
    pred_len: int = PREDICTION_LENGTH
    d_model: int = 64
    n_heads: int = 4
    ff_dim: int = 128
    n_layers: int = 1
    dropout: float = 0.1
    input_hidden: int = 16
    decoder_hidden: int = 34
    action_embed_dim: int = 8
    agent_embed_dim: int = 16

    def __post_init__(self) -> None:
        if self.name not in MODEL_SPECS:
            raise ValueError(f"unknown model {self.name!r}; expected one of {list(MODEL_SPECS)}")
        for f in ("n_actions", "n_agent_classes", "obs_len", "pred_len", "d_model", "n_heads",
                  "ff_dim", "n_layers", "input_hidden", "decoder_hidden", "action_embed_dim",
                  "agent_embed_dim"):  # fmt: skip
            if getattr(self, f) < 1:
                raise ValueError(f"ModelConfig.{f} must be >= 1, got {getattr(self, f)}")
        if self.obs_len < 2:
            raise ValueError(f"ModelConfig.obs_len must be >= 2, got {self.obs_len}")
        if self.d_model % self.n_heads:
            raise ValueError(f"d_model {self.d_model} is not divisible by n_heads {self.n_heads}")
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError(f"dropout must be in [0, 1), got {self.dropout}")

    @property
    def spec(self) -> ModelSpec:
        return MODEL_SPECS[self.name]

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @staticmethod
    def from_dict(d: dict[str, Any]) -> ModelConfig:
        return ModelConfig(**d)


def sinusoidal_positions(length: int, d_model: int) -> torch.Tensor:
    """(length, d_model) fixed sinusoidal position encoding (Vaswani et al.)."""
    pos = torch.arange(length, dtype=torch.float32)[:, None]
    div = torch.exp(torch.arange(0, d_model, 2, dtype=torch.float32) * (-math.log(1e4) / d_model))
    pe = torch.zeros(length, d_model)
    pe[:, 0::2] = torch.sin(pos * div)
    pe[:, 1::2] = torch.cos(pos * div)[:, : d_model // 2]
    return pe


def _mlp(d_in: int, hidden: int, d_out: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(d_in, hidden), nn.ReLU(), nn.Linear(hidden, d_out))


class TrackletTransformer(nn.Module):
    """The network; inputs are already scaled/encoded (see :class:`TransformerPredictor`)."""

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        self.config = config
        spec = config.spec
        in_dim = STATE_DIM + (config.action_embed_dim if spec.uses_actions else 0)
        self.action_embedding = (
            nn.Embedding(config.n_actions + 1, config.action_embed_dim)
            if spec.uses_actions
            else None
        )
        self.input_mlp = _mlp(in_dim, config.input_hidden, config.d_model)
        self.register_buffer(
            "positional", sinusoidal_positions(config.obs_len, config.d_model), persistent=False
        )
        layer = nn.TransformerEncoderLayer(
            config.d_model,
            config.n_heads,
            dim_feedforward=config.ff_dim,
            dropout=config.dropout,
            batch_first=True,
        )
        self.encoder = nn.TransformerEncoder(layer, config.n_layers, enable_nested_tensor=False)
        self.agent_embedding = (
            nn.Embedding(config.n_agent_classes, config.agent_embed_dim)
            if spec.uses_agent_class
            else None
        )
        context = config.d_model + (config.agent_embed_dim if spec.uses_agent_class else 0)
        self.trajectory_decoder = (
            _mlp(context, config.decoder_hidden, config.pred_len * 2)
            if spec.predicts_trajectory
            else None
        )
        self.action_decoder = (
            _mlp(context, config.decoder_hidden, config.pred_len * config.n_actions)
            if spec.predicts_actions
            else None
        )

    def forward(
        self, state: torch.Tensor, actions: torch.Tensor, agent_class: torch.Tensor
    ) -> tuple[torch.Tensor | None, torch.Tensor | None]:
        """Scaled state (B, T, 4), local actions (B, T) with ``n_actions`` = unknown, local
        class (B,) → scaled future velocities (B, P, 2) and action logits (B, P, A)."""
        x = state
        if self.action_embedding is not None:
            x = torch.cat([x, self.action_embedding(actions)], dim=-1)
        h = self.encoder(self.input_mlp(x) + self.positional).mean(dim=1)
        if self.agent_embedding is not None:
            h = torch.cat([h, self.agent_embedding(agent_class)], dim=-1)
        b, p = h.shape[0], self.config.pred_len
        velocities = (
            self.trajectory_decoder(h).view(b, p, 2)
            if self.trajectory_decoder is not None
            else None
        )
        logits = (
            self.action_decoder(h).view(b, p, self.config.n_actions)
            if self.action_decoder is not None
            else None
        )
        return velocities, logits


def count_parameters(module: nn.Module) -> int:
    """Number of trainable parameters."""
    return sum(p.numel() for p in module.parameters() if p.requires_grad)


def parameter_count(name: str, n_actions: int = 10, n_agent_classes: int = 5) -> int:
    """Trainable parameters of model ``name`` for the given vocabulary sizes."""
    return count_parameters(
        TrackletTransformer(
            ModelConfig(name=name, n_actions=n_actions, n_agent_classes=n_agent_classes)
        )
    )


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
        return Scaler(mean=np.asarray(d["mean"], dtype=np.float64),
                      std=np.asarray(d["std"], dtype=np.float64))  # fmt: skip


def future_velocities(positions: np.ndarray, obs_len: int, dt: float) -> np.ndarray:
    """(N, L-obs_len, 2) future per-step velocities [m/s] of tracklets (N, L, 2): the
    differences that integrate from the last observed position back to the logged future."""
    return np.diff(positions[:, obs_len - 1 :], axis=1) / dt


@dataclass(eq=False)
class TransformerPredictor:
    """A trained transformer behind the :class:`~predictors.base.Predictor` protocol.

    Attributes:
        network: the torch module (kept in eval mode).
        vocabulary: the actions / agent classes the model was trained on.
        state_scaler: scaler of (x, y, ẋ, ẏ) inputs.
        velocity_scaler: scaler of (ẋ, ẏ) future-velocity outputs.
        dt: sampling period the model was trained at [s].
        metrics: training metrics carried by the checkpoint.
    """

    network: TrackletTransformer
    vocabulary: Vocabulary
    state_scaler: Scaler
    velocity_scaler: Scaler
    dt: float = TIME_STEP
    metrics: dict[str, Any] = field(default_factory=dict)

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
        self, positions: np.ndarray, velocities: np.ndarray, actions: np.ndarray,
        agent_class: np.ndarray,
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:  # fmt: skip
        """Scaled state (B, T, 4) float32, local actions (B, T), local classes (B,) tensors.

        The first step's velocity is replaced by the second's (tracklets hold 0 there).
        Observed ``NO_ACTION`` steps become the "unknown" token; an action or class outside
        the vocabulary raises :class:`DataError`.
        """
        state = np.concatenate([positions, velocities], axis=-1).astype(np.float32)
        # Tracklets carry velocity 0 at their first step while a live track has a real one:
        # the model sees the second step's velocity there in both cases.
        state[:, 0, 2:] = state[:, 1, 2:]
        state -= self._state_mean
        state *= self._state_inv_std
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
        return (
            torch.from_numpy(state),
            torch.from_numpy(np.maximum(local_actions, 0)),
            torch.from_numpy(np.maximum(local_classes, 0)),
        )

    def predict(self, batch: ObservedBatch) -> Forecast:
        """Forecast (B, P, 2) positions [m] (NaN for ``act``) and (B, P, 14) action
        probabilities for the action models."""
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
        b = len(batch)
        state, actions, classes = self.encode(
            batch.positions, batch.velocities, batch.actions, batch.agent_class
        )
        with torch.inference_mode():
            velocities, logits = self.network(state, actions, classes)
            probs = torch.softmax(logits, dim=-1).numpy() if logits is not None else None
        if velocities is not None:
            vel = velocities.numpy().astype(np.float64) * self._vel_std + self._vel_mean
            positions = batch.positions[:, -1, None, :] + np.cumsum(vel, axis=1) * self.dt
        else:
            positions = np.full((b, self.pred_len, 2), np.nan)
        action_probs = None
        if probs is not None:
            action_probs = np.zeros((b, self.pred_len, N_GLOBAL_ACTIONS))
            action_probs[..., self._global_actions] = probs
        return Forecast(positions=positions, action_probs=action_probs)
