"""The compiled lookup and fill of :class:`~predictors.forecast_memo.ForecastMemo` (numba).

A row's key is the 64-bit words of its inputs: positions and velocities (T, 2) float64
as their bit patterns, actions (T,) and the class as int64 (``5T + 1`` words). The table
is open addressing with linear probing over ``slots`` (a power of two, at least twice the
capacity); a slot holds an entry index and the entry's hash, and a hit needs every key
word equal, so a hash collision is a miss, never a wrong row. When the entries are full
the table starts empty again (generational, no deletions).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from predictors.fused_forward import predict_batch

_PRIME = np.uint64(0x100000001B3)
_BASIS = np.uint64(0xCBF29CE484222325)
HITS = 1
"""``counters[HITS]``, ``counters[MISSES]``: rows found / computed; ``counters[0]``: entries."""
MISSES = 2


@njit(cache=True, inline="always")
def _mix(h: np.uint64) -> np.uint64:
    """splitmix64's finaliser (every input bit reaches every output bit)."""
    h = (h ^ (h >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    h = (h ^ (h >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return h ^ (h >> np.uint64(31))


@njit(cache=True)
def row_words(
    positions: np.ndarray, velocities: np.ndarray, actions: np.ndarray, agent_class: np.ndarray
) -> np.ndarray:
    """(B, 5T + 1) uint64 keys of contiguous positions / velocities (B, T, 2) float64,
    actions (B, T) int64 and classes (B,) int64."""
    b, t = actions.shape
    p = positions.reshape(positions.size).view(np.uint64)
    v = velocities.reshape(velocities.size).view(np.uint64)
    a = actions.reshape(actions.size).view(np.uint64)
    c = agent_class.view(np.uint64)
    words = np.empty((b, 5 * t + 1), np.uint64)
    for i in range(b):
        for k in range(2 * t):
            words[i, k] = p[i * 2 * t + k]
            words[i, 2 * t + k] = v[i * 2 * t + k]
        for k in range(t):
            words[i, 4 * t + k] = a[i * t + k]
        words[i, 5 * t] = c[i]
    return words


@njit(cache=True)
def row_hash(words: np.ndarray, i: int) -> np.uint64:
    """The 64-bit hash of key row ``i``."""
    h = _BASIS
    for k in range(words.shape[1]):
        h = (h ^ words[i, k]) * _PRIME
    return _mix(h)


@njit(cache=True)
def find(
    words: np.ndarray, i: int, h: np.uint64, keys: np.ndarray, slots: np.ndarray, hashes: np.ndarray
) -> tuple[int, int]:
    """(entry of key row ``i`` or -1, the slot where the probe stopped)."""
    mask = np.int64(slots.shape[0] - 1)
    s = np.int64(h & np.uint64(mask))
    width = words.shape[1]
    while slots[s] >= 0:
        e = slots[s]
        if hashes[s] == h:
            same = True
            for k in range(width):
                if keys[e, k] != words[i, k]:
                    same = False
                    break
            if same:
                return e, s
        s = np.int64((s + 1) & mask)
    return -1, s


@njit(cache=True)
def memo_predict(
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
    keys: np.ndarray,
    slots: np.ndarray,
    hashes: np.ndarray,
    stored_future: np.ndarray,
    stored_logits: np.ndarray,
    counters: np.ndarray,
) -> bool:
    """:func:`~predictors.fused_forward.predict_batch` (same arguments and outputs, same
    bits) with the rows found in the table copied from it and only the others computed,
    then stored. Returns False (the table unchanged, the outputs incomplete) where
    ``predict_batch`` does on the missing rows."""
    b, t = actions.shape
    words = row_words(positions, velocities, actions, agent_class)
    row_hashes = np.empty(b, np.uint64)
    missing = np.empty(b, np.int64)
    m = 0
    for i in range(b):
        h = row_hash(words, i)
        row_hashes[i] = h
        e, _ = find(words, i, h, keys, slots, hashes)
        if e < 0:
            missing[m] = i
            m += 1
        else:
            future[i] = stored_future[e]
            logits[i] = stored_logits[e]
    if m > 0:
        sub_pos = np.empty((m, t, 2))
        sub_vel = np.empty((m, t, 2))
        sub_act = np.empty((m, t), np.int64)
        sub_cls = np.empty(m, np.int64)
        for j in range(m):
            i = missing[j]
            sub_pos[j] = positions[i]
            sub_vel[j] = velocities[i]
            sub_act[j] = actions[i]
            sub_cls[j] = agent_class[i]
        sub_future = np.empty((m, future.shape[1], 2))
        sub_logits = np.empty((m, logits.shape[1]), np.float32)
        if not predict_batch(
            params,
            table,
            heads,
            sub_pos,
            sub_vel,
            sub_act,
            sub_cls,
            encoding,
            vel_std,
            vel_mean,
            dt,
            sub_future,
            sub_logits,
        ):
            return False
        capacity = keys.shape[0]
        for j in range(m):
            i = missing[j]
            future[i] = sub_future[j]
            logits[i] = sub_logits[j]
            if counters[0] >= capacity:  # full: start again empty
                slots[:] = -1
                counters[0] = 0
            e, s = find(words, i, row_hashes[i], keys, slots, hashes)
            if e >= 0:  # the same row twice in this batch
                continue
            e = counters[0]
            counters[0] += 1
            keys[e] = words[i]
            stored_future[e] = sub_future[j]
            stored_logits[e] = sub_logits[j]
            slots[s] = e
            hashes[s] = row_hashes[i]
    counters[HITS] += b - m
    counters[MISSES] += m
    return True
