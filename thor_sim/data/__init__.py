"""THÖR-MAGNI data layer: vocabularies, typed containers, loaders, writer, tracklets, stats."""

from __future__ import annotations

from thor_sim.data.errors import DataError
from thor_sim.data.formats import write_act
from thor_sim.data.loaders import (
    FORMATS,
    LoadResult,
    detect_format,
    load,
    load_recordings,
    load_tracklets,
)
from thor_sim.data.model import (
    MAX_SPEED,
    OBSERVATION_LENGTH,
    PREDICTION_LENGTH,
    TIME_STEP,
    TRACKLET_LENGTH,
    Recording,
    TrackletSet,
    kfold_indices,
    velocities_from_positions,
)
from thor_sim.data.processing import resample_recording
from thor_sim.data.stats import compute_stats
from thor_sim.data.tracklets import ExtractionReport, extract_tracklets
from thor_sim.data.vocab import ACTIONS, AGENT_CLASSES, NO_ACTION, Vocabulary

__all__ = [
    "ACTIONS",
    "AGENT_CLASSES",
    "FORMATS",
    "MAX_SPEED",
    "NO_ACTION",
    "OBSERVATION_LENGTH",
    "PREDICTION_LENGTH",
    "TIME_STEP",
    "TRACKLET_LENGTH",
    "DataError",
    "ExtractionReport",
    "LoadResult",
    "Recording",
    "TrackletSet",
    "Vocabulary",
    "compute_stats",
    "detect_format",
    "extract_tracklets",
    "kfold_indices",
    "load",
    "load_recordings",
    "load_tracklets",
    "resample_recording",
    "velocities_from_positions",
    "write_act",
]
