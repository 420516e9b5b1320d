"""The numpy forward of :class:`~predictors.transformer.TrackletTransformer` (eval mode).

It computes what the torch module computes in eval mode (dropout off), in float32, from a
snapshot of the module's weights, without torch's per-call overhead: a forecast for a
batch of ≤ 16 people costs a few tens of microseconds instead of ~0.3 ms or more. The
test suite checks it against the torch forward to 1e-5 for every model kind. It is the
forward used for every forecast (:class:`~predictors.learned.TransformerPredictor`), so
the env, offline evaluation and cross-validation share one implementation.

Encoder layers are post-norm (``norm_first=False``) with ReLU feed-forward, as built by
``nn.TransformerEncoderLayer``'s defaults; :meth:`NumpyTransformer.from_module` refuses a
module whose layers are configured otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from predictors.specs import ModelConfig

if TYPE_CHECKING:
    from predictors.transformer import TrackletTransformer

Linear = tuple[np.ndarray, np.ndarray]
"""(W^T (in, out), b (out,)) float32."""


@dataclass(frozen=True)
class EncoderLayerWeights:
    """One post-norm encoder layer: self-attention, then a ReLU feed-forward."""

    in_proj: Linear  # (d, 3d), (3d,)
    out_proj: Linear  # (d, d), (d,)
    norm1: Linear  # gain (d,), bias (d,)
    linear1: Linear  # (d, ff), (ff,)
    linear2: Linear  # (ff, d), (d,)
    norm2: Linear  # gain (d,), bias (d,)
    eps1: float
    eps2: float


def _linear(x: np.ndarray, layer: Linear) -> np.ndarray:
    return x @ layer[0] + layer[1]


def _mlp(x: np.ndarray, first: Linear, second: Linear) -> np.ndarray:
    return _linear(np.maximum(_linear(x, first), 0.0), second)


def _layer_norm(x: np.ndarray, norm: Linear, eps: float) -> np.ndarray:
    mean = x.mean(axis=-1, keepdims=True)
    centred = x - mean
    var = np.mean(centred * centred, axis=-1, keepdims=True)
    return centred / np.sqrt(var + np.float32(eps)) * norm[0] + norm[1]


def _softmax(x: np.ndarray) -> np.ndarray:
    e = np.exp(x - x.max(axis=-1, keepdims=True))
    return e / e.sum(axis=-1, keepdims=True)


@dataclass(frozen=True)
class NumpyTransformer:
    """Eval-mode forward of a :class:`~predictors.transformer.TrackletTransformer`.

    Attributes:
        config: the model's sizes.
        action_embedding: (n_actions + 1, E_a) float32, or None.
        input_mlp: the two linear layers of the input MLP.
        positional: (T_obs, d_model) float32 position encoding.
        layers: the encoder layers.
        agent_embedding: (n_agent_classes, E_c) float32, or None.
        trajectory_decoder / action_decoder: the two linear layers of each decoder, or None.
    """

    config: ModelConfig
    action_embedding: np.ndarray | None
    input_mlp: tuple[Linear, Linear]
    positional: np.ndarray
    layers: tuple[EncoderLayerWeights, ...]
    agent_embedding: np.ndarray | None
    trajectory_decoder: tuple[Linear, Linear] | None
    action_decoder: tuple[Linear, Linear] | None

    @staticmethod
    def from_module(module: TrackletTransformer) -> NumpyTransformer:
        """Snapshot (copy) the weights of ``module``; later changes to it are not seen."""

        def array(tensor: object) -> np.ndarray:
            return np.array(tensor.detach().cpu().numpy(), dtype=np.float32)  # type: ignore[attr-defined]

        def linear(lin: object) -> Linear:
            return (np.ascontiguousarray(array(lin.weight).T), array(lin.bias))  # type: ignore[attr-defined]

        def mlp(seq: object) -> tuple[Linear, Linear] | None:
            return None if seq is None else (linear(seq[0]), linear(seq[2]))  # type: ignore[index]

        layers = []
        for layer in module.encoder.layers:
            if layer.norm_first or layer.activation_relu_or_gelu != 1:
                raise ValueError("the numpy forward supports post-norm ReLU encoder layers only")
            attn = layer.self_attn
            layers.append(
                EncoderLayerWeights(
                    in_proj=(
                        np.ascontiguousarray(array(attn.in_proj_weight).T),
                        array(attn.in_proj_bias),
                    ),
                    out_proj=linear(attn.out_proj),
                    norm1=(array(layer.norm1.weight), array(layer.norm1.bias)),
                    linear1=linear(layer.linear1),
                    linear2=linear(layer.linear2),
                    norm2=(array(layer.norm2.weight), array(layer.norm2.bias)),
                    eps1=float(layer.norm1.eps),
                    eps2=float(layer.norm2.eps),
                )
            )
        if module.encoder.norm is not None:
            raise ValueError("the numpy forward supports encoders without a final norm only")
        return NumpyTransformer(
            config=module.config,
            action_embedding=(
                None if module.action_embedding is None else array(module.action_embedding.weight)
            ),
            input_mlp=mlp(module.input_mlp),  # type: ignore[arg-type]
            positional=array(module.positional),
            layers=tuple(layers),
            agent_embedding=(
                None if module.agent_embedding is None else array(module.agent_embedding.weight)
            ),
            trajectory_decoder=mlp(module.trajectory_decoder),
            action_decoder=mlp(module.action_decoder),
        )

    def _attention(self, x: np.ndarray, w: EncoderLayerWeights) -> np.ndarray:
        """Multi-head self-attention of (B, T, d) float32."""
        b, t, d = x.shape
        heads = self.config.n_heads
        dh = d // heads
        qkv = _linear(x, w.in_proj).reshape(b, t, 3, heads, dh).transpose(2, 0, 3, 1, 4)
        q, k, v = qkv[0], qkv[1], qkv[2]  # (B, H, T, dh)
        scores = (q * np.float32(1.0 / np.sqrt(dh))) @ k.transpose(0, 1, 3, 2)
        context = _softmax(scores) @ v  # (B, H, T, dh)
        return _linear(context.transpose(0, 2, 1, 3).reshape(b, t, d), w.out_proj)

    def forward(
        self, state: np.ndarray, actions: np.ndarray, agent_class: np.ndarray
    ) -> tuple[np.ndarray | None, np.ndarray | None]:
        """Scaled state (B, T, 4) float32, local actions (B, T) int (``n_actions`` =
        unknown), local classes (B,) int → scaled future velocities (B, P, 2) and action
        logits (B, P, A), float32 (None for a head the model lacks)."""
        x = state.astype(np.float32, copy=False)
        if self.action_embedding is not None:
            x = np.concatenate([x, self.action_embedding[actions]], axis=-1)
        h = _mlp(x, *self.input_mlp) + self.positional
        for w in self.layers:
            h = _layer_norm(h + self._attention(h, w), w.norm1, w.eps1)
            h = _layer_norm(h + _mlp(h, w.linear1, w.linear2), w.norm2, w.eps2)
        pooled = h.mean(axis=1)
        if self.agent_embedding is not None:
            pooled = np.concatenate([pooled, self.agent_embedding[agent_class]], axis=-1)
        b, p = pooled.shape[0], self.config.pred_len
        velocities = (
            None
            if self.trajectory_decoder is None
            else _mlp(pooled, *self.trajectory_decoder).reshape(b, p, 2)
        )
        logits = (
            None
            if self.action_decoder is None
            else _mlp(pooled, *self.action_decoder).reshape(b, p, self.config.n_actions)
        )
        return velocities, logits

    @staticmethod
    def softmax(logits: np.ndarray) -> np.ndarray:
        """Softmax over the last axis (float32 in, float32 out)."""
        return _softmax(logits)
