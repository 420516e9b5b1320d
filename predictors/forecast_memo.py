"""An exact memo of a learned predictor's per-person outputs.

The fused forward gives a person the same bits whatever else is in the batch
(:mod:`predictors.fused_forward`), and so do the input encoding and the velocity
integration around it: a person's forecast is a function of that person's input row
alone (observed positions and velocities, actions, class). People replayed from a
recording have the same input rows in every episode that passes the same grid step, so
runs of many episodes over the same recordings (sweeps with paired policies, training,
vector envs) repeat much of their forward work. :class:`ForecastMemo` keeps the outputs
of recent rows keyed on the rows' exact bits: a hit is the stored result of the same
input, never an approximation; anything else is computed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from predictors import memo_kernels
from predictors.memo_kernels import HITS, MISSES

DEFAULT_CAPACITY = 16384
"""Rows kept: about 1 KB each for the shipped models, so about 16 MB when full; a full
memo starts again empty."""


@dataclass(frozen=True)
class MemoStats:
    """Rows looked up since the last :meth:`ForecastMemo.clear`."""

    hits: int
    misses: int

    @property
    def hit_rate(self) -> float:
        """Share of rows found (0 when none was looked up)."""
        total = self.hits + self.misses
        return self.hits / total if total else 0.0


class ForecastMemo:
    """Per-row outputs of :func:`~predictors.fused_forward.predict_batch` keyed on the
    exact bits of each row's inputs (``capacity`` rows; see :mod:`predictors.memo_kernels`).

    Args:
        obs_len: observed steps T of a row; pred_len: forecast steps P of the future
            output (0 for a model without a trajectory head); n_logits: logits per row
            (P·A, or 0 without an action head).

    The tables are allocated at the first :meth:`predict` (about 1 KB per row).
    """

    def __init__(
        self, obs_len: int, pred_len: int, n_logits: int, capacity: int = DEFAULT_CAPACITY
    ) -> None:
        if capacity < 1:
            raise ValueError(f"ForecastMemo capacity must be at least 1, got {capacity}")
        self.obs_len, self.pred_len, self.n_logits = obs_len, pred_len, n_logits
        self.capacity = capacity
        self._tables: tuple[np.ndarray, ...] | None = None
        self._counters = np.zeros(3, np.int64)

    def __getstate__(self) -> dict[str, int]:
        """Pickled empty: a copy sent to another process starts its own memo."""
        return {
            "obs_len": self.obs_len,
            "pred_len": self.pred_len,
            "n_logits": self.n_logits,
            "capacity": self.capacity,
        }

    def __setstate__(self, state: dict[str, int]) -> None:
        self.__init__(**state)  # type: ignore[misc]

    def __len__(self) -> int:
        """Rows stored."""
        return int(self._counters[0])

    @property
    def stats(self) -> MemoStats:
        """Hits and misses since the last :meth:`clear`."""
        return MemoStats(int(self._counters[HITS]), int(self._counters[MISSES]))

    def clear(self) -> None:
        """Forget every row and reset the counts."""
        if self._tables is not None:
            self._tables[1][:] = -1
        self._counters[:] = 0

    def _allocate(self) -> tuple[np.ndarray, ...]:
        n_slots = 1 << (2 * self.capacity - 1).bit_length()  # a power of two ≥ 2·capacity
        self._tables = (
            np.zeros((self.capacity, 5 * self.obs_len + 1), np.uint64),  # keys
            np.full(n_slots, -1, np.int64),  # slot → entry
            np.zeros(n_slots, np.uint64),  # slot → hash
            np.empty((self.capacity, self.pred_len, 2)),  # future positions
            np.empty((self.capacity, self.n_logits), np.float32),  # logits
        )
        return self._tables

    def predict(
        self,
        packed: tuple[np.ndarray, np.ndarray],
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
    ) -> bool | None:
        """:func:`~predictors.fused_forward.predict_batch` through the memo (same
        arguments after the packed weights, same outputs and return value), or None when
        the inputs are not of the dtypes a key is defined for (float64 positions and
        velocities (B, T, 2), int64 actions (B, T) and classes (B,)): the caller then
        computes every row."""
        if (
            positions.dtype != np.float64
            or velocities.dtype != np.float64
            or actions.dtype != np.int64
            or agent_class.dtype != np.int64
            or actions.shape[1] != self.obs_len
        ):
            return None
        tables = self._tables if self._tables is not None else self._allocate()
        return bool(
            memo_kernels.memo_predict(
                *packed,
                heads,
                np.ascontiguousarray(positions),
                np.ascontiguousarray(velocities),
                np.ascontiguousarray(actions),
                np.ascontiguousarray(agent_class),
                encoding,
                vel_std,
                vel_mean,
                dt,
                future,
                logits,
                *tables,
                self._counters,
            )
        )
