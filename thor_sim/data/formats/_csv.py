"""Reading a track CSV file: bytes, UTF-8 text, header, cell counts and typed columns.

Shared by the format adapters. Errors name the file, the 1-based line of the file (the
header is line 1) and the column.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Final

import numpy as np
import pandas as pd

from thor_sim.data.errors import DataError, fmt_num

NA_STRINGS: Final[tuple[str, ...]] = ("", "NaN", "nan", "NA", "null")
"""Cell values read as missing in numeric columns."""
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
