"""Track memory of ``predictive-mpc``: people who vanish from the observation are kept for
a few steps, moving along the last forecast the robot had for them.

Logged people vanish for a few steps when their tracking drops out (occlusion; the
built-in warehouse draws such dropouts, as motion-capture logs have them) and reappear
further along their way, sometimes right at the robot. A planner that forgets them the
moment they vanish plans through the place where they reappear. The memory keeps every
person of the previous decision that no current person matches (no present person within
``gate`` of where the previous forecast put them now) as a *ghost* for up to ``steps``
decisions, following that forecast shifted by one step per decision (held at its last
position once the forecast runs out). People without a forecast were held at their last
position, so with predictor ``none`` a ghost stays where the person was last seen: the
no-prediction baseline stays a baseline.

Positions are complex world coordinates x + iy [m]; T is the forecast horizon.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class TrackMemory:
    """The people of the last decision and the ghosts (one episode).

    Attributes:
        steps: decisions a vanished person is kept (0: no memory).
        gate: [m] a present person within this distance of where a track's forecast put
            it now is that track (it did not vanish).
        tracks: (P, T) complex: where each person of the last decision (present or ghost)
            was forecast at steps 1..T after it.
        ages: (P,) decisions since each was last observed (0: present last decision).
    """

    steps: int
    gate: float
    tracks: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), dtype=np.complex128))
    ages: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))

    def update(self, now: np.ndarray, future: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Ghost positions now (G,) and at steps 1..T (G, T) given the present people's
        world positions now (M,) and forecasts (M, T); remembers this decision's people."""
        no_ghosts = np.zeros(0, dtype=np.complex128), np.zeros((0, future.shape[1]), np.complex128)
        if not self.steps:
            return no_ghosts
        ghost_future = None
        if len(self.tracks):
            predicted = self.tracks[:, 0]
            if len(now):
                distance = np.abs(predicted[:, None] - now[None, :])
                gone = np.minimum.reduce(distance, axis=1) > self.gate
            else:
                gone = np.ones(len(predicted), dtype=bool)
            keep = gone & (self.ages < self.steps)
            if keep.any():
                kept = self.tracks[keep]
                ghost_now = kept[:, 0]
                ghost_future = np.concatenate([kept[:, 1:], kept[:, -1:]], axis=1)
                ghost_ages = self.ages[keep] + 1
        if ghost_future is None:  # nobody vanished (the common case)
            self.tracks = future.copy()
            self.ages = np.zeros(len(future), dtype=np.int64)
            return no_ghosts
        self.tracks = np.concatenate([future, ghost_future])
        self.ages = np.concatenate([np.zeros(len(future), dtype=np.int64), ghost_ages])
        return ghost_now, ghost_future
