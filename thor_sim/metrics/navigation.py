"""Navigation metrics: outcome, time to goal, path length and efficiency, speed, jerk."""

from __future__ import annotations

import math

import numpy as np

from thor_sim.metrics.episode import EpisodeLog, per_log_cache
from thor_sim.metrics.registry import register_metric


def _row_norms(a: np.ndarray) -> np.ndarray:
    """(N,) Euclidean norms of the rows of (N, 2) ``a``: ``sqrt(a0² + a1²)``, the values
    ``np.linalg.norm(a, axis=1)`` gives, without its reduction over an axis of length 2."""
    return np.sqrt(a[:, 0] * a[:, 0] + a[:, 1] * a[:, 1])


@per_log_cache
def step_lengths(log: EpisodeLog) -> np.ndarray:
    """(T-1,) distance [m] the robot centre moved between consecutive recorded states."""
    return _row_norms(np.diff(log.robot_positions, axis=0))


@per_log_cache
def goal_step(log: EpisodeLog) -> int | None:
    """Index of the first recorded state with the robot centre within ``goal_radius`` of the
    goal, or None when the episode did not succeed."""
    if not log.success:
        return None
    return int(np.argmax(log.inside_goal()))  # EpisodeLog ensures one state is inside


@register_metric("success", kind="binary", label="success", bounds=(0.0, 1.0), headline=6, paired=3)
def success(log: EpisodeLog) -> bool:
    """True when the episode ended with the robot centre within ``goal_radius`` of the goal."""
    return log.success


@register_metric("timeout", kind="binary", label="timeout", bounds=(0.0, 1.0))
def timeout(log: EpisodeLog) -> bool:
    """True when the episode ended at its time limit."""
    return log.timeout


@register_metric(
    "time_to_goal",
    kind="continuous",
    unit="s",
    label="time to goal",
    bounds=(0.0, math.inf),
    headline=7,
    paired=7,
)
def time_to_goal(log: EpisodeLog) -> float | None:
    """Episode time [s] of the first recorded state within ``goal_radius`` of the goal;
    None unless the episode succeeded."""
    k = goal_step(log)
    return None if k is None else float(log.times[k])


@register_metric(
    "path_length", kind="continuous", unit="m", label="path length", bounds=(0.0, math.inf)
)
def path_length(log: EpisodeLog) -> float:
    """Length [m] of the robot's recorded trajectory: sum over consecutive states of
    ``‖p[t+1] - p[t]‖`` (0 for a single state)."""
    return float(step_lengths(log).sum())


@register_metric("path_efficiency", kind="continuous", label="path efficiency", bounds=(0.0, 1.0))
def path_efficiency(log: EpisodeLog) -> float | None:
    """Shortest possible path over path driven, in [0, 1]; None unless success.

    Shortest = ``max(0, ‖goal - p[0]‖ - goal_radius)`` (straight line from the start to
    the edge of the goal disc, obstacles ignored); driven = path length from state 0 to
    the first state within the goal disc (:func:`time_to_goal`). 1.0 when the robot starts
    inside the goal disc.
    """
    k = goal_step(log)
    if k is None:
        return None
    driven = float(step_lengths(log)[:k].sum())
    if driven == 0.0:
        return 1.0
    shortest = max(0.0, float(np.linalg.norm(log.goal - log.robot_positions[0])) - log.goal_radius)
    return min(1.0, shortest / driven)


@register_metric(
    "mean_speed", kind="continuous", unit="m/s", label="mean speed", bounds=(0.0, math.inf)
)
def mean_speed(log: EpisodeLog) -> float:
    """Mean over all T recorded states of the robot speed ``‖robot_velocities[t]‖`` [m/s]."""
    return float(_row_norms(log.robot_velocities).mean())


@register_metric("jerk", kind="continuous", unit="m/s³", label="jerk", bounds=(0.0, math.inf))
def jerk(log: EpisodeLog) -> float | None:
    """Mean absolute jerk [m/s³]: mean over t of ``‖Δ³p[t]‖ / dt³``, the third forward
    difference of the robot positions; None with fewer than 4 recorded states."""
    if log.n_steps < 4:
        return None
    third = np.diff(log.robot_positions, n=3, axis=0) / log.dt**3
    return float(_row_norms(third).mean())
