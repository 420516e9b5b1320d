"""A pygame window showing rendered frames (``render_mode="human"``).

pygame is an optional dependency (``pip install thor-sim[viz]``) imported only when a
window opens. The window shows each frame (H, W, 3) uint8 and then waits so that frames
follow each other at ``fps`` [1/s] (the env's ``metadata["render_fps"]`` = 1 / dt), like
HighwayEnv's and robot_sf's human mode. Closing the window ends the display; further
frames are dropped with one warning.
"""

from __future__ import annotations

import logging
from typing import Any

import numpy as np

logger = logging.getLogger(__name__)

INSTALL_HINT = 'render_mode="human" needs pygame: pip install thor-sim[viz] (or pip install pygame)'


def import_pygame() -> Any:
    """The ``pygame`` module, or ImportError naming the ``viz`` extra."""
    try:
        import pygame
    except ImportError as exc:
        raise ImportError(INSTALL_HINT) from exc
    return pygame


class FrameWindow:
    """One pygame window; :meth:`show` displays a frame and paces to ``fps``.

    Arguments:
        fps: frames per second of real time (> 0).
        title: the window caption.
    """

    def __init__(self, fps: float, title: str = "thor-sim") -> None:
        if not fps > 0:
            raise ValueError(f"fps must be positive, got {fps}")
        self.fps = float(fps)
        self.title = title
        self._pygame = import_pygame()
        self._screen: Any = None
        self._clock: Any = None
        self.closed = False

    def show(self, frame: np.ndarray) -> None:
        """Display ``frame`` (H, W, 3) uint8 and wait until ``1 / fps`` s after the last one."""
        if self.closed:
            return
        pg = self._pygame
        frame = np.asarray(frame)
        if frame.ndim != 3 or frame.shape[2] != 3 or frame.dtype != np.uint8:
            raise ValueError(f"a frame must be (H, W, 3) uint8, got {frame.shape} {frame.dtype}")
        height, width = frame.shape[:2]
        if self._screen is None or self._screen.get_size() != (width, height):
            if not pg.display.get_init():
                pg.display.init()
            self._screen = pg.display.set_mode((width, height))
            pg.display.set_caption(self.title)
            self._clock = pg.time.Clock()
        for event in pg.event.get():
            if event.type == pg.QUIT:
                logger.warning("the render window was closed; further frames are not shown")
                self.close()
                return
        pg.surfarray.blit_array(self._screen, frame.swapaxes(0, 1))
        pg.display.flip()
        self._clock.tick(self.fps)

    def close(self) -> None:
        """Close the window (idempotent)."""
        if self._screen is not None:
            self._pygame.display.quit()
            self._screen = None
        self.closed = True
