"""Colours, station markers and frame geometry shared by the frame renderer and the plots.

Pure data and arithmetic (no matplotlib import): :mod:`thor_sim.world.render` draws with
these, and tests compare pixels against them.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Final

import numpy as np

from thor_sim.data.vocab import ACTIONS
from thor_sim.world.layout import Layout

_TAB20: Final[tuple[str, ...]] = (
    "#1f77b4", "#aec7e8", "#ff7f0e", "#ffbb78", "#2ca02c", "#98df8a", "#d62728",
    "#ff9896", "#9467bd", "#c5b0d5", "#8c564b", "#c49c94", "#e377c2", "#f7b6d2",
)  # fmt: skip
ACTION_COLORS: Final[tuple[str, ...]] = _TAB20[: len(ACTIONS)]
"""Face colour of a person per action index (``ACTIONS`` order)."""
NO_ACTION_COLOR: Final[str] = "#9e9e9e"
"""Face colour of a person without an action label."""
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

TOP_PX: Final[int] = 20  # time text above the map
TICKS_PX: Final[int] = 22  # tick labels below the map
LEFT_PX: Final[int] = 34
RIGHT_PX: Final[int] = 8
LEGEND_COLUMN_PX: Final[int] = 130
LEGEND_ROW_PX: Final[int] = 14
N_SCENE_ENTRIES: Final[int] = 6
"""Legend rows after the actions and stations: robot, goal, trail, plan, forecast /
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


def legend_entries(layout: Layout, actions: Sequence[int]) -> int:
    """Legend rows: the actions, "(no label)", each station kind and the scene entries."""
    return len(actions) + 1 + len({s.kind for s in layout.stations}) + N_SCENE_ENTRIES


def legend_shape(n_entries: int, width: int) -> tuple[int, int]:
    """(columns, height [px]) of a legend of ``n_entries`` below a map ``width`` px wide."""
    n_columns = max(1, (width - 16) // LEGEND_COLUMN_PX)
    rows = -(-n_entries // n_columns)
    return n_columns, rows * LEGEND_ROW_PX + 8


def frame_size_for(
    layout: Layout, width: int = 960, legend_actions: Sequence[int] | None = None
) -> tuple[int, int]:
    """A (W, H) [px] frame size, both multiples of 16, that fits ``layout``'s aspect ratio
    and the legend (all actions unless ``legend_actions`` is given) below the map."""
    width = 16 * max(4, round(width / 16))
    xmin, ymin, xmax, ymax = layout.bounds
    aspect = (xmax - xmin + 0.6) / (ymax - ymin + 0.6)
    actions = range(len(ACTIONS)) if legend_actions is None else legend_actions
    _, legend_px = legend_shape(legend_entries(layout, list(actions)), width)
    height = (width - LEFT_PX - RIGHT_PX) / aspect + TOP_PX + TICKS_PX + legend_px
    return width, 16 * max(4, -(-int(np.ceil(height)) // 16))
