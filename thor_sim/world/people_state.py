"""The people visible at one instant of a replay: :class:`PeopleState` and the world's
:meth:`PeopleStateMixin.people_state` (a half of :class:`thor_sim.world.replay.ReplayWorld`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from thor_sim.data.model import Recording
from thor_sim.world.index import OUTSIDE, RecordingIndex, lerp


@dataclass(frozen=True, eq=False)
class PeopleState:
    """The people visible at one instant (M of them).

    Attributes:
        index: (M,) int rows into the recording's per-agent arrays, ascending.
        ag_ids: (M,) agent ids.
        positions: (M, 2) interpolated logged positions [m].
        velocities: (M, 2) logged velocities [m/s]: the current log segment's velocity;
            exactly on a sample, the backward difference (forward if the previous sample
            is invalid, 0 if both neighbours are).
        actions: (M,) int action index (into ``ACTIONS``) of the latest sample, or
            ``NO_ACTION``.
        agent_class: (M,) int agent class index.
    """

    index: np.ndarray
    ag_ids: tuple[str, ...]
    positions: np.ndarray
    velocities: np.ndarray
    actions: np.ndarray
    agent_class: np.ndarray

    def __len__(self) -> int:
        return len(self.index)


def readonly(a: np.ndarray) -> np.ndarray:
    """``a``, made read-only."""
    a.setflags(write=False)
    return a


class PeopleStateMixin:
    """:meth:`people_state` of a :class:`~thor_sim.world.replay.ReplayWorld` (it reads the
    world's location on the log and its people source's tables)."""

    index: RecordingIndex
    recording: Recording
    _code: int
    _alpha: float
    _pos: np.ndarray
    _sample_vel: np.ndarray
    _seg_vel: np.ndarray
    _state_cache: dict[int, tuple[Any, ...]]
    _visible_rows: list[tuple[int, ...]]

    def people_state(self) -> PeopleState:
        """The people visible at :attr:`time`."""
        code = self._code
        cached = self._state_cache.get(code)
        if cached is None:
            rows = () if code == OUTSIDE else self._visible_rows[code]
            index = np.array(rows, dtype=np.int64)
            if code == OUTSIDE:
                k, p0, p1 = 0, np.zeros((0, 2)), np.zeros((0, 2))
                vel, actions = np.zeros((0, 2)), np.zeros(0, dtype=np.int64)
            else:
                k = code // 2
                p0 = self._pos[index, k]
                p1 = p0 if code % 2 == 0 else self._pos[index, k + 1]
                idx = self.index
                vel = (self._sample_vel if code % 2 == 0 else self._seg_vel)[index, k]
                actions = idx.actions[index, k]
            ag_ids = tuple(self.recording.ag_ids[r] for r in rows)
            cached = (
                readonly(index),
                ag_ids,
                p0,
                p1,
                readonly(vel),
                readonly(actions),
                readonly(self.index.agent_class[index]),
            )
            if len(self._state_cache) > 64:
                self._state_cache.clear()
            self._state_cache[code] = cached
        index, ag_ids, p0, p1, vel, actions, agent_class = cached
        alpha = self._alpha
        positions = p0.copy() if alpha == 0.0 else lerp(p0, p1, alpha)
        return PeopleState(index, ag_ids, positions, vel, actions, agent_class)
