"""Shared machinery of the format adapters: CSV reading, per-row validation, and turning
validated rows into :class:`TrackletSet` / :class:`Recording` objects.

Every check is vectorised over rows; errors name the file, the 1-based line of the file
(the header is line 1) and the column.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Final

import numpy as np
import pandas as pd

from thor_sim.data.errors import DataError, fmt_num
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
"""Relative tolerance on a tracklet's time steps being equal (and equal to 0.4 s)."""
HEADER_BYTES: Final[int] = 1 << 20
"""At most this many bytes are read to find the header line."""


def _readable_bytes(path: Path, *, limit: int | None = None) -> bytes:
    """The bytes of ``path`` (the first ``limit`` bytes when given); OSError → DataError."""
    try:
        with open(path, "rb") as handle:
            return handle.read() if limit is None else handle.read(limit)
    except IsADirectoryError:
        raise DataError("is a directory, expected a CSV file", file=str(path)) from None
    except OSError as exc:
        raise DataError(f"cannot read the file: {exc.strerror or exc}", file=str(path)) from None


def decode_text(data: bytes, *, file: str) -> str:
    """``data`` decoded as UTF-8 (an optional BOM removed); binary or other encodings refused
    with the line and the offending byte."""
    nul = data.find(b"\x00")
    if nul >= 0:
        raise DataError(
            f"binary file, not CSV text (NUL byte at byte offset {nul}); expected a UTF-8 "
            "CSV text file",
            file=file,
            line=data.count(b"\n", 0, nul) + 1,
        )
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        start = exc.start
        line = data.count(b"\n", 0, start) + 1
        char = start - (data.rfind(b"\n", 0, start) + 1) + 1
        raise DataError(
            f"not UTF-8 text: byte 0x{data[start]:02x} at character {char} cannot be decoded "
            "(the file may be Latin-1/Windows-1252 or binary); save it as UTF-8",
            file=file,
            line=line,
        ) from None


def parse_header(first_line: str, *, file: str) -> list[str]:
    """Column names of a header line. Refuses an empty header, names with spaces around
    them (``Time, frame_id``) and repeated names."""
    header = next(csv.reader([first_line.rstrip("\r\n")]), None)
    if not header or all(not name.strip() for name in header):
        raise DataError("file is empty; expected a CSV header line", file=file, line=1)
    spaced = [name for name in header if name != name.strip()]
    if spaced:
        raise DataError(
            f"header names with spaces around them: {spaced}; write the header without "
            "spaces after the commas (e.g. 'Time,frame_id,x')",
            file=file,
            line=1,
        )
    seen: set[str] = set()
    for name in header:
        if name in seen:
            raise DataError(f"column {name!r} appears twice in the header", file=file, line=1)
        seen.add(name)
    return header


def read_header(path: Path) -> list[str]:
    """Column names of a CSV file (its first line)."""
    data = _readable_bytes(path, limit=HEADER_BYTES)
    newline = data.find(b"\n")
    first = data if newline < 0 else data[: newline + 1]
    return parse_header(decode_text(first, file=str(path)), file=str(path))


def data_lines(data: bytes, text: str, n_columns: int, *, file: str) -> np.ndarray:
    """1-based file line (n,) of each data row; refuses rows with more or fewer cells than
    the header has columns. Blank lines are skipped (as the CSV reader does)."""
    if b'"' not in data:
        raw = np.frombuffer(data, dtype=np.uint8)
        ends = np.flatnonzero(raw == ord("\n"))
        starts = np.concatenate([[0], ends + 1])
        ends = np.concatenate([ends, [len(raw)]])
        commas = np.concatenate([[0], np.cumsum(raw == ord(","))])
        n_cells = commas[ends] - commas[starts] + 1
        length = ends - starts
        has_cr = np.zeros(len(starts), dtype=bool)
        nonempty = length > 0
        has_cr[nonempty] = raw[ends[nonempty] - 1] == ord("\r")
        blank = (length - has_cr) == 0
        lines = np.arange(1, len(starts) + 1)
        keep = ~blank & (lines > 1)
        lines, n_cells = lines[keep], n_cells[keep]
    else:  # quoted cells may hold commas or newlines: count with the csv module
        found, counts, previous = [], [], 0
        reader = csv.reader(io.StringIO(text))
        for record in reader:
            start, previous = previous + 1, reader.line_num
            if start > 1 and record:
                found.append(start)
                counts.append(len(record))
        lines, n_cells = np.array(found, dtype=np.int64), np.array(counts, dtype=np.int64)
    wrong = np.flatnonzero(n_cells != n_columns)
    if len(wrong):
        i = wrong[0]
        kind = "extra cells" if n_cells[i] > n_columns else "missing cells"
        raise DataError(
            f"{kind}: the row has {n_cells[i]} cells but the header has {n_columns} columns",
            file=file,
            line=int(lines[i]),
        )
    return lines.astype(np.int64)


@dataclass(frozen=True, eq=False)
class Table:
    """The columns read from a CSV file.

    Attributes:
        frame: the required (+ present optional) columns; numeric ones float64.
        lines: (n,) int64 1-based file line of each row (the header is line 1).
    """

    frame: pd.DataFrame
    lines: np.ndarray


def read_table(
    path: Path,
    *,
    format_label: str,
    required: Sequence[str],
    numeric: Sequence[str],
    optional: Sequence[str] = (),
) -> Table:
    """Read the ``required`` (+ present ``optional``) columns of a CSV file.

    Columns in ``numeric`` come back as float64 (missing cells NaN); the others as
    strings (missing cells ""). Raises :class:`DataError` for an unreadable, binary or
    non-UTF-8 file, an empty file, a malformed header, missing columns (named, with the
    format expected), rows with extra or missing cells, non-numeric values and infinite
    values (line, column, value).
    """
    file = str(path)
    data = _readable_bytes(path)
    text = decode_text(data, file=file)
    header = parse_header(text.split("\n", 1)[0], file=file)
    missing = [c for c in required if c not in header]
    if missing:
        raise DataError(
            f"missing columns {missing}; {format_label} expects columns {list(required)}",
            file=file,
            line=1,
        )
    lines = data_lines(data, text, len(header), file=file)
    columns = [*required, *(c for c in optional if c in header and c not in required)]
    numeric_set = set(numeric)
    try:
        frame = pd.read_csv(
            io.StringIO(text),
            usecols=columns,
            dtype={c: str for c in columns if c not in numeric_set},
            keep_default_na=False,
            na_values={c: list(NA_STRINGS) for c in columns if c in numeric_set},
            skipinitialspace=False,
        )
    except (pd.errors.ParserError, ValueError) as exc:
        raise DataError(f"not a readable CSV file ({exc})", file=file) from None
    if len(frame) == 0:
        raise DataError("no data rows (only a header)", file=file)
    if len(frame) != len(lines):
        raise DataError(
            f"read {len(frame)} rows but the file has {len(lines)} data lines; check its quoting",
            file=file,
        )
    for column in columns:
        if column not in numeric_set:
            continue
        if not pd.api.types.is_numeric_dtype(frame[column]):
            raw = frame[column]
            converted = pd.to_numeric(raw, errors="coerce")
            bad = np.flatnonzero((converted.isna() & raw.notna()).to_numpy())
            if len(bad):
                row = int(bad[0])
                raise DataError(
                    f"non-numeric value {raw.iloc[row]!r}; expected a number",
                    file=file,
                    line=int(lines[row]),
                    column=column,
                )
            frame[column] = converted
        frame[column] = frame[column].astype(np.float64)
        infinite = np.flatnonzero(np.isinf(frame[column].to_numpy()))
        if len(infinite):
            row = int(infinite[0])
            raise DataError(
                f"value {fmt_num(frame[column].iloc[row])} is not finite; expected a finite number",
                file=file,
                line=int(lines[row]),
                column=column,
            )
    return Table(frame=frame, lines=lines)


def text_column(frame: pd.DataFrame, column: str) -> np.ndarray:
    """A string column as an (n,) object array of str."""
    return frame[column].astype(str).to_numpy(dtype=object)


def map_labels(
    values: np.ndarray,
    mapper: Callable[[str], int],
    *,
    file: str,
    column: str,
    lines: np.ndarray,
) -> np.ndarray:
    """Map string labels (n,) to int64 indices with ``mapper``, calling it once per label.

    A :class:`DataError` from ``mapper`` is re-raised naming the first line holding the label.
    """
    codes, uniques = pd.factorize(values)
    mapped = np.empty(len(uniques), dtype=np.int64)
    for i, label in enumerate(uniques):
        try:
            mapped[i] = mapper(str(label))
        except DataError as exc:
            line = int(lines[np.flatnonzero(codes == i)[0]])
            raise DataError(exc.reason, file=file, line=line, column=column) from None
    return mapped[codes]


def integer_column(frame: pd.DataFrame, column: str, *, file: str, lines: np.ndarray) -> np.ndarray:
    """A numeric column that must hold whole numbers everywhere, as int64 (n,)."""
    values = frame[column].to_numpy(dtype=np.float64)
    bad = np.flatnonzero(~np.isfinite(values) | (values != np.round(values)))
    if len(bad):
        value = values[bad[0]]
        shown = "missing" if np.isnan(value) else fmt_num(value)
        raise DataError(
            f"value {shown} is not a whole number; expected an integer id",
            file=file,
            line=int(lines[bad[0]]),
            column=column,
        )
    return values.astype(np.int64)


def check_metres(positions: np.ndarray, *, file: str, lines: np.ndarray) -> None:
    """Raise when a finite coordinate (n, 2) exceeds :data:`MAX_ABS_METRES` (millimetres)."""
    with np.errstate(invalid="ignore"):
        too_big = np.isfinite(positions) & (np.abs(positions) > MAX_ABS_METRES)
    if too_big.any():
        row, axis = np.argwhere(too_big)[0]
        raise DataError(
            f"coordinate {fmt_num(positions[row, axis])} looks like millimetres (positions "
            f"must be metres, |x|, |y| <= {fmt_num(MAX_ABS_METRES)}); convert the file to "
            "metres (divide x, y, z by 1000)",
            file=file,
            line=int(lines[row]),
            column="xy"[axis],
        )


def check_finite(values: np.ndarray, *, file: str, lines: np.ndarray, column: str) -> None:
    """Raise at the first missing (NaN) or infinite value of a required numeric column (n,)."""
    bad = np.flatnonzero(~np.isfinite(values))
    if len(bad):
        i = bad[0]
        reason = (
            "missing value; expected a number"
            if np.isnan(values[i])
            else f"value {fmt_num(values[i])} is not finite; expected a finite number"
        )
        raise DataError(reason, file=file, line=int(lines[i]), column=column)


def check_no_nan_positions(positions: np.ndarray, *, file: str, lines: np.ndarray) -> None:
    """Raise at the first row (n, 2) with a missing coordinate inside a tracklet."""
    missing = ~np.isfinite(positions)
    if missing.any():
        flat = np.argwhere(missing)
        first = flat[np.argmin(lines[flat[:, 0]])]
        raise DataError(
            "position is missing (NaN) inside a tracklet; tracklets must be fully tracked",
            file=file,
            line=int(lines[first[0]]),
            column="xy"[first[1]],
        )


@dataclass(frozen=True, eq=False)
class TrackRows:
    """Validated per-row arrays of one track file (n rows kept).

    Attributes:
        source: the file read.
        n_rows: data rows in the file (before any row filtering).
        line: (n,) int64 1-based file line of each kept row, for error messages.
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
    line: np.ndarray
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


def tracklets_from_rows(
    rows: TrackRows,
    *,
    length: int = TRACKLET_LENGTH,
    step: float | None = TIME_STEP,
    format_label: str = "the file",
) -> TrackletSet:
    """Group rows by ``tracklet_key`` (file order within each tracklet) and validate.

    Checks: no duplicate (tracklet, time) rows, exactly ``length`` rows per tracklet, no NaN
    positions, metres, strictly forward and regular time steps equal to ``step`` [s] (when
    given), one agent / recording / agent class per tracklet, and no tracklet repeating
    another's times and positions (a copy under a new id). Velocities follow
    ``velocities_from_positions``.
    """
    assert rows.tracklet_key is not None and rows.tracklet_id is not None
    file, key, time, lines = rows.source, rows.tracklet_key, rows.time, rows.line
    check_finite(time, file=file, lines=lines, column="Time")
    check_metres(rows.position, file=file, lines=lines)
    # Duplicate rows: same tracklet, same time.
    order = np.lexsort((time, key))
    same = (key[order][1:] == key[order][:-1]) & (time[order][1:] == time[order][:-1])
    if same.any():
        pairs = np.stack([order[:-1][same], order[1:][same]], axis=1)
        pairs.sort(axis=1)
        first, second = pairs[np.argmin(pairs[:, 1])]
        raise DataError(
            f"duplicate row: tracklet {rows.tracklet_id[second]} already has time "
            f"{fmt_num(time[second])} s at line {int(lines[first])}",
            file=file,
            line=int(lines[second]),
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
            line=int(lines[first_row]),
            column="tracklet_id",
        )
    index = np.argsort(key, kind="stable").reshape(len(counts), length)  # (N, L) row numbers
    check_no_nan_positions(rows.position, file=file, lines=lines)
    times = time[index]
    steps = np.diff(times, axis=1)
    backward = steps <= 0
    if backward.any():
        n, k = np.argwhere(backward)[0]
        raise DataError(
            f"time goes backward in tracklet {rows.tracklet_id[index[n, 0]]}: "
            f"{fmt_num(times[n, k + 1])} s after {fmt_num(times[n, k])} s; expected "
            "increasing times",
            file=file,
            line=int(lines[index[n, k + 1]]),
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
            line=int(lines[index[n, k + 1]]),
            column="Time",
        )
    if step is not None:
        off_rate = np.flatnonzero(np.abs(typical[:, 0] - step) > TIME_RTOL * step)
        if len(off_rate):
            n = off_rate[0]
            raise DataError(
                f"tracklet {rows.tracklet_id[index[n, 0]]} is sampled every "
                f"{typical[n, 0]:.6g} s; {format_label} holds tracklets sampled every "
                f"{fmt_num(step)} s (resample the data to {fmt_num(step)} s first)",
                file=file,
                line=int(lines[index[n, 1]]),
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
            before, after = per_step[n, 0], per_step[n, k]
            if name == "agent class":
                before, after = AGENT_CLASSES[before], AGENT_CLASSES[after]
            raise DataError(
                f"tracklet {rows.tracklet_id[index[n, 0]]} changes {name} from "
                f"{str(before)!r} to {str(after)!r}; expected one value per tracklet",
                file=file,
                line=int(lines[index[n, k]]),
            )
    positions = rows.position[index]
    _check_copies(rows, index, times, positions)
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


def _check_copies(
    rows: TrackRows, index: np.ndarray, times: np.ndarray, positions: np.ndarray
) -> None:
    """Refuse a tracklet (rows ``index`` (N, L)) repeating another's times and positions
    (N, L, 2) in the same recording or of the same agent (a copy under a new id; the same
    agent's copy lands in a new run of a format-B file, hence the second key)."""
    content = np.concatenate([times, positions.reshape(len(index), -1)], axis=1)
    head = index[:, 0]
    for label in (rows.recording, rows.ag_id):
        group = pd.factorize(label[head])[0].astype(np.float64)
        keyed = np.concatenate([group[:, None], content], axis=1)
        _, first_of, inverse = np.unique(keyed, axis=0, return_index=True, return_inverse=True)
        original = first_of[inverse.ravel()]
        copies = np.flatnonzero(original != np.arange(len(index)))
        if len(copies):
            n, m = copies[0], original[copies[0]]
            raise DataError(
                f"tracklet {rows.tracklet_id[head[n]]} repeats tracklet "
                f"{rows.tracklet_id[head[m]]} (line {int(rows.line[head[m]])}): same times and "
                "positions under another id; each tracklet must appear once",
                file=rows.source,
                line=int(rows.line[head[n]]),
                column="tracklet_id",
            )


def snap_to_grid(
    time: np.ndarray, *, start: float, step: float, file: str, lines: np.ndarray
) -> np.ndarray:
    """Grid index (n,) int64 of each time on ``start + step * k``; off by > step/4 is an error."""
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
        time, lines = rows.time[sel], rows.line[sel]
        start = float(time.min())
        rec_step = inferred_step(time, file=file) if step is None else step
        k = snap_to_grid(time, start=start, step=rec_step, file=file, lines=lines)
        n_steps = int(k.max()) + 1
        agent_codes, agent_names = pd.factorize(rows.ag_id[sel])
        flat = agent_codes * n_steps + k
        by_slot = np.argsort(flat, kind="stable")
        repeated = np.flatnonzero(flat[by_slot][1:] == flat[by_slot][:-1])
        if len(repeated):
            first, second = by_slot[repeated[0]], by_slot[repeated[0] + 1]
            raise DataError(
                f"duplicate row: agent {str(agent_names[agent_codes[second]])!r} already has "
                f"a sample at time {fmt_num(time[first])} s (line {int(lines[first])}) in "
                f"recording {str(rows.recording[sel[0]])!r}",
                file=file,
                line=int(lines[second]),
                column="Time",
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
                f"{AGENT_CLASSES[classes[i]]!r} within recording "
                f"{str(rows.recording[sel[0]])!r}",
                file=file,
                line=int(lines[i]),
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
