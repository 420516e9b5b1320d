"""Format D: plain continuous tracks, one CSV per recording (any track length).

Columns ``time, id, x, y`` (required) and ``action``, ``class`` (optional): time [s],
agent id, position [m], the agent's action at that time (empty: unlabelled) and its agent
class. Positions are taken as given (no smoothing). The file is one recording named after
the file; its grid step is the median time between consecutive samples of one id. At
0.4 s the rows are the recording; at a finer step that divides 0.4 s every k-th sample is
taken, at a finer step that does not, positions are interpolated linearly between the two
nearest samples (with a warning); a coarser step is refused (the environment steps every
0.4 s).
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Final

import numpy as np

from thor_sim.data.errors import DataError, fmt_num
from thor_sim.data.formats._columns import (
    check_finite,
    check_metres,
    check_nonempty,
    class_indices,
    map_labels,
    text_column,
)
from thor_sim.data.formats._csv import read_table
from thor_sim.data.formats._recordings import recordings_from_rows
from thor_sim.data.formats._rows import TrackRows, first_appearance_codes
from thor_sim.data.formats.runs import scenario_of
from thor_sim.data.model import TIME_STEP, Recording
from thor_sim.data.processing import resample_recording
from thor_sim.data.vocab import AGENT_CLASS_INDEX, NO_ACTION, action_index

logger = logging.getLogger(__name__)

NAME: Final[str] = "tracks"
LABEL: Final[str] = "format D (plain tracks)"
REQUIRED_COLUMNS: Final[tuple[str, ...]] = ("time", "id", "x", "y")
"""Columns every plain track file has."""
OPTIONAL_COLUMNS: Final[tuple[str, ...]] = ("action", "class")
"""Read when present: the action label of each row, the agent class of each row."""
DEFAULT_CLASS: Final[str] = "Visitors-Alone"
"""Agent class of every agent of a file without a ``class`` column (with a warning)."""
STEP_TOLERANCE: Final[float] = 1e-6
"""A median step within this [s] of 0.4 s is the 0.4 s grid."""


def matches(header: list[str]) -> bool:
    """True when a CSV header looks like a plain track file."""
    names = set(header)
    return set(REQUIRED_COLUMNS) <= names and not names & {"tracklet_id", "data_label"}


def _check_time_order(time: np.ndarray, ag_id: np.ndarray, *, file: str, lines: np.ndarray) -> None:
    """Refuse a row whose time is not after the previous row of the same id (a duplicate
    or a step back in time), naming the first such line and the earlier one."""
    codes = first_appearance_codes(ag_id)
    order = np.lexsort((lines, codes))
    same = codes[order][1:] == codes[order][:-1]
    previous, current = order[:-1][same], order[1:][same]
    bad = np.flatnonzero(time[current] <= time[previous])
    if not len(bad):
        return
    i = bad[np.argmin(lines[current[bad]])]
    row, before = int(current[i]), int(previous[i])
    if time[row] == time[before]:
        reason = (
            f"duplicate row: id {str(ag_id[row])!r} already has a sample at time "
            f"{fmt_num(time[row])} s (line {int(lines[before])})"
        )
    else:
        reason = (
            f"time {fmt_num(time[row])} s of id {str(ag_id[row])!r} is before its previous "
            f"sample at {fmt_num(time[before])} s (line {int(lines[before])}); each id's rows "
            "must be in increasing time"
        )
    raise DataError(reason, file=file, line=int(lines[row]), column="time")


def read_rows(path: Path, *, unknown_class: str | None = None) -> TrackRows:
    """Read and validate the rows of a plain track file.

    ``unknown_class`` maps unknown ``class`` labels onto that canonical class, and is the
    class of every agent when the file has no ``class`` column (else :data:`DEFAULT_CLASS`).
    """
    file = str(path)
    table = read_table(
        path,
        format_label=LABEL,
        required=REQUIRED_COLUMNS,
        numeric=("time", "x", "y"),
        optional=OPTIONAL_COLUMNS,
    )
    frame, lines = table.frame, table.lines
    n = len(frame)
    time = frame["time"].to_numpy(dtype=np.float64)
    check_finite(time, file=file, lines=lines, column="time")
    position = frame[["x", "y"]].to_numpy(dtype=np.float64)
    for axis, column in enumerate("xy"):
        check_finite(position[:, axis], file=file, lines=lines, column=column)
    check_metres(position, file=file, lines=lines)
    ag_id = text_column(frame, "id")
    check_nonempty(ag_id, file=file, lines=lines, column="id")
    _check_time_order(time, ag_id, file=file, lines=lines)
    if "class" in frame:
        agent_class = class_indices(
            text_column(frame, "class"),
            file=file,
            column="class",
            lines=lines,
            unknown_class=unknown_class,
        )
    else:
        name = DEFAULT_CLASS if unknown_class is None else unknown_class
        if name not in AGENT_CLASS_INDEX:
            raise DataError(f"unknown_class {name!r} is not a canonical agent class", file=file)
        logger.warning(
            "%s: no 'class' column: every agent is taken as %r (predictors conditioned on "
            "the agent class see that class)",
            file,
            name,
        )
        agent_class = np.full(n, AGENT_CLASS_INDEX[name], dtype=np.int64)
    if "action" in frame:
        action = map_labels(
            text_column(frame, "action"),
            lambda label: action_index(label, source=file),
            file=file,
            column="action",
            lines=lines,
        )
    else:
        action = np.full(n, NO_ACTION, dtype=np.int64)
    return TrackRows(
        source=file,
        n_rows=n,
        line=lines,
        time=time,
        position=position,
        ag_id=ag_id,
        recording=np.full(n, Path(path).name, dtype=object),
        scenario=np.full(n, scenario_of(path), dtype=object),
        agent_class=agent_class,
        action=action,
        time_column="time",
    )


def track_step(rows: TrackRows) -> float:
    """The grid step [s] of a plain track file: the median time between consecutive
    samples of one id (tracking gaps, a minority, do not move it)."""
    codes = first_appearance_codes(rows.ag_id)
    order = np.lexsort((rows.time, codes))
    same = codes[order][1:] == codes[order][:-1]
    steps = np.diff(rows.time[order])[same]
    if not len(steps):
        raise DataError(
            "cannot infer the sampling period: no id has two samples; need two or more "
            "samples of one id",
            file=rows.source,
        )
    return float(np.median(steps))


def _on_step(recording: Recording, step: float) -> Recording:
    """``recording`` (grid step ``step`` [s]) on the 0.4 s grid, positions as given."""
    if abs(step - TIME_STEP) <= STEP_TOLERANCE:
        return recording
    if step > TIME_STEP:
        raise DataError(
            f"recording {recording.name!r} is sampled every {fmt_num(round(step, 6))} s, "
            f"coarser than the {fmt_num(TIME_STEP)} s step the environment and the "
            f"predictors use; give samples every {fmt_num(TIME_STEP)} s (or finer)",
            file=recording.source,
        )
    return resample_recording(recording, dt=TIME_STEP, window=0.0)


def read_recordings(path: Path, *, unknown_class: str | None = None) -> tuple[list[Recording], int]:
    """The recording(s) of one plain track file on the 0.4 s grid and its row count
    (a file is split where nobody is tracked for more than ``MAX_GAP``)."""
    rows = read_rows(path, unknown_class=unknown_class)
    step = track_step(rows)
    if abs(step - TIME_STEP) <= STEP_TOLERANCE:
        step = TIME_STEP
    recordings = recordings_from_rows(rows, step=step)
    return [_on_step(rec, step) for rec in recordings], rows.n_rows
