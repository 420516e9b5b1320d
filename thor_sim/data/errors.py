"""Errors raised for bad input data, and plain number formatting for their messages."""

from __future__ import annotations

import math
import re
from typing import Any, Final


def fmt_num(value: float) -> str:
    """A number as plain text for messages: ``1.5``, ``100.4``, ``inf``, ``nan``, ``3``.

    Uses the shortest round-trip form of the float, never a numpy repr such as
    ``np.float64(1.5)``; whole numbers drop the ``.0``.
    """
    number = float(value)
    if math.isfinite(number) and number == int(number) and abs(number) < 1e15:
        return str(int(number))
    return repr(number)


MAX_VALUE_CHARS: Final[int] = 80
"""Longest value quoted in a message; longer ones are cut (:func:`fmt_value`)."""
_LONG_TOKEN: Final[re.Pattern[str]] = re.compile(r"\S{200,}")


def fmt_value(value: Any, limit: int = MAX_VALUE_CHARS) -> str:
    """``repr(value)`` for a message, cut to about ``limit`` characters: a 5 MB cell gives
    ``'HHHH…' (5000000 characters)``, not a 5 MB line."""
    text = repr(value)
    if len(text) <= limit:
        return text
    size = f" ({len(value)} characters)" if isinstance(value, str) else ""
    return f"{text[: max(limit - 1, 8)]}…{size}"


def shorten_long_values(message: str) -> str:
    """``message`` with every run of 200 or more non-space characters (a huge value pasted
    into it) cut to :data:`MAX_VALUE_CHARS` characters plus its length."""
    return _LONG_TOKEN.sub(
        lambda m: f"{m.group()[:MAX_VALUE_CHARS]}… ({len(m.group())} characters)", message
    )


class DataError(ValueError):
    """Bad input data. The message names the file, line and column where known.

    Attributes:
        file: path or name of the offending file (or None).
        line: 1-based line number in the file (the header is line 1, the first data row
            line 2), or None.
        column: column name or None.
    """

    def __init__(
        self,
        message: str,
        *,
        file: str | None = None,
        line: int | None = None,
        column: str | None = None,
    ) -> None:
        self.file = file
        self.line = line
        self.column = column
        message = shorten_long_values(message)
        self.reason = message
        where = []
        if file is not None:
            where.append(str(file))
        if line is not None:
            where.append(f"line {line}")
        if column is not None:
            where.append(f"column {column!r}")
        prefix = ", ".join(where)
        super().__init__(f"{prefix}: {message}" if prefix else message)
