"""Paths named inside a config file (a sweep, an episode spec) are relative to that file.

``env: {data: recordings/, layout: lab.yaml}`` in ``study/sweep.yaml`` means
``study/recordings/`` and ``study/lab.yaml``, wherever the command runs from — as a map
YAML's ``image`` is relative to the map YAML. Absolute paths are used as they are. For
files written before this rule, a relative path that exists only relative to the current
directory is still used, with a deprecation warning naming both places. A value that
exists in neither place (``auto``, a shipped layout's name, a mistyped path) is passed on
unchanged, so its error reads as before.

This applies to data and layout paths only: plugin modules (``module:Class``) are found
on ``sys.path`` and in the current directory, never in the config file's directory.
"""

from __future__ import annotations

import logging
from pathlib import Path

logger = logging.getLogger(__name__)

__all__ = ["resolve_beside"]


def resolve_beside(value: str, file: str | Path, key: str) -> str:
    """``value`` (a path named by ``key`` in ``file``) resolved against ``file``'s directory.

    Returns ``value`` unchanged when it is absolute, or when it exists neither beside the
    file nor relative to the current directory; the path beside the file when it exists
    there; else (it exists only relative to the current directory) ``value``, with a
    deprecation warning.
    """
    path = Path(value)
    if path.is_absolute() or not value or value.startswith("builtin:"):  # a built-in split
        return value
    beside = Path(file).parent / path
    if beside.exists():
        return str(beside)
    if path.exists():
        logger.warning(
            "%s: %s %r is resolved against the current directory; paths in a config file "
            "are relative to the file (looked for %s). Relying on the current directory is "
            "deprecated: write the path relative to %s, or absolute",
            file,
            key,
            value,
            beside,
            Path(file).parent,
        )
    return value
