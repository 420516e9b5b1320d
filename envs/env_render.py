"""Rendering half of :class:`envs.warehouse_nav.WarehouseNavEnv`: the planned path drawn in
the frames, ``render()`` (``rgb_array`` frames or the pygame window of ``human``)."""

from __future__ import annotations

from typing import Any

import numpy as np


class RenderMixin:
    """``set_planned_path`` and ``render`` of the env (which sets ``render_mode``,
    ``metadata``, ``planned_path`` and ``_window``)."""

    render_mode: str | None
    metadata: dict[str, Any]
    planned_path: np.ndarray | None
    _window: Any

    def set_planned_path(self, path: np.ndarray | None) -> None:
        """The path the policy plans, (T, 2) world-frame [m] or None, drawn in the next
        frames (render loops pass a policy's ``planned_path`` after each ``predict``)."""
        if path is None:
            self.planned_path = None
            return
        arr = np.asarray(path, dtype=float)
        if arr.ndim != 2 or arr.shape[1] != 2:
            raise ValueError(f"planned_path must be a (T, 2) array [m], got shape {arr.shape}")
        self.planned_path = arr.copy()

    def render(self) -> np.ndarray | None:
        """``rgb_array``: the frame (H, W, 3) uint8; ``human``: show it in a pygame window
        paced to ``metadata["render_fps"]`` (also done by every reset and step) and return
        None. The frame shows the people coloured by action, each forecast from its person
        in that colour with the logged future dashed beside it, the robot with its trail,
        goal and :attr:`planned_path`, and the contacts so far."""
        if self.render_mode is None:
            return None
        frame = self._render_frame()
        if self.render_mode == "rgb_array":
            return frame
        if self._window is None:
            from thor_sim.world.render_window import FrameWindow

            self._window = FrameWindow(self.metadata["render_fps"], "thor-sim WarehouseNav-v1")
        self._window.show(frame)
        return None

    def _render_frame(self) -> np.ndarray:
        from envs.frame import env_frame

        return env_frame(self)
