"""Format B: LHMP-challenge tracklets (``Scenario_N.csv``), without action labels.

Columns ``Time, frame_id, x, y, z, ag_id, data_label, map_name, Time_delta, x_delta, ...,
tracklet_id``; ``data_label`` holds the raw agent class. The recording of a tracklet is its
``map_name`` (the file name when that column is absent); the scenario is the file's stem.
"""

from __future__ import annotations

from pathlib import Path
from typing import Final

import numpy as np

from thor_sim.data.formats._table import (
    TrackRows,
    first_appearance_codes,
    integer_column,
    map_labels,
    read_table,
    recordings_and_count,
    text_column,
    tracklets_and_count,
)
from thor_sim.data.model import Recording, TrackletSet
from thor_sim.data.vocab import AGENT_CLASS_INDEX, NO_ACTION, canonical_agent_class

NAME: Final[str] = "lhmp"
LABEL: Final[str] = "format B (LHMP-challenge tracklets)"
REQUIRED_COLUMNS: Final[tuple[str, ...]] = ("Time", "x", "y", "ag_id", "data_label", "tracklet_id")
"""Columns the reader needs; ``map_name`` and ``frame_id`` are used when present."""


def matches(header: list[str]) -> bool:
    """True when a CSV header looks like format B."""
    return "tracklet_id" in header and "data_label" in header


def read_rows(path: Path, *, unknown_class: str | None = None) -> TrackRows:
    """Read and validate the rows of a format-B file (every action ``NO_ACTION``)."""
    file = str(path)
    frame = read_table(
        path,
        format_label=LABEL,
        required=REQUIRED_COLUMNS,
        numeric=("Time", "x", "y", "tracklet_id", "frame_id"),
        optional=("map_name", "frame_id"),
    )
    n = len(frame)
    rows = np.arange(n, dtype=np.int64)
    recording = (
        text_column(frame, "map_name")
        if "map_name" in frame
        else np.full(n, Path(path).name, dtype=object)
    )
    tracklet_id = integer_column(frame, "tracklet_id", file=file, rows=rows)
    return TrackRows(
        source=file,
        n_rows=n,
        row=rows,
        time=frame["Time"].to_numpy(dtype=np.float64),
        position=frame[["x", "y"]].to_numpy(dtype=np.float64),
        ag_id=text_column(frame, "ag_id"),
        recording=recording,
        scenario=np.full(n, Path(path).stem, dtype=object),
        agent_class=map_labels(
            text_column(frame, "data_label"),
            lambda label: AGENT_CLASS_INDEX[
                canonical_agent_class(label, source=file, unknown_class=unknown_class)
            ],
            file=file,
            column="data_label",
            rows=rows,
        ),
        action=np.full(n, NO_ACTION, dtype=np.int64),
        tracklet_key=first_appearance_codes(tracklet_id),
        tracklet_id=tracklet_id,
        frame_id=frame["frame_id"].to_numpy(dtype=np.float64) if "frame_id" in frame else None,
    )


def read_tracklets(path: Path, *, unknown_class: str | None = None) -> tuple[TrackletSet, int]:
    """Validated tracklets of a format-B file, and its number of data rows."""
    return tracklets_and_count(read_rows(path, unknown_class=unknown_class))


def read_recordings(path: Path, *, unknown_class: str | None = None) -> tuple[list[Recording], int]:
    """Recordings rebuilt from a format-B file (one per ``map_name``, 0.4 s grid)."""
    return recordings_and_count(read_rows(path, unknown_class=unknown_class))
