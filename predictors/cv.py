"""K-fold cross-validation of predictors (the paper's protocol: 5 folds, seed 42).

Every trainable model is trained on each fold's training part (its validation split
carved from it) and evaluated on the held-out fold; untrained baselines (``cvm`` ...)
are just evaluated. ``split="tracklets"`` folds tracklets at random (tracklets of one run
on both sides); ``split="recordings"`` keeps each recording run inside one test fold
(leave-one-recording-out when the folds equal the runs). Results are mean ± std (population std, ddof 0) over folds.
Folds run in ``jobs`` worker processes when ``jobs > 1``; results do not depend on it.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, replace
from multiprocessing import get_context
from typing import Any, Final

import numpy as np

from predictors.metrics import evaluate
from predictors.registry import BUILTIN_PREDICTORS, get_predictor
from predictors.specs import MODEL_SPECS, PAPER_PARAMS, check_model_data, infer_vocabulary
from predictors.training import TrainConfig, train_predictor
from predictors.transformer import count_parameters
from thor_sim.data.errors import DataError
from thor_sim.data.model import TrackletSet

log = logging.getLogger(__name__)

PAPER_MODELS: Final[tuple[str, ...]] = tuple(MODEL_SPECS)
METRICS: Final[tuple[str, ...]] = ("ade", "fde", "acc", "f1")
SPLITS: Final[tuple[str, ...]] = ("tracklets", "recordings")
"""What a fold holds: random tracklets, or whole recording runs."""

PAPER_RESULTS: Final[dict[str, dict[str, tuple[float, float]]]] = {
    "tf": {"ade": (0.71, 0.03), "fde": (1.37, 0.05)},
    "tf-agent": {"ade": (0.68, 0.03), "fde": (1.30, 0.07)},
    "tf-action": {"ade": (0.69, 0.03), "fde": (1.31, 0.07)},
    "tf-agent-action": {"ade": (0.67, 0.03), "fde": (1.28, 0.07)},
    "act": {"acc": (0.85, 0.01), "f1": (0.85, 0.01)},
    "mtl-agent": {
        "ade": (0.68, 0.04),
        "fde": (1.29, 0.08),
        "acc": (0.62, 0.02),
        "f1": (0.61, 0.02),
    },
    "mtl-action": {
        "ade": (0.70, 0.03),
        "fde": (1.33, 0.07),
        "acc": (0.83, 0.01),
        "f1": (0.83, 0.01),
    },
    "mtl-agent-action": {
        "ade": (0.70, 0.04),
        "fde": (1.32, 0.08),
        "acc": (0.85, 0.01),
        "f1": (0.85, 0.01),
    },
}
"""The paper's Tables I/II: metric → (mean, std) over 5 folds."""


@dataclass(frozen=True)
class CVConfig:
    """Cross-validation settings; ``train`` holds the per-fold training config.

    ``split``: one of :data:`SPLITS`; ``group_by_recording=True`` is the older spelling of
    ``split="recordings"``.
    """

    folds: int = 5
    seed: int = 42
    group_by_recording: bool = False
    jobs: int = 1
    train: TrainConfig = TrainConfig()
    split: str = "tracklets"

    def __post_init__(self) -> None:
        if self.split not in SPLITS:
            raise ValueError(f"CVConfig.split must be one of {list(SPLITS)}, got {self.split!r}")
        if self.group_by_recording and self.split != "recordings":
            object.__setattr__(self, "split", "recordings")
        if self.folds < 2:
            raise ValueError(f"CVConfig.folds must be >= 2, got {self.folds}")
        if self.jobs < 1:
            raise ValueError(f"CVConfig.jobs must be >= 1, got {self.jobs}")


def _run_fold(
    name: str, ts: TrackletSet, train_idx: np.ndarray, test_idx: np.ndarray, config: TrainConfig
) -> dict[str, Any]:
    """Train (when trainable) and evaluate one model on one fold."""
    tick = time.perf_counter()
    if name in MODEL_SPECS:
        vocab = infer_vocabulary(ts)  # whole-set vocabulary: every fold sees the same labels
        predictor = train_predictor(name, ts[train_idx], config, vocabulary=vocab).predictor
        params = count_parameters(predictor.network)
    else:
        predictor, params = get_predictor(name), 0
    scores = evaluate(predictor, ts[test_idx])
    return {
        **{m: scores[m] for m in METRICS if m in scores},
        "params": params,
        "seconds": time.perf_counter() - tick,
    }


def cross_validate(
    ts: TrackletSet, models: Sequence[str] = PAPER_MODELS, config: CVConfig = CVConfig()
) -> dict[str, Any]:
    """K-fold CV of ``models`` on ``ts``.

    Returns ``{"folds", "n", "split", "test_recordings" (per fold, the recordings of its
    test tracklets), "seed", "seconds", "models": {name: {"<m>_mean", "<m>_std" for m in
    ade/fde/acc/f1 where defined, "params", "per_fold": [...], "seconds"}}}``.
    """
    unknown = [m for m in models if m not in MODEL_SPECS and m not in BUILTIN_PREDICTORS]
    if unknown or not models:
        raise DataError(
            f"unknown models {unknown}; expected some of {[*BUILTIN_PREDICTORS, *MODEL_SPECS]}"
        )
    if "oracle" in models:
        raise DataError("the oracle needs no cross-validation (its errors are 0)")
    grouped = config.split == "recordings"
    splits = ts.kfold(config.folds, seed=config.seed, group_by_recording=grouped)
    vocab = infer_vocabulary(ts)
    obs_len = config.train.obs_len
    for m in models:  # fail before any training
        if m in MODEL_SPECS:
            check_model_data(m, ts, vocab, obs_len, ts.length - obs_len)
    min_train = min(len(tr) for tr, _ in splits)
    if min_train < 2:
        raise DataError(f"{len(ts)} tracklets are too few for {config.folds} folds")
    train_cfg = replace(config.train, seed=config.seed)
    jobs = [(m, k) for m in models for k in range(config.folds)]
    started = time.perf_counter()
    if config.jobs > 1:
        with ProcessPoolExecutor(config.jobs, mp_context=get_context("spawn")) as pool:
            futures = [pool.submit(_run_fold, m, ts, *splits[k], train_cfg) for m, k in jobs]
            outcomes = [f.result() for f in futures]
    else:
        outcomes = []
        for m, k in jobs:
            outcomes.append(_run_fold(m, ts, *splits[k], train_cfg))
            log.info("cv %s fold %d/%d: %s", m, k + 1, config.folds, outcomes[-1])
    results: dict[str, Any] = {}
    for m in models:
        per_fold = [o for (name, _), o in zip(jobs, outcomes, strict=True) if name == m]
        entry: dict[str, Any] = {
            "params": per_fold[0]["params"],
            "per_fold": per_fold,
            "seconds": sum(o["seconds"] for o in per_fold),
        }
        for metric in METRICS:
            values = [o[metric] for o in per_fold if metric in o]
            if values:
                entry[f"{metric}_mean"] = float(np.mean(values))
                entry[f"{metric}_std"] = float(np.std(values))
        results[m] = entry
    return {
        "folds": config.folds,
        "n": len(ts),
        "split": config.split,
        "test_recordings": [sorted(set(map(str, ts.recording[test]))) for _, test in splits],
        "seed": config.seed,
        "seconds": time.perf_counter() - started,
        "models": results,
    }


def format_table(result: dict[str, Any]) -> str:
    """Text table shaped like the paper's Tables I/II, the paper's figures alongside."""

    def cell(entry: dict[str, Any], metric: str) -> str:
        if f"{metric}_mean" not in entry or entry[f"{metric}_mean"] is None:
            return ""
        return f"{entry[f'{metric}_mean']:.2f} ± {entry[f'{metric}_std']:.2f}"

    def paper_cell(name: str, metric: str) -> str:
        value = PAPER_RESULTS.get(name, {}).get(metric)
        return f"({value[0]:.2f} ± {value[1]:.2f})" if value else ""

    header = f"{'model':<18}" + "".join(f"{m.upper():<28}" for m in METRICS) + "params"
    lines = [
        f"{result['folds']}-fold CV on {result['n']} tracklets"
        + (" grouped by recording" if result.get("split") == "recordings" else "")
        + " (paper's figures in brackets)",
        header,
    ]
    for name, entry in result["models"].items():
        row = f"{name:<18}"
        for metric in METRICS:
            row += f"{(cell(entry, metric) + ' ' + paper_cell(name, metric)).strip():<28}"
        paper_params = PAPER_PARAMS.get(name)
        params = f"{entry['params'] / 1000:.1f}K" if entry["params"] else "-"
        row += params + (f" ({paper_params / 1000:.1f}K)" if paper_params else "")
        lines.append(row)
    return "\n".join(lines)
