"""Format B: LHMP-challenge tracklets (``Scenario_N.csv``), without action labels.

Columns ``Time, frame_id, x, y, z, ag_id, data_label, map_name, Time_delta, x_delta, ...,
tracklet_id``; ``data_label`` holds the raw agent class. The scenario is the file's stem.

One file concatenates several recording runs under one ``map_name`` (the file name when
that column is absent), and ``Time`` starts again at each run while the same ``ag_id``
reappears. The runs are split apart: in file order, a new run of a map starts at the first
row whose time is before the same agent's previous time in the current run; the runs are
the recordings ``<map_name>#1``, ``<map_name>#2``, ... Within one run the same agent at the
same time twice is an error.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Final

import numpy as np
import pandas as pd

from thor_sim.data.errors import DataError, fmt_num
from thor_sim.data.formats._columns import (
    check_finite,
    class_indices,
    integer_column,
    text_column,
)
from thor_sim.data.formats._csv import read_table
from thor_sim.data.formats._recordings import tracklets_and_recordings
from thor_sim.data.formats._rows import TrackRows, first_appearance_codes
from thor_sim.data.model import Recording, TrackletSet
from thor_sim.data.vocab import NO_ACTION

logger = logging.getLogger(__name__)

NAME: Final[str] = "lhmp"
LABEL: Final[str] = "format B (LHMP-challenge tracklets)"
REQUIRED_COLUMNS: Final[tuple[str, ...]] = ("Time", "x", "y", "ag_id", "data_label", "tracklet_id")
"""Columns the reader needs; ``map_name`` and ``frame_id`` are used when present."""
RUN_SEPARATOR: Final[str] = "#"
"""Recording names are ``<map_name>#<k>``, k = 1, 2, ... in file order."""


def matches(header: list[str]) -> bool:
    """True when a CSV header looks like format B."""
    return "tracklet_id" in header and "data_label" in header


def split_runs(
    time: np.ndarray, ag_id: np.ndarray, map_name: np.ndarray, *, file: str, lines: np.ndarray
) -> np.ndarray:
    """Recording name ``<map_name>#<k>`` (n,) of each row, splitting concatenated runs.

    Args:
        time: (n,) [s] in file order; ag_id, map_name: (n,) str; lines: (n,) file lines.
    Raises:
        DataError: the same agent at the same time twice within one run.
    """
    n = len(time)
    key = first_appearance_codes(map_name, ag_id)
    by_key = np.argsort(key, kind="stable")
    previous = np.full(n, -1, dtype=np.int64)  # previous row of the same (map, agent)
    same = key[by_key][1:] == key[by_key][:-1]
    previous[by_key[1:][same]] = by_key[:-1][same]
    has_previous = previous >= 0
    previous_time = np.where(has_previous, time[np.maximum(previous, 0)], np.inf)
    candidates = np.flatnonzero(has_previous & (time <= previous_time))
    map_codes, map_names = pd.factorize(map_name)
    run_start = np.zeros(len(map_names), dtype=np.int64)
    boundaries: list[list[int]] = [[] for _ in map_names]
    for i in candidates:  # few: at most one per agent and run
        m = map_codes[i]
        if previous[i] < run_start[m]:
            continue  # the agent's previous sample belongs to an earlier run
        if time[i] == previous_time[i]:
            raise DataError(
                f"duplicate row: agent {str(ag_id[i])!r} already has a sample at time "
                f"{fmt_num(time[i])} s (line {int(lines[previous[i]])}) in run "
                f"{len(boundaries[m]) + 1} of map {str(map_names[m])!r}",
                file=file,
                line=int(lines[i]),
                column="Time",
            )
        run_start[m] = i
        boundaries[m].append(int(i))
    run = np.zeros(n, dtype=np.int64)
    for m, starts in enumerate(boundaries):
        mine = np.flatnonzero(map_codes == m)
        run[mine] = np.searchsorted(np.array(starts, dtype=np.int64), mine, side="right")
    if any(boundaries):
        logger.info(
            "%s: split into runs by restarting time: %s",
            file,
            {str(name): len(b) + 1 for name, b in zip(map_names, boundaries, strict=True)},
        )
    names = np.array([f"{name}{RUN_SEPARATOR}" for name in map_names], dtype=object)
    return names[map_codes] + (run + 1).astype(str).astype(object)


def read_rows(path: Path, *, unknown_class: str | None = None) -> TrackRows:
    """Read and validate the rows of a format-B file (every action ``NO_ACTION``)."""
    file = str(path)
    table = read_table(
        path,
        format_label=LABEL,
        required=REQUIRED_COLUMNS,
        numeric=("Time", "x", "y", "tracklet_id", "frame_id"),
        optional=("map_name", "frame_id"),
    )
    frame, lines = table.frame, table.lines
    n = len(frame)
    map_name = (
        text_column(frame, "map_name")
        if "map_name" in frame
        else np.full(n, Path(path).name, dtype=object)
    )
    time = frame["Time"].to_numpy(dtype=np.float64)
    check_finite(time, file=file, lines=lines, column="Time")
    ag_id = text_column(frame, "ag_id")
    tracklet_id = integer_column(frame, "tracklet_id", file=file, lines=lines)
    return TrackRows(
        source=file,
        n_rows=n,
        line=lines,
        time=time,
        position=frame[["x", "y"]].to_numpy(dtype=np.float64),
        ag_id=ag_id,
        recording=split_runs(time, ag_id, map_name, file=file, lines=lines),
        scenario=np.full(n, Path(path).stem, dtype=object),
        agent_class=class_indices(
            text_column(frame, "data_label"),
            file=file,
            column="data_label",
            lines=lines,
            unknown_class=unknown_class,
        ),
        action=np.full(n, NO_ACTION, dtype=np.int64),
        tracklet_key=first_appearance_codes(tracklet_id),
        tracklet_id=tracklet_id,
        frame_id=frame["frame_id"].to_numpy(dtype=np.float64) if "frame_id" in frame else None,
    )


def read_file(
    path: Path, *, unknown_class: str | None = None
) -> tuple[TrackletSet, list[Recording], int]:
    """Validated tracklets of a format-B file, its runs as recordings (``<map_name>#<k>``,
    0.4 s grid) and the number of data rows."""
    rows = read_rows(path, unknown_class=unknown_class)
    return (*tracklets_and_recordings(rows, format_label=LABEL), rows.n_rows)
