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
NAMES = st.text(alphabet="abcXYZ_-. 0123456789äö", min_size=0, max_size=8)


@st.composite
def tracklet_sets(draw: st.DrawFn) -> TrackletSet:
    n = draw(st.integers(1, 4))
    coordinate = st.floats(-99.0, 99.0, allow_nan=False, allow_infinity=False, width=64)
    positions = draw(arrays(np.float64, (n, LENGTH, 2), elements=coordinate))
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
