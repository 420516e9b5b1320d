"""Tracklet extraction from recordings, following the published THÖR-MAGNI Act pipeline.

Each agent's track is split at tracking gaps; every continuous segment is cut into
non-overlapping ``length``-step windows from its start (the tail shorter than a window is
unused); windows with any 2D speed above ``max_speed`` are dropped. Everything left out
is counted in an :class:`ExtractionReport` and logged.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import asdict, dataclass, replace

import numpy as np

from thor_sim.data.errors import DataError
from thor_sim.data.model import (
    MAX_SPEED,
    TRACKLET_LENGTH,
    Recording,
    TrackletSet,
    velocities_from_positions,
)

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class ExtractionReport:
    """Counts of one :func:`extract_tracklets` run.

    Attributes:
        n_recordings: recordings read.
        n_tracks: agent tracks (agents summed over recordings).
        n_steps: grid steps over all tracks.
        n_steps_untracked: steps with no valid position (gaps, before/after tracking).
        n_segments: continuous tracked segments.
        n_segments_too_short: segments shorter than one window (all their steps unused).
        n_windows: candidate windows cut from the segments.
        n_steps_unused_tail: tracked steps in no window (segment tails, short segments).
        n_dropped_speed: windows dropped for a 2D speed above ``max_speed``.
        n_tracklets: windows kept (``n_windows - n_dropped_speed``).
    """

    n_recordings: int
    n_tracks: int
    n_steps: int
    n_steps_untracked: int
    n_segments: int
    n_segments_too_short: int
    n_windows: int
    n_steps_unused_tail: int
    n_dropped_speed: int
    n_tracklets: int

    def __post_init__(self) -> None:
        for name, value in asdict(self).items():
            if value < 0:
                raise ValueError(f"ExtractionReport.{name} must be >= 0, got {value}")
        if self.n_tracklets != self.n_windows - self.n_dropped_speed:
            raise ValueError("ExtractionReport: n_tracklets must equal n_windows - n_dropped_speed")

    def as_dict(self) -> dict[str, int]:
        """The counts by name."""
        return asdict(self)


def _segments(tracked: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Continuous True runs of a (P, T) mask: (agent, start, length) arrays of shape (S,)."""
    n_agents, n_steps = tracked.shape
    padded = np.zeros((n_agents, n_steps + 2), dtype=np.int8)
    padded[:, 1:-1] = tracked
    edges = np.diff(padded, axis=1)  # +1 at a run start, -1 one past its end
    agent, start = np.nonzero(edges == 1)
    _, stop = np.nonzero(edges == -1)  # row-major order pairs each start with its stop
    return agent, start, stop - start


def extract_tracklets(
    recordings: Sequence[Recording],
    *,
    length: int = TRACKLET_LENGTH,
    max_speed: float = MAX_SPEED,
) -> tuple[TrackletSet, ExtractionReport]:
    """Cut recordings into tracklets of ``length`` steps.

    Args:
        recordings: recordings on their processing grid (e.g. 0.4 s): positions (P, T, 2) [m].
        length: steps per tracklet.
        max_speed: windows with any per-step 2D speed above this [m/s] are dropped.
    Returns:
        The tracklets (N, length), numbered 0..N-1 in recording / agent / time order, with
        velocities from ``velocities_from_positions`` (0 at the first step), and the counts.
    """
    if length < 2:
        raise DataError(f"tracklet length must be at least 2 steps, got {length}")
    if not max_speed > 0:
        raise DataError(f"max_speed must be > 0 m/s, got {max_speed}")
    parts: list[TrackletSet] = []
    counts = dict.fromkeys(
        (
            "n_tracks",
            "n_steps",
            "n_steps_untracked",
            "n_segments",
            "n_segments_too_short",
            "n_windows",
            "n_steps_unused_tail",
            "n_dropped_speed",
        ),
        0,
    )
    for recording in recordings:
        tracked = recording.valid & np.isfinite(recording.positions).all(axis=2)
        agent, start, seg_len = _segments(tracked)
        per_segment = seg_len // length
        counts["n_tracks"] += recording.n_agents
        counts["n_steps"] += tracked.size
        counts["n_steps_untracked"] += int((~tracked).sum())
        counts["n_segments"] += len(seg_len)
        counts["n_segments_too_short"] += int((per_segment == 0).sum())
        counts["n_windows"] += int(per_segment.sum())
        counts["n_steps_unused_tail"] += int((seg_len % length).sum())
        if not per_segment.sum():
            continue
        # Window w of segment s starts at start[s] + w * length.
        window_agent = np.repeat(agent, per_segment)
        first_window = np.cumsum(per_segment) - per_segment
        offset = np.arange(per_segment.sum()) - np.repeat(first_window, per_segment)
        window_start = np.repeat(start, per_segment) + offset * length
        step_index = window_start[:, None] + np.arange(length)  # (W, length)
        positions = recording.positions[window_agent[:, None], step_index]
        times = recording.times[step_index]
        velocities = velocities_from_positions(positions, times)
        fast = np.any(np.hypot(velocities[..., 0], velocities[..., 1]) > max_speed, axis=1)
        counts["n_dropped_speed"] += int(fast.sum())
        keep = ~fast
        n_keep = int(keep.sum())
        agents = window_agent[keep]
        parts.append(
            TrackletSet(
                positions=positions[keep],
                velocities=velocities[keep],
                times=times[keep],
                actions=recording.actions[agents[:, None], step_index[keep]],
                agent_class=np.asarray(recording.agent_class, dtype=np.int64)[agents],
                ag_id=np.array(recording.ag_ids, dtype=object)[agents],
                recording=np.full(n_keep, recording.name, dtype=object),
                tracklet_id=np.zeros(n_keep, dtype=np.int64),
                scenario=np.full(n_keep, recording.scenario, dtype=object),
            )
        )
    joined = TrackletSet.concatenate(parts) if parts else TrackletSet.empty(length)
    tracklets = replace(joined, tracklet_id=np.arange(len(joined), dtype=np.int64))
    report = ExtractionReport(
        n_recordings=len(recordings),
        n_tracklets=len(tracklets),
        **counts,
    )
    logger.info(
        "extracted %d tracklets of %d steps from %d recordings: %d segments (%d too short), "
        "%d windows, %d dropped for speed > %g m/s, %d tracked steps unused in segment tails",
        report.n_tracklets,
        length,
        report.n_recordings,
        report.n_segments,
        report.n_segments_too_short,
        report.n_windows,
        report.n_dropped_speed,
        max_speed,
        report.n_steps_unused_tail,
    )
    return tracklets, report
