"""compute_stats on the hand-made 2-tracklet fixture, against hand-computed values.

Tracklet 1 (Carrier-Box): +x at 1 m/s for 19 steps; Walk at steps 0-9, WalkBox at 10-19.
Tracklet 2 (Visitors-Group): still for steps 1-9 (DrawCard at 0-9), then +y at 0.5 m/s
(Walk at 10-19). dt = 0.4 s.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from thor_sim.data import DataError, TrackletSet
from thor_sim.data.loaders import load_tracklets
from thor_sim.data.stats import compute_stats

ACT = Path(__file__).parent / "fixtures" / "act_tiny.csv"


def _std(values: list[float]) -> float:
    mean = sum(values) / len(values)
    return math.sqrt(sum((v - mean) ** 2 for v in values) / len(values))  # ddof=0


def test_hand_computed_global_statistics() -> None:
    s = compute_stats(load_tracklets(ACT))
    assert s["n_tracklets"] == 2 and s["n_recordings"] == 1
    assert s["agent_classes"] == {"Carrier-Box": 1, "Visitors-Group": 1}
    speeds = [1.0] * 19 + [0.0] * 9 + [0.5] * 10
    assert s["speed_mean"] == pytest.approx(24 / 38)
    assert s["speed_std"] == pytest.approx(_std(speeds))
    accelerations = [0.0] * 18 + [0.0] * 8 + [1.25] + [0.0] * 9  # the 0 → 0.5 m/s jump
    assert s["acceleration_mean"] == pytest.approx(1.25 / 36)
    assert s["acceleration_std"] == pytest.approx(_std(accelerations))
    assert s["distance_mean"] == pytest.approx(4.8)  # (7.6 + 2.0) / 2
    assert s["distance_std"] == pytest.approx(2.8)


def test_hand_computed_action_statistics() -> None:
    actions = compute_stats(load_tracklets(ACT))["actions"]
    assert set(actions) == {"Walk", "WalkBox", "DrawCard"}
    walk = actions["Walk"]
    assert walk["n_tracklets"] == 2
    assert walk["speed_mean"] == pytest.approx(14 / 19)  # 9 steps at 1.0, 10 at 0.5
    assert walk["speed_std"] == pytest.approx(_std([1.0] * 9 + [0.5] * 10))
    assert walk["acceleration_mean"] == pytest.approx(1.25 / 18)  # 8 + 10 steps, one jump
    assert walk["distance_mean"] == pytest.approx(2.8)  # (3.6 + 2.0) / 2
    assert walk["distance_std"] == pytest.approx(0.8)
    box = actions["WalkBox"]
    assert box["n_tracklets"] == 1
    assert (box["speed_mean"], box["speed_std"]) == (pytest.approx(1.0), pytest.approx(0.0))
    assert box["acceleration_mean"] == pytest.approx(0.0, abs=1e-12)
    assert (box["distance_mean"], box["distance_std"]) == (pytest.approx(4.0), 0.0)
    card = actions["DrawCard"]
    assert card == {
        "n_tracklets": 1,
        "speed_mean": 0.0,
        "speed_std": 0.0,
        "acceleration_mean": 0.0,
        "distance_mean": 0.0,
        "distance_std": 0.0,
    }


def test_fixed_dt_and_empty_set() -> None:
    t = load_tracklets(ACT)
    assert compute_stats(t, dt=0.8)["speed_mean"] == pytest.approx(12 / 38)
    with pytest.raises(DataError, match="dt must be > 0"):
        compute_stats(t, dt=0.0)
    empty = compute_stats(TrackletSet.empty())
    assert empty["n_tracklets"] == 0 and empty["actions"] == {}
    assert math.isnan(empty["speed_mean"]) and empty["agent_classes"] == {}


def test_non_increasing_times_error() -> None:
    t = load_tracklets(ACT)
    times = np.array(t.times)
    times[1, 5] = times[1, 4]
    fields = {
        n: getattr(t, n)
        for n in (
            "positions",
            "velocities",
            "actions",
            "agent_class",
            "ag_id",
            "recording",
            "tracklet_id",
            "scenario",
        )
    }
    with pytest.raises(DataError, match="tracklet 2 has a non-increasing time at step 5"):
        compute_stats(TrackletSet(times=times, **fields))
