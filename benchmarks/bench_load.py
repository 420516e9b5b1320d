"""Time loading a 25k-row format-A CSV (generated with write_act into a temp dir).

Prints one JSON object: {"rows", "seconds", "rows_per_s"} (best of 5 loads).
"""

from __future__ import annotations

import json
import tempfile
import time
from pathlib import Path

import numpy as np

from thor_sim.data import TIME_STEP, TRACKLET_LENGTH, TrackletSet, velocities_from_positions
from thor_sim.data.formats import write_act
from thor_sim.data.loaders import load_tracklets
from thor_sim.data.vocab import ACTIONS, AGENT_CLASSES

N_TRACKLETS = 1250  # x 20 steps = 25,000 rows
REPEATS = 5


def synthetic_tracklets(n: int, seed: int = 0) -> TrackletSet:
    """Random-walk tracklets (n, 20) in the 20 m x 8 m lab, 10 recordings of 8 agents."""
    rng = np.random.default_rng(seed)
    times = np.round(
        TIME_STEP * (np.arange(n)[:, None] * TRACKLET_LENGTH + np.arange(TRACKLET_LENGTH)), 6
    )
    start = rng.uniform([-8, -3], [8, 3], size=(n, 1, 2))
    positions = start + np.cumsum(rng.normal(0, 0.3, size=(n, TRACKLET_LENGTH, 2)), axis=1)
    return TrackletSet(
        positions=positions,
        velocities=velocities_from_positions(positions, times),
        times=times,
        actions=rng.integers(0, len(ACTIONS), size=(n, TRACKLET_LENGTH)),
        agent_class=np.arange(n) % 8 % len(AGENT_CLASSES),  # one class per agent id
        ag_id=np.array([f"Helmet_{i % 8 + 1}" for i in range(n)], dtype=object),
        recording=np.array([f"THOR-Magni_run_{i % 10}.csv" for i in range(n)], dtype=object),
        tracklet_id=np.arange(n, dtype=np.int64),
        scenario=np.full(n, "Scenario_3", dtype=object),
    )


def main() -> None:
    tracklets = synthetic_tracklets(N_TRACKLETS)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.csv"
        write_act(tracklets, path)
        best = float("inf")
        for _ in range(REPEATS):
            start = time.perf_counter()
            loaded = load_tracklets(path)
            best = min(best, time.perf_counter() - start)
        if not loaded.equals(tracklets):
            raise SystemExit("benchmark round-trip mismatch")
    rows = N_TRACKLETS * TRACKLET_LENGTH
    print(json.dumps({"rows": rows, "seconds": round(best, 4), "rows_per_s": round(rows / best)}))


if __name__ == "__main__":
    main()
