"""Dataset statistics of tracklets, as defined for the published THÖR-MAGNI Act figures."""

from __future__ import annotations

from typing import Any

import numpy as np

from thor_sim.data.errors import DataError
from thor_sim.data.model import TrackletSet
from thor_sim.data.vocab import ACTIONS, AGENT_CLASSES


def _mean_std(values: np.ndarray) -> tuple[float, float]:
    """Mean and population std (ddof=0); NaN for no values."""
    if values.size == 0:
        return float("nan"), float("nan")
    return float(np.mean(values)), float(np.std(values))


def compute_stats(tracklets: TrackletSet, *, dt: float | None = None) -> dict[str, Any]:
    """Speed, acceleration and distance statistics of a tracklet set.

    Definitions (per tracklet of L steps, positions p_0..p_{L-1} [m]):

    - speed [m/s]: ``|p_k - p_{k-1}| / dt_k`` for every step k >= 1 (not the first);
    - acceleration [m/s²]: ``(speed_k - speed_{k-1}) / dt_k`` (signed) for k >= 2;
    - distance [m]: ``sum_k |p_k - p_{k-1}|`` per tracklet.

    Global means/stds pool every step (speed, acceleration) or every tracklet (distance).
    Per action: over the tracklets containing the action at any step, speed and
    acceleration pool the steps k carrying the action, and distance sums, per tracklet, the
    displacements of those steps. All standard deviations are population stds (ddof=0).
    Empty selections give NaN.

    Args:
        tracklets: the set; time deltas dt_k come from ``tracklets.times``.
        dt: a fixed time step [s] to use instead of the recorded times.
    Returns:
        ``n_tracklets``, ``n_recordings``, ``agent_classes`` (canonical name → tracklet
        count), ``speed_mean``/``_std``, ``acceleration_mean``/``_std``,
        ``distance_mean``/``_std``, and ``actions`` (name → ``n_tracklets``,
        ``speed_mean``, ``speed_std``, ``acceleration_mean``, ``distance_mean``,
        ``distance_std``) for every action present.
    """
    n, length = len(tracklets), tracklets.length
    if dt is not None:
        if not dt > 0:
            raise DataError(f"dt must be > 0 s, got {dt}")
        steps = np.full((n, length - 1), float(dt))
    else:
        steps = np.diff(tracklets.times, axis=1)
        if np.any(~(steps > 0)):
            i, k = np.argwhere(~(steps > 0))[0]
            raise DataError(
                f"tracklet {tracklets.tracklet_id[i]} has a non-increasing time at step "
                f"{k + 1}; pass dt= to use a fixed step"
            )
    displacement = np.linalg.norm(np.diff(tracklets.positions, axis=1), axis=2)  # (N, L-1)
    speed = displacement / steps  # step k = 1..L-1
    acceleration = np.diff(speed, axis=1) / steps[:, 1:]  # step k = 2..L-1
    distance = displacement.sum(axis=1)  # (N,)

    speed_mean, speed_std = _mean_std(speed)
    acc_mean, acc_std = _mean_std(acceleration)
    dist_mean, dist_std = _mean_std(distance)
    class_counts = np.bincount(tracklets.agent_class, minlength=len(AGENT_CLASSES))
    actions: dict[str, dict[str, float | int]] = {}
    for index, name in enumerate(ACTIONS):
        carries = tracklets.actions == index  # (N, L)
        contains = carries.any(axis=1)
        if not contains.any():
            continue
        action_speed = speed[carries[:, 1:]]
        action_acc = acceleration[carries[:, 2:]]
        action_dist = (displacement * carries[:, 1:])[contains].sum(axis=1)
        a_speed_mean, a_speed_std = _mean_std(action_speed)
        a_dist_mean, a_dist_std = _mean_std(action_dist)
        actions[name] = {
            "n_tracklets": int(contains.sum()),
            "speed_mean": a_speed_mean,
            "speed_std": a_speed_std,
            "acceleration_mean": _mean_std(action_acc)[0],
            "distance_mean": a_dist_mean,
            "distance_std": a_dist_std,
        }
    return {
        "n_tracklets": n,
        "n_recordings": len(np.unique(np.asarray(tracklets.recording, dtype=str))),
        "agent_classes": {
            name: int(count)
            for name, count in zip(AGENT_CLASSES, class_counts, strict=True)
            if count
        },
        "speed_mean": speed_mean,
        "speed_std": speed_std,
        "acceleration_mean": acc_mean,
        "acceleration_std": acc_std,
        "distance_mean": dist_mean,
        "distance_std": dist_std,
        "actions": actions,
    }
