"""The transformer's eval-mode forward as one compiled call over a batch (numba).

:func:`fused_forward` runs the whole network of :mod:`predictors.inference` — input MLP
and action embedding, positional add, the encoder layers (query/key/value projection,
attention softmax, output projection, residual + layer norm, ReLU feed-forward, residual +
layer norm), mean pooling over time and the decoders — in float32, stage by stage over
the batch, with the pieces of :mod:`predictors.fused_kernels`. Every row of every stage
goes through the same loop code and rows never mix, so a person's outputs depend on that
person's inputs only, never on the rest of the batch or on its position in it.

Every sum has a fixed order: a matrix product ``x @ W`` accumulates ``x[k] * W[k, j]``
over ``k`` ascending for each output ``j``; the layer norm's mean and variance are summed
in numpy's pairwise order for a row; softmax sums and the pooling run left to right. No
fast-math, no FMA, no libm ``exp``: the result is the same bits on any x86-64 CPU.

:func:`predict_batch` is the whole forecast of
:class:`~predictors.learned.TransformerPredictor` in one call: the input encoding, this
forward and the velocity integration. The weights come packed into one float32 vector
(:func:`pack`), so a call passes few arguments.
"""

from __future__ import annotations

from typing import Final

import numpy as np
from numba import njit

from predictors.forward_kernels import encode_batch, integrate_velocities
from predictors.fused_kernels import attention, matmul, residual_norm

# --------------------------------------------------------------- the packed weights
STATE_IN: Final = 0  # (4, hidden)
ACTION_TABLE: Final = 1  # (n_actions + 1 or 1, hidden), the first bias included
INPUT_W: Final = 2  # (hidden, d_model)
INPUT_B: Final = 3  # (T_obs, d_model): bias + positional encoding
TRAJ: Final = 4  # trajectory decoder: first (d, h), class table (K, h), W (h, o), b (1, o)
ACT: Final = 8  # action decoder: the same four
LAYER0: Final = 12  # first encoder layer; LAYER_SIZE tensors per layer:
LAYER_SIZE: Final = 14
# in_proj W (d, 3d), b (1, 3d); out_proj W (d, d), b (1, d); norm1 gain, shift (1, d);
# linear1 W (d, ff), b (1, ff); linear2 W (ff, d), b (1, d); norm2 gain, shift (1, d);
# eps1, eps2 (1, 1)


def pack(tensors: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """2-D float32 tensors, in the order of the indices above (an absent decoder as four
    (0, 0) arrays) → (params (N,) float32, table (n_tensors, 3) int64 of offset, rows,
    columns)."""
    table = np.zeros((len(tensors), 3), np.int64)
    offset = 0
    for i, t in enumerate(tensors):
        if t.ndim != 2:
            raise ValueError(f"pack: tensor {i} has shape {t.shape}, expected 2-D")
        table[i] = offset, t.shape[0], t.shape[1]
        offset += t.size
    params = np.empty(offset, np.float32)
    for i, t in enumerate(tensors):
        params[table[i, 0] : table[i, 0] + t.size] = np.asarray(t, np.float32).ravel()
    return params, table


@njit(cache=True, inline="always")
def _view(params: np.ndarray, table: np.ndarray, i: int) -> np.ndarray:
    """Tensor ``i`` of the packed weights, a (rows, cols) C-contiguous view."""
    o, r, c = table[i, 0], table[i, 1], table[i, 2]
    return params[o : o + r * c].reshape((r, c))


@njit(cache=True, inline="always")
def _decode(
    params: np.ndarray,
    table: np.ndarray,
    base: int,
    pooled: np.ndarray,
    classes: np.ndarray,
    out: np.ndarray,
) -> None:
    """One decoder for every person: ``relu(pooled @ first + class_table[c]) @ W + b``:
    pooled (B, d), classes (B,) → out (B, o)."""
    first = _view(params, table, base)
    cls_table = _view(params, table, base + 1)
    w = _view(params, table, base + 2)
    b = _view(params, table, base + 3)[0]
    hidden = np.empty((pooled.shape[0], first.shape[1]), np.float32)
    matmul(pooled, first, hidden)
    single = cls_table.shape[0] == 1
    for i in range(hidden.shape[0]):
        row = 0 if single else classes[i]
        if row < 0 or row >= cls_table.shape[0]:
            raise IndexError("fused_forward: an index is outside the embedding table")
        for j in range(hidden.shape[1]):
            v = hidden[i, j] + cls_table[row, j]
            hidden[i, j] = np.float32(0.0) if v < 0.0 else v
    matmul(hidden, w, out)
    for i in range(out.shape[0]):
        for j in range(out.shape[1]):
            out[i, j] += b[j]


@njit(cache=True, inline="always")
def _add_bias(x: np.ndarray, bias: np.ndarray, relu: bool) -> None:
    """``x += bias`` (then ReLU if ``relu``) in place: x (R, C), bias (C,)."""
    for r in range(x.shape[0]):
        row = x[r]
        for j in range(row.shape[0]):
            v = row[j] + bias[j]
            row[j] = (np.float32(0.0) if v < 0.0 else v) if relu else v


# ------------------------------------------------------------------ the forward
CHUNK: Final = 8
"""People per pass of :func:`_forward_chunk`: their activations stay in the cache."""


@njit(cache=True)
def fused_forward(
    params: np.ndarray,
    table: np.ndarray,
    heads: int,
    state: np.ndarray,
    actions: np.ndarray,
    classes: np.ndarray,
    velocities: np.ndarray,
    logits: np.ndarray,
) -> None:
    """Scaled state (B, T, 4) float32, local actions (B, T) int64, local classes (B,)
    int64 → scaled future velocities (B, 2P) and action logits (B, P·A) float32, written
    into ``velocities`` / ``logits`` (zero columns for a head the model lacks).

    :data:`CHUNK` people at a time, stage by stage: every product takes the chunk's rows
    at once, so a slice of a weight matrix is read into the cache once per chunk, not once
    per person, and the chunk's activations stay in the cache. Rows never mix (see
    :func:`~predictors.fused_kernels.matmul`) and attention runs per person, so the
    chunking does not change any result."""
    for c0 in range(0, state.shape[0], CHUNK):
        c1 = min(c0 + CHUNK, state.shape[0])
        _forward_chunk(
            params,
            table,
            heads,
            state[c0:c1],
            actions[c0:c1],
            classes[c0:c1],
            velocities[c0:c1],
            logits[c0:c1],
        )


@njit(cache=True)
def _forward_chunk(
    params: np.ndarray,
    table: np.ndarray,
    heads: int,
    state: np.ndarray,
    actions: np.ndarray,
    classes: np.ndarray,
    velocities: np.ndarray,
    logits: np.ndarray,
) -> None:
    """:func:`fused_forward` of a few people, stage by stage."""
    b, t_len, _ = state.shape
    bt = b * t_len
    state_in = _view(params, table, STATE_IN)
    action_table = _view(params, table, ACTION_TABLE)
    input_w = _view(params, table, INPUT_W)
    input_b = _view(params, table, INPUT_B)
    hidden_in, d = input_w.shape
    n_layers = (table.shape[0] - LAYER0) // LAYER_SIZE
    ff_dim = table[LAYER0 + 6, 2] if n_layers > 0 else 1
    if input_b.shape[0] != t_len:
        raise ValueError("fused_forward: the state's time steps differ from the model's")
    # input MLP: relu(state @ W1 + action_table[a]) @ W2 + (b2 + positions)
    x0 = np.empty((bt, hidden_in), np.float32)
    matmul(state.reshape((bt, state.shape[2])), state_in, x0)
    single = action_table.shape[0] == 1
    flat_actions = actions.reshape(bt)
    for r in range(bt):
        a = 0 if single else flat_actions[r]
        if a < 0 or a >= action_table.shape[0]:
            raise IndexError("fused_forward: an index is outside the embedding table")
        for j in range(hidden_in):
            v = x0[r, j] + action_table[a, j]
            x0[r, j] = np.float32(0.0) if v < 0.0 else v
    h = np.empty((bt, d), np.float32)
    matmul(x0, input_w, h)
    for r in range(bt):
        pos = input_b[r % t_len]
        for j in range(d):
            h[r, j] += pos[j]
    h1 = np.empty((bt, d), np.float32)
    tmp = np.empty((bt, d), np.float32)
    qkv = np.empty((bt, 3 * d), np.float32)
    context = np.empty((bt, d), np.float32)
    ff = np.empty((bt, ff_dim), np.float32)
    keys = np.zeros((d, heads * t_len), np.float32)
    values = np.zeros((heads * t_len, d), np.float32)
    scores = np.empty((t_len, heads * t_len), np.float32)
    queries = np.empty((t_len, d), np.float32)
    sq = np.empty(d, np.float32)
    for layer in range(n_layers):
        base = LAYER0 + LAYER_SIZE * layer
        matmul(h, _view(params, table, base), qkv)
        _add_bias(qkv, _view(params, table, base + 1)[0], False)
        for i in range(b):
            rows = slice(i * t_len, (i + 1) * t_len)
            attention(qkv[rows], heads, context[rows], keys, values, scores, queries)
        matmul(context, _view(params, table, base + 2), tmp)
        residual_norm(
            tmp,
            _view(params, table, base + 3)[0],
            h,
            _view(params, table, base + 4)[0],
            _view(params, table, base + 5)[0],
            _view(params, table, base + 12)[0, 0],
            h1,
            sq,
        )
        matmul(h1, _view(params, table, base + 6), ff)
        _add_bias(ff, _view(params, table, base + 7)[0], True)
        matmul(ff, _view(params, table, base + 8), tmp)
        residual_norm(
            tmp,
            _view(params, table, base + 9)[0],
            h1,
            _view(params, table, base + 10)[0],
            _view(params, table, base + 11)[0],
            _view(params, table, base + 13)[0, 0],
            h,
            sq,
        )
    pooled = np.empty((b, d), np.float32)
    ft = np.float32(t_len)
    for i in range(b):
        r0 = i * t_len
        for j in range(d):
            s = h[r0, j]
            for t in range(1, t_len):
                s += h[r0 + t, j]
            pooled[i, j] = s / ft
    if velocities.shape[1] > 0:
        _decode(params, table, TRAJ, pooled, classes, velocities)
    if logits.shape[1] > 0:
        _decode(params, table, ACT, pooled, classes, logits)


@njit(cache=True)
def predict_batch(
    params: np.ndarray,
    table: np.ndarray,
    heads: int,
    positions: np.ndarray,
    velocities: np.ndarray,
    actions: np.ndarray,
    agent_class: np.ndarray,
    encoding: tuple,  # type: ignore[type-arg]
    vel_std: np.ndarray,
    vel_mean: np.ndarray,
    dt: float,
    future: np.ndarray,
    logits: np.ndarray,
) -> bool:
    """Observed positions, velocities (B, T, 2) [m, m/s], global actions (B, T) and
    classes (B,) → future positions (B, P, 2) float64 [m] in ``future`` (for a model with
    a trajectory head) and action logits (B, P·A) float32 in ``logits``.

    ``encoding`` is the arguments of :func:`~predictors.forward_kernels.encode_batch`
    after the inputs (state mean and 1/std, action and class lookups, ``NO_ACTION``,
    whether the model needs actions / classes). Returns False, with the outputs
    incomplete, where :func:`~predictors.forward_kernels.encode_batch` does (the caller
    then runs the numpy code, which raises the error)."""
    b, t = actions.shape
    state = np.empty((b, t, 4), np.float32)
    local_actions = np.empty((b, t), np.int64)
    local_classes = np.empty(b, np.int64)
    mean, inv_std, action_lookup, class_lookup, no_action, needs_actions, needs_class = encoding
    if not encode_batch(
        positions,
        velocities,
        actions,
        agent_class,
        mean,
        inv_std,
        action_lookup,
        class_lookup,
        no_action,
        needs_actions,
        needs_class,
        state,
        local_actions,
        local_classes,
    ):
        return False
    scaled = np.empty((b, future.shape[1] * 2 if future.shape[1] > 0 else 0), np.float32)
    fused_forward(params, table, heads, state, local_actions, local_classes, scaled, logits)
    if future.shape[1] > 0:
        last = np.empty((b, 2))
        for i in range(b):
            last[i, 0] = positions[i, t - 1, 0]
            last[i, 1] = positions[i, t - 1, 1]
        p = future.shape[1]
        integrate_velocities(scaled.reshape((b, p, 2)), vel_std, vel_mean, last, dt, future)
    return True
