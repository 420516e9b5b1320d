"""Colours, station markers and frame geometry shared by the frame renderer and the plots.

Pure data and arithmetic (no matplotlib import): :mod:`thor_sim.world.render` draws with
these, and tests compare pixels against them.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from typing import Final

import numpy as np

from thor_sim.data.vocab import ACTIONS
from thor_sim.world.layout import Layout

_TAB20: Final[tuple[str, ...]] = (
    "#1f77b4",
    "#aec7e8",
    "#ff7f0e",
    "#ffbb78",
    "#2ca02c",
    "#98df8a",
    "#d62728",
    "#ff9896",
    "#9467bd",
    "#c5b0d5",
    "#8c564b",
    "#c49c94",
    "#e377c2",
    "#f7b6d2",
)
ACTION_COLORS: Final[tuple[str, ...]] = _TAB20[: len(ACTIONS)]
"""A colour per action index (``ACTIONS`` order), for plots that colour by action."""
NO_ACTION_COLOR: Final[str] = "#9e9e9e"
"""The colour of "no action label" in those plots."""
PERSON_COLORS: Final[tuple[str, ...]] = (
    "#1f77b4",
    "#ff7f0e",
    "#2ca02c",
    "#9467bd",
    "#8c564b",
    "#bcbd22",
    "#393b79",
    "#e7ba52",
    "#637939",
    "#7b4173",
)
"""Face colour of a person in frames, by recording row (cycling): who it is. Chosen apart
from the robot (near black), goal (red), plan (teal) and contact (magenta) colours."""
ACTION_MARKERS: Final[tuple[str, ...]] = (
    "o",
    "^",
    "s",
    "v",
    "<",
    "D",
    ">",
    "p",
    "*",
    "h",
    "P",
    "X",
    "d",
    "8",
)
"""Marker drawn on a person per action index (``ACTIONS`` order): what they do."""
MARKER_COLOR: Final[str] = "#ffffff"
"""Face colour of the action marker on a person."""
ROBOT_COLOR: Final[str] = "#222222"
"""The robot's disc and its trail."""
GOAL_COLOR: Final[str] = "#e31a1c"
"""The robot's goal ring."""
PLAN_COLOR: Final[str] = "#00a6b4"
"""The policy's planned path."""
CONTACT_COLOR: Final[str] = "#ff00ff"
"""Contact flags (a marker where each contact began; the robot's rim while in contact)."""
FORECAST_COLOR: Final[str] = "#444444"
"""A forecast that cannot be matched to a visible person."""

STATION_MARKERS: Final[dict[str, str]] = {
    "source": "^",
    "target": "v",
    "goal": "*",
    "card": "D",
    "hri": "h",
    "start": "P",
    "park": "X",
}
STATION_COLORS: Final[dict[str, str]] = {
    "box": "#a6611a",
    "bucket": "#2166ac",
    "bin": "#01665e",
    "lo": "#762a83",
    "goal": "#f1c232",
    "card": "#ffffff",
    "hri": "#d9d9d9",
}

TOP_PX: Final[int] = 20  # the title above the map
TICKS_PX: Final[int] = 34  # tick labels and "x [m]" below the map
LEFT_PX: Final[int] = 48  # tick labels and "y [m]" left of the map
RIGHT_PX: Final[int] = 8
LEGEND_COLUMN_PX: Final[int] = 130
LEGEND_ROW_PX: Final[int] = 14
N_SCENE_ENTRIES: Final[int] = 7
"""Legend rows after the actions and stations: robot, goal, trail, plan, forecast,
logged future, contact."""


def station_style(kind: str) -> tuple[str, str]:
    """(marker, colour) of a station kind: marker by role (``*_source`` ^, ``*_target`` v,
    goal *, card ◆, …), colour by carried object (box, bucket, bin, lo)."""
    family, _, role = kind.rpartition("_")
    marker = STATION_MARKERS.get(role or kind, STATION_MARKERS.get(kind, "o"))
    color = STATION_COLORS.get(family or kind, STATION_COLORS.get(kind, "#555555"))
    return marker, color


def action_color(action: int) -> str:
    """Colour of a global action index (``NO_ACTION`` and unknown indices give grey)."""
    return ACTION_COLORS[action] if 0 <= action < len(ACTION_COLORS) else NO_ACTION_COLOR


def person_color(row: int) -> str:
    """Face colour of the person in recording row ``row`` (:data:`PERSON_COLORS`, cycling)."""
    return PERSON_COLORS[int(row) % len(PERSON_COLORS)]


def action_marker(action: int) -> str:
    """Marker of a global action index; "" (none drawn) for ``NO_ACTION`` and unknown ones."""
    return ACTION_MARKERS[action] if 0 <= action < len(ACTION_MARKERS) else ""


def person_label(ag_id: str) -> str:
    """A short id drawn beside a person: ``Helmet_3`` → ``H3``; ids without a trailing
    number are cut to 4 characters."""
    match = re.fullmatch(r"(.*?)[_\- .#]*(\d+)", ag_id.strip())
    if match is None:
        return ag_id.strip()[:4]
    prefix, number = match.groups()
    return (prefix[:1].upper() if prefix else "") + number


def legend_actions_of(actions: Sequence[int]) -> list[int]:
    """The legend's action entries for the action indices present: each known action once
    in ``ACTIONS`` order, then ``NO_ACTION`` (-1) if an unlabelled person is present."""
    present = {int(a) for a in actions}
    known = [a for a in range(len(ACTIONS)) if a in present]
    return known + ([-1] if present - set(known) else [])


def legend_entries(layout: Layout, actions: Sequence[int], scene: bool = True) -> int:
    """Legend rows: the actions (-1: "(no label)"), each station kind and (``scene``) the
    robot's entries."""
    return len(actions) + len({s.kind for s in layout.stations}) + (N_SCENE_ENTRIES if scene else 0)


def wrap_label(text: str, width: int = 22, max_lines: int = 3) -> str:
    """``text`` broken into lines of at most ``width`` characters, after a ``:``, ``/``,
    ``_``, ``-``, ``.`` or space where one falls in the line (mid-word otherwise); beyond
    ``max_lines`` lines the last one ends in "…". Plot labels of long plugin names."""
    lines: list[str] = []
    rest = text
    while len(rest) > width:
        cut = max(rest.rfind(c, 1, width) for c in ":/_-. ")
        cut = width if cut < 0 else cut + 1
        lines.append(rest[:cut].rstrip())
        rest = rest[cut:].lstrip()
    lines.append(rest)
    if len(lines) > max_lines:
        lines = lines[: max_lines - 1] + [lines[max_lines - 1][: width - 1] + "…"]
    return "\n".join(lines)


def path_to_goal(path: np.ndarray, goal: np.ndarray | Sequence[float], radius: float) -> np.ndarray:
    """The drawn part of a planned path (T, 2) [m]: up to the first segment that comes
    within ``radius`` [m] of ``goal``, then the goal itself (a plan ends where the episode
    would); the whole path when it never comes that close."""
    pts = np.asarray(path, dtype=float).reshape(-1, 2)
    g = np.asarray(goal, dtype=float).reshape(2)
    if len(pts) == 0:
        return pts
    if np.hypot(*(pts[0] - g)) <= radius:
        return np.vstack([pts[:1], g])
    a, b = pts[:-1], pts[1:]
    ab = b - a
    length2 = np.einsum("ij,ij->i", ab, ab)
    t = np.clip(np.einsum("ij,ij->i", g - a, ab) / np.where(length2 > 0, length2, 1.0), 0, 1)
    near = np.hypot(*(a + t[:, None] * ab - g).T) <= radius
    if not near.any():
        return pts
    k = int(np.argmax(near))
    return np.vstack([pts[: k + 1], g])


def legend_shape(n_entries: int, width: int) -> tuple[int, int]:
    """(columns, height [px]) of a legend of ``n_entries`` below a map ``width`` px wide."""
    n_columns = max(1, (width - 16) // LEGEND_COLUMN_PX)
    rows = -(-n_entries // n_columns)
    return n_columns, rows * LEGEND_ROW_PX + 8


def frame_size_for(
    layout: Layout,
    width: int = 960,
    legend_actions: Sequence[int] | None = None,
    *,
    scene: bool = True,
) -> tuple[int, int]:
    """A (W, H) [px] frame size, both multiples of 16, that fits ``layout``'s aspect ratio
    and the legend (all actions and "(no label)" unless ``legend_actions`` is given; -1
    is "(no label)"; ``scene``: the robot's entries) below the map."""
    width = 16 * max(4, round(width / 16))
    xmin, ymin, xmax, ymax = layout.bounds
    aspect = (xmax - xmin + 0.6) / (ymax - ymin + 0.6)
    actions = [*range(len(ACTIONS)), -1] if legend_actions is None else legend_actions
    _, legend_px = legend_shape(legend_entries(layout, list(actions), scene), width)
    height = (width - LEFT_PX - RIGHT_PX) / aspect + TOP_PX + TICKS_PX + legend_px
    return width, 16 * max(4, -(-int(np.ceil(height)) // 16))
