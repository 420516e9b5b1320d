"""Data sources for the environment: layouts and recordings, loaded once per process."""

from __future__ import annotations

import functools
from pathlib import Path

from thor_sim.data.errors import DataError
from thor_sim.data.model import TIME_STEP, Recording
from thor_sim.world.layout import Layout, default_layout, load_layout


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
                f"{TIME_STEP} s",
                file=rec.source,
            )
    return tuple(recordings)


def find_recording(recordings: tuple[Recording, ...], name: str) -> Recording:
    """The recording called ``name``; the error lists the available names."""
    for rec in recordings:
        if rec.name == name:
            return rec
    names = [r.name for r in recordings]
    shown = names[:20] + (["..."] if len(names) > 20 else [])
    raise DataError(f"unknown recording {name!r}; available: {shown}")
