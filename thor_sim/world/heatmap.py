"""Occupancy heatmap of a recording: how long people spent in each cell of the layout.

Every tracked sample counts one sampling period (``recording.dt`` [s]) for the cell
holding the logged position, so a cell's value is person-seconds spent there. Drawn on a
log colour scale over the layout (``thor-sim data render --heatmap``).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from thor_sim.data.model import Recording
from thor_sim.world.layout import Layout

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class Occupancy:
    """Person-seconds per grid cell.

    Attributes:
        seconds: (ny, nx) person-seconds [s] per cell (row 0 at ``y0``).
        x0, y0: lower-left corner of the grid [m].
        cell: cell side [m].
        n_samples: tracked samples counted (inside the grid).
        n_outside: tracked samples outside the layout bounds (not counted).
        start, end: the time window [s after the recording's first sample].
    """

    seconds: np.ndarray
    x0: float
    y0: float
    cell: float
    n_samples: int
    n_outside: int
    start: float
    end: float

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(x0, x1, y0, y1) [m] of the grid, for ``imshow``."""
        ny, nx = self.seconds.shape
        return self.x0, self.x0 + nx * self.cell, self.y0, self.y0 + ny * self.cell


def occupancy(
    layout: Layout,
    recording: Recording,
    *,
    cell: float = 0.25,
    start: float = 0.0,
    duration: float | None = None,
) -> Occupancy:
    """Person-seconds per ``cell`` [m] square over ``layout``'s bounds of the samples from
    ``start`` [s after the first sample] for ``duration`` [s] (None: to the end)."""
    if not cell > 0:
        raise ValueError(f"heatmap cell must be > 0 m, got {cell}")
    if duration is not None and duration < 0:
        raise ValueError(f"duration must be non-negative, got {duration} s")
    if not 0.0 <= start <= recording.duration:
        raise ValueError(
            f"start {start} s is outside recording {recording.name!r} (0 … {recording.duration:.1f} s)"
        )
    end = recording.duration if duration is None else min(recording.duration, start + duration)
    t = recording.times - recording.times[0]
    in_window = (t >= start - 1e-9) & (t <= end + 1e-9)
    valid = recording.valid & in_window[None, :]
    points = recording.positions[valid]  # (S, 2)
    xmin, ymin, xmax, ymax = layout.bounds
    nx, ny = max(1, int(np.ceil((xmax - xmin) / cell))), max(1, int(np.ceil((ymax - ymin) / cell)))
    ix = np.floor((points[:, 0] - xmin) / cell).astype(np.int64)
    iy = np.floor((points[:, 1] - ymin) / cell).astype(np.int64)
    inside = (ix >= 0) & (ix < nx) & (iy >= 0) & (iy < ny)
    if (~inside).any():
        logger.warning(
            "%s: %d tracked samples lie outside layout %r and are not counted",
            recording.name,
            int((~inside).sum()),
            layout.name,
        )
    counts = np.zeros((ny, nx), dtype=np.int64)
    np.add.at(counts, (iy[inside], ix[inside]), 1)
    return Occupancy(
        seconds=counts * recording.dt,
        x0=float(xmin),
        y0=float(ymin),
        cell=float(cell),
        n_samples=int(inside.sum()),
        n_outside=int((~inside).sum()),
        start=float(start),
        end=float(end),
    )


def colorbar_ticks(vmin: float, vmax: float) -> list[float]:
    """Ticks of the log colour bar: the 1-2-5 values in [``vmin``, ``vmax``] (plain
    numbers such as 0.4, 1, 2, 5, 10, not 6×10⁰), or the two ends when none falls
    between them."""
    ticks = [
        m * 10.0**e
        for e in range(int(np.floor(np.log10(vmin))), int(np.ceil(np.log10(vmax))) + 1)
        for m in (1.0, 2.0, 5.0)
        if vmin * (1 - 1e-9) <= m * 10.0**e <= vmax * (1 + 1e-9)
    ]
    return [float(f"{t:.3g}") for t in ticks] if len(ticks) >= 2 else [vmin, vmax]


def plot_occupancy(
    layout: Layout, recording: Recording, occ: Occupancy, path: str | Path, *, width: int = 960
) -> tuple[int, int]:
    """Write the heatmap PNG (``width`` px wide) of ``occ`` over ``layout``; returns (W, H)."""
    fig = occupancy_figure(layout, recording, occ, width=width)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    w, h = fig.canvas.get_width_height()
    logger.info("wrote %s", path)
    return int(w), int(h)


def occupancy_figure(
    layout: Layout, recording: Recording, occ: Occupancy, *, width: int = 960
) -> Any:
    """The matplotlib figure of :func:`plot_occupancy`: axes in metres, the colour bar's
    ticks :func:`colorbar_ticks` (no minor tick labels)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.colors import LogNorm
    from matplotlib.figure import Figure
    from matplotlib.ticker import NullFormatter

    from thor_sim.world.render_layout import draw_layout

    xmin, ymin, xmax, ymax = layout.bounds
    aspect = (xmax - xmin + 0.6) / (ymax - ymin + 0.6)
    w_in = width / 100.0
    fig = Figure(figsize=(w_in, max(2.5, (w_in - 1.6) / aspect + 0.9)), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.add_axes((0.06, 0.1, 0.78, 0.8))
    draw_layout(ax, layout)
    data = np.ma.masked_equal(occ.seconds, 0.0)
    positive = occ.seconds[occ.seconds > 0]
    if positive.size:
        image = ax.imshow(
            data,
            origin="lower",
            extent=occ.extent,
            interpolation="nearest",
            zorder=1.5,
            norm=LogNorm(
                vmin=float(positive.min()),
                vmax=max(float(positive.max()), float(positive.min()) * 1.01),
            ),
            cmap="viridis",
            alpha=0.9,
        )
        bar = fig.colorbar(image, cax=fig.add_axes((0.86, 0.1, 0.025, 0.8)))
        bar.set_label(f"person-seconds per {occ.cell:g} m cell (log scale)", fontsize=8)
        bar.ax.tick_params(labelsize=7, which="both")
        ticks = colorbar_ticks(float(image.norm.vmin), float(image.norm.vmax))
        bar.set_ticks(ticks, labels=[f"{t:g}" for t in ticks])
        bar.ax.yaxis.set_minor_formatter(NullFormatter())
    ax.set_title(
        f"{recording.name}: occupancy {occ.start:.1f}–{occ.end:.1f} s "
        f"({occ.n_samples} samples every {recording.dt:g} s)",
        fontsize=9,
    )
    ax.set_xlabel("x [m]", fontsize=8)
    ax.set_ylabel("y [m]", fontsize=8)
    return fig
