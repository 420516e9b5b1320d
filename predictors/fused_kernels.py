"""The compiled pieces of the fused transformer forward (numba), float32, no fast-math.

Matrix products with a fixed summation order (:func:`matmul`), the layer norm
(:func:`residual_norm`), softmax attention of one person (:func:`attention`) and an
``exp`` of IEEE additions and multiplications only (:func:`exp32`), used by
:func:`predictors.fused_forward.fused_forward`. LLVM neither reassociates nor contracts a
multiply and an add into an FMA here, and nothing calls libm's ``exp``, so every result
is the same bits on any x86-64 CPU.
"""

from __future__ import annotations

from typing import Final

import numba
import numpy as np
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic

from predictors.forward_kernels import block_sum8

# ---------------------------------------------------------------------- exp
_LOG2E = 1.4426950408889634
_LN2_HI = 6.93147180369123816490e-01  # fdlibm's split of ln 2: n * _LN2_HI is exact
_LN2_LO = 1.90821492927058770002e-10
_POW2_BIAS = 160
_POW2 = np.array([2.0**k for k in range(-_POW2_BIAS, 141)])


@njit(cache=True, inline="always")
def _exp_in_range(c: float) -> float:
    """float64 ``exp(c)`` for c in [-104, 88.8]: range reduction by ln 2, a degree-11
    Taylor polynomial, an exact power of two (IEEE additions and multiplications only)."""
    n = np.floor(c * _LOG2E + 0.5)
    r = (c - n * _LN2_HI) - n * _LN2_LO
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
    return p * _POW2[np.int64(n) + _POW2_BIAS]


@njit(cache=True)
def exp32(x: np.float32) -> np.float32:
    """float32 ``exp(x)`` from float64 IEEE additions and multiplications only
    (:func:`_exp_in_range`), rounded once to float32: relative error of the float64 value
    below 1e-14, so within one float32 rounding of the true value, and the same bits on
    every CPU. NaN → NaN, below -104 → 0, above 88.8 → inf."""
    d = np.float64(x)
    if d != d:
        return np.float32(d)
    if d < -104.0:
        return np.float32(0.0)
    if d > 88.8:
        return np.float32(np.inf)
    return np.float32(_exp_in_range(d))


# ------------------------------------------------------------------ the pieces
@intrinsic
def stack_f32(typingctx, n):  # type: ignore[no-untyped-def]  # noqa: ANN001, ANN202
    """A pointer to ``n`` (a literal) float32 on the stack: the accumulators of
    :func:`matmul`, which LLVM keeps in vector registers (a heap array may alias the
    operands, so its elements would go through memory at every step)."""
    if not isinstance(n, types.IntegerLiteral):
        return None
    size = n.literal_value

    def codegen(context, builder, signature, args):  # noqa: ANN001, ANN202
        return cgutils.alloca_once(builder, context.get_value_type(types.float32), size=size)

    return types.CPointer(types.float32)(n), codegen


_BLOCK_COLS: Final = 32


@njit(cache=True, inline="always")
def matmul_rows(x: np.ndarray, w: np.ndarray, out: np.ndarray, t: int, j0: int) -> None:
    """Columns ``j0:`` of :func:`matmul` for row ``t``, one output at a time in memory."""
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
def matmul(x: np.ndarray, w: np.ndarray, out: np.ndarray) -> None:
    """``out[t, j] = sum_k x[t, k] * w[k, j]``: x (T, n), w (n, m), out (T, m) float32.

    Each output is ``x[t, 0] * w[0, j]``, then ``+= x[t, k] * w[k, j]`` for k = 1, 2, ...
    in turn, however the loops are blocked: 32 columns at a time (that slice of ``w``
    stays in the L1 cache) for rows in pairs with the 64 sums in registers, the rest one
    output at a time; the same bits either way."""
    rows, n = x.shape
    m = w.shape[1]
    full = m - m % _BLOCK_COLS
    acc0 = numba.carray(stack_f32(32), (32,))
    acc1 = numba.carray(stack_f32(32), (32,))
    for jb in range(0, full, _BLOCK_COLS):
        w0 = w[0, jb : jb + 32]
        for t in range(0, rows - 1, 2):
            xt = x[t]
            xu = x[t + 1]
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
        for t in range(rows - rows % 2):
            matmul_rows(x, w, out, t, full)
    if rows % 2 == 1:
        matmul_rows(x, w, out, rows - 1, 0)


@njit(cache=True)
def residual_norm(
    x: np.ndarray,
    bias: np.ndarray,
    residual: np.ndarray,
    gain: np.ndarray,
    shift: np.ndarray,
    eps: np.float32,
    out: np.ndarray,
    sq: np.ndarray,
) -> None:
    """``out = LayerNorm((x + bias) + residual)`` per row, as the numpy layer norm:
    mean and variance by :func:`~predictors.forward_kernels.block_sum8`, then ``(x - mean) / sqrt(var + eps) * gain +
    shift``. x, residual, out (T, d) (out distinct from both); bias, gain, shift (d,);
    sq (d,) scratch."""
    rows, d = x.shape
    fd = np.float32(d)
    acc = numba.carray(stack_f32(8), (8,))
    for t in range(rows):
        o = out[t]
        for k in range(d):
            o[k] = (x[t, k] + bias[k]) + residual[t, k]
        mean = block_sum8(o, d, acc) / fd
        for k in range(d):
            o[k] = o[k] - mean
            sq[k] = o[k] * o[k]
        var = block_sum8(sq, d, acc) / fd
        scale = np.float32(np.sqrt(var + eps))
        for k in range(d):
            o[k] = (o[k] / scale) * gain[k] + shift[k]


@njit(cache=True)
def exp_rows(x: np.ndarray) -> None:
    """``x = exp32(x)`` element-wise in place, x (R, C) float32, written without branches
    so the compiler vectorises it (the same operations as :func:`exp32`, the same bits)."""
    for r in range(x.shape[0]):
        row = x[r]
        for i in range(row.shape[0]):
            d = np.float64(row[i])
            c = d if d > -104.0 else -104.0
            c = c if c < 88.8 else 88.8
            v = _exp_in_range(c)
            row[i] = np.float32(v if d == d else d)


@njit(cache=True)
def attention(
    qkv: np.ndarray,
    heads: int,
    context: np.ndarray,
    keys: np.ndarray,
    values: np.ndarray,
    scores: np.ndarray,
    queries: np.ndarray,
) -> None:
    """Softmax attention of one person: qkv (T, 3d) (queries pre-scaled) → context (T, d).

    Scratch: keys (d, H·T) and values (H·T, d), zero outside their head blocks (the
    caller zeroes them once), scores (T, H·T), queries (T, d) (a contiguous copy). With
    the keys of head h in rows ``h·dh:(h+1)·dh``, columns ``h·T:(h+1)·T`` of ``keys``,
    one product gives every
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
    for q in range(t_len):
        for e in range(d):
            queries[q, e] = qkv[q, e]
    matmul(queries, keys, scores)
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
    exp_rows(scores)
    for q in range(t_len):
        row = scores[q]
        for h in range(heads):
            s = row[h * t_len : (h + 1) * t_len]
            total = s[0]
            for k in range(1, t_len):
                total += s[k]
            for k in range(t_len):
                s[k] = s[k] / total
    matmul(scores, values, context)
