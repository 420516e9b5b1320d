"""Per-column checks and conversions of a read CSV table, vectorised over rows.

Labels to indices, whole-number ids, metres not millimetres, finite values and fully
tracked positions; errors name the file, line and column of the first offending row.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Final

import numpy as np
import pandas as pd

from thor_sim.data.errors import DataError, fmt_num
from thor_sim.data.vocab import AGENT_CLASS_INDEX, canonical_agent_class

MAX_ABS_METRES: Final[float] = 100.0
"""Largest |x| or |y| [m] (the lab is about 20 m x 8 m; a file in millimetres exceeds it)."""


def text_column(frame: pd.DataFrame, column: str) -> np.ndarray:
    """A string column as an (n,) object array of str."""
    return frame[column].astype(str).to_numpy(dtype=object)


def check_nonempty(values: np.ndarray, *, file: str, lines: np.ndarray, column: str) -> None:
    """Raise at the first empty (or all-blank) cell of a text column (n,), e.g. ``ag_id``."""
    blank = np.flatnonzero(pd.Series(values, dtype=object).str.strip().eq("").to_numpy())
    if len(blank):
        raise DataError(
            f"empty {column}; every row needs one",
            file=file,
            line=int(lines[blank[0]]),
            column=column,
        )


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


def class_indices(
    labels: np.ndarray, *, file: str, column: str, lines: np.ndarray, unknown_class: str | None
) -> np.ndarray:
    """Agent-class indices (n,) int64 of raw class labels (n,) (aliases accepted; an unknown
    label is an error naming its first line, or ``unknown_class`` when given)."""
    return map_labels(
        labels,
        lambda label: AGENT_CLASS_INDEX[
            canonical_agent_class(label, source=file, unknown_class=unknown_class)
        ],
        file=file,
        column=column,
        lines=lines,
    )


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
    """Raise when a finite coordinate (n, 2) exceeds :data:`MAX_ABS_METRES` (millimetres, or
    a site whose origin lies far outside it); the message does not guess which."""
    with np.errstate(invalid="ignore"):
        too_big = np.isfinite(positions) & (np.abs(positions) > MAX_ABS_METRES)
    if too_big.any():
        row, axis = np.argwhere(too_big)[0]
        raise DataError(
            f"coordinate {fmt_num(positions[row, axis])} is beyond ±{fmt_num(MAX_ABS_METRES)} "
            f"m: positions must be metres with |x|, |y| <= {fmt_num(MAX_ABS_METRES)} (a file in "
            "millimetres: divide x, y, z by 1000; a larger site: move its origin into the "
            "recorded area)",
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
