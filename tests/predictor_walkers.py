"""Synthetic tracklets shared by the predictors tests (constant-velocity walkers).

A helper module, not a test file: ``from predictor_walkers import walkers``.
"""

from __future__ import annotations

import numpy as np

from thor_sim.data.model import TrackletSet, velocities_from_positions
from thor_sim.data.vocab import ACTION_INDEX, AGENT_CLASS_INDEX, NO_ACTION

DT = 0.4


def walkers(n: int = 120, *, seed: int = 0, labelled: bool = True, length: int = 20) -> TrackletSet:
    """``n`` straight-line walkers; fast ones are Visitors-Alone/Walk, slow ones
    Visitors-Group/DrawCard (a label the action models can learn from speed)."""
    rng = np.random.default_rng(seed)
    t = np.arange(length) * DT
    speed = rng.uniform(0.3, 1.5, n)
    heading = rng.uniform(0, 2 * np.pi, n)
    start = rng.uniform(-5, 5, (n, 2))
    direction = np.stack([np.cos(heading), np.sin(heading)], axis=-1)
    positions = start[:, None] + (speed[:, None] * direction)[:, None] * t[None, :, None]
    times = np.tile(t, (n, 1))
    fast = speed > 0.9
    actions = np.repeat(
        np.where(fast, ACTION_INDEX["Walk"], ACTION_INDEX["DrawCard"])[:, None], length, axis=1
    )
    if not labelled:
        actions = np.full((n, length), NO_ACTION)
    classes = np.where(
        fast, AGENT_CLASS_INDEX["Visitors-Alone"], AGENT_CLASS_INDEX["Visitors-Group"]
    )
    return TrackletSet(
        positions=positions,
        velocities=velocities_from_positions(positions, times),
        times=times,
        actions=actions.astype(np.int64),
        agent_class=classes.astype(np.int64),
        # One agent per tracklet: the same agent twice at one time in a run is refused.
        ag_id=np.array([f"Helmet_{i + 1}" for i in range(n)], dtype=object),
        recording=np.array([f"run_{i % 6}" for i in range(n)], dtype=object),
        tracklet_id=np.arange(n, dtype=np.int64),
    )
