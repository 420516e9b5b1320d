"""Checkpoints of trained transformers: one ``torch.save`` file of plain data only.

Contents: format tag and version, the model config, weights (tensors), scaler statistics,
vocabularies, observation/prediction lengths, time step and training metrics — all
tensors, dicts, lists, str, int, float, bool — so :func:`load_predictor` reads them
with ``torch.load(weights_only=True)`` and never unpickles arbitrary objects.

A checkpoint is refused (:class:`~thor_sim.data.errors.DataError` naming the file, and
the key or tensor) when it cannot be read, carries another format tag or version, lacks a
key, holds a tensor of the wrong name or shape for its model config, or holds NaN or
infinite weights or scaler statistics (such a model forecasts NaN, which the env would
silently treat like the ``none`` predictor).

The optional key ``training_recordings`` lists the recordings the model was trained on
(``{"name", "hash"}`` each, :mod:`thor_sim.data.provenance`); a checkpoint without it
(saved before it existed) loads with its training recordings unknown, a malformed one is
refused.
"""

from __future__ import annotations

import hashlib
import math
import os
from pathlib import Path
from typing import Any, Final

import numpy as np
import torch

from predictors.learned import Scaler, TransformerPredictor
from predictors.specs import ModelConfig
from predictors.transformer import TrackletTransformer
from thor_sim.data.errors import DataError
from thor_sim.data.model import TrackletSet
from thor_sim.data.provenance import RecordingRef, describe_refs, parse_refs
from thor_sim.data.vocab import Vocabulary

FORMAT: Final[str] = "thor-sim-predictor"
VERSION: Final[int] = 1
REQUIRED_KEYS: Final[tuple[str, ...]] = (
    "model",
    "state_dict",
    "state_scaler",
    "velocity_scaler",
    "vocabulary",
    "obs_len",
    "pred_len",
    "dt",
    "metrics",
)
"""Keys every checkpoint holds besides ``format`` and ``version`` (``extra`` and
``training_recordings`` are optional)."""
TRAINING_RECORDINGS: Final[str] = "training_recordings"
"""Optional key: the recordings the model was trained on (absent: unknown)."""


def data_hash(ts: TrackletSet) -> str:
    """16-hex-digit SHA-256 of the tracklets' positions, velocities, actions and classes."""
    h = hashlib.sha256()
    for array in (ts.positions, ts.velocities, ts.times, ts.actions, ts.agent_class):
        a = np.ascontiguousarray(array)
        h.update(str(a.shape).encode())
        h.update(a.astype(a.dtype.newbyteorder("<")).tobytes())
    return h.hexdigest()[:16]


def save_predictor(
    predictor: TransformerPredictor, path: str | Path, *, extra: dict[str, Any] | None = None
) -> Path:
    """Write ``predictor`` to ``path`` atomically (temp file + rename).

    Args:
        extra: more plain metadata (e.g. ``{"data_hash": ...}``), stored under ``extra``.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = {
        "format": FORMAT,
        "version": VERSION,
        "model": predictor.config.to_dict(),
        "state_dict": {k: v.detach().clone() for k, v in predictor.network.state_dict().items()},
        "state_scaler": predictor.state_scaler.to_dict(),
        "velocity_scaler": predictor.velocity_scaler.to_dict(),
        "vocabulary": {
            "actions": list(predictor.vocabulary.actions),
            "agent_classes": list(predictor.vocabulary.agent_classes),
        },
        "obs_len": predictor.obs_len,
        "pred_len": predictor.pred_len,
        "dt": float(predictor.dt),
        "metrics": dict(predictor.metrics),
        "extra": dict(extra or {}),
    }
    if predictor.training_recordings is not None:
        payload[TRAINING_RECORDINGS] = [ref.to_dict() for ref in predictor.training_recordings]
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    torch.save(payload, tmp)
    os.replace(tmp, path)
    return path


def read_checkpoint(path: str | Path) -> dict[str, Any]:
    """The raw checkpoint dict; :class:`DataError` when it is not a thor-sim checkpoint."""
    path = Path(path)
    if path.is_dir():
        raise DataError("is a directory, not a checkpoint file", file=str(path))
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint {path} does not exist")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises several types for corrupt/unsafe files
        # torch's own message advises weights_only=False; we never unpickle objects.
        raise DataError(
            f"not a {FORMAT} checkpoint: torch.load(weights_only=True) cannot read it "
            f"(a corrupt, truncated or unsafe file: {type(exc).__name__})",
            file=str(path),
        ) from None
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        tag = payload.get("format") if isinstance(payload, dict) else type(payload).__name__
        raise DataError(f"not a {FORMAT} checkpoint (format {tag!r})", file=str(path))
    if payload.get("version") != VERSION:
        raise DataError(
            f"checkpoint version {payload.get('version')!r} is not supported (expected {VERSION})",
            file=str(path),
        )
    missing = [k for k in REQUIRED_KEYS if k not in payload]
    if missing:
        raise DataError(f"checkpoint lacks keys {missing}", file=str(path))
    return payload


def check_weights(state_dict: Any, network: TrackletTransformer, file: str) -> None:
    """Refuse weights that are not exactly the tensors of ``network``, or not finite."""
    if not isinstance(state_dict, dict):
        raise DataError(f"'state_dict' is a {type(state_dict).__name__}, not a dict", file=file)
    expected = network.state_dict()
    missing = [k for k in expected if k not in state_dict]
    unexpected = [k for k in state_dict if k not in expected]
    if missing or unexpected:
        raise DataError(
            f"weights do not fit model {network.config.name!r}: missing tensors {missing}, "
            f"unexpected tensors {unexpected}",
            file=file,
        )
    for name, want in expected.items():
        got = state_dict[name]
        if not isinstance(got, torch.Tensor):
            raise DataError(f"weight {name!r} is a {type(got).__name__}, not a tensor", file=file)
        if tuple(got.shape) != tuple(want.shape):
            raise DataError(
                f"weight {name!r} has shape {tuple(got.shape)}, model "
                f"{network.config.name!r} expects {tuple(want.shape)}",
                file=file,
            )
        if not got.is_floating_point():
            raise DataError(f"weight {name!r} has dtype {got.dtype}, expected float", file=file)
        n_nan = int(torch.isnan(got).sum())
        n_inf = int(torch.isinf(got).sum())
        if n_nan or n_inf:
            kind = "NaN" if n_nan else "inf"
            raise DataError(
                f"tensor {name!r} holds {kind} weights ({n_nan} NaN, {n_inf} inf of "
                f"{got.numel()} values); a non-finite model is refused",
                file=file,
            )


def _scaler(payload: dict[str, Any], key: str, file: str) -> Scaler:
    d = payload[key]
    if not isinstance(d, dict) or not {"mean", "std"} <= set(d):
        raise DataError(f"{key!r} must hold 'mean' and 'std' lists", file=file)
    values = [*d["mean"], *d["std"]]
    if not all(isinstance(v, int | float) and math.isfinite(v) for v in values):
        raise DataError(f"{key!r} holds non-finite (NaN or inf) statistics: {d}", file=file)
    return Scaler.from_dict(d)


def _training_recordings(payload: dict[str, Any], file: str) -> tuple[RecordingRef, ...] | None:
    """The checkpoint's training recordings, None when it predates them."""
    if TRAINING_RECORDINGS not in payload:
        return None
    return parse_refs(payload[TRAINING_RECORDINGS], file=file, key=TRAINING_RECORDINGS)


def training_recordings(path: str | Path) -> tuple[RecordingRef, ...] | None:
    """The recordings the checkpoint at ``path`` was trained on; None when unknown."""
    return _training_recordings(read_checkpoint(path), str(path))


def describe_checkpoint(path: str | Path) -> dict[str, Any]:
    """What a checkpoint holds, as plain data: model name, vocabulary, lengths, step,
    training metrics and training recordings (None when unknown), with a one-line
    ``provenance`` sentence."""
    payload = read_checkpoint(path)
    refs = _training_recordings(payload, str(path))
    model = payload["model"]
    return {
        "path": str(path),
        "model": model.get("name") if isinstance(model, dict) else None,
        "vocabulary": payload["vocabulary"],
        "obs_len": payload["obs_len"],
        "pred_len": payload["pred_len"],
        "dt": payload["dt"],
        "metrics": payload["metrics"],
        "training_recordings": None if refs is None else [r.to_dict() for r in refs],
        "provenance": describe_refs(refs),
    }


def load_predictor(path: str | Path) -> TransformerPredictor:
    """Rebuild the predictor saved at ``path`` (eval mode); refuses malformed checkpoints."""
    payload = read_checkpoint(path)
    file = str(path)
    try:
        config = ModelConfig.from_dict(payload["model"])
        if (config.obs_len, config.pred_len) != (payload["obs_len"], payload["pred_len"]):
            raise DataError("checkpoint obs/pred lengths disagree with its model config")
        dt = payload["dt"]
        if not isinstance(dt, int | float) or not math.isfinite(dt) or dt <= 0:
            raise DataError(f"'dt' must be a finite time step > 0 s, got {dt!r}")
        network = TrackletTransformer(config)
        check_weights(payload["state_dict"], network, file)
        network.load_state_dict(payload["state_dict"])
        vocab = payload["vocabulary"]
        predictor = TransformerPredictor(
            network=network,
            vocabulary=Vocabulary(
                actions=tuple(vocab["actions"]), agent_classes=tuple(vocab["agent_classes"])
            ),
            state_scaler=_scaler(payload, "state_scaler", file),
            velocity_scaler=_scaler(payload, "velocity_scaler", file),
            dt=float(dt),
            metrics=dict(payload["metrics"]),
            training_recordings=_training_recordings(payload, file),
        )
    except DataError as exc:
        if exc.file is None:
            raise DataError(str(exc), file=file) from None
        raise
    except (KeyError, TypeError, RuntimeError, ValueError) as exc:
        raise DataError(f"malformed checkpoint: {exc}", file=file) from None
    return predictor
