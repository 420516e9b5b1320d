"""Compiled element-wise steps of the numpy transformer forward (numba).

Each kernel fuses a run of float32 numpy operations of :mod:`predictors.inference`
(bias adds, residual adds, ReLU, layer norm, mean pooling, the softmax's max and
normalisation) into one pass, and rounds exactly as numpy does: the same float32
operations in the same order, sums over a contiguous last axis in numpy's pairwise order
(:func:`pairwise_sum`), sums over another axis left to right. No fast-math, so LLVM
neither reassociates nor contracts into FMAs. The matrix products stay numpy/BLAS calls
and ``exp`` stays numpy's (libm's ``expf`` can differ in the last bit), so the forward is
bit-identical to the uncompiled sequence it replaces; every row of a batch goes through
the same code, so a row's result does not depend on the other rows.
"""

from __future__ import annotations

import numpy as np
from numba import njit

_BLOCK = 128  # numpy's PW_BLOCKSIZE


@njit(cache=True)
def _block_sum(a: np.ndarray, start: int, n: int) -> np.float32:
    """numpy's pairwise sum of ``a[start:start + n]`` for n <= 128 (one block)."""
    if n < 8:
        res = np.float32(0.0)
        for i in range(n):
            res += a[start + i]
        return res
    r0 = a[start]
    r1 = a[start + 1]
    r2 = a[start + 2]
    r3 = a[start + 3]
    r4 = a[start + 4]
    r5 = a[start + 5]
    r6 = a[start + 6]
    r7 = a[start + 7]
    i = 8
    end = n - n % 8
    while i < end:
        r0 += a[start + i]
        r1 += a[start + i + 1]
        r2 += a[start + i + 2]
        r3 += a[start + i + 3]
        r4 += a[start + i + 4]
        r5 += a[start + i + 5]
        r6 += a[start + i + 6]
        r7 += a[start + i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[start + i]
        i += 1
    return res


@njit(cache=True)
def pairwise_sum(a: np.ndarray, start: int, n: int) -> np.float32:
    """Sum of float32 ``a[start:start + n]`` in the order of numpy's pairwise summation
    (``np.add.reduce`` along a contiguous axis), float32 throughout.

    numpy halves a run longer than 128 (the left half a multiple of 8 long) until the
    pieces fit a block; that recursion is unrolled onto an explicit stack here (numba
    cannot cache recursive functions)."""
    if n <= _BLOCK:
        return _block_sum(a, start, n)
    starts = np.empty(64, np.int64)
    counts = np.empty(64, np.int64)
    phase = np.zeros(64, np.int64)
    values = np.empty(64, np.float32)
    top, nv = 0, 0
    starts[0], counts[0] = start, n
    while top >= 0:
        s, c = starts[top], counts[top]
        if c <= _BLOCK:
            values[nv] = _block_sum(a, s, c)
            nv += 1
            top -= 1
            continue
        half = c // 2
        half -= half % 8
        if phase[top] == 0:  # left half first
            phase[top] = 1
            starts[top + 1], counts[top + 1], phase[top + 1] = s, half, 0
            top += 1
        elif phase[top] == 1:  # then the right half
            phase[top] = 2
            starts[top + 1], counts[top + 1], phase[top + 1] = s + half, c - half, 0
            top += 1
        else:
            values[nv - 2] = values[nv - 2] + values[nv - 1]
            nv -= 1
            top -= 1
    return values[0]


@njit(cache=True)
def embed_relu(h: np.ndarray, table: np.ndarray, index: np.ndarray) -> None:
    """``h += table[index]`` (one row of ``table`` for every index if it has one row),
    then ReLU, in place. h (B, T, H), table (K, H), index (B, T) int."""
    b, t, hidden = h.shape
    single = table.shape[0] == 1
    for i in range(b):
        for j in range(t):
            row = 0 if single else index[i, j]
            if row < 0 or row >= table.shape[0]:
                raise IndexError("embed_relu: an index is outside the embedding table")
            for k in range(hidden):
                v = h[i, j, k] + table[row, k]
                h[i, j, k] = np.float32(0.0) if v < 0.0 else v


@njit(cache=True)
def add_bias(x: np.ndarray, bias: np.ndarray) -> None:
    """``x += bias`` in place: x (B, T, D), bias (T, D) or (1, D) broadcast over T."""
    b, t, d = x.shape
    single = bias.shape[0] == 1
    for i in range(b):
        for j in range(t):
            row = 0 if single else j
            for k in range(d):
                x[i, j, k] += bias[row, k]


@njit(cache=True)
def add_bias_relu(x: np.ndarray, bias: np.ndarray) -> None:
    """``x += bias`` then ReLU, in place: x (B, T, D), bias (D,)."""
    b, t, d = x.shape
    for i in range(b):
        for j in range(t):
            for k in range(d):
                v = x[i, j, k] + bias[k]
                x[i, j, k] = np.float32(0.0) if v < 0.0 else v


@njit(cache=True)
def block_sum8(v: np.ndarray, n: int, acc: np.ndarray) -> np.float32:
    """:func:`_block_sum` of ``v[:n]`` (``v`` contiguous; numpy's order for n <= 128) with
    the eight partial sums in ``acc`` (8,), so the compiler can keep them in one vector
    register."""
    if n < 8:
        res = np.float32(0.0)
        for i in range(n):
            res += v[i]
        return res
    for c in range(8):
        acc[c] = v[c]
    end = n - n % 8
    for i in range(8, end, 8):
        for c in range(8):
            acc[c] += v[i + c]
    res = ((acc[0] + acc[1]) + (acc[2] + acc[3])) + ((acc[4] + acc[5]) + (acc[6] + acc[7]))
    for i in range(end, n):
        res += v[i]
    return res


@njit(cache=True)
def _row_sum(v: np.ndarray, n: int, acc: np.ndarray) -> np.float32:
    """numpy's pairwise sum of the contiguous float32 ``v[:n]``."""
    if n <= _BLOCK:
        return block_sum8(v, n, acc)
    return pairwise_sum(v, 0, n)


@njit(cache=True)
def residual_norm(
    x: np.ndarray,
    bias: np.ndarray,
    residual: np.ndarray,
    gain: np.ndarray,
    shift: np.ndarray,
    eps: np.float32,
    out: np.ndarray,
) -> None:
    """``out = LayerNorm((x + bias) + residual)`` over the last axis, with the operations
    of the numpy layer norm (mean and variance summed in numpy's pairwise order, then
    ``(x - mean) / sqrt(var + eps) * gain + shift``). x, residual, out (B, T, D) (x is
    only read); bias, gain, shift (D,)."""
    b, t, d = x.shape
    fd = np.float32(d)
    acc = np.empty(8, np.float32)
    row = np.empty(d, np.float32)
    sq = np.empty(d, np.float32)
    for i in range(b):
        for j in range(t):
            for k in range(d):
                row[k] = (x[i, j, k] + bias[k]) + residual[i, j, k]
            mean = _row_sum(row, d, acc) / fd
            for k in range(d):
                row[k] = row[k] - mean
                sq[k] = row[k] * row[k]
            var = _row_sum(sq, d, acc) / fd
            scale = np.float32(np.sqrt(var + eps))
            for k in range(d):
                out[i, j, k] = (row[k] / scale) * gain[k] + shift[k]


@njit(cache=True)
def mean_over_time(h: np.ndarray, pooled: np.ndarray) -> None:
    """``pooled = h.sum(axis=1) / T`` (summed over time left to right, as numpy reduces a
    non-contiguous axis): h (B, T, D) → pooled (B, 1, D)."""
    b, t, d = h.shape
    ft = np.float32(t)
    for i in range(b):
        for k in range(d):
            s = h[i, 0, k]
            for j in range(1, t):
                s += h[i, j, k]
            pooled[i, 0, k] = s / ft


@njit(cache=True)
def subtract_max_keys(w: np.ndarray) -> None:
    """``w -= w.max(axis=-2)`` in place: attention scores (B, H, T_key, T_query)."""
    b, heads, tk, tq = w.shape
    m = np.empty(tq, np.float32)
    for i in range(b):
        for h in range(heads):
            for q in range(tq):
                m[q] = w[i, h, 0, q]
            for k in range(1, tk):
                for q in range(tq):
                    v = w[i, h, k, q]
                    if v > m[q] or np.isnan(v):
                        m[q] = v
            for k in range(tk):
                for q in range(tq):
                    w[i, h, k, q] -= m[q]


@njit(cache=True)
def normalise_keys(w: np.ndarray) -> None:
    """``w /= w.sum(axis=-2)`` in place (summed over keys left to right)."""
    b, heads, tk, tq = w.shape
    s = np.empty(tq, np.float32)
    for i in range(b):
        for h in range(heads):
            for q in range(tq):
                s[q] = w[i, h, 0, q]
            for k in range(1, tk):
                for q in range(tq):
                    s[q] += w[i, h, k, q]
            for k in range(tk):
                for q in range(tq):
                    w[i, h, k, q] /= s[q]


@njit(cache=True)
def embed_relu_rows(x: np.ndarray, table: np.ndarray, index: np.ndarray) -> None:
    """``x += table[index][:, None]`` (``table[0]`` for every row if it has one row),
    then ReLU, in place: x (B, 1, H), table (K, H), index (B,) int."""
    b, _, hidden = x.shape
    single = table.shape[0] == 1
    for i in range(b):
        row = 0 if single else index[i]
        if row < 0 or row >= table.shape[0]:
            raise IndexError("embed_relu_rows: an index is outside the embedding table")
        for k in range(hidden):
            v = x[i, 0, k] + table[row, k]
            x[i, 0, k] = np.float32(0.0) if v < 0.0 else v


@njit(cache=True)
def subtract_max_last(x: np.ndarray) -> None:
    """``x -= x.max(axis=-1)`` in place: x (B, P, A) float32."""
    b, p, a = x.shape
    for i in range(b):
        for j in range(p):
            m = x[i, j, 0]
            for k in range(1, a):
                v = x[i, j, k]
                if v > m or np.isnan(v):
                    m = v
            for k in range(a):
                x[i, j, k] -= m


@njit(cache=True)
def normalise_last(x: np.ndarray) -> None:
    """``x /= x.sum(axis=-1)`` in place (numpy's pairwise order): x (B, P, A) float32."""
    b, p, a = x.shape
    for i in range(b):
        for j in range(p):
            row = x[i, j]
            s = pairwise_sum(row, 0, a)
            for k in range(a):
                row[k] /= s


# ------------------------------------------------------------ encoding and decoding
@njit(cache=True)
def encode_batch(
    positions: np.ndarray,
    velocities: np.ndarray,
    actions: np.ndarray,
    agent_class: np.ndarray,
    state_mean: np.ndarray,
    state_inv_std: np.ndarray,
    action_lookup: np.ndarray,
    class_lookup: np.ndarray,
    no_action: int,
    needs_actions: bool,
    needs_class: bool,
    state: np.ndarray,
    local_actions: np.ndarray,
    local_classes: np.ndarray,
) -> bool:
    """``TransformerPredictor.encode`` for a batch that needs no error message: fills the
    scaled state (B, T, 4) float32 and the local actions (B, T) / classes (B,), rounding
    as the numpy code does (float32 cast, then ``- mean``, then ``* 1/std``);
    ``action_lookup`` is indexed by ``action - no_action``.

    Returns False, leaving the outputs incomplete, when the numpy code must run instead:
    fewer than 2 steps, an index outside a lookup table, a ``NO_ACTION`` step (local
    step) or an action outside the vocabulary for a model that
    needs actions, a class outside the vocabulary for a model that needs classes."""
    b, t = actions.shape
    if t < 2:
        return False
    n_lookup = action_lookup.shape[0]
    for i in range(b):
        for j in range(t):
            src = 1 if j == 0 else j
            for c in range(2):
                v = np.float32(positions[i, j, c]) - state_mean[c]
                state[i, j, c] = v * state_inv_std[c]
                w = np.float32(velocities[i, src, c]) - state_mean[2 + c]
                state[i, j, 2 + c] = w * state_inv_std[2 + c]
            if needs_actions and actions[i, j] == no_action:
                return False
            g = actions[i, j] - no_action
            if g < 0 or g >= n_lookup:
                return False
            local = action_lookup[g]
            if local < 0:
                if needs_actions:
                    return False
                local = 0
            local_actions[i, j] = local
        g = agent_class[i]
        if g < 0 or g >= class_lookup.shape[0]:
            return False
        local = class_lookup[g]
        if local < 0:
            if needs_class:
                return False
            local = 0
        local_classes[i] = local
    return True


@njit(cache=True)
def integrate_velocities(
    velocities: np.ndarray,
    std: np.ndarray,
    mean: np.ndarray,
    last: np.ndarray,
    dt: float,
    positions: np.ndarray,
) -> None:
    """``positions = last[:, None] + cumsum(v * std + mean, axis=1) * dt`` in float64 as
    numpy rounds it: scaled velocities (B, P, 2) float32, ``last`` (B, 2), positions
    (B, P, 2) float64."""
    b, p, _ = velocities.shape
    for i in range(b):
        for c in range(2):
            s = 0.0
            for k in range(p):
                v = np.float64(velocities[i, k, c]) * std[c] + mean[c]
                s = v if k == 0 else s + v
                positions[i, k, c] = last[i, c] + s * dt
