"""Layouts and checks from recordings' logged positions: the ``auto`` layout (a walled box
around the data) and the count of logged samples inside a layout's obstacles."""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Final

import numpy as np

from thor_sim.data.errors import DataError, fmt_num
from thor_sim.data.model import Recording
from thor_sim.world.layout import Layout
from thor_sim.world.layout_checks import check_extent

logger = logging.getLogger(__name__)

AUTO_LAYOUT: Final[str] = "auto"
"""The ``layout`` value asking for a walled box around the data."""
AUTO_MARGIN: Final[float] = 2.0
"""Space [m] between the outermost logged position and the auto layout's walls."""
AUTO_MIN_SIZE: Final[float] = 8.0
"""Smallest side [m] of an auto layout (room for a robot route of the default 6 m)."""


def data_extent(recordings: Sequence[Recording]) -> tuple[float, float, float, float] | None:
    """(xmin, ymin, xmax, ymax) [m] of every valid logged position, or None when none."""
    lows, highs = [], []
    for rec in recordings:
        pos = rec.positions[rec.valid]
        pos = pos[np.isfinite(pos).all(axis=1)]
        if len(pos):
            lows.append(pos.min(axis=0))
            highs.append(pos.max(axis=0))
    if not lows:
        return None
    lo, hi = np.min(lows, axis=0), np.max(highs, axis=0)
    return float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])


def auto_layout(
    recordings: Sequence[Recording],
    *,
    margin: float = AUTO_MARGIN,
    min_size: float = AUTO_MIN_SIZE,
) -> Layout:
    """Layout ``auto``: walls ``margin`` [m] around the recordings' logged positions (each
    side at least ``min_size`` [m], centred on the data), no obstacles, stations or areas."""
    extent = data_extent(recordings)
    if extent is None:
        raise DataError("layout 'auto' needs logged positions; the recordings have none")
    bounds = []
    for lo, hi in ((extent[0], extent[2]), (extent[1], extent[3])):
        lo, hi = lo - margin, hi + margin
        if hi - lo < min_size:
            mid = (lo + hi) / 2
            lo, hi = mid - min_size / 2, mid + min_size / 2
        bounds.append((round(lo, 3), round(hi, 3)))
    (x0, x1), (y0, y1) = bounds
    try:
        check_extent(x1 - x0, y1 - y0, "walls")
    except DataError as exc:
        raise DataError(
            f"layout 'auto' around the recordings: {exc} (the logged positions span x "
            f"{fmt_num(round(extent[0], 3))}..{fmt_num(round(extent[2], 3))} m, y "
            f"{fmt_num(round(extent[1], 3))}..{fmt_num(round(extent[3], 3))} m, plus "
            f"{fmt_num(margin)} m margins)"
        ) from None
    return Layout(name=AUTO_LAYOUT, bounds=(x0, y0, x1, y1), obstacles=(), stations=())


@dataclass(frozen=True)
class ObstacleOverlap:
    """Logged samples inside a layout's obstacles.

    Attributes:
        n_inside: valid samples strictly inside an obstacle.
        n_samples: valid samples in total.
        first: (recording name, agent id, time [s], x [m], y [m]) of the first one, or None.
    """

    n_inside: int
    n_samples: int
    first: tuple[str, str, float, float, float] | None

    @property
    def share(self) -> float | None:
        """n_inside / n_samples (None without samples)."""
        return self.n_inside / self.n_samples if self.n_samples else None


def _count_samples(
    recordings: Sequence[Recording], hits: Callable[[np.ndarray], np.ndarray] | None
) -> ObstacleOverlap:
    """Count the valid logged samples of ``recordings`` for which ``hits`` ((N, 2)
    positions [m] → (N,) bool) is true, and the first of them (``hits`` None: none are)."""
    n_hit = n_samples = 0
    first = None
    for rec in recordings:
        valid = rec.valid & np.isfinite(rec.positions).all(axis=2)
        n_samples += int(valid.sum())
        if hits is None or not valid.any():
            continue
        agents, steps = np.nonzero(valid)
        hit = hits(rec.positions[agents, steps])
        n_hit += int(hit.sum())
        if first is None and hit.any():
            k = int(np.argmax(hit))
            a, s = int(agents[k]), int(steps[k])
            x, y = rec.positions[a, s]
            first = (rec.name, rec.ag_ids[a], float(rec.times[s]), float(x), float(y))
    return ObstacleOverlap(n_hit, n_samples, first)


def _warn_samples(count: ObstacleOverlap, where: str, layout: Layout) -> None:
    """Log how many logged samples lie ``where`` (e.g. "inside obstacles") and the first."""
    if not count.n_inside or count.first is None:
        return
    name, agent, t, x, y = count.first
    logger.warning(
        "%d of %d logged samples (%.1f %%) lie %s of layout %r; first: "
        "recording %r, agent %r at t = %s s, (%s, %s) m",
        count.n_inside,
        count.n_samples,
        100.0 * (count.share or 0.0),
        where,
        layout.name,
        name,
        agent,
        fmt_num(t),
        fmt_num(round(x, 3)),
        fmt_num(round(y, 3)),
    )


def obstacle_overlap(recordings: Sequence[Recording], layout: Layout) -> ObstacleOverlap:
    """Count the valid logged samples of ``recordings`` that lie inside obstacles."""
    return _count_samples(recordings, layout.inside_obstacle if layout.obstacles else None)


def warn_obstacle_overlap(recordings: Sequence[Recording], layout: Layout) -> ObstacleOverlap:
    """:func:`obstacle_overlap`, logging a warning with the count when any sample is inside
    (and :func:`warn_outside_walls`)."""
    overlap = obstacle_overlap(recordings, layout)
    _warn_samples(overlap, "inside obstacles", layout)
    warn_outside_walls(recordings, layout)
    return overlap


def warn_outside_walls(recordings: Sequence[Recording], layout: Layout) -> int:
    """Log a warning, like the in-obstacle one, counting the valid logged samples outside
    the layout's walls (people replayed there cannot meet the robot); returns the count."""
    outside = _count_samples(recordings, lambda positions: ~layout.contains_point(positions))
    _warn_samples(outside, "outside the walls", layout)
    return outside.n_inside
