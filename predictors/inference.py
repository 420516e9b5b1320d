"""The eval-mode forward of :class:`~predictors.transformer.TrackletTransformer` without torch.

It computes what the torch module computes in eval mode (dropout off), in float32, from a
snapshot of the module's weights, without torch's per-call overhead.
:meth:`NumpyTransformer.forward` is one compiled call over the batch
(:mod:`predictors.fused_forward`: fixed summation orders, no FMA, the same bits on any
x86-64 CPU and for a person whatever else is in the batch); it is the forward used for
every forecast (:class:`~predictors.learned.TransformerPredictor`), so the env, offline
evaluation and cross-validation share one implementation.
:meth:`NumpyTransformer.forward_reference` is the former forward, kept as a reference:
numpy/BLAS products one tracklet at a time with compiled steps between them
(:mod:`predictors.forward_kernels`). The two round differently (by about 1e-6 relative);
the test suite checks both against the torch forward to 1e-5 for every model kind.

Encoder layers are post-norm (``norm_first=False``) with ReLU feed-forward, as built by
``nn.TransformerEncoderLayer``'s defaults; :meth:`NumpyTransformer.from_module` refuses a
module whose layers are configured otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from predictors import forward_kernels as kernels
from predictors import fused_forward as fused
from predictors.specs import ModelConfig

if TYPE_CHECKING:
    from predictors.transformer import TrackletTransformer

Linear = tuple[np.ndarray, np.ndarray]
"""(W^T (in, out), b (out,)) float32."""


@dataclass(frozen=True)
class EncoderLayerWeights:
    """One post-norm encoder layer: self-attention, then a ReLU feed-forward.

    The query part of ``in_proj`` is pre-multiplied by 1/sqrt(head dim).
    """

    in_proj: Linear  # (d, 3d), (3d,)
    out_proj: Linear  # (d, d), (d,)
    norm1: Linear  # gain (d,), bias (d,)
    linear1: Linear  # (d, ff), (ff,)
    linear2: Linear  # (ff, d), (d,)
    norm2: Linear  # gain (d,), bias (d,)
    eps1: np.float32
    eps2: np.float32


@dataclass(frozen=True)
class Decoder:
    """A decoder MLP whose first layer is split: ``pooled @ first[0] + class_table[c]``
    (the agent-class embedding already multiplied through, bias folded in) → ReLU →
    ``second``."""

    first: np.ndarray  # (d_model, hidden)
    class_table: np.ndarray  # (n_agent_classes or 1, hidden), first bias included
    second: Linear  # (hidden, out), (out,)


def _rows(pair: Linear) -> list[np.ndarray]:
    """A (matrix or vector, vector) pair as 2-D arrays for :func:`fused.pack`."""
    return [np.atleast_2d(pair[0]), pair[1][None]]


def _tensor(t: object) -> np.ndarray:
    return np.array(t.detach().cpu().numpy(), dtype=np.float32)  # type: ignore[attr-defined]


def _linear_of(lin: object) -> Linear:
    return (np.ascontiguousarray(_tensor(lin.weight).T), _tensor(lin.bias))  # type: ignore[attr-defined]


def _decoder_of(seq: object, agent_embedding: np.ndarray | None, d_model: int) -> Decoder:
    w, b = _linear_of(seq[0])  # type: ignore[index]
    table = b[None] if agent_embedding is None else agent_embedding @ w[d_model:] + b
    return Decoder(
        first=np.ascontiguousarray(w[:d_model]),
        class_table=np.ascontiguousarray(table, dtype=np.float32),
        second=_linear_of(seq[2]),  # type: ignore[index]
    )


@dataclass(frozen=True)
class NumpyTransformer:
    """Eval-mode forward of a :class:`~predictors.transformer.TrackletTransformer`.

    Embeddings are multiplied through the first linear layer they feed once, at snapshot
    time, so a call is a short fixed sequence of float32 array operations.

    Attributes:
        config: the model's sizes.
        state_in: (4, hidden) first input-MLP weights of the state features.
        action_table: (n_actions + 1, hidden) action embeddings through the first input
            layer, its bias included ((1, hidden) bias only for models without actions).
        input_out: second input-MLP layer (hidden, d_model) and its bias plus the
            positional encoding, (T_obs, d_model).
        layers: the encoder layers.
        trajectory_decoder / action_decoder: the decoders, or None.
    """

    config: ModelConfig
    state_in: np.ndarray
    action_table: np.ndarray
    input_out: Linear
    layers: tuple[EncoderLayerWeights, ...]
    trajectory_decoder: Decoder | None
    action_decoder: Decoder | None
    packed: tuple[np.ndarray, np.ndarray] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        empty = [np.zeros((0, 0), np.float32)] * 4
        tensors = [self.state_in, self.action_table, *self.input_out]
        for dec in (self.trajectory_decoder, self.action_decoder):
            tensors += empty if dec is None else [dec.first, dec.class_table, *_rows(dec.second)]
        for w in self.layers:
            tensors += [
                *_rows(w.in_proj),
                *_rows(w.out_proj),
                *_rows(w.norm1),
                *_rows(w.linear1),
                *_rows(w.linear2),
                *_rows(w.norm2),
                np.full((1, 1), w.eps1, np.float32),
                np.full((1, 1), w.eps2, np.float32),
            ]
        object.__setattr__(self, "packed", fused.pack(tensors))

    @staticmethod
    def from_module(module: TrackletTransformer) -> NumpyTransformer:
        """Snapshot (copy) the weights of ``module``; later changes to it are not seen."""
        cfg = module.config
        w1, b1 = _linear_of(module.input_mlp[0])
        if module.action_embedding is None:
            action_table = b1[None]
        else:
            action_table = _tensor(module.action_embedding.weight) @ w1[4:] + b1
        w2, b2 = _linear_of(module.input_mlp[2])
        layers = []
        scale = np.float32(1.0 / np.sqrt(cfg.d_model // cfg.n_heads))
        for layer in module.encoder.layers:
            if layer.norm_first or layer.activation_relu_or_gelu != 1:
                raise ValueError("the forward supports post-norm ReLU encoder layers only")
            attn = layer.self_attn
            w_in = np.ascontiguousarray(_tensor(attn.in_proj_weight).T)
            b_in = _tensor(attn.in_proj_bias)
            w_in[:, : cfg.d_model] *= scale
            b_in[: cfg.d_model] *= scale
            layers.append(
                EncoderLayerWeights(
                    in_proj=(w_in, b_in),
                    out_proj=_linear_of(attn.out_proj),
                    norm1=(_tensor(layer.norm1.weight), _tensor(layer.norm1.bias)),
                    linear1=_linear_of(layer.linear1),
                    linear2=_linear_of(layer.linear2),
                    norm2=(_tensor(layer.norm2.weight), _tensor(layer.norm2.bias)),
                    eps1=np.float32(layer.norm1.eps),
                    eps2=np.float32(layer.norm2.eps),
                )
            )
        if module.encoder.norm is not None:
            raise ValueError("the forward supports encoders without a final norm only")
        agent = None if module.agent_embedding is None else _tensor(module.agent_embedding.weight)
        return NumpyTransformer(
            config=cfg,
            state_in=np.ascontiguousarray(w1[:4]),
            action_table=np.ascontiguousarray(action_table, dtype=np.float32),
            input_out=(w2, (b2 + _tensor(module.positional)).astype(np.float32)),
            layers=tuple(layers),
            trajectory_decoder=(
                None
                if module.trajectory_decoder is None
                else _decoder_of(module.trajectory_decoder, agent, cfg.d_model)
            ),
            action_decoder=(
                None
                if module.action_decoder is None
                else _decoder_of(module.action_decoder, agent, cfg.d_model)
            ),
        )

    def _decode(self, dec: Decoder, pooled: np.ndarray, classes: np.ndarray) -> np.ndarray:
        """(B, 1, d_model) pooled → (B, 1, out)."""
        hidden = pooled @ dec.first
        kernels.embed_relu_rows(hidden, dec.class_table, classes)
        out = hidden @ dec.second[0]
        out += dec.second[1]
        return out

    def forward(
        self, state: np.ndarray, actions: np.ndarray, agent_class: np.ndarray
    ) -> tuple[np.ndarray | None, np.ndarray | None]:
        """Scaled state (B, T, 4) float32, local actions (B, T) int (``n_actions`` =
        unknown), local classes (B,) int → scaled future velocities (B, P, 2) and action
        logits (B, P, A), float32 (None for a head the model lacks).

        One compiled call (:func:`predictors.fused_forward.fused_forward`): every person
        goes through the same loop code with fixed summation orders, so a forecast does
        not depend on the rest of the batch and is the same bits on any x86-64 CPU. It
        rounds differently from :meth:`forward_reference` (by about 1e-6 relative).
        """
        cfg = self.config
        b, t = state.shape[:2]
        if t != cfg.obs_len:
            raise ValueError(f"forward: the state has {t} steps, the model observes {cfg.obs_len}")
        p = cfg.pred_len
        vel = np.empty((b, 2 * p if self.trajectory_decoder else 0), np.float32)
        logits = np.empty((b, p * cfg.n_actions if self.action_decoder else 0), np.float32)
        fused.fused_forward(
            *self.packed,
            cfg.n_heads,
            np.ascontiguousarray(state, dtype=np.float32),
            np.ascontiguousarray(actions, dtype=np.int64),
            np.ascontiguousarray(agent_class, dtype=np.int64),
            vel,
            logits,
        )
        return (
            None if self.trajectory_decoder is None else vel.reshape(b, p, 2),
            None if self.action_decoder is None else logits.reshape(b, p, cfg.n_actions),
        )

    def forward_reference(
        self, state: np.ndarray, actions: np.ndarray, agent_class: np.ndarray
    ) -> tuple[np.ndarray | None, np.ndarray | None]:
        """The former forward: numpy/BLAS products, the reference :meth:`forward` is
        checked against (same arguments and results; not used for forecasts).

        Every product is taken per tracklet ((T, ·) @ (·, ·) matrices stacked over B), so a
        tracklet's forecast does not depend on the other tracklets of the batch, and BLAS
        stays single-threaded (its matrices are below OpenBLAS's threading threshold). The
        steps between the products are compiled (:mod:`predictors.forward_kernels`) and
        round as the numpy operations they replace.
        """
        cfg = self.config
        b, t = state.shape[:2]
        d, heads = cfg.d_model, cfg.n_heads
        dh = d // heads
        h = state.astype(np.float32, copy=False) @ self.state_in  # (B, T, hidden)
        kernels.embed_relu(h, self.action_table, actions)
        h = h @ self.input_out[0]
        kernels.add_bias(h, self.input_out[1])  # bias + positional encoding
        for w in self.layers:
            qkv = h @ w.in_proj[0]
            kernels.add_bias(qkv, w.in_proj[1][None])
            qkv = qkv.reshape(b, t, 3, heads, dh).transpose(2, 0, 3, 1, 4)  # (3, B, H, T, dh)
            # keys on axis -2: the softmax reduces along a non-contiguous axis
            weights = qkv[1] @ qkv[0].transpose(0, 1, 3, 2)  # (B, H, T_key, T_query)
            kernels.subtract_max_keys(weights)
            np.exp(weights, out=weights)
            kernels.normalise_keys(weights)
            context = np.empty((b, t, heads, dh), np.float32)
            np.matmul(weights.transpose(0, 1, 3, 2), qkv[2], out=context.transpose(0, 2, 1, 3))
            attn = context.reshape(b, t, d) @ w.out_proj[0]
            h1 = np.empty_like(attn)
            kernels.residual_norm(attn, w.out_proj[1], h, w.norm1[0], w.norm1[1], w.eps1, h1)
            ff = h1 @ w.linear1[0]
            kernels.add_bias_relu(ff, w.linear1[1])
            out = ff @ w.linear2[0]
            h = np.empty_like(out)
            kernels.residual_norm(out, w.linear2[1], h1, w.norm2[0], w.norm2[1], w.eps2, h)
        pooled = np.empty((b, 1, d), np.float32)
        kernels.mean_over_time(h, pooled)
        p = cfg.pred_len
        velocities = (
            None
            if self.trajectory_decoder is None
            else self._decode(self.trajectory_decoder, pooled, agent_class).reshape(b, p, 2)
        )
        logits = (
            None
            if self.action_decoder is None
            else self._decode(self.action_decoder, pooled, agent_class).reshape(b, p, cfg.n_actions)
        )
        return velocities, logits

    @staticmethod
    def softmax(logits: np.ndarray) -> np.ndarray:
        """Softmax over the last axis (float32 in, float32 out; ``logits`` is kept)."""
        x = np.array(logits, dtype=np.float32)
        kernels.subtract_max_last(x)
        np.exp(x, out=x)
        kernels.normalise_last(x)
        return x
