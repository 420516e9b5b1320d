"""The legend of an episode frame (:mod:`thor_sim.world.render`): one entry per action
present (its marker), per station kind of the layout and per scene element, forecast and
logged future apart."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Final

from matplotlib.lines import Line2D

from thor_sim.data.vocab import ACTIONS
from thor_sim.world.layout import Layout
from thor_sim.world.render_style import (
    CONTACT_COLOR,
    GOAL_COLOR,
    MARKER_COLOR,
    NO_ACTION_COLOR,
    PLAN_COLOR,
    ROBOT_COLOR,
    action_marker,
    station_style,
)

FORECAST_WIDTH: Final[float] = 2.0
"""[pt] solid forecast lines."""
LOGGED_WIDTH: Final[float] = 1.2
"""[pt] dashed logged futures."""
LOGGED_DASHES: Final[tuple[int, tuple[int, int]]] = (0, (3, 2))
"""Line style of the logged futures."""
ENTRY_COLOR: Final[str] = "#555555"
"""Line colour of the forecast and logged-future legend entries (frames draw each in its
person's colour)."""


def legend_handles(layout: Layout, actions: Sequence[int], scene: bool = True) -> list[Line2D]:
    """Legend handles (each with its label): ``actions`` (global indices, -1 for "(no
    label)") as their markers on a grey person, the layout's station kinds, then
    (``scene``) robot, goal, trail, planned path, forecast, logged future and contact."""
    handles: list[Line2D] = []
    for a in actions:
        marker = action_marker(int(a))
        label = ACTIONS[a] if 0 <= a < len(ACTIONS) else "(no label)"
        handles.append(
            Line2D(
                [],
                [],
                marker=marker or "o",
                markersize=7 if marker else 9,
                markerfacecolor=MARKER_COLOR if marker else NO_ACTION_COLOR,
                markeredgecolor="black",
                markeredgewidth=0.6,
                linestyle="none",
                label=label,
            )
        )
    for kind in sorted({s.kind for s in layout.stations}):
        marker, color = station_style(kind)
        handles.append(
            Line2D(
                [],
                [],
                marker=marker,
                color=color,
                markeredgecolor="black",
                linestyle="none",
                markersize=7,
                label=kind,
            )
        )
    if not scene:
        return handles
    handles += [
        Line2D(
            [], [], marker="o", color=ROBOT_COLOR, linestyle="none", markersize=8, label="robot"
        ),
        Line2D(
            [],
            [],
            marker="o",
            markerfacecolor="none",
            markeredgecolor=GOAL_COLOR,
            markeredgewidth=2.0,
            linestyle="none",
            markersize=8,
            label="robot goal",
        ),
        Line2D([], [], color=ROBOT_COLOR, linewidth=1.0, alpha=0.6, label="robot trail"),
        Line2D([], [], color=PLAN_COLOR, linewidth=1.6, linestyle=":", label="planned path"),
        Line2D([], [], color=ENTRY_COLOR, linewidth=FORECAST_WIDTH, label="forecast"),
        Line2D(
            [],
            [],
            color=ENTRY_COLOR,
            linewidth=LOGGED_WIDTH,
            linestyle=LOGGED_DASHES,
            label="logged future",
        ),
        Line2D(
            [],
            [],
            marker="X",
            color=CONTACT_COLOR,
            markeredgecolor="black",
            linestyle="none",
            markersize=8,
            label="contact",
        ),
    ]
    return handles


def draw_legend(
    figure: Any, layout: Layout, actions: Sequence[int], n_columns: int, scene: bool = True
) -> Any:
    """The legend of :func:`legend_handles` below the map, ``n_columns`` wide."""
    return figure.legend(
        handles=legend_handles(layout, actions, scene),
        loc="lower center",
        bbox_to_anchor=(0.5, 0.0),
        ncol=n_columns,
        fontsize=7,
        frameon=False,
        handlelength=1.6,
        borderaxespad=0.3,
        columnspacing=0.8,
    )
