"""Drawing a layout (walls, areas, obstacles, stations) on a matplotlib axes, shared by the
episode frames (:mod:`thor_sim.world.render`) and the occupancy heatmap
(:mod:`thor_sim.world.heatmap`)."""

from __future__ import annotations

from typing import Any

import numpy as np
from matplotlib.patches import Polygon, Rectangle

from thor_sim.world.layout import Layout
from thor_sim.world.render_style import station_style


def draw_layout(ax: Any, layout: Layout) -> None:
    """Draw ``layout`` on ``ax`` (data units metres, equal aspect, 0.3 m margin)."""
    xmin, ymin, xmax, ymax = layout.bounds
    margin = 0.3
    ax.set_xlim(xmin - margin, xmax + margin)
    ax.set_ylim(ymin - margin, ymax + margin)
    ax.set_aspect("equal", adjustable="box")
    ax.tick_params(labelsize=7)
    ax.set_facecolor("#f7f7f2")
    ax.add_patch(
        Rectangle(
            (xmin, ymin), xmax - xmin, ymax - ymin, fill=False, edgecolor="black", linewidth=2.5
        )
    )
    for area in layout.areas:
        x0, y0, x1, y1 = area.bounds
        ax.add_patch(
            Rectangle(
                (x0, y0),
                x1 - x0,
                y1 - y0,
                fill=False,
                edgecolor="#777777",
                linestyle="--",
                linewidth=1.0,
            )
        )
        ax.text(x0, y1, area.name, fontsize=6, color="#555555", ha="left", va="bottom")
    for obstacle in layout.obstacles:
        ax.add_patch(
            Polygon(
                np.asarray(obstacle.polygon),
                closed=True,
                facecolor="#8d8d8d",
                edgecolor="#3a3a3a",
                linewidth=1.0,
                zorder=2,
            )
        )
    for station in layout.stations:
        marker, color = station_style(station.kind)
        x, y = np.asarray(station.position, dtype=float)
        ax.plot(
            [x],
            [y],
            marker=marker,
            color=color,
            markersize=9,
            markeredgecolor="black",
            markeredgewidth=0.5,
            linestyle="none",
            zorder=3,
        )
