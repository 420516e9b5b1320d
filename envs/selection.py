"""The ``recording`` key's value: one name or glob pattern, or a list of them (checked
against the data by :func:`envs.sources.select_recordings`)."""

from __future__ import annotations

import os
from typing import Any, Final

import numpy as np

RECORDING_WILDCARDS: Final[str] = "*?["
"""Characters that make a ``recording`` entry a glob pattern (:func:`fnmatch.fnmatchcase`)."""


def strict_recording(value: Any, key: str = "recording") -> str | tuple[str, ...] | None:
    """``value`` as a recording selection: None (every recording), one name or glob
    pattern (a str, kept as it is), or a non-empty list of names and patterns (a tuple,
    in the order given). Empty names and an entry listed twice are refused; whether the
    names exist is checked against the data (:func:`envs.sources.select_recordings`)."""
    if value is None:
        return None
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, list | tuple):
        if not value:
            raise ValueError(
                f"{key}: expected a recording name, a pattern or a non-empty list of them, "
                "got an empty list (leave it out to sample every recording)"
            )
        entries = tuple(
            _recording_entry(v, f"{key}[{i}]", " or pattern") for i, v in enumerate(value)
        )
        twice = sorted({e for e in entries if entries.count(e) > 1})
        if twice:
            raise ValueError(f"{key}: {twice[0]!r} is listed twice in {list(entries)!r}")
        return entries
    return _recording_entry(value, key, ", a pattern or a list of them")


def _recording_entry(value: Any, key: str, expected: str) -> str:
    """One recording name or pattern: a non-empty string (a path is taken as its string)."""
    if isinstance(value, os.PathLike):
        value = os.fspath(value)
    if not isinstance(value, str):
        raise ValueError(
            f"{key}: expected a string, got {value!r} ({type(value).__name__}): "
            f"a recording name{expected}"
        )
    if not value.strip():
        raise ValueError(f"{key}: expected a recording name or pattern, got {value!r}")
    return value
