"""Property test: write_act then load_tracklets gives back the same TrackletSet exactly."""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from thor_sim.data import TrackletSet, velocities_from_positions
from thor_sim.data.formats import write_act
from thor_sim.data.loaders import load_tracklets
from thor_sim.data.vocab import ACTIONS, AGENT_CLASSES, NO_ACTION

LENGTH = 20
# Ids and run names are never blank (an empty ag_id or file_name is refused).
NAMES = st.text(alphabet="abcXYZ_-. 0123456789äö", min_size=1, max_size=8).filter(str.strip)


@st.composite
def tracklet_sets(draw: st.DrawFn) -> TrackletSet:
    n = draw(st.integers(1, 4))
    # Walks: a start within +-60 m and steps of at most 1 m per axis per 0.4 s (people
    # faster than 12 m/s are refused), so every position stays within the 100 m bound.
    start = st.floats(-60.0, 60.0, allow_nan=False, allow_infinity=False, width=64)
    step = st.floats(-1.0, 1.0, allow_nan=False, allow_infinity=False, width=64)
    origin = draw(arrays(np.float64, (n, 1, 2), elements=start))
    moves = draw(arrays(np.float64, (n, LENGTH - 1, 2), elements=step))
    positions = np.concatenate([origin, origin + np.cumsum(moves, axis=1)], axis=1)
    # Format A is sampled every 0.4 s (the loader refuses other steps); starts on the grid.
    starts = np.array(draw(st.lists(st.integers(0, 25_000), min_size=n, max_size=n)))
    times = np.round(0.4 * (starts[:, None] + np.arange(LENGTH)), 6)
    return TrackletSet(
        positions=positions,
        velocities=velocities_from_positions(positions, times),
        times=times,
        actions=draw(
            arrays(np.int64, (n, LENGTH), elements=st.integers(NO_ACTION, len(ACTIONS) - 1))
        ),
        agent_class=draw(arrays(np.int64, n, elements=st.integers(0, len(AGENT_CLASSES) - 1))),
        # Distinct agents: two equal tracklets of one agent are a copy, which is refused.
        ag_id=np.array(draw(st.lists(NAMES, min_size=n, max_size=n, unique=True)), dtype=object),
        # One recording per tracklet: the same agent twice at one time in a run is refused.
        recording=np.array(
            draw(st.lists(NAMES, min_size=n, max_size=n, unique=True)), dtype=object
        ),
        tracklet_id=np.array(
            draw(st.lists(st.integers(0, 10**9), min_size=n, max_size=n, unique=True)),
            dtype=np.int64,
        ),
        scenario=np.array(draw(st.lists(NAMES, min_size=n, max_size=n)), dtype=object),
    )


@settings(max_examples=60, deadline=None)
@given(tracklet_sets())
def test_write_then_load_round_trips_exactly(tracklets: TrackletSet) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "tracklets.csv"
        write_act(tracklets, path)
        loaded = load_tracklets(path)
        assert loaded.equals(tracklets)
        again = Path(tmp) / "again.csv"
        write_act(loaded, again)
        assert again.read_bytes() == path.read_bytes()
