"""The data set's figures (``thor-sim data stats --plot FILE.png``): per-action speed
distributions and per-class and per-action tracklet counts, in the manner of the
THÖR-MAGNI Act paper's data figures.

Speeds follow :func:`thor_sim.data.stats.action_speeds` (the steps carrying each action);
counts are those of :func:`thor_sim.data.stats.compute_stats` (tracklets per agent class,
tracklets containing each action). matplotlib's Agg canvas, no pyplot state.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import numpy as np

from thor_sim.data.model import TrackletSet
from thor_sim.data.stats import action_speeds, compute_stats
from thor_sim.data.vocab import ACTIONS

logger = logging.getLogger(__name__)


def _action_color(name: str) -> Any:
    """The renderer's action colour (tab20, ``ACTIONS`` order)."""
    from matplotlib import colormaps

    return colormaps["tab20"](ACTIONS.index(name))


def stats_figure(tracklets: TrackletSet, *, title: str = "", dt: float | None = None) -> Any:
    """The figure: (a) speed distribution per action (box: quartiles, whiskers: 5th–95th
    percentile, white dot: mean), (b) tracklets per agent class, (c) tracklets per action."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    stats = compute_stats(tracklets, dt=dt)
    speeds = action_speeds(tracklets, dt=dt)
    fig = Figure(figsize=(13.0, 8.0), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    grid = fig.add_gridspec(2, 2, height_ratios=(1.25, 1.0))
    ax_speed = fig.add_subplot(grid[0, :])
    names = list(speeds)
    if names:
        boxes = ax_speed.boxplot(
            [speeds[n] for n in names],
            whis=(5, 95),
            showfliers=False,
            patch_artist=True,
            medianprops={"color": "black"},
            widths=0.6,
        )
        for patch, name in zip(boxes["boxes"], names, strict=True):
            patch.set_facecolor(_action_color(name))
        means = [float(np.mean(speeds[n])) for n in names]
        ax_speed.plot(
            np.arange(1, len(names) + 1),
            means,
            "o",
            color="white",
            markeredgecolor="black",
            markersize=5,
            label="mean",
        )
        labels = [f"{n}\n(n={speeds[n].size})" for n in names]
        ax_speed.set_xticks(np.arange(1, len(names) + 1), labels, fontsize=8)
        ax_speed.legend(loc="upper right", fontsize=8)
    else:
        ax_speed.text(0.5, 0.5, "no action labels", ha="center", va="center")
    ax_speed.set_ylim(bottom=0)
    ax_speed.set_ylabel("speed [m/s]")
    ax_speed.set_title("(a) speed per action (steps carrying the action; whiskers 5–95 %)")
    ax_speed.grid(axis="y", alpha=0.3)

    ax_class = fig.add_subplot(grid[1, 0])
    classes = stats["agent_classes"]
    bars = ax_class.barh(list(classes)[::-1], list(classes.values())[::-1], color="#4c72b0")
    ax_class.bar_label(bars, fontsize=8, padding=2)
    ax_class.set_xlabel("tracklets")
    ax_class.set_title("(b) tracklets per agent class")

    ax_action = fig.add_subplot(grid[1, 1])
    actions = stats["actions"]
    counts = [actions[n]["n_tracklets"] for n in actions]
    bars = ax_action.barh(
        list(actions)[::-1], counts[::-1], color=[_action_color(n) for n in actions][::-1]
    )
    ax_action.bar_label(bars, fontsize=8, padding=2)
    ax_action.set_xlabel("tracklets containing the action")
    ax_action.set_title("(c) tracklets per action")
    for ax in (ax_class, ax_action):
        ax.tick_params(labelsize=8)
        ax.margins(x=0.12)
    fig.suptitle(
        f"{title}{': ' if title else ''}{stats['n_tracklets']} tracklets from "
        f"{stats['n_recordings']} recordings, speed {stats['speed_mean']:.2f} ± "
        f"{stats['speed_std']:.2f} m/s",
        fontsize=11,
    )
    return fig


def plot_stats(
    tracklets: TrackletSet, path: str | Path, *, title: str = "", dt: float | None = None
) -> Path:
    """Write :func:`stats_figure` to ``path`` (a ``.png``); returns the path."""
    path = Path(path)
    if path.suffix.lower() != ".png":
        raise ValueError(f"--plot must end in .png, got {path.name!r}")
    fig = stats_figure(tracklets, title=title, dt=dt)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    logger.info("wrote %s", path)
    return path
