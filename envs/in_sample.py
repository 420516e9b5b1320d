"""Whether an env's predictor was trained on the recordings the env replays.

A learned predictor carries the recordings it was trained on (``training_recordings``:
names and content hashes, or None when its checkpoint predates them); untrained and
plugin predictors carry none (``n/a``). :func:`predictor_sample` compares them with the
env's evaluation recordings by content hash (:func:`thor_sim.data.provenance.check_sample`);
:func:`warn_if_in_sample` is the env's one warning. A recording's hash is computed once
per process (:func:`recording_ref`, cached by identity), so resets never hash.
"""

from __future__ import annotations

import contextlib
import logging
from collections.abc import Iterator, Sequence
from typing import Any, Final

from thor_sim.data.errors import DataError
from thor_sim.data.model import Recording
from thor_sim.data.provenance import (
    IN_SAMPLE,
    NOT_APPLICABLE_CHECK,
    RecordingRef,
    SampleCheck,
    check_sample,
    recording_hash,
)
from thor_sim.world.cache import by_identity

logger = logging.getLogger(__name__)

NOT_TRAINED: Final[object] = object()
"""What :func:`training_refs` gives for a model with no training recordings at all (n/a)."""
_warned: set[tuple[Any, ...]] = set()
_quiet: list[bool] = []  # one entry per open checked_by_caller()
_silent: set[bool] = set()  # {True} once silence_env_warnings() ran


@contextlib.contextmanager
def checked_by_caller() -> Iterator[None]:
    """Envs built inside do not warn: the caller (a sweep's preflight, which warns per
    cell unless ``allow_in_sample``) has checked their recordings."""
    _quiet.append(True)
    try:
        yield
    finally:
        _quiet.pop()


def silence_env_warnings() -> None:
    """No env of this process warns (a sweep's worker process: its parent checked)."""
    _silent.add(True)


@by_identity
def recording_ref(recording: Recording) -> RecordingRef:
    """Name and content hash of one recording (hashed once per recording object)."""
    return RecordingRef(recording.name, recording_hash(recording))


def evaluation_refs(recordings: Sequence[Recording]) -> tuple[RecordingRef, ...]:
    """The refs of the recordings an env's episodes can draw from, in order (cached)."""
    return tuple(recording_ref(rec) for rec in recordings)


def training_refs(model: Any) -> tuple[RecordingRef, ...] | None | object:
    """A model's ``training_recordings`` (a tuple, None = unknown), or
    :data:`NOT_TRAINED` when it has no such attribute (untrained or plugin: ``n/a``).
    Anything else (a plugin's own attribute of that name) is a :class:`DataError`."""
    found = getattr(model, "training_recordings", NOT_TRAINED)
    if found is NOT_TRAINED or found is None:
        return found
    if not isinstance(found, tuple | list) or not all(isinstance(r, RecordingRef) for r in found):
        name = getattr(model, "name", type(model).__name__)
        raise DataError(
            f"predictor {name!r}: 'training_recordings' must be None or a tuple of "
            f"thor_sim.data.provenance.RecordingRef, got {type(found).__name__}"
        )
    return tuple(found)


def sample_of(
    training: tuple[RecordingRef, ...] | None | object, evaluation: Sequence[RecordingRef]
) -> SampleCheck:
    """The check of a model whose training refs are ``training`` (from
    :func:`training_refs` or a policy file: None = unknown, the sentinel = n/a)."""
    if training is NOT_TRAINED:
        return NOT_APPLICABLE_CHECK
    return check_sample(evaluation, training)  # type: ignore[arg-type]


def predictor_sample(predictor: Any, recordings: Sequence[Recording]) -> SampleCheck:
    """Whether ``predictor`` was trained on any of ``recordings`` (by content hash)."""
    training = training_refs(predictor)
    if training is NOT_TRAINED:
        return NOT_APPLICABLE_CHECK
    return sample_of(training, evaluation_refs(recordings))


def warn_if_in_sample(predictor: Any, recordings: Sequence[Recording]) -> SampleCheck:
    """Log one warning per process and (predictor, recordings) when ``predictor`` was
    trained on any of the env's ``recordings`` (none inside :func:`checked_by_caller`);
    returns the check."""
    check = predictor_sample(predictor, recordings)
    if check.status != IN_SAMPLE or _quiet or _silent:
        return check
    key = (getattr(predictor, "name", type(predictor).__name__), check, *map(id, recordings))
    if key not in _warned:
        _warned.add(key)
        logger.warning(
            "predictor %r was trained on %s of the env's recordings (%s): what is measured "
            "on them is in-sample for it",
            getattr(predictor, "name", type(predictor).__name__),
            len(check.overlap),
            check.names(),
        )
    return check
