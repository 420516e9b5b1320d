"""Shared machinery of the format adapters: CSV reading, per-row validation, and turning
validated rows into :class:`TrackletSet` / :class:`Recording` objects.

Every check is vectorised over rows; errors name the file, the 0-based data row and the
column.
"""

from __future__ import annotations

import csv
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Final

import numpy as np
import pandas as pd

from thor_sim.data.errors import DataError
from thor_sim.data.model import (
    TIME_STEP,
    TRACKLET_LENGTH,
    Recording,
    TrackletSet,
    velocities_from_positions,
)
from thor_sim.data.vocab import AGENT_CLASSES, NO_ACTION

MAX_ABS_METRES: Final[float] = 100.0
"""|x| or |y| above this [m] means the file is in millimetres (the lab is about 20 m x 8 m)."""
NA_STRINGS: Final[tuple[str, ...]] = ("", "NaN", "nan", "NA", "null")
"""Cell values read as missing in numeric columns."""
TIME_RTOL: Final[float] = 1e-3
"""Relative tolerance on a tracklet's time steps being equal."""


def read_header(path: Path) -> list[str]:
    """Column names of a CSV file (its first line)."""
    with open(path, newline="", encoding="utf-8-sig") as handle:
        header = next(csv.reader(handle), None)
    if not header or all(not name.strip() for name in header):
        raise DataError("file is empty; expected a CSV header line", file=str(path))
    return [name.strip() for name in header]


def read_table(
    path: Path,
    *,
    format_label: str,
    required: Sequence[str],
    numeric: Sequence[str],
    optional: Sequence[str] = (),
) -> pd.DataFrame:
    """Read the ``required`` (+ present ``optional``) columns of a CSV file.

    Columns in ``numeric`` come back as float64 (missing cells NaN); the others as
    strings (missing cells ""). Raises :class:`DataError` for an empty file, missing
    columns (named, with the format expected) and non-numeric values (row, column, value).
    """
    header = read_header(path)
    missing = [c for c in required if c not in header]
    if missing:
        raise DataError(
            f"missing columns {missing}; {format_label} expects columns {list(required)}",
            file=str(path),
        )
    columns = [*required, *(c for c in optional if c in header and c not in required)]
    numeric_set = set(numeric)
    try:
        frame = pd.read_csv(
            path,
            usecols=columns,
            dtype={c: str for c in columns if c not in numeric_set},
            keep_default_na=False,
            na_values={c: list(NA_STRINGS) for c in columns if c in numeric_set},
            encoding="utf-8-sig",
            skipinitialspace=False,
        )
    except (pd.errors.ParserError, UnicodeDecodeError) as exc:
        raise DataError(f"not a readable CSV file ({exc})", file=str(path)) from None
    frame.columns = [str(c).strip() for c in frame.columns]
    if len(frame) == 0:
        raise DataError("no data rows (only a header)", file=str(path))
    for column in columns:
        if column in numeric_set and not pd.api.types.is_numeric_dtype(frame[column]):
            raw = frame[column]
            converted = pd.to_numeric(raw, errors="coerce")
            bad = np.flatnonzero((converted.isna() & raw.notna()).to_numpy())
            if len(bad):
                row = int(bad[0])
                raise DataError(
                    f"non-numeric value {raw.iloc[row]!r}; expected a number",
                    file=str(path),
                    row=row,
                    column=column,
                )
            frame[column] = converted
        if column in numeric_set:
            frame[column] = frame[column].astype(np.float64)
    return frame


def text_column(frame: pd.DataFrame, column: str) -> np.ndarray:
    """A string column as an (n,) object array of str."""
    return frame[column].astype(str).to_numpy(dtype=object)


def map_labels(
    values: np.ndarray,
    mapper: Callable[[str], int],
    *,
    file: str,
    column: str,
    rows: np.ndarray,
) -> np.ndarray:
    """Map string labels (n,) to int64 indices with ``mapper``, calling it once per label.

    A :class:`DataError` from ``mapper`` is re-raised naming the first row holding the label.
    """
    codes, uniques = pd.factorize(values)
    mapped = np.empty(len(uniques), dtype=np.int64)
    for i, label in enumerate(uniques):
        try:
            mapped[i] = mapper(str(label))
        except DataError as exc:
            message = str(exc).removeprefix(f"{file}: ")
            row = int(rows[np.flatnonzero(codes == i)[0]])
            raise DataError(message, file=file, row=row, column=column) from None
    return mapped[codes]


def integer_column(frame: pd.DataFrame, column: str, *, file: str, rows: np.ndarray) -> np.ndarray:
    """A numeric column that must hold whole numbers everywhere, as int64 (n,)."""
    values = frame[column].to_numpy(dtype=np.float64)
    bad = np.flatnonzero(~np.isfinite(values) | (values != np.round(values)))
    if len(bad):
        raise DataError(
            f"value {values[bad[0]]!r} is not a whole number; expected an integer id",
            file=file,
            row=int(rows[bad[0]]),
            column=column,
        )
    return values.astype(np.int64)


def check_metres(positions: np.ndarray, *, file: str, rows: np.ndarray) -> None:
    """Raise when a finite coordinate (n, 2) exceeds :data:`MAX_ABS_METRES` (millimetres)."""
    with np.errstate(invalid="ignore"):
        too_big = np.abs(positions) > MAX_ABS_METRES
    if too_big.any():
        row, axis = np.argwhere(too_big)[0]
        raise DataError(
            f"coordinate {positions[row, axis]!r} looks like millimetres (positions must be "
            f"metres, |x|, |y| <= {MAX_ABS_METRES:g}); convert the file to metres "
            "(divide x, y, z by 1000)",
            file=file,
            row=int(rows[row]),
            column="xy"[axis],
        )


def check_finite(values: np.ndarray, *, file: str, rows: np.ndarray, column: str) -> None:
    """Raise at the first missing (NaN) value of a required numeric column (n,)."""
    missing = np.flatnonzero(~np.isfinite(values))
    if len(missing):
        raise DataError(
            "missing value; expected a number", file=file, row=int(rows[missing[0]]), column=column
        )


def check_no_nan_positions(positions: np.ndarray, *, file: str, rows: np.ndarray) -> None:
    """Raise at the first row (n, 2) with a missing coordinate inside a tracklet."""
    missing = ~np.isfinite(positions)
    if missing.any():
        flat = np.argwhere(missing)
        first = flat[np.argmin(rows[flat[:, 0]])]
        raise DataError(
            "position is missing (NaN) inside a tracklet; tracklets must be fully tracked",
            file=file,
            row=int(rows[first[0]]),
            column="xy"[first[1]],
        )


@dataclass(frozen=True, eq=False)
class TrackRows:
    """Validated per-row arrays of one track file (n rows kept).

    Attributes:
        source: the file read.
        n_rows: data rows in the file (before any row filtering).
        row: (n,) int64 0-based data row of each kept row, for error messages.
        time: (n,) [s].
        position: (n, 2) [m]; NaN where not tracked (format C only).
        ag_id, recording, scenario: (n,) str.
        agent_class: (n,) int64 index into ``AGENT_CLASSES``.
        action: (n,) int64 index into ``ACTIONS`` or ``NO_ACTION``.
        tracklet_key: (n,) int64 tracklet number (order of first appearance), or None.
        tracklet_id: (n,) int64 tracklet id as written in the file, or None.
        frame_id: (n,) float64 motion-capture frame, or None when the file has none.
    """

    source: str
    n_rows: int
    row: np.ndarray
    time: np.ndarray
    position: np.ndarray
    ag_id: np.ndarray
    recording: np.ndarray
    scenario: np.ndarray
    agent_class: np.ndarray
    action: np.ndarray
    tracklet_key: np.ndarray | None = None
    tracklet_id: np.ndarray | None = None
    frame_id: np.ndarray | None = None


def first_appearance_codes(*keys: np.ndarray) -> np.ndarray:
    """Codes 0..K-1 (n,) of the distinct key tuples, numbered in order of first appearance."""
    combined = np.zeros(len(keys[0]), dtype=np.int64)
    for key in keys:
        codes, uniques = pd.factorize(key)
        combined = combined * max(len(uniques), 1) + codes
    return pd.factorize(combined)[0].astype(np.int64)


def tracklets_from_rows(rows: TrackRows, *, length: int = TRACKLET_LENGTH) -> TrackletSet:
    """Group rows by ``tracklet_key`` (file order within each tracklet) and validate.

    Checks: no duplicate (tracklet, time) rows, exactly ``length`` rows per tracklet, no NaN
    positions, metres, strictly forward and regular time steps, and one agent / recording /
    agent class per tracklet. Velocities follow ``velocities_from_positions``.
    """
    assert rows.tracklet_key is not None and rows.tracklet_id is not None
    file, key, time = rows.source, rows.tracklet_key, rows.time
    check_finite(time, file=file, rows=rows.row, column="Time")
    check_metres(rows.position, file=file, rows=rows.row)
    # Duplicate rows: same tracklet, same time.
    order = np.lexsort((time, key))
    same = (key[order][1:] == key[order][:-1]) & (time[order][1:] == time[order][:-1])
    if same.any():
        pairs = np.stack([order[:-1][same], order[1:][same]], axis=1)
        pairs.sort(axis=1)
        first, second = pairs[np.argmin(pairs[:, 1])]
        raise DataError(
            f"duplicate row: tracklet {rows.tracklet_id[second]} already has time "
            f"{time[second]!r} s at row {int(rows.row[first])}",
            file=file,
            row=int(rows.row[second]),
            column="Time",
        )
    counts = np.bincount(key)
    wrong = np.flatnonzero(counts != length)
    if len(wrong):
        k = int(wrong[0])
        first_row = int(np.flatnonzero(key == k)[0])
        raise DataError(
            f"tracklet {rows.tracklet_id[first_row]} has {counts[k]} rows, expected {length}",
            file=file,
            row=int(rows.row[first_row]),
            column="tracklet_id",
        )
    index = np.argsort(key, kind="stable").reshape(len(counts), length)  # (N, L) row numbers
    check_no_nan_positions(rows.position, file=file, rows=rows.row)
    times = time[index]
    steps = np.diff(times, axis=1)
    backward = steps <= 0
    if backward.any():
        n, k = np.argwhere(backward)[0]
        raise DataError(
            f"time goes backward in tracklet {rows.tracklet_id[index[n, 0]]}: "
            f"{times[n, k + 1]!r} s after {times[n, k]!r} s; expected increasing times",
            file=file,
            row=int(rows.row[index[n, k + 1]]),
            column="Time",
        )
    typical = np.median(steps, axis=1, keepdims=True)
    irregular = np.abs(steps - typical) > TIME_RTOL * typical
    if irregular.any():
        n, k = np.argwhere(irregular)[0]
        raise DataError(
            f"irregular time step {steps[n, k]:.6g} s in tracklet "
            f"{rows.tracklet_id[index[n, 0]]} (its other steps are {typical[n, 0]:.6g} s); "
            "expected a regular sampling period",
            file=file,
            row=int(rows.row[index[n, k + 1]]),
            column="Time",
        )
    for name, values in (
        ("ag_id", rows.ag_id),
        ("recording", rows.recording),
        ("agent class", rows.agent_class),
    ):
        per_step = values[index]
        changes = per_step != per_step[:, :1]
        if changes.any():
            n, k = np.argwhere(changes)[0]
            raise DataError(
                f"tracklet {rows.tracklet_id[index[n, 0]]} changes {name} from "
                f"{per_step[n, 0]!r} to {per_step[n, k]!r}; expected one value per tracklet",
                file=file,
                row=int(rows.row[index[n, k]]),
            )
    positions = rows.position[index]
    head = index[:, 0]
    return TrackletSet(
        positions=positions,
        velocities=velocities_from_positions(positions, times),
        times=times,
        actions=rows.action[index],
        agent_class=rows.agent_class[head],
        ag_id=np.array(rows.ag_id[head], dtype=object),
        recording=np.array(rows.recording[head], dtype=object),
        tracklet_id=rows.tracklet_id[head],
        scenario=np.array(rows.scenario[head], dtype=object),
    )


def snap_to_grid(
    time: np.ndarray, *, start: float, step: float, file: str, rows: np.ndarray
) -> np.ndarray:
    """Grid index (n,) int64 of each time on ``start + step * k``; off by > step/4 is an error."""
    k = np.rint((time - start) / step).astype(np.int64)
    off = np.abs(time - (start + k * step))
    bad = np.flatnonzero(off > step / 4)
    if len(bad):
        i = bad[0]
        raise DataError(
            f"time {time[i]!r} s is {off[i]:.4g} s off the {step:g} s grid starting at "
            f"{start!r} s (tolerance {step / 4:g} s)",
            file=file,
            row=int(rows[i]),
            column="Time",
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


def recordings_from_rows(rows: TrackRows, *, step: float | None) -> list[Recording]:
    """One :class:`Recording` per recording name (order of first appearance).

    Each recording's rows are snapped onto the grid ``t0 + step * k`` (``t0`` its first
    time; ``step`` inferred per recording when None); grid steps without a row are invalid
    (NaN positions, ``NO_ACTION``). Raises on two rows of one agent at one grid step and on
    an agent whose class changes within a recording.
    """
    file = rows.source
    rec_codes = first_appearance_codes(rows.recording)
    order = np.argsort(rec_codes, kind="stable")
    bounds = np.concatenate([[0], np.cumsum(np.bincount(rec_codes))])
    recordings = []
    for r in range(len(bounds) - 1):
        sel = order[bounds[r] : bounds[r + 1]]
        time, data_rows = rows.time[sel], rows.row[sel]
        start = float(time.min())
        rec_step = inferred_step(time, file=file) if step is None else step
        k = snap_to_grid(time, start=start, step=rec_step, file=file, rows=data_rows)
        n_steps = int(k.max()) + 1
        agent_codes, agent_names = pd.factorize(rows.ag_id[sel])
        flat = agent_codes * n_steps + k
        by_slot = np.argsort(flat, kind="stable")
        repeated = np.flatnonzero(flat[by_slot][1:] == flat[by_slot][:-1])
        if len(repeated):
            first, second = by_slot[repeated[0]], by_slot[repeated[0] + 1]
            raise DataError(
                f"duplicate row: agent {agent_names[agent_codes[second]]!r} already has a "
                f"sample at time {time[first]!r} s (row {int(data_rows[first])}) in "
                f"recording {rows.recording[sel[0]]!r}",
                file=file,
                row=int(data_rows[second]),
                column="Time",
            )
        classes = rows.agent_class[sel]
        first_of_agent = np.unique(agent_codes, return_index=True)[1]
        agent_class = classes[first_of_agent]
        changed = np.flatnonzero(classes != agent_class[agent_codes])
        if len(changed):
            i = changed[0]
            raise DataError(
                f"agent {agent_names[agent_codes[i]]!r} changes class from "
                f"{AGENT_CLASSES[agent_class[agent_codes[i]]]!r} to "
                f"{AGENT_CLASSES[classes[i]]!r} within recording {rows.recording[sel[0]]!r}",
                file=file,
                row=int(data_rows[i]),
            )
        n_agents = len(agent_names)
        positions = np.full((n_agents, n_steps, 2), np.nan)
        positions[agent_codes, k] = rows.position[sel]
        actions = np.full((n_agents, n_steps), NO_ACTION, dtype=np.int64)
        actions[agent_codes, k] = rows.action[sel]
        recordings.append(
            Recording(
                name=str(rows.recording[sel[0]]),
                scenario=str(rows.scenario[sel[0]]),
                source=file,
                times=np.round(start + rec_step * np.arange(n_steps), 6),
                ag_ids=tuple(str(a) for a in agent_names),
                agent_class=agent_class.astype(np.int64),
                positions=positions,
                valid=np.isfinite(positions).all(axis=2),
                actions=actions,
            )
        )
    return recordings


def tracklets_and_count(rows: TrackRows) -> tuple[TrackletSet, int]:
    """Validated tracklets of a tracklet file's rows (formats A and B), and the row count."""
    return tracklets_from_rows(rows), rows.n_rows


def recordings_and_count(rows: TrackRows) -> tuple[list[Recording], int]:
    """Recordings rebuilt from a tracklet file's rows on the 0.4 s grid, and the row count.

    The tracklets are validated first, so a file is accepted or refused the same way
    whichever of the two views is asked for.
    """
    tracklets_from_rows(rows)
    return recordings_from_rows(rows, step=TIME_STEP), rows.n_rows
