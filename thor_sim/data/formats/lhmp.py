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
    check_nonempty,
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
    time: np.ndarray,
    ag_id: np.ndarray,
    map_name: np.ndarray,
    *,
    file: str,
    lines: np.ndarray,
    tracklet_id: np.ndarray | None = None,
    position: np.ndarray | None = None,
) -> np.ndarray:
    """Recording name ``<map_name>#<k>`` (n,) of each row, splitting concatenated runs.

    The rows are taken in the order of ``(tracklet_id, Time)`` when tracklet ids are given
    (so the split does not depend on how the file's rows are sorted), else in file order;
    in that order a new run of a map starts at the first row whose time is before the same
    agent's previous time in the current run.

    Args:
        time: (n,) [s]; ag_id, map_name: (n,) str; lines: (n,) file lines;
        tracklet_id: (n,) int ids, or None; position: (n, 2) [m], or None.
    Raises:
        DataError: the same agent at the same time twice within one run; a tracklet giving
            an agent the same times as that agent's previous tracklet (or, as a run of its
            own, as its tracklets of earlier runs) under another id (a duplicate).
    """
    n = len(time)
    order = np.arange(n) if tracklet_id is None else np.lexsort((time, tracklet_id))
    seq = _Sequence(
        time[order],
        ag_id[order],
        lines[order],
        None if tracklet_id is None else tracklet_id[order],
        None if position is None else position[order],
        file,
    )
    map_codes, map_names = pd.factorize(map_name[order])
    key = first_appearance_codes(map_name[order], ag_id[order])
    by_key = np.argsort(key, kind="stable")
    previous = np.full(n, -1, dtype=np.int64)  # previous row of the same (map, agent)
    same = key[by_key][1:] == key[by_key][:-1]
    previous[by_key[1:][same]] = by_key[:-1][same]
    has_previous = previous >= 0
    t = seq.time
    previous_time = np.where(has_previous, t[np.maximum(previous, 0)], np.inf)
    candidates = np.flatnonzero(has_previous & (t <= previous_time))
    run_start = np.zeros(len(map_names), dtype=np.int64)
    boundaries: list[list[int]] = [[] for _ in map_names]
    for i in candidates:  # few: at most one per agent and run
        m = map_codes[i]
        if previous[i] < run_start[m]:
            continue  # the agent's previous sample belongs to an earlier run
        if t[i] == previous_time[i]:
            raise DataError(
                f"duplicate row: agent {str(seq.ag_id[i])!r} already has a sample at time "
                f"{fmt_num(t[i])} s (line {int(seq.lines[previous[i]])}) in run "
                f"{len(boundaries[m]) + 1} of map {str(map_names[m])!r}",
                file=file,
                line=int(seq.lines[i]),
                column="Time",
            )
        seq.check_repeat(int(i), int(previous[i]))
        run_start[m] = i
        boundaries[m].append(int(i))
    run = np.zeros(n, dtype=np.int64)
    for m, starts in enumerate(boundaries):
        mine = np.flatnonzero(map_codes == m)
        run[mine] = np.searchsorted(np.array(starts, dtype=np.int64), mine, side="right")
        for k in range(1, len(starts) + 1):
            seq.check_single_agent_run(run == k, run < k, mine)
    if any(boundaries):
        logger.info(
            "%s: split into runs by restarting time: %s",
            file,
            {str(name): len(b) + 1 for name, b in zip(map_names, boundaries, strict=True)},
        )
    names = np.array([f"{name}{RUN_SEPARATOR}" for name in map_names], dtype=object)
    out = np.empty(n, dtype=object)
    out[order] = names[map_codes] + (run + 1).astype(str).astype(object)
    return out


class _Sequence:
    """The rows of a format-B file in split order, with the duplicate-tracklet checks."""

    def __init__(
        self,
        time: np.ndarray,
        ag_id: np.ndarray,
        lines: np.ndarray,
        tracklet_id: np.ndarray | None,
        position: np.ndarray | None,
        file: str,
    ) -> None:
        self.time, self.ag_id, self.lines, self.file = time, ag_id, lines, file
        self.tracklet_id, self.position = tracklet_id, position
        if tracklet_id is not None:  # rows of one tracklet are contiguous in this order
            self.starts = np.flatnonzero(np.r_[True, tracklet_id[1:] != tracklet_id[:-1]])
            self.stops = np.r_[self.starts[1:], len(tracklet_id)]

    def _rows(self, row: int) -> slice:
        """Rows of the tracklet holding ``row``."""
        k = int(np.searchsorted(self.starts, row, side="right")) - 1
        return slice(int(self.starts[k]), int(self.stops[k]))

    def _raise_repeat(self, mine: slice, other: slice) -> None:
        assert self.tracklet_id is not None
        apart = ""
        if self.position is not None:
            gap = np.hypot(*(self.position[mine] - self.position[other]).T)
            apart = f", up to {fmt_num(round(float(np.max(gap)), 3))} m apart"
        raise DataError(
            f"duplicate tracklet: tracklet {int(self.tracklet_id[mine.start])} gives agent "
            f"{str(self.ag_id[mine.start])!r} the same {mine.stop - mine.start} times "
            f"({fmt_num(self.time[mine.start])}..{fmt_num(self.time[mine.stop - 1])} s) as its "
            f"tracklet {int(self.tracklet_id[other.start])} (line "
            f"{int(self.lines[other.start])}){apart}; one agent is at one place at a time: "
            "remove one of them",
            file=self.file,
            line=int(self.lines[mine.start]),
            column="tracklet_id",
        )

    def _same_times(self, a: slice, b: slice) -> bool:
        return np.array_equal(self.time[a], self.time[b])

    def _same_place(self, a: slice, b: slice) -> bool:
        """Same positions too: an exact copy, refused by the tracklet checks with their
        own message."""
        return self.position is not None and np.array_equal(self.position[a], self.position[b])

    def check_repeat(self, row: int, previous: int) -> None:
        """Refuse a tracklet starting at ``row`` repeating the times of the agent's tracklet
        holding ``previous`` (a duplicate under another id, not a new run)."""
        if self.tracklet_id is None:
            return
        mine, other = self._rows(row), self._rows(previous)
        if mine != other and self._same_times(mine, other) and not self._same_place(mine, other):
            self._raise_repeat(mine, other)

    def check_single_agent_run(self, run: np.ndarray, before: np.ndarray, mine: np.ndarray) -> None:
        """Refuse a run (rows ``mine[run[mine]]``) of one agent whose every tracklet repeats
        the times of one of that agent's tracklets in an earlier run (``before``)."""
        if self.tracklet_id is None:
            return
        rows = mine[run[mine]]
        if len(set(self.ag_id[rows])) != 1:
            return
        earlier = mine[before[mine] & (self.ag_id[mine] == self.ag_id[rows[0]])]
        heads = np.unique([self._rows(int(r)).start for r in earlier])
        first_match: tuple[slice, slice] | None = None
        for start in np.unique([self._rows(int(r)).start for r in rows]):
            tracklet = self._rows(int(start))
            match = next(
                (
                    self._rows(int(h))
                    for h in heads
                    if self._same_times(tracklet, self._rows(int(h)))
                ),
                None,
            )
            if match is None or self._same_place(tracklet, match):
                return
            first_match = first_match or (tracklet, match)
        if first_match is not None:
            self._raise_repeat(*first_match)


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
    check_nonempty(ag_id, file=file, lines=lines, column="ag_id")
    tracklet_id = integer_column(frame, "tracklet_id", file=file, lines=lines)
    position = frame[["x", "y"]].to_numpy(dtype=np.float64)
    recording = split_runs(
        time, ag_id, map_name, file=file, lines=lines, tracklet_id=tracklet_id, position=position
    )
    agent_class = class_indices(
        text_column(frame, "data_label"),
        file=file,
        column="data_label",
        lines=lines,
        unknown_class=unknown_class,
    )
    frame_id = frame["frame_id"].to_numpy(dtype=np.float64) if "frame_id" in frame else None
    # One canonical row order (tracklet, time): the recordings, their agents and the
    # tracklets come out the same however the file's rows are sorted.
    order = np.lexsort((time, tracklet_id))
    return TrackRows(
        source=file,
        n_rows=n,
        line=lines[order],
        time=time[order],
        position=position[order],
        ag_id=ag_id[order],
        recording=recording[order],
        scenario=np.full(n, Path(path).stem, dtype=object),
        agent_class=agent_class[order],
        action=np.full(n, NO_ACTION, dtype=np.int64),
        tracklet_key=first_appearance_codes(tracklet_id[order]),
        tracklet_id=tracklet_id[order],
        frame_id=None if frame_id is None else frame_id[order],
    )


def read_file(
    path: Path, *, unknown_class: str | None = None
) -> tuple[TrackletSet, list[Recording], int]:
    """Validated tracklets of a format-B file, its runs as recordings (``<map_name>#<k>``,
    0.4 s grid) and the number of data rows."""
    rows = read_rows(path, unknown_class=unknown_class)
    return (*tracklets_and_recordings(rows, format_label=LABEL), rows.n_rows)
