"""Short tracking gaps filled by linear interpolation (the env's ``gap_fill``).

Motion-capture dropouts (markers occluded) are an artefact of the recording, not an
absence: the person was there. A **gap** is a run of untracked samples strictly between two
tracked samples of the same person; untracked samples before a person's first or after
their last tracked sample are not gaps. A gap of ``n`` missing samples *spans* ``n · dt``
seconds (``dt``: the recording's step; the time between its observed ends is
``(n + 1) · dt``). ``gap_fill`` [s] bounds the span: a gap with ``n · dt <= gap_fill``
(within :data:`BOUND_EPS`) is filled, a longer one stays an absence; 0 fills nothing.

A filled sample lies on the straight line between the gap's observed ends, at its time's
fraction of the way (:func:`thor_sim.world.index.lerp`); the velocities the index
differences from these positions are the line's constant velocity. Filled samples carry
no action label (``NO_ACTION``) and are flagged ``interpolated``.

:func:`gap_filled_index` is the one place recordings enter the replay with filling: the
index of the filled recording, built once per recording and bound, shared by the physics,
the observation, the forecast inputs and the episode log.

Units: positions [m], times [s].
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Final

import numpy as np

from thor_sim.data.model import Recording
from thor_sim.data.vocab import NO_ACTION
from thor_sim.world.cache import by_identity
from thor_sim.world.index import RecordingIndex, lerp, recording_index

BOUND_EPS: Final[float] = 1e-9
"""Slack [s] of the ``gap_fill`` comparison (a span of exactly the bound is filled)."""


@dataclass(frozen=True, eq=False)
class FilledTracks:
    """A recording with its short gaps filled.

    Attributes:
        recording: the filled recording (same name, times, people; ``valid`` True and
            ``positions`` interpolated on the filled samples, ``actions`` NO_ACTION there).
        interpolated: (P, T) bool, True exactly on the filled samples.
    """

    recording: Recording
    interpolated: np.ndarray


def gaps(valid: np.ndarray) -> list[tuple[int, int, int]]:
    """Every gap of ``valid`` (P, T) as ``(row, a, b)``: samples ``a`` and ``b`` are
    tracked, ``a + 1 .. b - 1`` (at least one) are not; in row, then time order."""
    out = []
    for row in range(valid.shape[0]):
        tracked = np.flatnonzero(valid[row])
        jumps = np.flatnonzero(np.diff(tracked) > 1)
        out.extend((row, int(tracked[j]), int(tracked[j + 1])) for j in jumps)
    return out


def fillable(n_missing: int, dt: float, gap_fill: float) -> bool:
    """Whether a gap of ``n_missing`` samples at step ``dt`` [s] is within ``gap_fill`` [s]."""
    return n_missing * dt <= gap_fill + BOUND_EPS


def fill_gaps(rec: Recording, gap_fill: float) -> FilledTracks:
    """``rec`` with every gap of span at most ``gap_fill`` [s] filled (see the module).

    ``gap_fill`` must be a finite number >= 0 (ValueError otherwise). With no gap to fill
    the recording itself is returned (and an all-False mask).
    """
    if not (np.isfinite(gap_fill) and gap_fill >= 0):
        raise ValueError(f"gap_fill must be a finite number of seconds >= 0, got {gap_fill!r}")
    valid = np.asarray(rec.valid, dtype=bool)
    interpolated = np.zeros(valid.shape, dtype=bool)
    dt = rec.dt
    todo = [g for g in gaps(valid) if fillable(g[2] - g[1] - 1, dt, gap_fill)]
    if not todo:
        interpolated.setflags(write=False)
        return FilledTracks(rec, interpolated)
    times = np.asarray(rec.times, dtype=np.float64)
    positions = np.array(rec.positions, dtype=np.float64)
    actions = np.array(rec.actions)
    for row, a, b in todo:
        inside = np.arange(a + 1, b)
        alpha = ((times[inside] - times[a]) / (times[b] - times[a]))[:, None]
        positions[row, inside] = lerp(positions[row, a], positions[row, b], alpha)
        interpolated[row, inside] = True
        actions[row, inside] = NO_ACTION
    filled = replace(rec, positions=positions, valid=valid | interpolated, actions=actions)
    interpolated.setflags(write=False)
    return FilledTracks(filled, interpolated)


@by_identity
def _filled_indices(rec: Recording) -> dict[float, RecordingIndex]:
    """Per recording: ``gap_fill`` → the index of the filled recording."""
    return {}


def gap_filled_index(rec: Recording, gap_fill: float) -> RecordingIndex:
    """The :class:`RecordingIndex` the replay reads for ``rec`` with ``gap_fill`` [s]:
    :func:`recording_index` of ``rec`` itself when nothing is filled (0, or no gap that
    short), else that of the filled recording with its ``interpolated`` mask (built once
    per recording and ``gap_fill``)."""
    found = _filled_indices(rec).get(gap_fill)
    if found is None:
        filled = fill_gaps(rec, gap_fill)
        if filled.recording is rec:
            found = recording_index(rec)
        else:
            found = RecordingIndex.build(filled.recording, filled.interpolated)
        _filled_indices(rec)[gap_fill] = found
    return found


def interpolation_errors(rec: Recording, k: int) -> np.ndarray:
    """Errors [m] of the linear interpolation over artificial gaps of ``k`` samples:
    inside every fully tracked stretch of every person, spans of ``k`` samples (one
    tracked sample apart: stride ``k + 1``) are removed and interpolated between their
    neighbours; returns the distance to the recorded position of every removed sample."""
    valid = np.asarray(rec.valid, dtype=bool)
    times = np.asarray(rec.times, dtype=np.float64)
    out = []
    for row in range(valid.shape[0]):
        tracked = np.flatnonzero(valid[row])
        for run in np.split(tracked, np.flatnonzero(np.diff(tracked) > 1) + 1):
            for i in range(0, len(run) - k - 1, k + 1):
                a, b = int(run[i]), int(run[i + k + 1])
                inside = np.arange(a + 1, b)
                alpha = ((times[inside] - times[a]) / (times[b] - times[a]))[:, None]
                guess = lerp(rec.positions[row, a], rec.positions[row, b], alpha)
                out.append(np.hypot(*(guess - rec.positions[row, inside]).T))
    return np.concatenate(out) if out else np.zeros(0)
