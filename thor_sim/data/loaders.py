"""Load THÖR-MAGNI files of any supported format into tracklets or recordings.

Formats (DESIGN.md §4): ``"act"`` (A, THÖR-MAGNI Act tracklets), ``"lhmp"`` (B,
LHMP-challenge tracklets), ``"runs"`` (C, per-run 100 Hz tracks with an optional
``QTM_frames_actions.csv``), ``"tracks"`` (D, plain continuous tracks ``time, id, x, y``). ``format="auto"`` detects the format from the CSV header.
A path is a file or a directory of CSV files (not searched recursively).
"""

from __future__ import annotations

import errno
import hashlib
import logging
import os
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Final

import numpy as np

from thor_sim.data.archive import load_recording_npz, load_recordings_npz
from thor_sim.data.coverage import coverage
from thor_sim.data.dataset import archive_dir, is_archive
from thor_sim.data.errors import DataError
from thor_sim.data.formats import act, lhmp, runs, tracks
from thor_sim.data.formats._csv import read_header
from thor_sim.data.model import Recording, TrackletSet
from thor_sim.data.processing import resample_recording
from thor_sim.data.tracklets import ExtractionReport, extract_tracklets

logger = logging.getLogger(__name__)

FORMATS: Final[tuple[str, ...]] = ("act", "lhmp", "runs", "tracks")
"""Format names accepted by ``format=`` (besides ``"auto"``)."""
_ADAPTERS: Final = {"act": act, "lhmp": lhmp, "runs": runs, "tracks": tracks}
ARCHIVE_FORMAT: Final[str] = "npz"
"""``LoadResult.format`` of tracklets cut from ``.npz`` recordings (read by ``"auto"``)."""


@dataclass(frozen=True, eq=False)
class LoadResult:
    """Tracklets loaded from a path, with what was read to get them.

    Attributes:
        tracklets: the tracklets.
        format: the format read (one of :data:`FORMATS`, or :data:`ARCHIVE_FORMAT`).
        files: track files read, in order.
        n_rows: data rows in those files.
        extraction: the extraction counts for formats C, D and ``.npz`` recordings
            (tracklets cut from recordings), else None.
        recordings: the recordings the tracklets come from, on the 0.4 s grid (format C
            resampled; A and B rebuilt from their tracklets).
    """

    tracklets: TrackletSet
    format: str
    files: tuple[str, ...]
    n_rows: int
    extraction: ExtractionReport | None = None
    recordings: tuple[Recording, ...] = ()


def _check_path(path: Path) -> None:
    """Raise FileNotFoundError / DataError for a missing path, a broken symlink or a loop."""
    if path.exists():
        return
    if path.is_symlink():
        try:
            path.resolve(strict=True)
        except RuntimeError:  # Python < 3.13 reports a loop this way
            raise DataError(
                "symlink loop: the link points back to itself", file=str(path)
            ) from None
        except OSError as exc:
            if exc.errno == errno.ELOOP:
                raise DataError(
                    "symlink loop: the link points back to itself", file=str(path)
                ) from None
        raise DataError(
            f"broken symlink: it points to {os.readlink(path)!r}, which does not exist",
            file=str(path),
        )
    raise FileNotFoundError(f"no such file or directory: {path}")


def _check_distinct_content(files: list[Path]) -> None:
    """Refuse a directory holding the same file content twice (it would count twice)."""
    seen: dict[str, Path] = {}
    for file in files:
        digest = hashlib.sha256()
        try:
            with open(file, "rb") as handle:
                for block in iter(lambda h=handle: h.read(1 << 20), b""):
                    digest.update(block)
        except OSError as exc:
            raise DataError(
                f"cannot read the file: {exc.strerror or exc}", file=str(file)
            ) from None
        key = digest.hexdigest()
        if key in seen:
            raise DataError(
                f"same content as {seen[key]} (sha256 {key[:12]}); a directory must not "
                "hold a file twice (its rows would count twice): remove one copy",
                file=str(file),
            )
        seen[key] = file


def track_files(path: str | Path) -> list[Path]:
    """The track CSV files at ``path``: the file itself, or a directory's ``*.csv`` (sorted),
    leaving out the format-C action event file.

    Raises for a missing path, a broken symlink or symlink loop (also among a directory's
    files) and for two files of a directory with identical content.
    """
    path = Path(path)
    _check_path(path)
    if path.is_dir():
        candidates = sorted(p for p in path.glob("*.csv") if not runs.is_action_file(p))
        for candidate in candidates:
            _check_path(candidate)
        files = [p for p in candidates if p.is_file()]
        skipped = [p.name for p in candidates if not p.is_file()]
        if skipped:
            logger.info("%s: skipped entries that are not files: %s", path, skipped)
        if not files:
            hint = (
                "; its .npz recordings replay as env.data (and in `data recordings`), "
                "tracklets come from CSV files (a data set's merged_data.csv)"
                if archive_dir(path) is not None
                else ""
            )
            raise DataError(f"no CSV track files in this directory{hint}", file=str(path))
        _check_distinct_content(files)
        return files
    if runs.is_action_file(path):
        raise DataError(
            f"{runs.ACTIONS_FILE} is the action event file of format C; pass the run "
            "file(s) or their directory",
            file=str(path),
        )
    return [path]


def _detect_file(path: Path) -> str:
    header = read_header(path)
    for name, adapter in _ADAPTERS.items():
        if adapter.matches(header):
            return name
    expected = "; ".join(f"{a.LABEL}: {list(a.REQUIRED_COLUMNS)}" for a in _ADAPTERS.values())
    raise DataError(
        f"cannot tell the format from the header {header}; expected {expected}", file=str(path)
    )


def detect_format(path: str | Path) -> str:
    """``"act"``, ``"lhmp"``, ``"runs"`` or ``"tracks"`` from the CSV header of a file (or of every track
    file in a directory, which must agree)."""
    found = {str(f): _detect_file(f) for f in track_files(path)}
    distinct = sorted(set(found.values()))
    if len(distinct) > 1:
        by_format = {fmt: [f for f, v in found.items() if v == fmt] for fmt in distinct}
        raise DataError(f"files of different formats in one directory: {by_format}", file=str(path))
    return distinct[0]


def _resolve(path: str | Path, format: str) -> tuple[list[Path], str]:
    if format != "auto" and format not in FORMATS:
        raise DataError(f"unknown format {format!r}; expected 'auto' or one of {list(FORMATS)}")
    files = track_files(path)
    return files, detect_format(path) if format == "auto" else format


def _read_runs(files: list[Path], unknown_class: str | None) -> tuple[list[Recording], int]:
    """Format-C recordings of ``files``, actions from each directory's event file."""
    events: dict[Path, runs.ActionEvents | None] = {}
    recordings: list[Recording] = []
    n_rows = 0
    for file in files:
        folder = file.parent
        if folder not in events:
            event_file = folder / runs.ACTIONS_FILE
            events[folder] = runs.read_action_events(event_file) if event_file.is_file() else None
            if events[folder] is None:
                logger.info("%s: no %s, actions left unlabelled", folder, runs.ACTIONS_FILE)
        found, n = runs.read_recordings(file, unknown_class=unknown_class, events=events[folder])
        recordings.extend(found)
        n_rows += n
    return recordings, n_rows


def _read_tracks(files: list[Path], unknown_class: str | None) -> tuple[list[Recording], int]:
    """Format-D recordings of ``files`` on the 0.4 s grid (names checked unique)."""
    recordings: list[Recording] = []
    n_rows = 0
    for file in files:
        found, n = tracks.read_recordings(file, unknown_class=unknown_class)
        recordings.extend(found)
        n_rows += n
    _check_unique_names(recordings)
    return recordings, n_rows


def _with_unique_ids(tracklets: TrackletSet) -> TrackletSet:
    """Renumber tracklet ids 0..N-1 when they repeat (e.g. across scenarios or files)."""
    if len(np.unique(tracklets.tracklet_id)) == len(tracklets):
        return tracklets
    logger.warning(
        "tracklet ids repeat across scenarios/files; renumbered 0..%d", len(tracklets) - 1
    )
    return replace(tracklets, tracklet_id=np.arange(len(tracklets), dtype=np.int64))


def _check_unique_names(recordings: list[Recording]) -> None:
    """Refuse two recordings of one name from different files (the same run read twice)."""
    first: dict[str, str] = {}
    for rec in recordings:
        if rec.name in first:
            raise DataError(
                f"recording {rec.name!r} also comes from {first[rec.name]}; each recording "
                "run must be in one file only (the same run read twice would count twice)",
                file=rec.source,
            )
        first[rec.name] = rec.source


def _read_tracklet_files(
    files: list[Path], fmt: str, unknown_class: str | None
) -> tuple[TrackletSet, list[Recording], int]:
    """Formats A and B: tracklets and recordings of every file, validated both ways."""
    adapter = _ADAPTERS[fmt]
    parts, recordings, n_rows = [], [], 0
    for file in files:
        part, found, n = adapter.read_file(file, unknown_class=unknown_class)
        parts.append(part)
        recordings.extend(found)
        n_rows += n
    _check_unique_names(recordings)
    return _with_unique_ids(TrackletSet.concatenate(parts)), recordings, n_rows


def load(path: str | Path, *, format: str = "auto", unknown_class: str | None = None) -> LoadResult:
    """Tracklets of ``path`` plus the format, files, row count and extraction counts.

    Formats A and B: the tracklets in the file(s), validated (and the recordings rebuilt
    from them validated too, so what loads here also replays in the environment).
    Format C: recordings → :func:`~thor_sim.data.processing.resample_recording` (0.4 s) →
    :func:`~thor_sim.data.tracklets.extract_tracklets`. Format D: its recordings (0.4 s,
    not smoothed) → :func:`~thor_sim.data.tracklets.extract_tracklets`.
    ``.npz`` recordings (a directory of them or one file; a data set directory reads its
    CSV tracklets): :func:`~thor_sim.data.tracklets.extract_tracklets`, format ``"npz"``.
    ``unknown_class`` maps unknown agent labels onto that canonical class instead of raising.
    """
    if format == "auto" and _only_archives(path):
        recordings = load_archives(path)
        tracklets, report = extract_tracklets(recordings)
        sources = tuple(r.source for r in recordings)
        return LoadResult(tracklets, ARCHIVE_FORMAT, sources, 0, report, tuple(recordings))
    files, fmt = _resolve(path, format)
    if fmt == "runs":
        recordings, n_rows = _read_runs(files, unknown_class)
        resampled = tuple(resample_recording(r) for r in recordings)
        tracklets, report = extract_tracklets(resampled)
        return LoadResult(tracklets, fmt, tuple(map(str, files)), n_rows, report, resampled)
    if fmt == "tracks":
        recordings, n_rows = _read_tracks(files, unknown_class)
        tracklets, report = extract_tracklets(recordings)
        return LoadResult(tracklets, fmt, tuple(map(str, files)), n_rows, report, tuple(recordings))
    tracklets, rebuilt, n_rows = _read_tracklet_files(files, fmt, unknown_class)
    return LoadResult(tracklets, fmt, tuple(map(str, files)), n_rows, None, tuple(rebuilt))


def _only_archives(path: str | Path) -> bool:
    """True for one ``.npz`` file or a directory holding ``.npz`` recordings and no CSV."""
    path = Path(path)
    return is_archive(path) and (path.is_file() or archive_dir(path) == path)


def load_tracklets(
    path: str | Path, *, format: str = "auto", unknown_class: str | None = None
) -> TrackletSet:
    """Validated tracklets (N, 20) of a file or directory; see :func:`load`."""
    return load(path, format=format, unknown_class=unknown_class).tracklets


def load_archives(path: str | Path) -> list[Recording]:
    """The ``.npz`` recordings of a data set directory, its ``recordings/``, a directory of
    ``.npz`` files or one ``.npz`` file (manifest order when the set has a manifest)."""
    path = Path(path)
    _check_path(path)
    if path.is_file():
        return [load_recording_npz(path)]
    directory = archive_dir(path)
    if directory is None:
        raise DataError("no .npz recordings in this directory", file=str(path))
    if directory != path:
        logger.info(
            "%s: a data set directory: replaying its continuous recordings %s (its "
            "tracklets are for predictor training)",
            path,
            directory,
        )
    return load_recordings_npz(directory)


def warn_tracklet_replay(recordings: list[Recording], fmt: str, path: str | Path) -> None:
    """Warn when recordings rebuilt from tracklets (formats A and B) miss person-time:
    the share missing between each agent's first and last sample, and what to pass."""
    cover = coverage(recordings)
    missing = cover.missing_share
    if missing is None or missing <= 0.0:
        return
    label = _ADAPTERS[fmt].LABEL
    logger.warning(
        "%s: %s holds tracklets (8 s windows), not continuous tracks: %.1f %% of the "
        "person-time between each agent's first and last sample is missing (more is lost "
        "after the last window), so people vanish and reappear in the replay; pass the "
        "continuous recordings instead (a data set directory or its recordings/*.npz, or "
        "format C per-run files)",
        path,
        label,
        100.0 * missing,
    )


def load_recordings(
    path: str | Path, *, format: str = "auto", unknown_class: str | None = None
) -> list[Recording]:
    """Recordings of a file or directory, validated exactly as :func:`load` validates.

    A data set directory (``data generate --out D``), its ``recordings/`` or ``.npz``
    files: the continuous recordings stored there (:func:`load_archives`).
    A: rebuilt per ``file_name`` (agents by ``ag_id``) on a 0.4 s grid, gaps invalid,
    with a warning giving the share of person-time the tracklets miss.
    B: likewise per run ``<map_name>#<k>`` (runs concatenated in one file are split where
    time starts again, in tracklet-id order), without actions. C: each run file at its raw
    rate, with actions from ``QTM_frames_actions.csv`` in the same directory when present.
    D: each file one recording on the 0.4 s grid, with its rows' actions.
    Every format: spans of more than :data:`~thor_sim.data.formats._recordings.MAX_GAP`
    with nobody tracked split a recording.
    """
    if format == "auto" and is_archive(path):
        return load_archives(path)
    files, fmt = _resolve(path, format)
    if fmt == "runs":
        return _read_runs(files, unknown_class)[0]
    if fmt == "tracks":
        return _read_tracks(files, unknown_class)[0]
    recordings = _read_tracklet_files(files, fmt, unknown_class)[1]
    warn_tracklet_replay(recordings, fmt, path)
    return recordings
