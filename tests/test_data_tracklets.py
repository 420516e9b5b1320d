"""extract_tracklets on a hand-built recording, and k-fold splits of loaded tracklets."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from thor_sim.data import DataError, Recording, TrackletSet, velocities_from_positions
from thor_sim.data.formats import write_act
from thor_sim.data.loaders import load_tracklets
from thor_sim.data.tracklets import ExtractionReport, extract_tracklets
from thor_sim.data.vocab import ACTION_INDEX


def _recording() -> Recording:
    """Two agents over 50 steps of 0.4 s.

    Agent 0 walks +x at 0.5 m/s, tracked at steps 0-44 except step 21.
    Agent 1 walks +y at 1 m/s for 50 steps but jumps 2 m at step 30 (5 m/s).
    """
    n_steps = 50
    times = np.round(0.4 * np.arange(n_steps), 6)
    positions = np.zeros((2, n_steps, 2))
    positions[0, :, 0] = 0.2 * np.arange(n_steps)
    positions[1, :, 1] = 0.4 * np.arange(n_steps) + np.where(np.arange(n_steps) >= 30, 2.0, 0.0)
    valid = np.ones((2, n_steps), dtype=bool)
    valid[0, 21] = False
    valid[0, 45:] = False
    positions[~valid] = np.nan
    actions = np.full((2, n_steps), ACTION_INDEX["Walk"], dtype=np.int64)
    actions[0, 30:] = ACTION_INDEX["WalkBox"]
    return Recording(
        name="run.csv",
        scenario="Scenario_9",
        source="memory",
        times=times,
        ag_ids=("Helmet_1", "Helmet_2"),
        agent_class=np.array([0, 4]),
        positions=positions,
        valid=valid,
        actions=actions,
    )


def test_extraction_windows_and_counts() -> None:
    rec = _recording()
    tracklets, report = extract_tracklets([rec])
    assert report == ExtractionReport(
        n_recordings=1,
        n_tracks=2,
        n_steps=100,
        n_steps_untracked=6,
        n_segments=3,  # agent 0: 0-20 and 22-44; agent 1: 0-49
        n_segments_too_short=0,
        n_windows=4,  # 0-19 | 22-41 | 0-19, 20-39
        n_steps_unused_tail=14,  # 1 + 3 + 10
        n_dropped_speed=1,  # agent 1, window 20-39 holds the 5 m/s jump
        n_tracklets=3,
    )
    np.testing.assert_array_equal(tracklets.tracklet_id, [0, 1, 2])
    np.testing.assert_array_equal(tracklets.ag_id, ["Helmet_1", "Helmet_1", "Helmet_2"])
    np.testing.assert_array_equal(tracklets.times[0], rec.times[0:20])
    np.testing.assert_array_equal(tracklets.times[1], rec.times[22:42])
    np.testing.assert_array_equal(tracklets.positions[1], rec.positions[0, 22:42])
    np.testing.assert_array_equal(tracklets.positions[2], rec.positions[1, 0:20])
    np.testing.assert_array_equal(
        tracklets.velocities, velocities_from_positions(tracklets.positions, tracklets.times)
    )
    assert (tracklets.velocities[:, 0] == 0).all()
    np.testing.assert_allclose(tracklets.velocities[0, 1:, 0], 0.5)
    np.testing.assert_array_equal(tracklets.actions[1, :8], ACTION_INDEX["Walk"])
    np.testing.assert_array_equal(tracklets.actions[1, 8:], ACTION_INDEX["WalkBox"])
    np.testing.assert_array_equal(tracklets.agent_class, [0, 0, 4])
    assert set(tracklets.recording) == {"run.csv"} and set(tracklets.scenario) == {"Scenario_9"}


def test_extraction_parameters() -> None:
    rec = _recording()
    short, report = extract_tracklets([rec], length=25, max_speed=10.0)
    assert (report.n_windows, report.n_segments_too_short, report.n_dropped_speed) == (2, 2, 0)
    assert short.length == 25 and len(short) == 2
    with pytest.raises(DataError, match="at least 2"):
        extract_tracklets([rec], length=1)
    with pytest.raises(DataError, match="max_speed"):
        extract_tracklets([rec], max_speed=0.0)
    empty, report = extract_tracklets([])
    assert len(empty) == 0 and report.n_tracklets == 0


def test_report_validation() -> None:
    counts = dict.fromkeys(ExtractionReport.__dataclass_fields__, 0)
    with pytest.raises(ValueError, match=">= 0"):
        ExtractionReport(**{**counts, "n_segments": -1})
    with pytest.raises(ValueError, match="n_windows - n_dropped_speed"):
        ExtractionReport(**{**counts, "n_tracklets": 1})


def _six_recordings(tmp_path: Path) -> TrackletSet:
    """12 tracklets, 2 per recording, written and loaded through format A."""
    n = 12
    times = 0.4 * np.arange(20) + 8.0 * (np.arange(n) % 2)[:, None]
    # Each recording's walk starts 1 m further along y (identical copies are refused).
    positions = np.cumsum(np.full((n, 20, 2), 0.1), axis=1) + (np.arange(n) // 2)[:, None, None]
    tracklets = TrackletSet(
        positions=positions,
        velocities=velocities_from_positions(positions, times),
        times=times,
        actions=np.zeros((n, 20), dtype=np.int64),
        agent_class=np.zeros(n, dtype=np.int64),
        ag_id=np.full(n, "Helmet_1", dtype=object),
        recording=np.array([f"run_{i // 2}.csv" for i in range(n)], dtype=object),
        tracklet_id=np.arange(n, dtype=np.int64),
        scenario=np.full(n, "Scenario_2", dtype=object),
    )
    write_act(tracklets, tmp_path / "six.csv")
    return load_tracklets(tmp_path / "six.csv")


def test_kfold_deterministic_and_grouped(tmp_path: Path) -> None:
    tracklets = _six_recordings(tmp_path)
    folds = tracklets.kfold(3, group_by_recording=True)
    again = tracklets.kfold(3, group_by_recording=True)
    assert all(
        np.array_equal(a, c) and np.array_equal(b, d)
        for (a, b), (c, d) in zip(folds, again, strict=True)
    )
    test_recordings = [set(tracklets.recording[test]) for _, test in folds]
    for i, names in enumerate(test_recordings):
        for j, other in enumerate(test_recordings):
            assert i == j or not names & other  # no recording in two test folds
    assert set().union(*test_recordings) == {f"run_{i}.csv" for i in range(6)}
    for train, test in folds:
        assert not set(tracklets.recording[train]) & set(tracklets.recording[test])
        assert len(train) + len(test) == 12
    plain = tracklets.kfold(4, seed=7)
    assert sorted(np.concatenate([test for _, test in plain]).tolist()) == list(range(12))
    assert all(
        np.array_equal(a[1], b[1]) for a, b in zip(plain, tracklets.kfold(4, seed=7), strict=True)
    )
