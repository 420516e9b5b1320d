"""Creating the default checkpoints, trained on the built-in training split
(``builtin:train``): train once, cache, reuse.

Only ``thor-sim predictors defaults`` and ``thor-sim demo`` call :func:`default_checkpoint`;
the registry (:mod:`predictors.registry`) merely looks the result up and never trains.

A default checkpoint is the shipped ``predictors/checkpoints/<name>.pt`` when its recorded
data hash equals the hash of the data, else the cached
``$THOR_SIM_CACHE/checkpoints/<key>/<name>.pt`` (``<key>`` =
``builtin-<generator key>`` for the built-in data, the data hash for other data) when its
recorded hash matches, else the model is trained with the project's trainer
(:func:`predictors.training.train_predictor`, default config) and cached there. A default
checkpoint trained on the built-in data records the training split's recordings (names and
content hashes, ``predictors info``).
"""

from __future__ import annotations

import logging
from pathlib import Path

from predictors import registry
from predictors.checkpoint import data_hash, read_checkpoint, save_predictor
from predictors.specs import MODEL_SPECS
from predictors.training import TrainConfig, train_predictor
from thor_sim.data.errors import DataError
from thor_sim.data.model import TrackletSet
from thor_sim.data.provenance import RecordingRef, recording_refs

log = logging.getLogger(__name__)

__all__ = ["data_hash", "default_checkpoint"]


def _matches(path: Path, digest: str) -> bool:
    if not path.is_file():
        return False
    try:
        return read_checkpoint(path).get("extra", {}).get("data_hash") == digest
    except DataError:
        log.warning("ignoring unreadable checkpoint %s", path)
        return False


def default_checkpoint(
    name: str, *, data: TrackletSet | None = None, config: TrainConfig | None = None
) -> Path:
    """Path of the default checkpoint of model ``name`` for ``data`` (default: the
    tracklets of the built-in training split), training it with ``config`` (default
    :class:`TrainConfig`) and caching it when missing."""
    if name not in MODEL_SPECS:
        raise DataError(f"no default checkpoint for {name!r}; expected one of {list(MODEL_SPECS)}")
    directory: Path | None = None
    refs: tuple[RecordingRef, ...] | None = None
    if data is None:
        try:
            from thor_sim.data.builtin import default_recordings, default_tracklets
        except ModuleNotFoundError:
            raise DataError(
                f"no built-in data to train the default {name} checkpoint on; "
                "pass a checkpoint path instead"
            ) from None
        data = default_tracklets("train")
        refs = recording_refs(default_recordings("train"))
        directory = registry.builtin_cache_dir()
    digest = data_hash(data)
    shipped = registry.SHIPPED_DIR / f"{name}.pt"
    if _matches(shipped, digest):
        return shipped
    cached = (directory or registry.cache_dir() / digest) / f"{name}.pt"
    if _matches(cached, digest):
        return cached
    log.info(
        "training default %s checkpoint on %d built-in tracklets → %s", name, len(data), cached
    )
    result = train_predictor(name, data, config or TrainConfig(), training_recordings=refs)
    save_predictor(result.predictor, cached, extra={"data_hash": digest})
    log.info("default %s: %s", name, result.metrics())
    return cached
