"""Format A: THÖR-MAGNI Act processed tracklets (``merged_data.csv``, ``Scenario_N.csv``).

One row per step, 20 rows per ``tracklet_id``; positions in metres at 0.4 s. The derived
columns (deltas, speeds, accelerations) are written but not read back: velocities are
recomputed from positions so every loader follows one definition.
"""

from __future__ import annotations

from pathlib import Path
from typing import Final

import numpy as np
import pandas as pd

from thor_sim.data.errors import DataError
from thor_sim.data.formats._columns import (
    check_nonempty,
    class_indices,
    integer_column,
    map_labels,
    text_column,
)
from thor_sim.data.formats._csv import read_table
from thor_sim.data.formats._recordings import tracklets_and_recordings
from thor_sim.data.formats._rows import TrackRows, first_appearance_codes
from thor_sim.data.model import TRACKLET_LENGTH, Recording, TrackletSet
from thor_sim.data.vocab import (
    ACTIONS,
    AGENT_CLASSES,
    action_index,
)

NAME: Final[str] = "act"
LABEL: Final[str] = "format A (THÖR-MAGNI Act tracklets)"
REQUIRED_COLUMNS: Final[tuple[str, ...]] = (
    "Time",
    "x",
    "y",
    "ag_id",
    "agent_type",
    "action",
    "file_name",
    "dataset_name",
    "tracklet_id",
)
"""Columns the reader needs; ``frame_id``, ``z`` and the derived columns are optional."""
COLUMNS: Final[tuple[str, ...]] = (
    "Time",
    "frame_id",
    "x",
    "y",
    "z",
    "ag_id",
    "agent_type",
    "action",
    "file_name",
    "dataset_name",
    "tracklet_id",
    "x_delta",
    "y_delta",
    "x_speed",
    "y_speed",
    "2D_speed",
    "x_acc",
    "y_acc",
    "2D_acc",
)
"""Columns written by :func:`write_act`, in order."""
FRAME_RATE: Final[float] = 100.0
"""Motion-capture rate [Hz] used to derive ``frame_id`` from ``Time`` when writing."""


def matches(header: list[str]) -> bool:
    """True when a CSV header looks like format A."""
    return "tracklet_id" in header and ("agent_type" in header or "action" in header)


def read_rows(path: Path, *, unknown_class: str | None = None) -> TrackRows:
    """Read and validate the rows of a format-A file (labels mapped to indices)."""
    file = str(path)
    table = read_table(
        path,
        format_label=LABEL,
        required=REQUIRED_COLUMNS,
        numeric=("Time", "x", "y", "tracklet_id", "frame_id"),
        optional=("frame_id",),
    )
    frame, lines = table.frame, table.lines
    scenario = text_column(frame, "dataset_name")
    tracklet_id = integer_column(frame, "tracklet_id", file=file, lines=lines)
    ag_id, recording = text_column(frame, "ag_id"), text_column(frame, "file_name")
    check_nonempty(ag_id, file=file, lines=lines, column="ag_id")
    check_nonempty(recording, file=file, lines=lines, column="file_name")
    return TrackRows(
        source=file,
        n_rows=len(frame),
        line=lines,
        time=frame["Time"].to_numpy(dtype=np.float64),
        position=frame[["x", "y"]].to_numpy(dtype=np.float64),
        ag_id=ag_id,
        recording=recording,
        scenario=scenario,
        agent_class=class_indices(
            text_column(frame, "agent_type"),
            file=file,
            column="agent_type",
            lines=lines,
            unknown_class=unknown_class,
        ),
        action=map_labels(
            text_column(frame, "action"),
            lambda label: action_index(label, source=file),
            file=file,
            column="action",
            lines=lines,
        ),
        tracklet_key=first_appearance_codes(scenario, tracklet_id),
        tracklet_id=tracklet_id,
        frame_id=frame["frame_id"].to_numpy(dtype=np.float64) if "frame_id" in frame else None,
    )


def read_file(
    path: Path, *, unknown_class: str | None = None
) -> tuple[TrackletSet, list[Recording], int]:
    """Validated tracklets of a format-A file, the recordings rebuilt from them (one per
    ``file_name``, 0.4 s grid) and the number of data rows."""
    rows = read_rows(path, unknown_class=unknown_class)
    return (*tracklets_and_recordings(rows, format_label=LABEL), rows.n_rows)


def write_act(tracklets: TrackletSet, path: str | Path) -> None:
    """Write ``tracklets`` as a format-A CSV that :func:`read_tracklets` reads back exactly.

    Floats are written in their shortest round-trip form, so identical input gives
    byte-identical files. ``frame_id`` is ``round(Time * 100)``; ``z`` is left empty; the
    first row of a tracklet has empty deltas and speeds, the first two empty accelerations.
    Velocities are re-derived from positions on reading, so a set round-trips exactly when
    its velocities follow ``velocities_from_positions`` (as every loader's output does).

    Raises :class:`DataError` for tracklets that are not ``TRACKLET_LENGTH`` steps, have
    non-finite positions or times, or repeat a (scenario, tracklet_id) pair.
    """
    n, length = len(tracklets), tracklets.length
    if length != TRACKLET_LENGTH:
        raise DataError(
            f"format A holds {TRACKLET_LENGTH}-step tracklets, got {length} steps", file=str(path)
        )
    if not (np.isfinite(tracklets.positions).all() and np.isfinite(tracklets.times).all()):
        raise DataError("cannot write tracklets with NaN/inf positions or times", file=str(path))
    keys = pd.MultiIndex.from_arrays(
        [tracklets.scenario.astype(str), tracklets.tracklet_id.astype(np.int64)]
    )
    if keys.has_duplicates:
        scenario, tracklet_id = keys[keys.duplicated()][0]
        raise DataError(
            f"tracklet_id {tracklet_id} appears twice in scenario {scenario!r}; ids must be "
            "unique per scenario",
            file=str(path),
        )
    positions, velocities, times = tracklets.positions, tracklets.velocities, tracklets.times
    step = np.diff(times, axis=1)
    deltas = np.full_like(positions, np.nan)
    deltas[:, 1:] = np.diff(positions, axis=1)
    speed_xy = np.array(velocities, dtype=np.float64)
    speed_xy[:, 0] = np.nan
    speed = np.hypot(speed_xy[..., 0], speed_xy[..., 1])
    acc_xy = np.full_like(positions, np.nan)
    acc_xy[:, 2:] = np.diff(speed_xy[:, 1:], axis=1) / step[:, 1:, None]
    acc = np.full_like(times, np.nan)
    acc[:, 2:] = np.diff(speed[:, 1:], axis=1) / step[:, 1:]
    action_names = np.array([*ACTIONS, ""], dtype=object)  # index -1 → ""

    def per_step(values: np.ndarray) -> np.ndarray:
        return np.repeat(np.asarray(values, dtype=object).astype(str), length)

    columns = {
        "Time": times.ravel(),
        "frame_id": np.rint(times.ravel() * FRAME_RATE).astype(np.int64),
        "x": positions[..., 0].ravel(),
        "y": positions[..., 1].ravel(),
        "z": np.full(n * length, np.nan),
        "ag_id": per_step(tracklets.ag_id),
        "agent_type": per_step(np.array(AGENT_CLASSES, dtype=object)[tracklets.agent_class]),
        "action": action_names[tracklets.actions.ravel()],
        "file_name": per_step(tracklets.recording),
        "dataset_name": per_step(tracklets.scenario),
        "tracklet_id": np.repeat(tracklets.tracklet_id.astype(np.int64), length),
        "x_delta": deltas[..., 0].ravel(),
        "y_delta": deltas[..., 1].ravel(),
        "x_speed": speed_xy[..., 0].ravel(),
        "y_speed": speed_xy[..., 1].ravel(),
        "2D_speed": speed.ravel(),
        "x_acc": acc_xy[..., 0].ravel(),
        "y_acc": acc_xy[..., 1].ravel(),
        "2D_acc": acc.ravel(),
    }
    frame = pd.DataFrame({name: columns[name] for name in COLUMNS})
    frame.to_csv(path, index=False, lineterminator="\n")
