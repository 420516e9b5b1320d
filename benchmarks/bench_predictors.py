"""Predictor speed: forecasts per second at several batch sizes on 1 thread (JSON).

Every row is the median call time of a timed loop (after one untimed call that loads the
compiled kernels) and the process CPU time per call (``cpu_us_per_call``: less moved by
other processes on a shared machine than the wall time); the machine's load moves all
rows together, so compare rows of one run.

``tf-agent-action`` is the forecast every call site uses (the fused forward, one
compiled call); ``tf-agent-action (reference forward)`` is the same model through the
former BLAS forward (``NumpyTransformer.forward_reference``) and ``tf-agent-action
(torch)`` through the torch module, timed in the same run for comparison. Those rows
run with the forecast memo off (every call computes every person); ``tf-agent-action
(memo, every row found)`` is the same model with its memo on, where every call after the
first finds all of its people (what a replayed person costs in a later episode).

Usage: ``python benchmarks/bench_predictors.py [--cv] [--jobs 2]``. With ``--cv`` also
times the full default 5-fold CV of the paper's 8 models on 1227 tracklets (the built-in
data when available, else synthetic turning walkers) — this takes minutes.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time

import numpy as np
import torch

from predictors import ObservedBatch, get_predictor
from predictors.learned import Scaler, TransformerPredictor
from predictors.specs import ModelConfig
from predictors.transformer import TrackletTransformer
from thor_sim.data.model import TrackletSet, velocities_from_positions
from thor_sim.data.vocab import ACTION_INDEX, AGENT_CLASS_INDEX, PAPER_AGENT_CLASSES, Vocabulary

BATCH_SIZES = (1, 8, 16, 32, 40, 80, 1024)
"""1: one person; 8-80: one env's visible people up to the vector env's batch of 8 envs."""


def random_batch(b: int, rng: np.random.Generator) -> ObservedBatch:
    positions = np.cumsum(rng.normal(0, 0.3, (b, 8, 2)), axis=1)
    velocities = np.zeros_like(positions)
    velocities[:, 1:] = np.diff(positions, axis=1) / 0.4
    return ObservedBatch(
        positions=positions,
        velocities=velocities,
        actions=np.full((b, 8), ACTION_INDEX["Walk"]),
        agent_class=np.full(b, AGENT_CLASS_INDEX["Visitors-Alone"]),
    )


def untrained(name: str) -> TransformerPredictor:
    """A freshly initialised model (speed does not depend on the weights)."""
    torch.manual_seed(0)
    return TransformerPredictor(
        TrackletTransformer(ModelConfig(name=name)),
        Vocabulary(),
        Scaler(np.zeros(4), np.ones(4)),
        Scaler(np.zeros(2), np.ones(2)),
    )


class _ReferenceForward:
    """``predict`` through the BLAS reference forward (encode, forward, decode)."""

    def __init__(self, predictor: TransformerPredictor) -> None:
        self.predictor = predictor

    def predict(self, batch: ObservedBatch):  # noqa: ANN201 - a Forecast
        p = self.predictor
        velocities, logits = p._forward.forward_reference(*p._encode_checked(batch))
        probs = None if logits is None else p._forward.softmax(logits)
        return p._decode(batch, velocities, probs)


class _TorchForward:
    """``predict`` through the torch module (the reference the fused forward matches)."""

    def __init__(self, predictor: TransformerPredictor) -> None:
        self.predictor = predictor

    def predict(self, batch: ObservedBatch):  # noqa: ANN201 - a Forecast
        return self.predictor.predict_torch(batch)


def forecasts_per_second(predictor, batch: ObservedBatch, min_seconds: float = 1.0) -> dict:
    predictor.predict(batch)
    times = []
    start, cpu_start = time.perf_counter(), time.process_time()
    while time.perf_counter() - start < min_seconds or len(times) < 5:
        tick = time.perf_counter()
        predictor.predict(batch)
        times.append(time.perf_counter() - tick)
    cpu = (time.process_time() - cpu_start) / len(times)
    median = float(np.median(times))
    return {
        "forecasts_per_s": len(batch) / median,
        "median_call_ms": median * 1e3,
        "cpu_us_per_call": cpu * 1e6,
    }


def synthetic_set(n: int, seed: int = 0) -> TrackletSet:
    """Walkers with a slowly turning heading and class-dependent speeds and actions."""
    rng = np.random.default_rng(seed)
    classes = rng.integers(0, len(PAPER_AGENT_CLASSES), n)
    speed = 0.5 + 0.2 * classes + rng.normal(0, 0.15, n)
    heading = rng.uniform(0, 2 * np.pi, n)[:, None] + np.cumsum(rng.normal(0, 0.15, (n, 20)), 1)
    step = 0.4 * np.abs(speed)[:, None, None] * np.stack([np.cos(heading), np.sin(heading)], -1)
    positions = rng.uniform(-8, 8, (n, 1, 2)) + np.cumsum(step, axis=1)
    times = np.tile(np.arange(20) * 0.4, (n, 1))
    walk_like = ["WalkBox", "WalkBucket", "WalkLO", "Walk", "Walk"]
    actions = np.where(
        np.arange(20)[None] < rng.integers(5, 20, n)[:, None],
        np.array([ACTION_INDEX[walk_like[c]] for c in classes])[:, None],
        ACTION_INDEX["DrawCard"],
    )
    return TrackletSet(
        positions=positions,
        velocities=velocities_from_positions(positions, times),
        times=times,
        actions=actions.astype(np.int64),
        agent_class=np.array([AGENT_CLASS_INDEX[PAPER_AGENT_CLASSES[c]] for c in classes]),
        ag_id=np.array(["Helmet_1"] * n, dtype=object),
        recording=np.array([f"run_{i % 12}" for i in range(n)], dtype=object),
        tracklet_id=np.arange(n),
    )


def cv_tracklets(n: int = 1227) -> tuple[TrackletSet, str]:
    try:
        from thor_sim.data.builtin import default_tracklets
    except ModuleNotFoundError:
        return synthetic_set(n), "synthetic walkers"
    ts = default_tracklets("train")
    idx = np.random.default_rng(0).permutation(len(ts))[:n]
    return ts[np.sort(idx)], "built-in"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--cv", action="store_true", help="also time the default 5-fold CV")
    parser.add_argument("--jobs", type=int, default=2, help="CV worker processes")
    args = parser.parse_args()
    torch.set_num_threads(1)
    rng = np.random.default_rng(0)
    out: dict = {"threads": 1, "python": platform.python_version(), "torch": torch.__version__}
    model = untrained("tf-agent-action")
    model.memo = None  # every call computes every person
    remembering = untrained("tf-agent-action")
    predictors = {
        "cvm": get_predictor("cvm"),
        "tf-agent-action": model,
        "tf-agent-action (memo, every row found)": remembering,
        "tf-agent-action (reference forward)": _ReferenceForward(model),
        "tf-agent-action (torch)": _TorchForward(model),
    }
    out["inference"] = {
        name: {str(b): forecasts_per_second(p, random_batch(b, rng)) for b in BATCH_SIZES}
        for name, p in predictors.items()
    }
    if args.cv:
        from predictors.cv import CVConfig, cross_validate

        ts, source = cv_tracklets()
        result = cross_validate(ts, config=CVConfig(jobs=args.jobs))
        out["cv"] = {
            "data": source,
            "n": len(ts),
            "jobs": args.jobs,
            "wall_seconds": result["seconds"],
            "models": {
                m: {k: v for k, v in e.items() if k != "per_fold"}
                for m, e in result["models"].items()
            },
        }
    json.dump(out, sys.stdout, sort_keys=True)
    sys.stdout.write("\n")


if __name__ == "__main__":
    main()
