"""Format C: preprocessed per-run tracks (one CSV per recording run) + action events.

Track file columns ``Time, frame_id, x, y, z, ag_id, data_label`` (+ optional rotations),
positions in metres at the raw 100 Hz rate. Only the tracked people (``ag_id`` starting
with ``Helmet``) are read; other tracked objects are skipped and counted in the log.

The optional event file ``QTM_frames_actions.csv`` (``file_name, ag_id, qtm_frame_act,
action``) labels actions: each event is aligned to the recording's nearest frame and its
action holds until that agent's next event (``NO_ACTION`` before the first one).
"""

from __future__ import annotations

import logging
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Final

import numpy as np
import pandas as pd

from thor_sim.data.errors import DataError
from thor_sim.data.formats._columns import (
    check_finite,
    check_metres,
    check_nonempty,
    class_indices,
    map_labels,
    text_column,
)
from thor_sim.data.formats._csv import read_table
from thor_sim.data.formats._recordings import inferred_step, recordings_from_rows, snap_to_grid
from thor_sim.data.formats._rows import TrackRows
from thor_sim.data.model import Recording
from thor_sim.data.vocab import NO_ACTION, action_index

logger = logging.getLogger(__name__)

NAME: Final[str] = "runs"
LABEL: Final[str] = "format C (per-run tracks)"
REQUIRED_COLUMNS: Final[tuple[str, ...]] = ("Time", "x", "y", "ag_id", "data_label")
"""Columns the track reader needs; ``frame_id`` is needed to align action events."""
ACTIONS_FILE: Final[str] = "QTM_frames_actions.csv"
"""Name of the action event file next to the track files."""
ACTION_COLUMNS: Final[tuple[str, ...]] = ("file_name", "ag_id", "qtm_frame_act", "action")
PERSON_PREFIX: Final[str] = "Helmet"
"""``ag_id`` prefix of tracked people."""


def matches(header: list[str]) -> bool:
    """True when a CSV header looks like a format-C track file."""
    return "tracklet_id" not in header and "data_label" in header and "Time" in header


def is_action_file(path: Path) -> bool:
    """True for the action event file, which sits among the track files."""
    return Path(path).name == ACTIONS_FILE


def scenario_of(path: Path) -> str:
    """Scenario of a run file: ``..._SC3A_...`` → ``Scenario_3``; else a ``Scenario_*`` parent."""
    match = re.search(r"_SC(\d)", Path(path).name)
    if match:
        return f"Scenario_{match.group(1)}"
    parent = Path(path).resolve().parent.name
    return parent if parent.startswith("Scenario") else ""


@dataclass(frozen=True, eq=False)
class ActionEvents:
    """Rows of a ``QTM_frames_actions.csv`` file.

    Attributes:
        source: the event file.
        file_name, ag_id: (E,) str run and agent of each event.
        frame: (E,) float64 motion-capture frame where the action starts.
        action: (E,) int64 index into ``ACTIONS``.
        line: (E,) int64 1-based file line of each event.
    """

    source: str
    file_name: np.ndarray
    ag_id: np.ndarray
    frame: np.ndarray
    action: np.ndarray
    line: np.ndarray


def read_action_events(path: Path) -> ActionEvents:
    """Read and validate an action event file."""
    file = str(path)
    table = read_table(
        path,
        format_label="the action event file (QTM_frames_actions.csv)",
        required=ACTION_COLUMNS,
        numeric=("qtm_frame_act",),
    )
    frame, lines = table.frame, table.lines
    frames = frame["qtm_frame_act"].to_numpy(dtype=np.float64)
    missing = np.flatnonzero(~np.isfinite(frames))
    if len(missing):
        raise DataError(
            "missing frame number", file=file, line=int(lines[missing[0]]), column="qtm_frame_act"
        )
    actions = map_labels(
        text_column(frame, "action"),
        lambda label: action_index(label, source=file),
        file=file,
        column="action",
        lines=lines,
    )
    unlabeled = np.flatnonzero(actions == NO_ACTION)
    if len(unlabeled):
        raise DataError(
            "empty action label; every event needs an action",
            file=file,
            line=int(lines[unlabeled[0]]),
            column="action",
        )
    return ActionEvents(
        source=file,
        file_name=text_column(frame, "file_name"),
        ag_id=text_column(frame, "ag_id"),
        frame=frames,
        action=actions,
        line=lines,
    )


def read_rows(path: Path, *, unknown_class: str | None = None) -> TrackRows:
    """Read and validate the rows of the tracked people in a format-C file."""
    file = str(path)
    table = read_table(
        path,
        format_label=LABEL,
        required=REQUIRED_COLUMNS,
        numeric=("Time", "x", "y", "frame_id"),
        optional=("frame_id",),
    )
    frame = table.frame
    ag_id = text_column(frame, "ag_id")
    check_nonempty(ag_id, file=file, lines=table.lines, column="ag_id")
    person = pd.Series(ag_id).str.startswith(PERSON_PREFIX).to_numpy(dtype=bool)
    if not person.any():
        raise DataError(
            f"no tracked people: no ag_id starts with {PERSON_PREFIX!r}", file=file, column="ag_id"
        )
    if not person.all():
        logger.info(
            "%s: skipped %d rows of non-person agents %s",
            file,
            int((~person).sum()),
            sorted(set(ag_id[~person])),
        )
    lines = table.lines[person]
    time = frame["Time"].to_numpy(dtype=np.float64)[person]
    check_finite(time, file=file, lines=lines, column="Time")
    position = frame[["x", "y"]].to_numpy(dtype=np.float64)[person]
    check_metres(position, file=file, lines=lines)
    n = len(lines)
    return TrackRows(
        source=file,
        n_rows=len(frame),
        line=lines,
        time=time,
        position=position,
        ag_id=ag_id[person],
        recording=np.full(n, Path(path).name, dtype=object),
        scenario=np.full(n, scenario_of(path), dtype=object),
        agent_class=class_indices(
            text_column(frame, "data_label")[person],
            file=file,
            column="data_label",
            lines=lines,
            unknown_class=unknown_class,
        ),
        action=np.full(n, NO_ACTION, dtype=np.int64),
        frame_id=frame["frame_id"].to_numpy(dtype=np.float64)[person]
        if "frame_id" in frame
        else None,
    )


def _frames_by_step(rows: TrackRows, recording: Recording) -> np.ndarray:
    """Motion-capture frame (T,) of each grid step of ``recording`` (the whole run or one
    piece of it), interpolated over steps without rows."""
    assert rows.frame_id is not None
    step = inferred_step(rows.time, file=rows.source)
    start, stop = float(recording.times[0]), float(recording.times[-1])
    mine = (rows.time >= start - step / 4) & (rows.time <= stop + step / 4)
    time, lines = rows.time[mine], rows.line[mine]
    k = snap_to_grid(time, start=start, step=step, file=rows.source, lines=lines, report=False)
    known, first = np.unique(k, return_index=True)
    frames = rows.frame_id[mine][first]
    if not np.isfinite(frames).all() or np.any(np.diff(frames) <= 0):
        raise DataError(
            "frame_id must be present and increase with Time to align action events",
            file=rows.source,
            column="frame_id",
        )
    return np.interp(np.arange(recording.n_steps), known, frames)


def _nearest(sorted_values: np.ndarray, queries: np.ndarray) -> np.ndarray:
    """Index (Q,) of the nearest entry of increasing ``sorted_values`` (ties → earlier)."""
    upper = np.clip(np.searchsorted(sorted_values, queries), 1, len(sorted_values) - 1)
    lower = upper - 1
    if len(sorted_values) == 1:
        return np.zeros(len(queries), dtype=np.int64)
    take_upper = np.abs(sorted_values[upper] - queries) < np.abs(queries - sorted_values[lower])
    return np.where(take_upper, upper, lower).astype(np.int64)


def label_actions(
    recording: Recording, rows: TrackRows, events: ActionEvents, run: str | None = None
) -> Recording:
    """The recording with per-step actions from the events of its run (``file_name``:
    ``run``, default the recording's name)."""
    of_run = events.file_name == (recording.name if run is None else run)
    if not of_run.any():
        return recording
    if rows.frame_id is None:
        raise DataError(
            f"column 'frame_id' is needed to align the actions of {events.source}",
            file=rows.source,
        )
    frames = _frames_by_step(rows, recording)
    actions = np.full((recording.n_agents, recording.n_steps), NO_ACTION, dtype=np.int64)
    steps = np.arange(recording.n_steps)
    # Events after the recording's last frame (half a step's frames of slack) belong to a
    # later piece of a run split at a gap, not to its last step.
    slack = (frames[-1] - frames[-2]) / 2 if len(frames) > 1 else 0.0
    within = events.frame <= frames[-1] + slack
    for a, ag_id in enumerate(recording.ag_ids):
        mine = np.flatnonzero(of_run & within & (events.ag_id == ag_id))
        if not len(mine):
            continue
        mine = mine[np.argsort(events.frame[mine], kind="stable")]
        event_steps = _nearest(frames, events.frame[mine])
        latest = np.searchsorted(event_steps, steps, side="right") - 1
        actions[a] = np.where(latest >= 0, events.action[mine][np.maximum(latest, 0)], NO_ACTION)
    others = sorted(set(events.ag_id[of_run]) - set(recording.ag_ids))
    if others:
        logger.info(
            "%s: events for agents not tracked in %s ignored: %s",
            events.source,
            recording.name,
            others,
        )
    return Recording(
        name=recording.name,
        scenario=recording.scenario,
        source=recording.source,
        times=np.array(recording.times),
        ag_ids=recording.ag_ids,
        agent_class=np.array(recording.agent_class),
        positions=np.array(recording.positions),
        valid=np.array(recording.valid),
        actions=actions,
    )


def read_recordings(
    path: Path, *, unknown_class: str | None = None, events: ActionEvents | None = None
) -> tuple[list[Recording], int]:
    """The recording of one run file at its raw rate, with actions from ``events``."""
    rows = read_rows(path, unknown_class=unknown_class)
    recordings = recordings_from_rows(rows, step=None)
    if events is not None:
        recordings = [label_actions(rec, rows, events, Path(path).name) for rec in recordings]
    return recordings, rows.n_rows
