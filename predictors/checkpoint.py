"""Checkpoints of trained transformers: one ``torch.save`` file of plain data only.

Contents: format tag and version, the model config, weights (tensors), scaler statistics,
vocabularies, observation/prediction lengths, time step and training metrics — all
tensors, dicts, lists, str, int, float, bool — so :func:`load_predictor` reads them
with ``torch.load(weights_only=True)`` and never unpickles arbitrary objects.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Final

import torch

from predictors.training import check_model_data
from predictors.transformer import ModelConfig, Scaler, TrackletTransformer, TransformerPredictor
from thor_sim.data.errors import DataError
from thor_sim.data.model import TrackletSet
from thor_sim.data.vocab import Vocabulary

FORMAT: Final[str] = "thor-sim-predictor"
VERSION: Final[int] = 1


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
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    torch.save(payload, tmp)
    os.replace(tmp, path)
    return path


def read_checkpoint(path: str | Path) -> dict[str, Any]:
    """The raw checkpoint dict; :class:`DataError` when it is not a thor-sim checkpoint."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint {path} does not exist")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises several types for corrupt/unsafe files
        # torch's own message advises weights_only=False; we never unpickle objects.
        raise DataError(
            f"not a {FORMAT} checkpoint: torch.load(weights_only=True) cannot read it "
            f"({type(exc).__name__})",
            file=str(path),
        ) from None
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise DataError(f"not a {FORMAT} checkpoint", file=str(path))
    if payload.get("version") != VERSION:
        raise DataError(
            f"checkpoint version {payload.get('version')} is not supported (expected {VERSION})",
            file=str(path),
        )
    return payload


def load_predictor(path: str | Path) -> TransformerPredictor:
    """Rebuild the predictor saved at ``path`` (eval mode)."""
    payload = read_checkpoint(path)
    try:
        config = ModelConfig.from_dict(payload["model"])
        if (config.obs_len, config.pred_len) != (payload["obs_len"], payload["pred_len"]):
            raise DataError("checkpoint obs/pred lengths disagree with its model config")
        network = TrackletTransformer(config)
        network.load_state_dict(payload["state_dict"])
        vocab = payload["vocabulary"]
        predictor = TransformerPredictor(
            network=network,
            vocabulary=Vocabulary(
                actions=tuple(vocab["actions"]), agent_classes=tuple(vocab["agent_classes"])
            ),
            state_scaler=Scaler.from_dict(payload["state_scaler"]),
            velocity_scaler=Scaler.from_dict(payload["velocity_scaler"]),
            dt=float(payload["dt"]),
            metrics=dict(payload["metrics"]),
        )
    except (KeyError, TypeError, RuntimeError, ValueError) as exc:
        raise DataError(f"malformed checkpoint: {exc}", file=str(path)) from None
    return predictor


def check_compatible(predictor: TransformerPredictor, ts: TrackletSet) -> None:
    """Refuse data whose length, action labels or vocabulary do not fit the checkpoint."""
    try:
        check_model_data(
            predictor.name, ts, predictor.vocabulary, predictor.obs_len, predictor.pred_len
        )
    except DataError as exc:
        raise DataError(f"checkpoint does not match the data: {exc}") from None
