"""Writing frames to ``.gif`` / ``.mp4`` / ``.png`` files with imageio
(:func:`write_animation`, re-exported by :mod:`thor_sim.world.render`)."""

from __future__ import annotations

import logging
from collections.abc import Iterable
from pathlib import Path
from typing import Final

import numpy as np

logger = logging.getLogger(__name__)

SUFFIXES: Final[tuple[str, ...]] = (".gif", ".mp4", ".png")
"""File types :func:`write_animation` writes."""


def write_animation(
    frames: Iterable[np.ndarray], path: str | Path, *, fps: float | None = None
) -> Path:
    """Write frames (each (H, W, 3) uint8) to ``path``: ``.gif`` or ``.mp4`` animation
    playing ``fps`` frames per second of real time (for episodes the env's
    ``metadata["render_fps"]``), or ``.png`` (the first frame). GIF frame durations are
    whole centiseconds (``1000 / fps`` ms rounded to 10 ms). Returns the path; raises
    ValueError for another suffix, no frames, or an animation without ``fps > 0``."""
    import imageio.v2 as imageio_v2
    import imageio.v3 as iio

    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in SUFFIXES:
        raise ValueError(f"cannot write {path}: the file type must be one of {list(SUFFIXES)}")
    if suffix != ".png" and (fps is None or not fps > 0):
        raise ValueError(f"an animation needs a positive fps (frames per second), got {fps}")
    iterator = iter(frames)
    first = next(iterator, None)
    if first is None:
        raise ValueError(f"no frames to write to {path}")
    path.parent.mkdir(parents=True, exist_ok=True)
    if suffix == ".png":
        iio.imwrite(path, first)
    elif suffix == ".gif":
        iio.imwrite(path, np.stack([first, *iterator]), duration=10 * round(100.0 / fps), loop=0)
    else:
        writer = imageio_v2.get_writer(path, fps=fps, codec="libx264", macro_block_size=16)
        try:
            writer.append_data(first)
            for frame in iterator:
                writer.append_data(frame)
        finally:
            writer.close()
    logger.info("wrote %s", path)
    return path
