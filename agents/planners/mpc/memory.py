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
from numba import njit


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
        m = len(now)
        all_now, all_future = self.update_in_frame(now, future, 0j, 1 + 0j)
        return all_now[m:], all_future[m:]

    def update_in_frame(
        self, now: np.ndarray, future: np.ndarray, origin: complex, rot: complex
    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`update` for people given in a frame whose world coordinates are
        ``origin + rot · p`` (the robot's): the present people followed by the ghosts,
        now (M + G,) and at steps 1..T (M + G, T), in that frame."""
        if not self.steps:
            return now, future
        tracks = self.tracks if len(self.tracks) else self.tracks.reshape(0, future.shape[1])
        all_now, all_future, self.tracks, self.ages = _remember(
            tracks,
            self.ages,
            self.steps,
            self.gate,
            np.ascontiguousarray(now, dtype=np.complex128),
            np.ascontiguousarray(future, dtype=np.complex128),
            complex(origin),
            complex(rot),
        )
        return all_now, all_future


@njit(cache=True)
def _remember(
    tracks: np.ndarray,
    ages: np.ndarray,
    steps: int,
    gate: float,
    now: np.ndarray,
    future: np.ndarray,
    origin: complex,
    rot: complex,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(people and ghosts now, and at each step, in the given frame; the new tracks (world)
    and their ages) of :meth:`TrackMemory.update_in_frame`."""
    m, t_steps = future.shape
    world_now = np.empty(m, dtype=np.complex128)
    tracks_out_rows = m
    for j in range(m):
        world_now[j] = origin + rot * now[j]
    keep = np.zeros(len(tracks), dtype=np.bool_)
    for i in range(len(tracks)):
        if ages[i] >= steps:
            continue
        gone = True
        for j in range(m):
            if abs(tracks[i, 0] - world_now[j]) <= gate:
                gone = False
                break
        keep[i] = gone
    g = int(keep.sum())
    tracks_out_rows += g
    new_tracks = np.empty((tracks_out_rows, t_steps), dtype=np.complex128)
    new_ages = np.zeros(tracks_out_rows, dtype=np.int64)
    for j in range(m):
        for t in range(t_steps):
            new_tracks[j, t] = origin + rot * future[j, t]
    if not g:
        return now, future, new_tracks, new_ages
    all_now = np.empty(m + g, dtype=np.complex128)
    all_future = np.empty((m + g, t_steps), dtype=np.complex128)
    all_now[:m] = now
    all_future[:m] = future
    back = rot.conjugate()
    r = m
    for i in range(len(tracks)):
        if not keep[i]:
            continue
        # the ghost follows its forecast one step on (held at its end once it runs out)
        all_now[r] = (tracks[i, 0] - origin) * back
        for t in range(t_steps):
            q = tracks[i, min(t + 1, t_steps - 1)]
            new_tracks[r, t] = q
            all_future[r, t] = (q - origin) * back
        new_ages[r] = ages[i] + 1
        r += 1
    return all_now, all_future, new_tracks, new_ages
