"""Validated rows snapped onto a time grid as one :class:`Recording` per recording name."""

from __future__ import annotations

import logging
from typing import Final

import numpy as np
import pandas as pd

from thor_sim.data.errors import DataError, fmt_num
from thor_sim.data.formats._rows import TrackRows, first_appearance_codes
from thor_sim.data.formats._tracklets import tracklets_from_rows
from thor_sim.data.model import TIME_STEP, Recording, TrackletSet
from thor_sim.data.vocab import AGENT_CLASSES, NO_ACTION

logger = logging.getLogger(__name__)


MAX_GAP: Final[float] = 10.0
"""A time span longer than this [s] in which nobody is tracked splits a recording into
``<name>~1``, ``<name>~2``, ... (episodes never land in an empty stretch; memory follows
the data, not its time stamps)."""
SPLIT_SEPARATOR: Final[str] = "~"
MAX_PLAUSIBLE_SPEED: Final[float] = 12.0
"""Faster than this [m/s] between two samples of one agent is no walking person (a
tracking error, a unit or time-stamp mistake): refused, naming the row."""
OFF_GRID_REPORT: Final[float] = 1e-4
"""Times farther than this [s] from the grid are snapped onto it with a warning."""
MAX_GRID_CELLS: Final[int] = 1 << 25
"""Most agent x sample cells of one recording (about 0.5 GB of positions)."""


def snap_to_grid(
    time: np.ndarray,
    *,
    start: float,
    step: float,
    file: str,
    lines: np.ndarray,
    report: bool = True,
    column: str = "Time",
) -> np.ndarray:
    """Grid index (n,) int64 of each time on ``start + step * k``; off by > step/4 is an
    error naming the time ``column``, off by more than :data:`OFF_GRID_REPORT` a warning
    (when ``report``)."""
    k = np.rint((time - start) / step).astype(np.int64)
    off = np.abs(time - (start + k * step))
    bad = np.flatnonzero(off > step / 4)
    if len(bad):
        i = bad[0]
        raise DataError(
            f"time {fmt_num(time[i])} s is {off[i]:.4g} s off the {fmt_num(step)} s grid "
            f"starting at {fmt_num(start)} s (tolerance {fmt_num(step / 4)} s)",
            file=file,
            line=int(lines[i]),
            column=column,
        )
    shifted = np.flatnonzero(off > OFF_GRID_REPORT)
    if report and len(shifted):
        i = shifted[np.argmin(lines[shifted])]
        logger.warning(
            "%s: %d sample times lie off the %s s grid starting at %s s, by up to %.4g s "
            "(first: line %d, %s s snapped to %s s); they were snapped onto the grid",
            file,
            len(shifted),
            fmt_num(step),
            fmt_num(start),
            float(off.max()),
            int(lines[i]),
            fmt_num(time[i]),
            fmt_num(round(start + k[i] * step, 6)),
        )
    return k


def inferred_step(time: np.ndarray, *, file: str) -> float:
    """Median positive difference of the sorted distinct times [s]."""
    distinct = np.unique(time)
    if len(distinct) < 2:
        raise DataError(
            "cannot infer the sampling period from a single time stamp; need two or more",
            file=file,
        )
    return float(np.median(np.diff(distinct)))


def _pieces(rows: TrackRows, sel: np.ndarray, name: str) -> list[np.ndarray]:
    """The rows ``sel`` of one recording cut at every span of more than :data:`MAX_GAP`
    with nobody tracked (untracked rows inside such a span carry nothing and are left out,
    counted in the warning)."""
    time = rows.time[sel]
    tracked = np.isfinite(rows.position[sel]).all(axis=1)
    distinct = np.unique(time[tracked])
    gaps = np.flatnonzero(np.diff(distinct) > MAX_GAP)
    if not len(gaps):
        return [sel]
    after, before = distinct[gaps + 1], distinct[gaps]
    piece = np.searchsorted(after, time, side="right")
    gap = np.minimum(piece, len(gaps) - 1)  # the gap just after each row's piece
    inside = (piece < len(gaps)) & (time > before[gap]) & (time < after[gap])
    parts = [sel[(piece == p) & ~inside] for p in range(len(gaps) + 1)]
    first = int(np.argmax(after - before))
    logger.warning(
        "%s: recording %r has %d spans of more than %s s with nobody tracked (longest %s s, "
        "from %s to %s s): split into %d recordings %s~1..%s~%d%s",
        rows.source,
        name,
        len(gaps),
        fmt_num(MAX_GAP),
        fmt_num(round(float(after[first] - before[first]), 3)),
        fmt_num(round(float(before[first]), 6)),
        fmt_num(round(float(after[first]), 6)),
        len(parts),
        name,
        name,
        len(parts),
        f" ({int(inside.sum())} untracked rows inside them left out)" if inside.any() else "",
    )
    return parts


def _check_speeds(rows: TrackRows, sel: np.ndarray, agent_codes: np.ndarray, name: str) -> None:
    """Refuse two consecutive tracked samples of one agent more than
    :data:`MAX_PLAUSIBLE_SPEED` apart in speed, naming the second row."""
    time, position = rows.time[sel], rows.position[sel]
    tracked = np.flatnonzero(np.isfinite(position).all(axis=1))
    order = tracked[np.lexsort((time[tracked], agent_codes[tracked]))]
    same = agent_codes[order][1:] == agent_codes[order][:-1]
    a, b = order[:-1][same], order[1:][same]
    dt = time[b] - time[a]
    with np.errstate(divide="ignore", invalid="ignore"):
        speed = np.hypot(*(position[b] - position[a]).T) / dt
    fast = np.flatnonzero((dt > 0) & (speed > MAX_PLAUSIBLE_SPEED))
    if len(fast):
        i = fast[np.argmin(rows.line[sel][b[fast]])]
        raise DataError(
            f"agent {str(rows.ag_id[sel][b[i]])!r} moves {fmt_num(round(float(speed[i]), 3))} "
            f"m/s since its sample at {fmt_num(time[a[i]])} s (line {int(rows.line[sel][a[i]])})"
            f" in recording {name!r}; people walk below {fmt_num(MAX_PLAUSIBLE_SPEED)} m/s "
            "(a tracking error or a wrong unit or time stamp): fix or remove the row",
            file=rows.source,
            line=int(rows.line[sel][b[i]]),
        )


def _recording(rows: TrackRows, sel: np.ndarray, name: str, step: float) -> Recording:
    """The :class:`Recording` of rows ``sel`` snapped onto ``t0 + step * k``."""
    file = rows.source
    time, lines = rows.time[sel], rows.line[sel]
    start = float(time.min())
    k = snap_to_grid(time, start=start, step=step, file=file, lines=lines, column=rows.time_column)
    n_steps = int(k.max()) + 1
    agent_codes, agent_names = pd.factorize(rows.ag_id[sel])
    if len(agent_names) * n_steps > MAX_GRID_CELLS:
        raise DataError(
            f"recording {name!r} spans {fmt_num(round(float(time.max() - start), 3))} s at "
            f"{fmt_num(step)} s for {len(agent_names)} agents ({len(agent_names) * n_steps} "
            f"cells, at most {MAX_GRID_CELLS}); split it into shorter runs",
            file=file,
        )
    flat = agent_codes * n_steps + k
    by_slot = np.argsort(flat, kind="stable")
    repeated = np.flatnonzero(flat[by_slot][1:] == flat[by_slot][:-1])
    if len(repeated):
        first, second = by_slot[repeated[0]], by_slot[repeated[0] + 1]
        raise DataError(
            f"duplicate row: agent {str(agent_names[agent_codes[second]])!r} already has "
            f"a sample at time {fmt_num(time[first])} s (line {int(lines[first])}) in "
            f"recording {name!r}",
            file=file,
            line=int(lines[second]),
            column=rows.time_column,
        )
    classes = rows.agent_class[sel]
    first_of_agent = np.unique(agent_codes, return_index=True)[1]
    agent_class = classes[first_of_agent]
    changed = np.flatnonzero(classes != agent_class[agent_codes])
    if len(changed):
        i = changed[0]
        raise DataError(
            f"agent {str(agent_names[agent_codes[i]])!r} changes class from "
            f"{AGENT_CLASSES[agent_class[agent_codes[i]]]!r} to "
            f"{AGENT_CLASSES[classes[i]]!r} within recording {name!r}",
            file=file,
            line=int(lines[i]),
        )
    _check_speeds(rows, sel, agent_codes, name)
    positions = np.full((len(agent_names), n_steps, 2), np.nan)
    positions[agent_codes, k] = rows.position[sel]
    actions = np.full((len(agent_names), n_steps), NO_ACTION, dtype=np.int64)
    actions[agent_codes, k] = rows.action[sel]
    return Recording(
        name=name,
        scenario=str(rows.scenario[sel[0]]),
        source=file,
        times=np.round(start + step * np.arange(n_steps), 6),
        ag_ids=tuple(str(a) for a in agent_names),
        agent_class=agent_class.astype(np.int64),
        positions=positions,
        valid=np.isfinite(positions).all(axis=2),
        actions=actions,
    )


def recordings_from_rows(rows: TrackRows, *, step: float | None) -> list[Recording]:
    """One :class:`Recording` per recording name (order of first appearance), split at
    spans of more than :data:`MAX_GAP` with nobody tracked.

    Each recording's rows are snapped onto the grid ``t0 + step * k`` (``t0`` its first
    time; ``step`` inferred per recording when None); grid steps without a row are invalid
    (NaN positions, ``NO_ACTION``). Raises on two rows of one agent at one grid step, on
    an agent whose class changes within a recording and on implausible speeds.
    """
    rec_codes = first_appearance_codes(rows.recording)
    order = np.argsort(rec_codes, kind="stable")
    bounds = np.concatenate([[0], np.cumsum(np.bincount(rec_codes))])
    recordings = []
    for r in range(len(bounds) - 1):
        sel = order[bounds[r] : bounds[r + 1]]
        name = str(rows.recording[sel[0]])
        rec_step = inferred_step(rows.time[sel], file=rows.source) if step is None else step
        parts = _pieces(rows, sel, name)
        for p, part in enumerate(parts):
            piece = name if len(parts) == 1 else f"{name}{SPLIT_SEPARATOR}{p + 1}"
            recordings.append(_recording(rows, part, piece, rec_step))
    return recordings


def tracklets_and_recordings(
    rows: TrackRows, *, format_label: str
) -> tuple[TrackletSet, list[Recording]]:
    """Validated tracklets of a tracklet file's rows (formats A and B) and the recordings
    rebuilt from them on the 0.4 s grid.

    Both views are always built, so a file is accepted or refused the same way whichever
    one is asked for (``data stats`` reads tracklets, the environment replays recordings).
    """
    tracklets = tracklets_from_rows(rows, format_label=format_label)
    return tracklets, recordings_from_rows(rows, step=TIME_STEP)
