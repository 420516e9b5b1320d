"""The paper's transformer family: ``tf*`` trajectory models, ``act`` and ``mtl-*``.

Architecture: per input step the state (x, y, ẋ, ẏ), standard-scaled,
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

import torch
from torch import nn

from predictors.specs import MODEL_SPECS, PAPER_PARAMS, STATE_DIM, ModelConfig, ModelSpec

__all__ = [
    "MODEL_SPECS",
    "PAPER_PARAMS",
    "STATE_DIM",
    "ModelConfig",
    "ModelSpec",
    "TrackletTransformer",
    "count_parameters",
    "parameter_count",
    "sinusoidal_positions",
]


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
