"""Checks of a pinned episode, made before it runs: the robot's goal is reachable, a pinned
start leaves room for the whole time limit, and ``step()`` is called inside an episode.

Each refusal is a ``ValueError`` (a user error: exit code 2 on the command line) naming the
keys and values at fault.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from envs.config import EnvConfig
from thor_sim.data.errors import fmt_num, fmt_value
from thor_sim.data.model import Recording
from thor_sim.world.fields import field_planner
from thor_sim.world.layout import Layout
from thor_sim.world.planner import PlannerConfig

REACH_SLACK: float = 0.1
"""[m] the reachability test uses a clearance this much below the robot's radius (the
planner's 10 cm grid tests cell centres: a gap the robot just fits through stays open)."""


logger = logging.getLogger(__name__)
_WARNED: set[tuple[object, ...]] = set()


class ResetNeeded(gym.error.ResetNeeded, RuntimeError, ValueError):
    """``step()`` before the first ``reset()`` or after the episode ended: a mistake of the
    calling code, reported as a user error (a ``ValueError``) naming what to call."""


def _point(values: Sequence[float]) -> str:
    return "[" + ", ".join(fmt_num(round(float(v), 3)) for v in values) + "]"


def check_reachable(
    layout: Layout, start: Sequence[float], goal: Sequence[float], robot_radius: float
) -> None:
    """Refuse a fixed ``robot_start`` (x, y[, heading]) and ``goal`` (x, y) [m] that no
    path joins in ``layout`` (e.g. on two sides of a wall): every episode would time out.

    The path is the grid planner's (:class:`~thor_sim.world.planner.Planner`, 10 cm cells)
    with clearance ``robot_radius`` − :data:`REACH_SLACK`.
    """
    # (cached per layout and clearance: a reset with a pinned start and goal asks again
    # every episode, and building a planner takes tens of ms)
    planner = field_planner(layout, PlannerConfig(clearance=max(0.0, robot_radius - REACH_SLACK)))
    try:
        planner.plan(np.asarray(start[:2], dtype=np.float64), np.asarray(goal, dtype=np.float64))
    except ValueError:
        raise ValueError(
            f"goal {_point(goal)} cannot be reached from robot_start {_point(start[:2])} in "
            f"layout {layout.name!r}: no path keeps the robot (robot_radius "
            f"{fmt_num(robot_radius)} m) clear of the walls and obstacles between them, so "
            "every episode would time out; move robot_start or goal"
        ) from None


def check_window(rec: Recording, start_index: int, config: EnvConfig, *, refuse: bool) -> None:
    """A pinned ``start_time`` whose episode (``time_limit``) would run past the end of the
    recording stops early, counted as a timeout: refused (``refuse``: an episode spec, which
    pins one whole episode) or logged as a warning once per recording, start and limit (a
    reset: the caller may step only part of the episode)."""
    last = rec.n_steps - 1
    if start_index + config.max_steps <= last:
        return
    key = (rec.source, rec.name, start_index, config.max_steps)
    if not refuse and key in _WARNED:
        return
    start, end = float(rec.times[start_index]), float(rec.times[last])
    room = end - start
    latest = end - config.max_steps * rec.dt
    fix = (
        f"start at most at {fmt_num(round(latest, 6))} s or shorten time_limit to "
        f"{fmt_num(round(room, 6))} s"
        if latest >= float(rec.times[0])
        else f"shorten time_limit to {fmt_num(round(room, 6))} s"
    )
    message = (
        f"start_time {fmt_num(start)} s + time_limit {fmt_num(config.time_limit)} s = "
        f"{fmt_num(round(start + config.time_limit, 6))} s runs past the end of recording "
        f"{rec.name!r} ({fmt_num(round(end, 6))} s): the episode would stop after "
        f"{fmt_num(round(room, 6))} s and count as a timeout; {fix}"
    )
    if refuse:
        raise ValueError(message)
    _WARNED.add(key)
    logger.warning("%s", message)


def check_reset_arguments(seed: Any, options: Any, known: frozenset[str]) -> None:
    """Refuse a ``reset(seed=..., options=...)`` seed that is not an integer >= 0 (or None)
    and options that are not a mapping (or None); the option names are checked by the env."""
    if seed is not None and (
        isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0
    ):
        raise ValueError(f"reset(seed=...) must be an integer >= 0 or None, got {fmt_value(seed)}")
    if options is not None and not isinstance(options, Mapping):
        raise ValueError(
            f"reset(options=...) must be a mapping with keys among {sorted(known)} (or None), "
            f"got {type(options).__name__} {fmt_value(options)}"
        )
