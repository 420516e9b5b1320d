"""The validated per-row arrays of one track file, from which tracklets and recordings
are built."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd


@dataclass(frozen=True, eq=False)
class TrackRows:
    """Validated per-row arrays of one track file (n rows kept).

    Attributes:
        source: the file read.
        n_rows: data rows in the file (before any row filtering).
        line: (n,) int64 1-based file line of each kept row, for error messages.
        time: (n,) [s].
        position: (n, 2) [m]; NaN where not tracked (format C only).
        ag_id, recording, scenario: (n,) str.
        agent_class: (n,) int64 index into ``AGENT_CLASSES``.
        action: (n,) int64 index into ``ACTIONS`` or ``NO_ACTION``.
        tracklet_key: (n,) int64 tracklet number (order of first appearance), or None.
        tracklet_id: (n,) int64 tracklet id as written in the file, or None.
        frame_id: (n,) float64 motion-capture frame, or None when the file has none.
        time_column: the file's name of the time column (for error messages).
    """

    source: str
    n_rows: int
    line: np.ndarray
    time: np.ndarray
    position: np.ndarray
    ag_id: np.ndarray
    recording: np.ndarray
    scenario: np.ndarray
    agent_class: np.ndarray
    action: np.ndarray
    tracklet_key: np.ndarray | None = None
    tracklet_id: np.ndarray | None = None
    frame_id: np.ndarray | None = None
    time_column: str = "Time"


def first_appearance_codes(*keys: np.ndarray) -> np.ndarray:
    """Codes 0..K-1 (n,) of the distinct key tuples, numbered in order of first appearance."""
    combined = np.zeros(len(keys[0]), dtype=np.int64)
    for key in keys:
        codes, uniques = pd.factorize(key)
        combined = combined * max(len(uniques), 1) + codes
    return pd.factorize(combined)[0].astype(np.int64)
