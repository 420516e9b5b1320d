"""Training of the transformer family on a :class:`~thor_sim.data.model.TrackletSet`.

Protocol (the paper's): standard scalers fitted on the training part only, Adam
(lr 1e-3, weight decay 1e-4), batch 64, up to 250 epochs, early stopping (patience 20)
on the validation loss with the best weights restored, ReduceLROnPlateau (patience 5).
The validation split is carved from the given set with the config's seed. Loss =
MSE of the standard-scaled future velocities + λ · cross-entropy of the future actions
(steps without a label are ignored). Runs are seeded and bit-identical on CPU: the global
torch RNG, thread count and deterministic-algorithms flag are restored afterwards.
"""

from __future__ import annotations

import contextlib
import csv
import json
import logging
import time
from collections.abc import Iterator, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from predictors.learned import Scaler, TransformerPredictor, future_velocities
from predictors.specs import MODEL_SPECS, ModelConfig, check_model_data, infer_vocabulary
from predictors.transformer import TrackletTransformer
from thor_sim.data.errors import DataError
from thor_sim.data.model import OBSERVATION_LENGTH, TIME_STEP, TrackletSet
from thor_sim.data.provenance import RecordingRef
from thor_sim.data.vocab import (
    NO_ACTION,
    Vocabulary,
)

log = logging.getLogger(__name__)

IGNORE_INDEX = -100  # cross-entropy target of unlabelled / out-of-vocabulary steps


@dataclass(frozen=True)
class TrainConfig:
    """Training hyper-parameters (defaults: the paper's)."""

    epochs: int = 250
    patience: int = 20
    lr: float = 1e-3
    weight_decay: float = 1e-4
    batch_size: int = 64
    lr_patience: int = 5
    lr_factor: float = 0.5
    val_fraction: float = 0.1
    action_loss_weight: float = 1.0
    obs_len: int = OBSERVATION_LENGTH
    seed: int = 42
    threads: int = 1
    progress: bool = False

    def __post_init__(self) -> None:
        for name in ("epochs", "patience", "batch_size", "lr_patience", "obs_len", "threads"):
            if getattr(self, name) < 1:
                raise ValueError(f"TrainConfig.{name} must be >= 1, got {getattr(self, name)}")
        if not self.lr > 0 or self.weight_decay < 0:
            raise ValueError(
                f"need lr > 0 and weight_decay >= 0, got {self.lr}, {self.weight_decay}"
            )
        if not 0 < self.val_fraction < 1:
            raise ValueError(f"TrainConfig.val_fraction must be in (0, 1), got {self.val_fraction}")
        if not 0 < self.lr_factor < 1:
            raise ValueError(f"TrainConfig.lr_factor must be in (0, 1), got {self.lr_factor}")
        if self.action_loss_weight < 0:
            raise ValueError(f"action_loss_weight must be >= 0, got {self.action_loss_weight}")


@dataclass(frozen=True)
class EpochLog:
    """One row of the per-epoch log (losses are means over the epoch's samples)."""

    epoch: int
    train_loss: float
    val_loss: float
    lr: float
    seconds: float


@dataclass(frozen=True)
class TrainResult:
    """A trained predictor with its training record."""

    predictor: TransformerPredictor
    history: tuple[EpochLog, ...]
    best_epoch: int
    best_val_loss: float
    n_train: int
    n_val: int
    seconds: float

    def metrics(self) -> dict[str, Any]:
        """Summary stored in checkpoints (plain floats/ints)."""
        return {
            "best_epoch": self.best_epoch,
            "best_val_loss": self.best_val_loss,
            "epochs_run": len(self.history),
            "n_train": self.n_train,
            "n_val": self.n_val,
            "train_seconds": self.seconds,
        }


def write_history(history: tuple[EpochLog, ...] | list[EpochLog], path: str | Path) -> Path:
    """Write the per-epoch log as ``.csv`` or ``.json`` (by suffix)."""
    path = Path(path)
    rows = [asdict(e) for e in history]
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix == ".json":
        path.write_text(json.dumps(rows, indent=1) + "\n")
    elif path.suffix == ".csv":
        with path.open("w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=list(EpochLog.__dataclass_fields__))
            writer.writeheader()
            writer.writerows(rows)
    else:
        raise ValueError(f"training log {path} must end in .csv or .json")
    return path


@contextlib.contextmanager
def torch_determinism(seed: int, threads: int) -> Iterator[None]:
    """Seed torch, fix the thread count and request deterministic algorithms; restore after."""
    old_threads = torch.get_num_threads()
    old_det = torch.are_deterministic_algorithms_enabled()
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        torch.set_num_threads(threads)
        torch.use_deterministic_algorithms(True)
        try:
            yield
        finally:
            torch.use_deterministic_algorithms(old_det)
            torch.set_num_threads(old_threads)


@dataclass(frozen=True)
class _Tensors:
    state: torch.Tensor  # (N, T, 4) scaled
    actions: torch.Tensor  # (N, T) local, n_actions = unknown
    agent_class: torch.Tensor  # (N,) local
    target_velocity: torch.Tensor  # (N, P, 2) scaled
    target_action: torch.Tensor  # (N, P) local or IGNORE_INDEX


def _tensors(predictor: TransformerPredictor, ts: TrackletSet, dt: float) -> _Tensors:
    obs = predictor.obs_len
    state, actions, classes = predictor.encode(
        np.asarray(ts.positions[:, :obs]),
        np.asarray(ts.velocities[:, :obs]),
        np.asarray(ts.actions[:, :obs]),
        np.asarray(ts.agent_class),
    )
    vel = predictor.velocity_scaler.transform(future_velocities(ts.positions, obs, dt))
    future = np.asarray(ts.actions[:, obs:])
    local = np.asarray(predictor.vocabulary.action_lookup())[np.maximum(future, 0)]
    target_action = np.where((future == NO_ACTION) | (local < 0), IGNORE_INDEX, local)
    return _Tensors(
        state=torch.from_numpy(state),
        actions=torch.from_numpy(actions),
        agent_class=torch.from_numpy(classes),
        target_velocity=torch.from_numpy(vel.astype(np.float32)),
        target_action=torch.from_numpy(target_action.astype(np.int64)),
    )


def _loss(
    network: TrackletTransformer, data: _Tensors, idx: torch.Tensor | slice, weight: float
) -> torch.Tensor:
    """Mean loss over the samples ``idx``."""
    velocities, logits = network(data.state[idx], data.actions[idx], data.agent_class[idx])
    loss = torch.zeros(())
    if velocities is not None:
        loss = loss + nn.functional.mse_loss(velocities, data.target_velocity[idx])
    if logits is not None:
        target = data.target_action[idx]
        if bool((target != IGNORE_INDEX).any()):
            ce = nn.functional.cross_entropy(
                logits.reshape(-1, logits.shape[-1]), target.reshape(-1), ignore_index=IGNORE_INDEX
            )
            loss = loss + weight * ce
    return loss


def train_predictor(
    name: str,
    ts: TrackletSet,
    config: TrainConfig = TrainConfig(),
    *,
    vocabulary: Vocabulary | None = None,
    model_config: ModelConfig | None = None,
    log_path: str | Path | None = None,
    training_recordings: Sequence[RecordingRef] | None = None,
) -> TrainResult:
    """Train model ``name`` (a key of :data:`MODEL_SPECS`) on ``ts``.

    Args:
        ts: training tracklets (N, L, ...); a validation split is carved from them.
        vocabulary: model vocabulary; default :func:`infer_vocabulary`.
        model_config: sizes; default the paper's for ``name`` and the vocabulary.
        log_path: optional ``.csv``/``.json`` per-epoch log.
        training_recordings: the recordings ``ts`` was cut from (names + content hashes,
            :func:`thor_sim.data.provenance.recording_refs`), kept on the predictor and
            in its checkpoint; None leaves them unknown.
    """
    if name not in MODEL_SPECS:
        raise DataError(f"unknown trainable model {name!r}; expected one of {list(MODEL_SPECS)}")
    vocabulary = vocabulary or infer_vocabulary(ts)
    pred_len = ts.length - config.obs_len
    if model_config is None:
        model_config = ModelConfig(
            name=name,
            n_actions=vocabulary.n_actions,
            n_agent_classes=vocabulary.n_agent_classes,
            obs_len=config.obs_len,
            pred_len=max(pred_len, 1),
        )
    check_model_data(name, ts, vocabulary, model_config.obs_len, model_config.pred_len)
    n = len(ts)
    n_val = max(1, int(round(config.val_fraction * n)))
    if n - n_val < 1:
        raise DataError(f"{n} tracklets are too few to train with a validation split")
    dt = float(np.median(np.diff(ts.times, axis=1))) if ts.length > 1 else TIME_STEP
    order = np.random.default_rng(config.seed).permutation(n)
    train_set, val_set = ts[np.sort(order[n_val:])], ts[np.sort(order[:n_val])]
    obs = model_config.obs_len
    # Step 0 is left out of the velocity statistics: the encoder copies step 1 there.
    state_scaler = Scaler.fit(
        np.concatenate([train_set.positions[:, 1:obs], train_set.velocities[:, 1:obs]], axis=-1)
    )
    velocity_scaler = Scaler.fit(future_velocities(train_set.positions, obs, dt))

    started = time.perf_counter()
    history: list[EpochLog] = []
    with torch_determinism(config.seed, config.threads):
        network = TrackletTransformer(model_config)
        predictor = TransformerPredictor(
            network, vocabulary, state_scaler, velocity_scaler, dt=round(dt, 6)
        )
        train_data, val_data = _tensors(predictor, train_set, dt), _tensors(predictor, val_set, dt)
        optimizer = torch.optim.Adam(
            network.parameters(), lr=config.lr, weight_decay=config.weight_decay
        )
        scheduler = torch.optim.lr_scheduler.ReduceLROnPlateau(
            optimizer, factor=config.lr_factor, patience=config.lr_patience
        )
        generator = torch.Generator().manual_seed(config.seed)
        best_state = {k: v.clone() for k, v in network.state_dict().items()}
        best_loss, best_epoch, stale = float("inf"), 0, 0
        with _progress(config.progress, name, config.epochs) as advance:
            for epoch in range(1, config.epochs + 1):
                tick = time.perf_counter()
                network.train()
                perm = torch.randperm(len(train_set), generator=generator)
                total = 0.0
                for start in range(0, len(perm), config.batch_size):
                    idx = perm[start : start + config.batch_size]
                    optimizer.zero_grad()
                    loss = _loss(network, train_data, idx, config.action_loss_weight)
                    loss.backward()
                    optimizer.step()
                    total += loss.item() * len(idx)
                network.eval()
                with torch.no_grad():
                    val_loss = float(
                        _loss(network, val_data, slice(None), config.action_loss_weight)
                    )
                scheduler.step(val_loss)
                history.append(
                    EpochLog(
                        epoch=epoch,
                        train_loss=total / len(perm),
                        val_loss=val_loss,
                        lr=optimizer.param_groups[0]["lr"],
                        seconds=time.perf_counter() - tick,
                    )
                )
                advance(epoch, val_loss)
                if val_loss < best_loss:
                    best_loss, best_epoch, stale = val_loss, epoch, 0
                    best_state = {k: v.clone() for k, v in network.state_dict().items()}
                else:
                    stale += 1
                    if stale >= config.patience:
                        log.info("%s: early stop at epoch %d (best %d)", name, epoch, best_epoch)
                        break
        network.load_state_dict(best_state)
        network.eval()
        # The predictor snapshots the weights: rebuild it from the trained network.
        predictor = TransformerPredictor(
            network, vocabulary, state_scaler, velocity_scaler, dt=round(dt, 6)
        )
    seconds = time.perf_counter() - started
    log.info(
        "%s: trained %d epochs in %.1f s, best val loss %.4f at epoch %d",
        name,
        len(history),
        seconds,
        best_loss,
        best_epoch,
    )
    if log_path is not None:
        write_history(history, log_path)
    result = TrainResult(
        predictor=predictor,
        history=tuple(history),
        best_epoch=best_epoch,
        best_val_loss=best_loss,
        n_train=len(train_set),
        n_val=len(val_set),
        seconds=seconds,
    )
    predictor.metrics = result.metrics()
    if training_recordings is not None:
        predictor.training_recordings = tuple(training_recordings)
    return result


@contextlib.contextmanager
def _progress(enabled: bool, name: str, epochs: int) -> Iterator[Any]:
    """A rich progress bar (or a no-op) yielding ``advance(epoch, val_loss)``."""
    if not enabled:
        yield lambda epoch, val_loss: None
        return
    from rich.console import Console
    from rich.progress import Progress

    with Progress(console=Console(stderr=True), transient=True) as progress:
        task = progress.add_task(f"train {name}", total=epochs)

        def advance(epoch: int, val_loss: float) -> None:
            progress.update(task, completed=epoch, description=f"train {name} val {val_loss:.4f}")

        yield advance
