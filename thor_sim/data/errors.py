"""Errors raised for bad input data."""

from __future__ import annotations


class DataError(ValueError):
    """Bad input data. The message names the file, row and column where known.

    Attributes:
        file: path or name of the offending file (or None).
        row: 0-based data row (excluding the header) or None.
        column: column name or None.
    """

    def __init__(
        self,
        message: str,
        *,
        file: str | None = None,
        row: int | None = None,
        column: str | None = None,
    ) -> None:
        self.file = file
        self.row = row
        self.column = column
        where = []
        if file is not None:
            where.append(str(file))
        if row is not None:
            where.append(f"row {row}")
        if column is not None:
            where.append(f"column {column!r}")
        prefix = ", ".join(where)
        super().__init__(f"{prefix}: {message}" if prefix else message)
