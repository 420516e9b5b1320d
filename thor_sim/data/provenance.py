"""Which recordings a model saw: each recording's name and a hash of its track content.

The content hash covers what is replayed and cut into tracklets (the time grid, agent ids,
agent classes, positions where tracked, the tracked mask and the actions), not the file
it was read from: the same recording read from another path, or as a data set's ``.npz``,
has the same hash. A recording finer than 0.4 s (a 100 Hz format-C run) is hashed as the
environment replays it, resampled with the published pipeline, so its raw and resampled
forms have one hash.
"""

from __future__ import annotations

import hashlib
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any, Final

import numpy as np

from thor_sim.data.errors import DataError
from thor_sim.data.model import TIME_STEP, Recording
from thor_sim.data.processing import resample_recording

HASH_LENGTH: Final[int] = 16
"""Hex digits of a recording's content hash (64 bits)."""
_HASH: Final[re.Pattern[str]] = re.compile(rf"[0-9a-f]{{{HASH_LENGTH}}}")
_TAG: Final[bytes] = b"thor-sim recording content v1\x00"


def recording_hash(recording: Recording) -> str:
    """16-hex-digit SHA-256 of a recording's track content on the 0.4 s grid (deterministic,
    little-endian; untracked positions hashed as NaN whatever the array holds there)."""
    if recording.n_steps > 1 and recording.dt < TIME_STEP * 0.99:
        recording = resample_recording(recording)  # as the environment replays it
    h = hashlib.sha256(_TAG)
    h.update("\x00".join(recording.ag_ids).encode("utf-8") + b"\x00")
    valid = np.asarray(recording.valid, dtype=bool)
    positions = np.where(valid[..., None], recording.positions, np.nan)
    for array in (
        np.asarray(recording.times, dtype="<f8"),
        np.asarray(recording.agent_class, dtype="<i8"),
        positions.astype("<f8"),
        valid.astype(np.uint8),
        np.asarray(recording.actions, dtype="<i8"),
    ):
        a = np.ascontiguousarray(array)
        h.update(str(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()[:HASH_LENGTH]


@dataclass(frozen=True)
class RecordingRef:
    """One recording a model was trained on.

    Attributes:
        name: the recording's name (e.g. ``THOR-Magni_SYN_SC2_R1.csv``, ``Scenario_5#4``).
        hash: :func:`recording_hash` of its content.
    """

    name: str
    hash: str

    def to_dict(self) -> dict[str, str]:
        """The plain form stored in checkpoints and policy metadata."""
        return {"name": self.name, "hash": self.hash}


def recording_refs(recordings: Iterable[Recording]) -> tuple[RecordingRef, ...]:
    """Name and content hash of each recording, in the order given."""
    return tuple(RecordingRef(rec.name, recording_hash(rec)) for rec in recordings)


def parse_refs(value: Any, *, file: str, key: str) -> tuple[RecordingRef, ...]:
    """Recording references read back from plain data: a list of ``{"name", "hash"}``
    mappings (exactly those keys; a non-empty name, a 16-digit lowercase hex hash; names
    distinct). Anything else is refused naming ``file``, ``key`` and the entry."""
    if not isinstance(value, list | tuple):
        raise DataError(
            f"{key!r} must be a list of {{'name', 'hash'}} mappings, got {type(value).__name__}",
            file=file,
        )
    refs: list[RecordingRef] = []
    seen: set[str] = set()
    for i, entry in enumerate(value):
        where = f"{key!r} entry {i}"
        if not isinstance(entry, dict) or set(entry) != {"name", "hash"}:
            keys = sorted(map(str, entry)) if isinstance(entry, dict) else type(entry).__name__
            raise DataError(
                f"{where} must have exactly the keys ['hash', 'name'], got {keys}", file=file
            )
        name, digest = entry["name"], entry["hash"]
        if not isinstance(name, str) or not name:
            raise DataError(f"{where}: 'name' must be a non-empty string, got {name!r}", file=file)
        if not isinstance(digest, str) or not _HASH.fullmatch(digest):
            raise DataError(
                f"{where}: 'hash' must be {HASH_LENGTH} lowercase hex digits, got {digest!r}",
                file=file,
            )
        if name in seen:
            raise DataError(f"{where}: recording {name!r} is listed twice", file=file)
        seen.add(name)
        refs.append(RecordingRef(name, digest))
    return tuple(refs)


def describe_refs(refs: Sequence[RecordingRef] | None) -> str:
    """One line for people: ``unknown`` (saved before recordings were recorded) or the
    count and names."""
    if refs is None:
        return "training recordings unknown (saved before thor-sim recorded them)"
    names = ", ".join(ref.name for ref in refs[:5])
    more = f", … ({len(refs) - 5} more)" if len(refs) > 5 else ""
    return f"trained on {len(refs)} recordings: {names}{more}"
