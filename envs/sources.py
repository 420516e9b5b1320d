"""Data sources for the environment: layouts and recordings, loaded once per process."""

from __future__ import annotations

import functools
import logging
from collections.abc import Sequence
from pathlib import Path
from typing import Final

import numpy as np

from thor_sim.data.errors import DataError, fmt_num
from thor_sim.data.model import TIME_STEP, Recording
from thor_sim.world.layout import Layout, default_layout, load_layout

logger = logging.getLogger(__name__)

OUTSIDE_MARGIN: Final[float] = 1.0
"""Logged positions may lie this far outside the layout's walls [m] (tracking noise,
people in doorways); farther out, the data does not belong to the layout."""


@functools.lru_cache(maxsize=8)
def get_layout(path: str | None) -> Layout:
    """The layout at ``path`` (None = the shipped THÖR-MAGNI lab layout)."""
    return default_layout() if path is None else load_layout(path)


@functools.lru_cache(maxsize=8)
def get_recordings(path: str | None) -> tuple[Recording, ...]:
    """Recordings on the 0.4 s grid from ``path`` (None = the built-in synthetic warehouse).

    Recordings at a higher rate (e.g. 100 Hz format C runs) are resampled with the
    published pipeline. Raises :class:`DataError` when none are found.
    """
    if path is None:
        from thor_sim.data.builtin import default_recordings

        recordings = list(default_recordings())
    else:
        from thor_sim.data.loaders import load_recordings
        from thor_sim.data.processing import resample_recording

        recordings = []
        for rec in load_recordings(Path(path)):
            if rec.dt < TIME_STEP * 0.99:
                rec = resample_recording(rec)
            recordings.append(rec)
    if not recordings:
        raise DataError("no recordings found", file=str(path))
    for rec in recordings:
        if abs(rec.dt - TIME_STEP) > 1e-6:
            raise DataError(
                f"recording {rec.name!r} has step {rec.dt:.4f} s; the environment needs "
                f"{fmt_num(TIME_STEP)} s",
                file=rec.source,
            )
    return tuple(recordings)


def check_inside_layout(
    recordings: Sequence[Recording],
    layout: Layout,
    *,
    margin: float = OUTSIDE_MARGIN,
    refuse: bool = True,
) -> None:
    """Refuse recordings with logged positions more than ``margin`` [m] outside the layout.

    People replayed outside the walls would never meet the robot, so the episode's numbers
    would describe an empty room. The message counts the offending samples, agents and
    recordings and names the first one (recording, agent, time, position). With
    ``refuse=False`` (programmatic scenes built in code) it is logged as a warning instead.
    """
    xmin, ymin, xmax, ymax = layout.bounds
    n_samples, agents, names = 0, 0, []
    first: tuple[Recording, int, int] | None = None
    for rec in recordings:
        pos = rec.positions
        with np.errstate(invalid="ignore"):
            outside = rec.valid & (
                (pos[..., 0] < xmin - margin)
                | (pos[..., 0] > xmax + margin)
                | (pos[..., 1] < ymin - margin)
                | (pos[..., 1] > ymax + margin)
            )
        if not outside.any():
            continue
        n_samples += int(outside.sum())
        agents += int(outside.any(axis=1).sum())
        names.append(rec.name)
        if first is None:
            agent, step = np.argwhere(outside)[0]
            first = (rec, int(agent), int(step))
    if first is None:
        return
    rec, agent, step = first
    x, y = rec.positions[agent, step]
    error = DataError(
        f"{n_samples} logged positions of {agents} agents in {len(names)} recordings lie more "
        f"than {fmt_num(margin)} m outside layout {layout.name!r} (x {fmt_num(xmin)}.."
        f"{fmt_num(xmax)} m, y {fmt_num(ymin)}..{fmt_num(ymax)} m); first: recording "
        f"{rec.name!r}, agent {rec.ag_ids[agent]!r} at t = {fmt_num(rec.times[step])} s, "
        f"({fmt_num(round(float(x), 3))}, {fmt_num(round(float(y), 3))}) m. The data does not "
        "belong to this layout: pass the layout it was recorded in",
        file=rec.source,
    )
    if refuse:
        raise error
    logger.warning("%s", error)


def find_recording(recordings: tuple[Recording, ...], name: str) -> Recording:
    """The recording called ``name``; the error lists the available names."""
    for rec in recordings:
        if rec.name == name:
            return rec
    names = [r.name for r in recordings]
    shown = names[:20] + (["..."] if len(names) > 20 else [])
    raise DataError(f"unknown recording {name!r}; available: {shown}")
