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


OUT_OF_SAMPLE: Final[str] = "out-of-sample"
"""A model evaluated on none of the recordings it was trained on."""
IN_SAMPLE: Final[str] = "in-sample"
"""A model evaluated on (a copy of) a recording it was trained on."""
UNKNOWN: Final[str] = "unknown"
"""A model saved before its training recordings were recorded."""
NOT_APPLICABLE: Final[str] = "n/a"
"""Nothing trained on recordings (a baseline, a scripted policy, a plugin)."""
SAMPLE_STATES: Final[tuple[str, ...]] = (OUT_OF_SAMPLE, IN_SAMPLE, UNKNOWN, NOT_APPLICABLE)


@dataclass(frozen=True)
class SampleCheck:
    """Whether a model is evaluated on recordings it was trained on.

    Attributes:
        status: one of :data:`SAMPLE_STATES`.
        overlap: the evaluation recordings whose content the model was trained on (their
            evaluation names, in evaluation order; empty unless ``in-sample``).
        renamed: (evaluation name, training name) of the overlapping recordings trained
            under another name (a renamed copy).
    """

    status: str
    overlap: tuple[str, ...] = ()
    renamed: tuple[tuple[str, str], ...] = ()

    def names(self, limit: int = 5) -> str:
        """The overlapping recordings for people: ``a, b (trained as c), … (3 more)``."""
        as_trained = dict(self.renamed)
        names = [
            f"{n} (trained as {as_trained[n]})" if n in as_trained else n
            for n in self.overlap[:limit]
        ]
        more = f", … ({len(self.overlap) - limit} more)" if len(self.overlap) > limit else ""
        return ", ".join(names) + more

    def describe(self, limit: int = 5) -> str:
        """``in-sample (a, b, … (3 more))``, or the bare status."""
        return f"{IN_SAMPLE} ({self.names(limit)})" if self.status == IN_SAMPLE else self.status


NOT_APPLICABLE_CHECK: Final[SampleCheck] = SampleCheck(NOT_APPLICABLE)


def check_sample(
    evaluation: Sequence[RecordingRef], training: Sequence[RecordingRef] | None
) -> SampleCheck:
    """Compare the recordings a model is evaluated on with those it was trained on BY
    CONTENT HASH (a renamed copy of a training recording is in-sample; a recording of the
    same name but other content is not). ``training`` None: ``unknown``."""
    if training is None:
        return SampleCheck(UNKNOWN)
    trained = {ref.hash: ref.name for ref in training}
    overlap = tuple(ref.name for ref in evaluation if ref.hash in trained)
    if not overlap:
        return SampleCheck(OUT_OF_SAMPLE)
    renamed = tuple(
        (ref.name, trained[ref.hash])
        for ref in evaluation
        if ref.hash in trained and trained[ref.hash] != ref.name
    )
    return SampleCheck(IN_SAMPLE, overlap, renamed)


def combine_samples(*checks: SampleCheck) -> SampleCheck:
    """One mark for several models evaluated together (a cell's predictor and policy, a
    pair's two cells): ``in-sample`` when any is (overlaps merged, first-seen order), else
    ``unknown`` when any is, else ``out-of-sample`` when any is, else ``n/a``."""
    inside = [c for c in checks if c.status == IN_SAMPLE]
    if inside:
        overlap = tuple(dict.fromkeys(n for c in inside for n in c.overlap))
        renamed = tuple(dict.fromkeys(r for c in inside for r in c.renamed))
        return SampleCheck(IN_SAMPLE, overlap, renamed)
    for status in (UNKNOWN, OUT_OF_SAMPLE):
        if any(c.status == status for c in checks):
            return SampleCheck(status)
    return NOT_APPLICABLE_CHECK
