"""The sweep output directory: lock, durable episode records, fingerprint checks.

``OUT/episodes.jsonl`` holds one JSON record per finished episode (flush + fsync after
each). ``OUT/sweep.json`` maps every fingerprint digest seen in ``OUT`` to what it was
computed from, so a refusal can say what changed. ``OUT/.lock`` is held with an exclusive
``flock`` while a run writes, so two runs never share an output directory.
"""

from __future__ import annotations

import errno
import json
import logging
import os
import shutil
import tempfile
import time
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import IO, Any, Final

from agents.experiments.sweep.config import Key, SweepConfig, SweepError
from agents.experiments.sweep.identity import COMPONENTS, SHARED, describe_differences
from agents.experiments.sweep.preflight import SweepIdentity

logger = logging.getLogger(__name__)

EPISODES_FILE: Final[str] = "episodes.jsonl"
MANIFEST_FILE: Final[str] = "sweep.json"
LOCK_FILE: Final[str] = ".lock"
PREVIOUS_DIR: Final[str] = "previous"
"""``--fresh`` moves older outputs to ``OUT/previous/<UTC time>/``."""
SUMMARY_FILE: Final[str] = "summary.csv"
REPORT_FILE: Final[str] = "report.md"
SAFETY_PLOT: Final[str] = "safety.png"
ERROR_PLOT: Final[str] = "forecast_error_vs_collision.png"
PAIRED_FILE: Final[str] = "paired.csv"
BY_ACTION_FILE: Final[str] = "by_action.csv"
FOREST_PLOT: Final[str] = "paired_forest.png"
GIF_FILE: Final[str] = "episode.gif"
GIF_ID_FILE: Final[str] = ".episode.gif.id"
"""Fingerprint id of the episode the GIF shows (re-rendered when it changes)."""
OUTPUT_FILES: Final[tuple[str, ...]] = (
    EPISODES_FILE,
    MANIFEST_FILE,
    SUMMARY_FILE,
    REPORT_FILE,
    SAFETY_PLOT,
    ERROR_PLOT,
    PAIRED_FILE,
    BY_ACTION_FILE,
    FOREST_PLOT,
    GIF_FILE,
    GIF_ID_FILE,
)
"""Everything a sweep writes into OUT (what ``--fresh`` moves aside)."""


def record_key(record: Mapping[str, Any]) -> Key:
    """(predictor, policy label, episode[, variant]) of a record."""
    key = (record["predictor"], record["policy"], int(record["episode"]))
    variant = record.get("variant")
    if variant:
        if not isinstance(variant, str):
            raise TypeError(f"record variant must be a string, got {variant!r}")
        return (*key, variant)
    return key


def _reason(exc: OSError) -> str:
    return exc.strerror or str(exc)


def out_error(out: Path, what: str, exc: OSError) -> SweepError:
    """The user error of an ``--out`` that cannot be written (read-only, full, no
    permission): one line naming the path."""
    return SweepError(f"--out {out}: cannot {what} ({_reason(exc)})")


def check_out_dir(out: Path) -> None:
    """Refuse, before any work, an ``--out`` that is not a directory or cannot be written:
    a file, under a file, on a read-only file system, without permission (probed by
    creating and removing a temporary file in it, or the first missing directory on its
    path), or on a full file system."""
    if out.exists() and not out.is_dir():
        raise SweepError(f"--out {out} exists and is not a directory")
    existing = out
    for parent in out.parents:
        if parent.exists():
            if not parent.is_dir():
                raise SweepError(f"--out {out}: {parent} is not a directory")
            existing = parent
            break
    try:
        if out.is_dir():
            existing = out
            with tempfile.TemporaryFile(dir=out):
                pass
            what = "write into it"
        else:
            first_missing = out
            while first_missing.parent != existing and first_missing.parent != first_missing:
                first_missing = first_missing.parent
            what = f"create {first_missing}"
            first_missing.mkdir()
            first_missing.rmdir()
        what = f"read the free space of {existing}"
        fs = os.statvfs(existing)
    except OSError as exc:
        raise out_error(out, what, exc) from None
    if fs.f_blocks > 0 and fs.f_bavail == 0:  # pseudo file systems report no blocks
        raise SweepError(f"--out {out}: no space left on the file system of {existing}")


def make_out_dir(out: Path) -> None:
    """Create ``--out`` (and its parents); a failure is a user error naming it."""
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise out_error(out, "create the directory", exc) from None


def repair_torn_tail(path: Path) -> int:
    """Cut a torn last line (an interrupted write, no final newline, not a full JSON
    record) back to the end of the last complete record, on disk. Returns the bytes cut."""
    if not path.is_file():
        return 0
    size = path.stat().st_size
    if size == 0:
        return 0
    with path.open("rb+") as fh:
        fh.seek(max(0, size - 1))
        if fh.read(1) == b"\n":
            return 0
        # Find the start of the last line.
        pos, block = size, 1 << 16
        start = 0
        while pos > 0:
            step = min(block, pos)
            pos -= step
            fh.seek(pos)
            chunk = fh.read(step)
            nl = chunk.rfind(b"\n")
            if nl >= 0:
                start = pos + nl + 1
                break
        fh.seek(start)
        tail = fh.read()
        try:
            record_key(json.loads(tail))
        except (ValueError, KeyError, TypeError):
            fh.truncate(start)
            fh.flush()
            os.fsync(fh.fileno())
            logger.warning("%s: cut a torn last line (%d bytes)", path, size - start)
            return size - start
        fh.seek(0, os.SEEK_END)  # a complete record that only lacks its newline
        fh.write(b"\n")
        fh.flush()
        os.fsync(fh.fileno())
        return 0


def iter_records(path: Path) -> Iterator[tuple[int, dict[str, Any]]]:
    """(line number, record) of every record in ``episodes.jsonl``; a line that is not a
    record is an error naming it (a torn last line is ignored, see
    :func:`repair_torn_tail`)."""
    if not path.is_file():
        return
    with path.open("r", encoding="utf-8", errors="replace") as fh:
        for i, line in enumerate(fh, start=1):
            if not line.strip():
                continue
            try:
                rec = json.loads(line)
                record_key(rec)
            except (ValueError, KeyError, TypeError):
                if not line.endswith("\n"):
                    logger.warning("%s: ignoring a torn last line %d", path, i)
                    return
                raise SweepError(
                    f"{path}: line {i} is not an episode record (expected JSON with "
                    "'predictor', 'policy' and 'episode'); move the file away or use --fresh"
                ) from None
            yield i, rec


def read_records(path: Path) -> dict[Key, dict[str, Any]]:
    """Records of ``episodes.jsonl`` by key (the last line of a key wins)."""
    return {record_key(rec): rec for _, rec in iter_records(Path(path))}


class OutputLock:
    """An exclusive ``flock`` on ``OUT/.lock`` (released on close or process exit)."""

    def __init__(self, out: Path) -> None:
        import fcntl

        self.path = out / LOCK_FILE
        try:
            self._fh: IO[str] | None = self.path.open("a+", encoding="utf-8")
        except OSError as exc:
            raise out_error(out, f"open {self.path}", exc) from None
        try:
            fcntl.flock(self._fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            if exc.errno not in (errno.EAGAIN, errno.EACCES, errno.EWOULDBLOCK):
                raise
            self._fh.seek(0)
            holder = self._fh.read().strip() or "unknown"
            self._fh.close()
            self._fh = None
            raise SweepError(
                f"--out {out} is in use by another run (lock {self.path} held by pid "
                f"{holder}); wait for it to finish or choose another --out"
            ) from None
        self._fh.seek(0)
        self._fh.truncate()
        self._fh.write(str(os.getpid()))
        self._fh.flush()

    def close(self) -> None:
        """Release the lock."""
        if self._fh is not None:
            self._fh.close()
            self._fh = None

    def __enter__(self) -> OutputLock:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def move_to_previous(out: Path, names: tuple[str, ...]) -> Path | None:
    """``--fresh``: move the existing outputs ``names`` of ``out`` into
    ``out/previous/<UTC time>/``; returns that directory (None when nothing moved)."""
    present = [out / n for n in names if (out / n).exists()]
    if not present:
        return None
    stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
    dest = out / PREVIOUS_DIR / stamp
    k = 1
    while dest.exists():
        k += 1
        dest = out / PREVIOUS_DIR / f"{stamp}-{k}"
    try:
        dest.mkdir(parents=True)
        for p in present:
            shutil.move(str(p), dest / p.name)
    except OSError as exc:
        raise out_error(out, f"move the previous outputs to {dest}", exc) from None
    logger.info("moved the previous outputs of %s to %s", out, dest)
    return dest


def load_manifest(out: Path) -> dict[str, dict[str, Any]]:
    """component → digest → description, from ``OUT/sweep.json`` (empty when absent)."""
    path = out / MANIFEST_FILE
    if not path.is_file():
        return {}
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        return {str(k): dict(v) for k, v in data["components"].items()}
    except (ValueError, KeyError, TypeError, AttributeError):
        logger.warning("%s is unreadable; mismatch messages will lack details", path)
        return {}


def save_manifest(out: Path, identity: SweepIdentity, extra: Mapping[str, Any]) -> None:
    """Merge the identity's descriptions into ``OUT/sweep.json`` (atomic replace)."""
    components = load_manifest(out)
    for comp, table in identity.descriptions.items():
        components.setdefault(comp, {}).update(table)
    path = out / MANIFEST_FILE
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    text = (
        json.dumps({**extra, "components": components}, sort_keys=True, indent=1, default=str)
        + "\n"
    )
    try:
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise out_error(out, f"write {path}", exc) from None


def check_records(
    sweep: SweepConfig, identity: SweepIdentity, out: Path
) -> dict[Key, dict[str, Any]]:
    """The records of ``OUT/episodes.jsonl`` that belong to this sweep, by key.

    Every record must agree with the current sweep on each component the sweep defines:
    the shared ones always, the predictor (policy) one when the sweep has that predictor
    (policy label), and ``seed == sweep.seed + episode``. Records of predictors or policy
    labels the sweep does not list are kept on disk and left out of the result.

    Raises:
        SweepError: when a record disagrees, naming what differs and how to start afresh.
    """
    path = out / EPISODES_FILE
    manifest: dict[str, dict[str, Any]] | None = None
    current = {**identity.shared}
    mine: dict[Key, dict[str, Any]] = {}
    for line, rec in iter_records(path):
        key = record_key(rec)
        fp = rec.get("fingerprint")
        if not isinstance(fp, Mapping):
            raise SweepError(
                f"--out {out} holds records without a fingerprint ({path} line {line}, written "
                "by an older thor-sim); use --fresh to move them aside, or another --out"
            )
        pred, label, episode = key[:3]
        variant = key[3] if len(key) > 3 else ""
        expect = dict(current)
        if variant:
            if variant in identity.variants:
                expect["env"] = identity.variants[variant]
            else:
                del expect["env"]  # a variant this sweep does not define
        if pred in identity.predictors:
            expect["predictor"] = identity.predictors[pred]
        if label in identity.policies:
            expect["policy"] = identity.policies[label]
        differing = [c for c in COMPONENTS if c in expect and fp.get(c) != expect[c]]
        seed_now = sweep.seed + episode
        if differing or fp.get("seed") != seed_now:
            if manifest is None:
                manifest = load_manifest(out)
            details = []
            for comp in differing:
                table = identity.descriptions.get(comp, {})
                new = table.get(expect[comp], {})
                old = manifest.get(comp, {}).get(str(fp.get(comp)))
                name = pred if comp == "predictor" else label
                what = comp if comp in SHARED else f"{comp} {name!r}"
                if comp == "env" and variant:
                    what = f"env of variant {variant!r}"
                details.append(f"{what} ({describe_differences(old, new)})")
            if fp.get("seed") != seed_now:
                details.append(f"seed of episode {episode}: {fp.get('seed')} → {seed_now}")
            raise SweepError(
                f"--out {out} holds records of another configuration ({path} line {line}: "
                f"{pred} / {label}{' / ' + variant if variant else ''} / episode {episode}); differs in: {'; '.join(details)}. "
                "Use --fresh to move the old outputs to "
                f"{out / PREVIOUS_DIR}/<time>/ and start again, or choose another --out"
            )
        if sweep.order(key) is not None:
            mine[key] = rec
    return mine


class Appender:
    """Appends records to ``episodes.jsonl``, durably (flush + fsync after each)."""

    def __init__(self, path: Path) -> None:
        from agents.episodes import json_line

        self._json_line = json_line
        self.path = path
        try:
            self._fh = path.open("a", encoding="utf-8")
        except OSError as exc:
            raise out_error(path.parent, f"open {path}", exc) from None

    def write(self, record: Mapping[str, Any]) -> dict[str, Any]:
        """Append one record; returns it as read back from disk (JSON round trip).

        Raises:
            SweepError: the file cannot be written (a full disk, a read-only file
                system); the records before it are on disk.
        """
        line = self._json_line(record)
        try:
            self._fh.write(line + "\n")
            self._fh.flush()
            os.fsync(self._fh.fileno())
        except OSError as exc:
            raise out_error(self.path.parent, f"write {self.path}", exc) from None
        return json.loads(line)

    def close(self) -> None:
        """Close the file (what a failed write left in its buffer is dropped: the torn
        line is cut on the next run)."""
        try:
            self._fh.close()
        except OSError as exc:
            logger.warning("%s: %s", self.path, _reason(exc))
