"""The transformer's eval-mode forward as one compiled call over a batch (numba).

:func:`fused_forward` runs the whole network of :mod:`predictors.inference` — input MLP
and action embedding, positional add, the encoder layers (query/key/value projection,
attention softmax, output projection, residual + layer norm, ReLU feed-forward, residual +
layer norm), mean pooling over time and the decoders — person by person through the same
loop code into scratch buffers, float32 throughout. A person's outputs therefore depend on
that person's inputs only, never on the rest of the batch or on its position in it.

Every sum has a fixed order: a matrix product ``x @ W`` accumulates ``x[k] * W[k, j]``
over ``k`` ascending for each output ``j`` (``j`` innermost and contiguous, so the
compiler vectorises across outputs without reordering any sum); the layer norm's mean and
variance are summed in numpy's pairwise order for a row (eight interleaved partial sums);
softmax sums and the pooling run left to right. No fast-math: LLVM neither reassociates
nor contracts a multiply and an add into an FMA, and ``exp`` is :func:`exp32` (IEEE
arithmetic only, no libm), so the result is the same bits on any x86-64 CPU.

The weights come packed into one float32 vector (:func:`pack`), so a call passes eight
arguments, not thirty.
"""

from __future__ import annotations

from typing import Final

import numba
import numpy as np
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic

from predictors.forward_kernels import _row_sum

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


@njit(cache=True)
def _view(params: np.ndarray, table: np.ndarray, i: int) -> np.ndarray:
    """Tensor ``i`` of the packed weights, a (rows, cols) C-contiguous view."""
    o, r, c = table[i, 0], table[i, 1], table[i, 2]
    return params[o : o + r * c].reshape((r, c))


# ---------------------------------------------------------------------- exp
_LOG2E = 1.4426950408889634
_LN2_HI = 6.93147180369123816490e-01  # fdlibm's split of ln 2: n * _LN2_HI is exact
_LN2_LO = 1.90821492927058770002e-10
_POW2_BIAS = 160
_POW2 = np.array([2.0**k for k in range(-_POW2_BIAS, 141)])


@njit(cache=True)
def exp32(x: np.float32) -> np.float32:
    """float32 ``exp(x)`` from float64 IEEE additions and multiplications only (range
    reduction by ln 2, a degree-11 Taylor polynomial, an exact power of two), rounded once
    to float32: relative error of the float64 value below 1e-14, so within one float32
    rounding of the true value, and the same bits on every CPU. NaN → NaN,
    below -104 → 0, above 88.8 → inf."""
    d = np.float64(x)
    if d != d:
        return np.float32(d)
    if d < -104.0:
        return np.float32(0.0)
    if d > 88.8:
        return np.float32(np.inf)
    n = np.floor(d * _LOG2E + 0.5)
    r = (d - n * _LN2_HI) - n * _LN2_LO
    p = 1.0 / 39916800.0
    p = p * r + 1.0 / 3628800.0
    p = p * r + 1.0 / 362880.0
    p = p * r + 1.0 / 40320.0
    p = p * r + 1.0 / 5040.0
    p = p * r + 1.0 / 720.0
    p = p * r + 1.0 / 120.0
    p = p * r + 1.0 / 24.0
    p = p * r + 1.0 / 6.0
    p = p * r + 0.5
    p = p * r + 1.0
    p = p * r + 1.0
    return np.float32(p * _POW2[int(n) + _POW2_BIAS])


# ------------------------------------------------------------------ the pieces
@intrinsic
def _stack_f32(typingctx, n):  # type: ignore[no-untyped-def]  # noqa: ANN001, ANN202
    """A pointer to ``n`` (a literal) float32 on the stack: the accumulators of
    :func:`_matmul`, which LLVM keeps in vector registers (a heap array may alias the
    operands, so its elements would go through memory at every step)."""
    if not isinstance(n, types.IntegerLiteral):
        return None
    size = n.literal_value

    def codegen(context, builder, signature, args):  # noqa: ANN001, ANN202
        return cgutils.alloca_once(builder, context.get_value_type(types.float32), size=size)

    return types.CPointer(types.float32)(n), codegen


_BLOCK_COLS: Final = 32


@njit(cache=True)
def _matmul_rows(x: np.ndarray, w: np.ndarray, out: np.ndarray, t: int, j0: int) -> None:
    """Columns ``j0:`` of :func:`_matmul` for row ``t``, one output at a time in memory."""
    n, m = w.shape
    xt = x[t]
    ot = out[t]
    x0 = xt[0]
    w0 = w[0]
    for j in range(j0, m):
        ot[j] = x0 * w0[j]
    for k in range(1, n):
        xk = xt[k]
        wk = w[k]
        for j in range(j0, m):
            ot[j] += xk * wk[j]


@njit(cache=True)
def _matmul(x: np.ndarray, w: np.ndarray, out: np.ndarray) -> None:
    """``out[t, j] = sum_k x[t, k] * w[k, j]``: x (T, n), w (n, m), out (T, m) float32.

    Each output is ``x[t, 0] * w[0, j]``, then ``+= x[t, k] * w[k, j]`` for k = 1, 2, ...
    in turn, however the loops are blocked: rows in pairs and 32 columns at a time with
    the 64 sums in registers, the rest one output at a time; the same bits either way."""
    rows, n = x.shape
    m = w.shape[1]
    full = m - m % _BLOCK_COLS
    acc0 = numba.carray(_stack_f32(32), (32,))
    acc1 = numba.carray(_stack_f32(32), (32,))
    for t in range(0, rows - 1, 2):
        xt = x[t]
        xu = x[t + 1]
        for jb in range(0, full, _BLOCK_COLS):
            w0 = w[0, jb : jb + 32]
            c0 = xt[0]
            c1 = xu[0]
            for j in range(32):
                acc0[j] = c0 * w0[j]
                acc1[j] = c1 * w0[j]
            for k in range(1, n):
                c0 = xt[k]
                c1 = xu[k]
                wk = w[k, jb : jb + 32]
                for j in range(32):
                    acc0[j] += c0 * wk[j]
                    acc1[j] += c1 * wk[j]
            o0 = out[t, jb : jb + 32]
            o1 = out[t + 1, jb : jb + 32]
            for j in range(32):
                o0[j] = acc0[j]
                o1[j] = acc1[j]
        if full < m:
            _matmul_rows(x, w, out, t, full)
            _matmul_rows(x, w, out, t + 1, full)
    if rows % 2 == 1:
        _matmul_rows(x, w, out, rows - 1, 0)


@njit(cache=True)
def _residual_norm(
    x: np.ndarray,
    bias: np.ndarray,
    residual: np.ndarray,
    gain: np.ndarray,
    shift: np.ndarray,
    eps: np.float32,
    out: np.ndarray,
    row: np.ndarray,
    sq: np.ndarray,
    acc: np.ndarray,
) -> None:
    """``out = LayerNorm((x + bias) + residual)`` per row: x, residual, out (T, d);
    bias, gain, shift (d,); row, sq (d,) and acc (8,) scratch."""
    rows, d = x.shape
    fd = np.float32(d)
    for t in range(rows):
        for k in range(d):
            row[k] = (x[t, k] + bias[k]) + residual[t, k]
        mean = _row_sum(row, d, acc) / fd
        for k in range(d):
            row[k] = row[k] - mean
            sq[k] = row[k] * row[k]
        var = _row_sum(sq, d, acc) / fd
        scale = np.float32(np.sqrt(var + eps))
        for k in range(d):
            out[t, k] = (row[k] / scale) * gain[k] + shift[k]


@njit(cache=True)
def _exp_rows(x: np.ndarray) -> None:
    """``x = exp32(x)`` element-wise in place, x (R, C) float32, written without branches
    so the compiler vectorises it (the same operations as :func:`exp32`, the same bits)."""
    for r in range(x.shape[0]):
        row = x[r]
        for i in range(row.shape[0]):
            d = np.float64(row[i])
            c = d if d > -104.0 else -104.0
            c = c if c < 88.8 else 88.8
            n = np.floor(c * _LOG2E + 0.5)
            t = (c - n * _LN2_HI) - n * _LN2_LO
            p = 1.0 / 39916800.0
            p = p * t + 1.0 / 3628800.0
            p = p * t + 1.0 / 362880.0
            p = p * t + 1.0 / 40320.0
            p = p * t + 1.0 / 5040.0
            p = p * t + 1.0 / 720.0
            p = p * t + 1.0 / 120.0
            p = p * t + 1.0 / 24.0
            p = p * t + 1.0 / 6.0
            p = p * t + 0.5
            p = p * t + 1.0
            p = p * t + 1.0
            v = p * _POW2[np.int64(n) + _POW2_BIAS]
            row[i] = np.float32(v if d == d else d)


@njit(cache=True)
def _attention(
    qkv: np.ndarray,
    heads: int,
    context: np.ndarray,
    keys: np.ndarray,
    values: np.ndarray,
    scores: np.ndarray,
) -> None:
    """Softmax attention of one person: qkv (T, 3d) (queries pre-scaled) → context (T, d).

    Scratch: keys (d, H·T) and values (H·T, d), zero outside their head blocks (the
    caller zeroes them once), scores (T, H·T). With the keys of head h in rows
    ``h·dh:(h+1)·dh``, columns ``h·T:(h+1)·T`` of ``keys``, one product gives every
    head's scores: the other heads' terms are exact zeros, so a score is the sum over its
    head's dims ascending, bit for bit (finite inputs). The softmax (max, :func:`exp32`,
    sum, divide) and the probability-weighted values run over keys left to right."""
    t_len = qkv.shape[0]
    d = qkv.shape[1] // 3
    dh = d // heads
    for h in range(heads):
        for k in range(t_len):
            col = h * t_len + k
            for e in range(h * dh, (h + 1) * dh):
                keys[e, col] = qkv[k, d + e]
                values[col, e] = qkv[k, 2 * d + e]
    _matmul(qkv[:, :d], keys, scores)
    for q in range(t_len):
        row = scores[q]
        for h in range(heads):
            s = row[h * t_len : (h + 1) * t_len]
            m = s[0]
            for k in range(1, t_len):
                v = s[k]
                if v > m or v != v:
                    m = v
            for k in range(t_len):
                s[k] = s[k] - m
    _exp_rows(scores)
    for q in range(t_len):
        row = scores[q]
        for h in range(heads):
            s = row[h * t_len : (h + 1) * t_len]
            total = s[0]
            for k in range(1, t_len):
                total += s[k]
            for k in range(t_len):
                s[k] = s[k] / total
    _matmul(scores, values, context)


@njit(cache=True)
def _decode(
    params: np.ndarray,
    table: np.ndarray,
    base: int,
    pooled: np.ndarray,
    cls: int,
    hidden: np.ndarray,
    out: np.ndarray,
) -> None:
    """One decoder: ``relu(pooled @ first + class_table[cls]) @ W + b`` → out (o,);
    pooled (1, d), hidden (1, h) scratch."""
    first = _view(params, table, base)
    cls_table = _view(params, table, base + 1)
    w = _view(params, table, base + 2)
    b = _view(params, table, base + 3)
    _matmul(pooled, first, hidden)
    row = 0 if cls_table.shape[0] == 1 else cls
    if row < 0 or row >= cls_table.shape[0]:
        raise IndexError("fused_forward: an index is outside the embedding table")
    for j in range(hidden.shape[1]):
        v = hidden[0, j] + cls_table[row, j]
        hidden[0, j] = np.float32(0.0) if v < 0.0 else v
    _matmul(hidden, w, out.reshape((1, out.shape[0])))
    for j in range(out.shape[0]):
        out[j] += b[0, j]


# ------------------------------------------------------------------ the forward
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
    into ``velocities`` / ``logits`` (zero columns for a head the model lacks)."""
    b, t_len, _ = state.shape
    state_in = _view(params, table, STATE_IN)
    action_table = _view(params, table, ACTION_TABLE)
    input_w = _view(params, table, INPUT_W)
    input_b = _view(params, table, INPUT_B)
    hidden_in, d = input_w.shape
    n_layers = (table.shape[0] - LAYER0) // LAYER_SIZE
    ff_dim = table[LAYER0 + 6, 2] if n_layers > 0 else 1
    if input_b.shape[0] != t_len:
        raise ValueError("fused_forward: the state's time steps differ from the model's")
    x0 = np.empty((t_len, hidden_in), np.float32)
    h = np.empty((t_len, d), np.float32)
    h1 = np.empty((t_len, d), np.float32)
    tmp = np.empty((t_len, d), np.float32)
    qkv = np.empty((t_len, 3 * d), np.float32)
    context = np.empty((t_len, d), np.float32)
    ff = np.empty((t_len, ff_dim), np.float32)
    keys = np.zeros((d, heads * t_len), np.float32)
    values = np.zeros((heads * t_len, d), np.float32)
    scores = np.empty((t_len, heads * t_len), np.float32)
    row = np.empty(d, np.float32)
    sq = np.empty(d, np.float32)
    acc = np.empty(8, np.float32)
    pooled = np.empty((1, d), np.float32)
    traj_hidden = np.empty((1, table[TRAJ, 2]), np.float32)
    act_hidden = np.empty((1, table[ACT, 2]), np.float32)
    single = action_table.shape[0] == 1
    ft = np.float32(t_len)
    for i in range(b):
        # input MLP: relu(state @ W1 + action_table[a]) @ W2 + (b2 + positions)
        _matmul(state[i], state_in, x0)
        for t in range(t_len):
            a = 0 if single else actions[i, t]
            if a < 0 or a >= action_table.shape[0]:
                raise IndexError("fused_forward: an index is outside the embedding table")
            for j in range(hidden_in):
                v = x0[t, j] + action_table[a, j]
                x0[t, j] = np.float32(0.0) if v < 0.0 else v
        _matmul(x0, input_w, h)
        for t in range(t_len):
            for j in range(d):
                h[t, j] += input_b[t, j]
        for layer in range(n_layers):
            base = LAYER0 + LAYER_SIZE * layer
            in_b = _view(params, table, base + 1)[0]
            _matmul(h, _view(params, table, base), qkv)
            for t in range(t_len):
                for j in range(3 * d):
                    qkv[t, j] += in_b[j]
            _attention(qkv, heads, context, keys, values, scores)
            _matmul(context, _view(params, table, base + 2), tmp)
            _residual_norm(
                tmp,
                _view(params, table, base + 3)[0],
                h,
                _view(params, table, base + 4)[0],
                _view(params, table, base + 5)[0],
                _view(params, table, base + 12)[0, 0],
                h1,
                row,
                sq,
                acc,
            )
            l1_b = _view(params, table, base + 7)[0]
            _matmul(h1, _view(params, table, base + 6), ff)
            for t in range(t_len):
                for j in range(ff_dim):
                    v = ff[t, j] + l1_b[j]
                    ff[t, j] = np.float32(0.0) if v < 0.0 else v
            _matmul(ff, _view(params, table, base + 8), tmp)
            _residual_norm(
                tmp,
                _view(params, table, base + 9)[0],
                h1,
                _view(params, table, base + 10)[0],
                _view(params, table, base + 11)[0],
                _view(params, table, base + 13)[0, 0],
                h,
                row,
                sq,
                acc,
            )
        for j in range(d):
            s = h[0, j]
            for t in range(1, t_len):
                s += h[t, j]
            pooled[0, j] = s / ft
        if velocities.shape[1] > 0:
            _decode(params, table, TRAJ, pooled, classes[i], traj_hidden, velocities[i])
        if logits.shape[1] > 0:
            _decode(params, table, ACT, pooled, classes[i], act_hidden, logits[i])
