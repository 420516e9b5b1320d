"""Dataset statistics of tracklets, as defined for the published THÖR-MAGNI Act figures."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any, Final

import numpy as np

from thor_sim.data.errors import DataError
from thor_sim.data.model import OBSERVATION_LENGTH, TrackletSet
from thor_sim.data.vocab import ACTIONS, AGENT_CLASSES


def _mean_std(values: np.ndarray) -> tuple[float, float]:
    """Mean and population std (ddof=0); NaN for no values."""
    if values.size == 0:
        return float("nan"), float("nan")
    return float(np.mean(values)), float(np.std(values))


def _time_steps(tracklets: TrackletSet, dt: float | None) -> np.ndarray:
    """(N, L-1) time step [s] before each step k >= 1: ``dt`` or the recorded deltas
    (DataError naming the tracklet when they do not increase)."""
    n, length = len(tracklets), tracklets.length
    if dt is not None:
        if not dt > 0:
            raise DataError(f"dt must be > 0 s, got {dt}")
        return np.full((n, length - 1), float(dt))
    steps = np.diff(tracklets.times, axis=1)
    if np.any(~(steps > 0)):
        i, k = np.argwhere(~(steps > 0))[0]
        raise DataError(
            f"tracklet {tracklets.tracklet_id[i]} has a non-increasing time at step "
            f"{k + 1}; pass dt= to use a fixed step"
        )
    return steps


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
    n = len(tracklets)
    steps = _time_steps(tracklets, dt)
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


STOP_SPEED: Final[float] = 0.2
"""Speed [m/s] below which a step counts as a stop and has no heading, so the jitter of
standing people never counts as a turn (:attr:`Predictability.stop_speed` reports it)."""
LARGE_ERROR: Final[float] = 2.0
"""CVM ADE [m] above which a tracklet counts as badly predicted."""


@dataclass(frozen=True)
class Predictability:
    """How well constant velocity forecasts a tracklet set, and why (see :func:`predictability`).

    Attributes:
        n_tracklets: tracklets measured.
        cvm_ade: constant-velocity average displacement error [m].
        cvm_fde: constant-velocity final displacement error [m].
        cvm_large_share: share of tracklets whose CVM ADE exceeds :data:`LARGE_ERROR`.
        n_turns: tracklets with a defined turn angle.
        turn_median: median turn angle [deg] (NaN when none is defined).
        turn_p90: 90th percentile turn angle [deg].
        heading_change_mean: mean per-step heading change [deg].
        stop_share: share of steps slower than :data:`STOP_SPEED`.
        acceleration_std: population std of the signed 2D acceleration [m/s²].
        stop_speed: the stop threshold [m/s] used (:data:`STOP_SPEED`).
    """

    n_tracklets: int
    cvm_ade: float
    cvm_fde: float
    cvm_large_share: float
    n_turns: int
    turn_median: float
    turn_p90: float
    heading_change_mean: float
    stop_share: float
    acceleration_std: float
    stop_speed: float = STOP_SPEED

    def as_dict(self) -> dict[str, float | int]:
        """JSON-ready fields (NaN stays NaN)."""
        return asdict(self)


def _angle_deg(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Unsigned angles [deg] in [0, 180] between vectors u and v (..., 2)."""
    cross = u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]
    dot = np.sum(u * v, axis=-1)
    return np.degrees(np.abs(np.arctan2(cross, dot)))


def predictability(
    tracklets: TrackletSet, *, obs_len: int = OBSERVATION_LENGTH, dt: float | None = None
) -> Predictability:
    """Constant-velocity error and the motion features behind it.

    Definitions (observation = the first ``obs_len`` steps, the rest is the future; speed
    of step k = ``|p_k - p_{k-1}| / dt_k``):

    - CVM: ``p̂_{o+j} = p_{o-1} + (j + 1)(p_{o-1} - p_{o-2})`` for the future steps j;
      ADE averages the Euclidean errors over all future steps and tracklets, FDE those of
      the last step; ``cvm_large_share`` is the share of tracklets whose own ADE exceeds
      :data:`LARGE_ERROR` m.
    - turn angle: between the last observed displacement ``p_{o-1} - p_{o-2}`` and the
      mean future displacement ``(p_{L-1} - p_{o-1}) / (L - o)``; defined when both
      speeds are at least :data:`STOP_SPEED` (``n_turns`` tracklets); median and 90th
      percentile (numpy's linear interpolation).
    - heading change: angle between consecutive displacements, over step pairs whose
      speeds are both at least :data:`STOP_SPEED`; the mean.
    - stop share: steps (k >= 1) slower than :data:`STOP_SPEED`, over all steps.
    - acceleration spread: ``acceleration_std`` of :func:`compute_stats`.

    Args:
        tracklets: the set (length > obs_len >= 2).
        obs_len: observed steps.
        dt: a fixed time step [s] instead of the recorded times (as in compute_stats).
    Returns:
        A :class:`Predictability`; NaN fields for an empty set.
    """
    length = tracklets.length
    if not 2 <= obs_len < length:
        raise DataError(f"obs_len must be in [2, {length - 1}] for {length}-step tracklets")
    stats = compute_stats(tracklets, dt=dt)
    n = len(tracklets)
    if n == 0:
        nan = float("nan")
        return Predictability(0, nan, nan, nan, 0, nan, nan, nan, nan, nan)
    if dt is not None:
        steps = np.full((n, length - 1), float(dt))
    else:
        steps = np.diff(tracklets.times, axis=1)
    pos = np.asarray(tracklets.positions, dtype=np.float64)
    disp = np.diff(pos, axis=1)  # (N, L-1, 2), step k = 1..L-1
    speed = np.linalg.norm(disp, axis=2) / steps
    last = disp[:, obs_len - 2]
    k = np.arange(1, length - obs_len + 1, dtype=np.float64)
    predicted = pos[:, obs_len - 1, None, :] + k[None, :, None] * last[:, None, :]
    error = np.linalg.norm(predicted - pos[:, obs_len:], axis=2)  # (N, L-o)
    per_tracklet = error.mean(axis=1)

    future_steps = steps[:, obs_len - 1 :]
    mean_future = (pos[:, -1] - pos[:, obs_len - 1]) / (length - obs_len)
    future_speed = np.linalg.norm(pos[:, -1] - pos[:, obs_len - 1], axis=1) / future_steps.sum(1)
    defined = (speed[:, obs_len - 2] >= STOP_SPEED) & (future_speed >= STOP_SPEED)
    turns = _angle_deg(last[defined], mean_future[defined])
    moving_pair = (speed[:, 1:] >= STOP_SPEED) & (speed[:, :-1] >= STOP_SPEED)
    heading = _angle_deg(disp[:, :-1], disp[:, 1:])[moving_pair]
    return Predictability(
        n_tracklets=n,
        cvm_ade=float(error.mean()),
        cvm_fde=float(error[:, -1].mean()),
        cvm_large_share=float(np.mean(per_tracklet > LARGE_ERROR)),
        n_turns=int(defined.sum()),
        turn_median=float(np.median(turns)) if turns.size else float("nan"),
        turn_p90=float(np.percentile(turns, 90)) if turns.size else float("nan"),
        heading_change_mean=float(heading.mean()) if heading.size else float("nan"),
        stop_share=float(np.mean(speed < STOP_SPEED)),
        acceleration_std=stats["acceleration_std"],
    )


def action_speeds(tracklets: TrackletSet, *, dt: float | None = None) -> dict[str, np.ndarray]:
    """Per action present, the speeds [m/s] of the steps carrying it: step k >= 1 of a
    tracklet has speed ``|p_k - p_{k-1}| / dt_k`` (the definition of :func:`compute_stats`,
    whose per-action ``speed_mean`` / ``speed_std`` are these samples' mean and std).
    Actions in ``ACTIONS`` order; steps without a label are left out."""
    steps = _time_steps(tracklets, dt)
    speed = np.linalg.norm(np.diff(tracklets.positions, axis=1), axis=2) / steps
    out: dict[str, np.ndarray] = {}
    for index, name in enumerate(ACTIONS):
        carries = tracklets.actions[:, 1:] == index
        if carries.any():
            out[name] = speed[carries]
    return out
