"""Data set directories and recording archives given as data paths.

A data set directory is what ``thor-sim data generate --out D`` writes (and what the
built-in set's cache directory holds)::

    D/merged_data.csv     format-A tracklets (predictor training)
    D/recordings/*.npz    the continuous recordings (replay)
    D/manifest.json       what was generated; its ``layout`` names the room

Replay reads the recordings, never the tracklets: format A holds 8 s windows cut from the
tracks, with the untracked stretches and unused tails between them left out. The layout of
a data set is its manifest's ``layout`` (a shipped layout's name or a file relative to the
directory); a manifest written by the generator without one means the shipped layout, the
room every generated set is simulated in.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any, Final

from thor_sim.data.errors import DataError

logger = logging.getLogger(__name__)

MANIFEST_FILE: Final[str] = "manifest.json"
RECORDINGS_DIR: Final[str] = "recordings"
ARCHIVE_SUFFIX: Final[str] = ".npz"
GENERATOR_LAYOUT: Final[str] = "thor_magni"
"""The layout the generator simulates in (:func:`thor_sim.world.layout.default_layout`)."""


def archive_dir(path: str | Path) -> Path | None:
    """The directory of ``.npz`` recordings ``path`` names: ``path/recordings`` of a data set
    directory, ``path`` itself when it holds ``.npz`` files and no CSV, else None."""
    path = Path(path)
    if not path.is_dir():
        return None
    sub = path / RECORDINGS_DIR
    if sub.is_dir() and any(sub.glob(f"*{ARCHIVE_SUFFIX}")):
        return sub
    if any(path.glob(f"*{ARCHIVE_SUFFIX}")) and not any(path.glob("*.csv")):
        return path
    return None


def is_archive(path: str | Path) -> bool:
    """True for a path of recordings stored as ``.npz``: a file, a directory of them or a
    data set directory."""
    path = Path(path)
    if path.is_file():
        return path.suffix.lower() == ARCHIVE_SUFFIX
    return archive_dir(path) is not None


def _manifest_path(path: Path) -> Path | None:
    """The manifest of the data set ``path`` belongs to (the directory, its ``recordings/``
    or one archive in it), or None."""
    candidates = [path / MANIFEST_FILE] if path.is_dir() else []
    if path.is_dir() and path.name == RECORDINGS_DIR:
        candidates.append(path.parent / MANIFEST_FILE)
    if path.is_file() and path.parent.name == RECORDINGS_DIR:
        candidates.append(path.parent.parent / MANIFEST_FILE)
    return next((c for c in candidates if c.is_file()), None)


def read_manifest(path: str | Path) -> dict[str, Any] | None:
    """The manifest of the data set at ``path`` (see :func:`_manifest_path`), or None."""
    manifest = _manifest_path(Path(path))
    if manifest is None:
        return None
    try:
        doc = json.loads(manifest.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise DataError(f"cannot read the data set manifest: {exc}", file=str(manifest)) from None
    if not isinstance(doc, dict):
        raise DataError("a data set manifest holds a JSON object", file=str(manifest))
    return doc


def data_set_layout(path: str | Path) -> str | None:
    """The layout a data set was recorded in: its manifest's ``layout`` (a shipped layout's
    name, or a file resolved against the manifest's directory), the generator's layout for
    a generated set without one, None for data without a manifest."""
    manifest = _manifest_path(Path(path))
    doc = read_manifest(path)
    if doc is None or manifest is None:
        return None
    layout = doc.get("layout")
    if layout is None:
        return GENERATOR_LAYOUT if "generator" in doc else None
    if not isinstance(layout, str) or not layout.strip():
        raise DataError(
            f"'layout' must name a layout (a shipped name or a file), got {layout!r}",
            file=str(manifest),
        )
    if Path(layout).suffix:  # a file, relative to the manifest
        return str((manifest.parent / layout).resolve())
    return layout
