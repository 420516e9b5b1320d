"""Training curves of several seeds: every seed thin, their mean thick, per source.

:func:`write_seed_curves` reads the ``curves.csv`` of each run (written by
:func:`agents.training.curves.write_curves`) and draws, for each group (a forecast
source of ``compare-forecasts``, or the one setting of ``policy train --seeds``), the
rolling-mean return, success and collision rate of every seed as a thin line and the mean
over the seeds as a thick line of the same colour. The mean is taken on a common grid of
env steps (each seed's rolling mean interpolated linearly, inside the steps every seed
covers).
"""

from __future__ import annotations

import csv
import logging
from collections.abc import Mapping
from pathlib import Path
from typing import Final

import numpy as np

from agents.training.curves import CURVE_COLUMNS, rolling_curves

logger = logging.getLogger(__name__)

GRID_POINTS: Final[int] = 200
"""Env-step grid of the mean curve."""
PANELS: Final[tuple[tuple[str, str], ...]] = (
    ("episode_return", "episode return"),
    ("success", "success rate"),
    ("collision", "collision rate"),
)


def read_curves(path: Path) -> list[tuple[int, float, float, float]]:
    """The rows of one run's ``curves.csv`` (a ValueError naming the file and row when
    it is not the four columns ``write_curves`` writes)."""
    with path.open(newline="") as f:
        reader = csv.reader(f)
        header = next(reader, None)
        if header is None or tuple(header) != CURVE_COLUMNS:
            raise ValueError(f"{path}: expected the header {','.join(CURVE_COLUMNS)}, got {header}")
        rows = []
        for line, row in enumerate(reader, start=2):
            try:
                steps, ret, success, collision = row
                rows.append((int(steps), float(ret), float(success), float(collision)))
            except ValueError:
                raise ValueError(f"{path}, row {line}: expected 4 numbers, got {row}") from None
    return rows


def mean_curve(
    curves: list[dict[str, np.ndarray]], column: str, points: int = GRID_POINTS
) -> tuple[np.ndarray, np.ndarray] | None:
    """(steps, mean over runs) of ``column`` on a grid inside every run's step range;
    None when the runs share no step range."""
    starts = [float(c["timesteps"][0]) for c in curves]
    stops = [float(c["timesteps"][-1]) for c in curves]
    low, high = max(starts), min(stops)
    if high < low:
        return None
    grid = np.linspace(low, high, points) if high > low else np.array([low])
    values = [np.interp(grid, c["timesteps"], c[column]) for c in curves]
    return grid, np.mean(values, axis=0)


def write_seed_curves(
    runs: Mapping[str, Mapping[int, Path]], png: Path, *, window: int = 100
) -> Path | None:
    """``png``: group → seed → ``curves.csv``; each seed thin, the mean thick. Runs
    without a ``curves.csv`` or without finished episodes are left out (logged); None
    when nothing is left or matplotlib is missing."""
    data: dict[str, dict[int, dict[str, np.ndarray]]] = {}
    for group, seeds in runs.items():
        for seed, path in seeds.items():
            if not path.is_file():
                logger.warning("%s seed %d: no %s, left out of %s", group, seed, path, png)
                continue
            rows = read_curves(path)
            if rows:
                data.setdefault(group, {})[seed] = rolling_curves(rows, window)
    if not data:
        return None
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        from matplotlib.ticker import EngFormatter, MaxNLocator
    except ModuleNotFoundError:
        logger.warning("matplotlib is not installed: no %s", png)
        return None
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.0))
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for k, (group, seeds) in enumerate(data.items()):
        colour = colours[k % len(colours)]
        curves = list(seeds.values())
        for ax, (column, _) in zip(axes, PANELS, strict=True):
            for c in curves:
                ax.plot(c["timesteps"], c[column], color=colour, lw=0.7, alpha=0.45)
            mean = mean_curve(curves, column)
            if mean is not None:
                label = f"{group} (mean of {len(curves)} seeds)"
                ax.plot(*mean, color=colour, lw=2.4, label=label)
    for ax, (_, ylabel) in zip(axes, PANELS, strict=True):
        ax.set_ylabel(ylabel)
        ax.set_xlabel("env steps")
        ax.xaxis.set_major_formatter(EngFormatter(sep=""))
        ax.xaxis.set_major_locator(MaxNLocator(5, steps=[1, 2, 2.5, 5, 10]))
        ax.grid(alpha=0.3)
    for ax in axes[1:]:
        ax.set_ylim(-0.02, 1.02)
    axes[0].legend(fontsize=8)
    fig.suptitle(
        f"training curves (rolling mean of {window} episodes; thin: one seed)", fontsize=10
    )
    fig.tight_layout()
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=90)
    plt.close(fig)
    return png
