"""Safety metrics: collisions, surface distances to people, proxemic intrusions, near
misses, time to collision.

All distances are surface to surface: centre distance − ``robot_radius`` −
``people_radius`` [m] (negative when the discs overlap), only where a person is visible.
The minimum distances (``min_distance_to_human``, ``min_distance_by_*``) are taken at
every physics substep (``EpisodeLog.people_min_distances``), the resolution at which the
env detects contacts, so a negative minimum always comes with a contact; the per-state
metrics (mean minimum distance, intrusion ratios, near misses, time to collision) use the
recorded states.
"""

from __future__ import annotations

import math

import numpy as np

from thor_sim.data.vocab import ACTIONS, AGENT_CLASSES
from thor_sim.metrics.episode import (
    INTIMATE_DISTANCE,
    NEAR_MISS_DISTANCE,
    PERSONAL_DISTANCE,
    STATIONARY_SPEED,
    EpisodeLog,
    per_log_cache,
)
from thor_sim.metrics.registry import register_metric


@per_log_cache
def visible(log: EpisodeLog) -> np.ndarray:
    """(T, P) bool, person p visible at state t."""
    return np.isfinite(log.people_positions[..., 0])


@per_log_cache
def surface_distances(log: EpisodeLog) -> np.ndarray:
    """(T, P) robot–person surface distance [m]; NaN where the person is not visible."""
    offset = log.people_positions - log.robot_positions[:, None, :]
    return np.hypot(offset[..., 0], offset[..., 1]) - (log.robot_radius + log.people_radius)


@per_log_cache
def step_min_distance(log: EpisodeLog) -> np.ndarray:
    """(T,) minimum surface distance [m] over the visible people; NaN where none is visible."""
    if log.n_people == 0:
        return np.full(log.n_steps, np.nan)
    mins = np.where(visible(log), surface_distances(log), np.inf).min(axis=1)
    return np.where(np.isfinite(mins), mins, np.nan)


@per_log_cache
def substep_min_distances(log: EpisodeLog) -> np.ndarray:
    """(T, P) minimum surface distance [m] over the physics substeps of each policy step
    (the recorded states when the log has no substep distances); NaN where not visible."""
    if log.people_min_distances is not None:
        return log.people_min_distances
    return np.where(visible(log), surface_distances(log), np.nan)


@per_log_cache
def _human_events(log: EpisodeLog) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Steps, persons and robot speeds [m/s] of the human collisions, each (E,)
    (read-only: shared by the metrics of the log)."""
    events = [e for e in log.collisions if e.kind == "human"]
    out = (
        np.array([e.step for e in events], dtype=np.int64),
        np.array([e.person for e in events], dtype=np.int64),
        np.array([e.robot_speed for e in events], dtype=np.float64),
    )
    for a in out:
        a.setflags(write=False)
    return out


@register_metric(
    "collision", kind="binary", label="collision", bounds=(0.0, 1.0), headline=1, paired=1
)
def collision(log: EpisodeLog) -> bool:
    """True when the robot touched a person or a static obstacle at least once."""
    return len(log.collisions) > 0


@register_metric(
    "n_collisions_human", kind="continuous", label="person contacts", bounds=(0.0, math.inf)
)
def n_collisions_human(log: EpisodeLog) -> int:
    """Number of robot–person collision events."""
    return sum(e.kind == "human" for e in log.collisions)


@register_metric(
    "n_collisions_static", kind="continuous", label="static contacts", bounds=(0.0, math.inf)
)
def n_collisions_static(log: EpisodeLog) -> int:
    """Number of robot–static-obstacle collision events."""
    return sum(e.kind == "static" for e in log.collisions)


@register_metric(
    "n_collisions_robot_stationary",
    kind="continuous",
    label="contacts with the robot standing",
    bounds=(0.0, math.inf),
)
def n_collisions_robot_stationary(
    log: EpisodeLog, *, stationary_speed: float = STATIONARY_SPEED
) -> int:
    """Human collisions with the robot slower than ``stationary_speed`` [m/s] at contact:
    a replayed person (who does not react) walked into a standing robot."""
    _, _, speeds = _human_events(log)
    return int(np.count_nonzero(speeds < stationary_speed))


@register_metric(
    "time_to_first_collision",
    kind="continuous",
    unit="s",
    label="time to first collision",
    bounds=(0.0, math.inf),
)
def time_to_first_collision(log: EpisodeLog) -> float | None:
    """Earliest collision time [s] (human or static); None without collisions."""
    return min((e.time for e in log.collisions), default=None)


@register_metric(
    "min_distance_to_human", kind="continuous", unit="m", label="min distance", headline=3, paired=4
)
def min_distance_to_human(log: EpisodeLog) -> float | None:
    """Minimum surface distance [m] to any visible person over all physics substeps (see
    :func:`substep_min_distances`); None when no person is ever visible."""
    mins = substep_min_distances(log)
    return float(np.nanmin(mins)) if np.isfinite(mins).any() else None


@register_metric("mean_min_distance", kind="continuous", unit="m", label="mean min distance")
def mean_min_distance(log: EpisodeLog) -> float | None:
    """Mean over the states with someone visible of the per-state minimum surface
    distance [m]; None when no person is ever visible."""
    mins = step_min_distance(log)
    seen = np.isfinite(mins)
    return float(mins[seen].mean()) if seen.any() else None


def _intrusion_ratio(log: EpisodeLog, threshold: float) -> float:
    mins = step_min_distance(log)
    return float(np.count_nonzero(np.isfinite(mins) & (mins < threshold)) / log.n_steps)


@register_metric(
    "intrusion_ratio_intimate",
    kind="continuous",
    label="intimate intrusion",
    bounds=(0.0, 1.0),
    headline=4,
    paired=5,
)
def intrusion_ratio_intimate(log: EpisodeLog) -> float:
    """Fraction of ALL T recorded states whose minimum surface distance to a visible person
    is below ``INTIMATE_DISTANCE`` (0.45 m); states with nobody visible count as clear."""
    return _intrusion_ratio(log, INTIMATE_DISTANCE)


@register_metric(
    "intrusion_ratio_personal",
    kind="continuous",
    label="personal intrusion",
    bounds=(0.0, 1.0),
    headline=5,
    paired=6,
)
def intrusion_ratio_personal(log: EpisodeLog) -> float:
    """Fraction of ALL T recorded states whose minimum surface distance to a visible person
    is below ``PERSONAL_DISTANCE`` (1.2 m); states with nobody visible count as clear."""
    return _intrusion_ratio(log, PERSONAL_DISTANCE)


@register_metric("n_near_misses", kind="continuous", label="near misses", bounds=(0.0, math.inf))
def n_near_misses(log: EpisodeLog, *, near_miss_distance: float = NEAR_MISS_DISTANCE) -> int:
    """Number of close approaches that did not end in contact.

    For each person, a close interval is a maximal run of consecutive recorded states
    a..b at which the person is visible with surface distance < ``near_miss_distance``
    [m]. It is a near miss unless a human collision event with that person has a step in
    a..b+1 (a contact during a policy step that enters, stays in or leaves the run).
    """
    return len(_near_miss_runs(log, near_miss_distance)[0])


def _near_miss_runs(
    log: EpisodeLog, near_miss_distance: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Person, first state and first state after the run (each (N,)) of every near miss
    of :func:`n_near_misses`."""
    close = visible(log) & (surface_distances(log) < near_miss_distance)  # NaN compares False
    padded = np.zeros((log.n_people, log.n_steps + 2), dtype=np.int8)
    padded[:, 1:-1] = close.T
    change = np.diff(padded, axis=1)
    run_person, run_start = np.nonzero(change == 1)
    _, run_stop = np.nonzero(change == -1)  # first state after the run; same (p, t) order
    if len(run_start) == 0:
        return run_person, run_start, run_stop
    steps, persons, _ = _human_events(log)
    explained = (
        (persons[None, :] == run_person[:, None])
        & (steps[None, :] >= run_start[:, None])
        & (steps[None, :] <= run_stop[:, None])
    ).any(axis=1)
    return run_person[~explained], run_start[~explained], run_stop[~explained]


UNLABELLED: str = "unlabelled"
"""Breakdown key of events whose person had no action label at that state."""


def _count_by_action(log: EpisodeLog, steps: np.ndarray, persons: np.ndarray) -> dict[str, int]:
    """Action name → number of (state, person) events, by the person's action label at
    that state (:data:`UNLABELLED` when none); only names that occur."""
    counts: dict[str, int] = {}
    for t, p in zip(steps.tolist(), persons.tolist(), strict=True):
        a = int(log.people_actions[t, p])
        name = ACTIONS[a] if a >= 0 else UNLABELLED
        counts[name] = counts.get(name, 0) + 1
    return counts


@register_metric("collisions_by_action", kind="breakdown", label="contacts by action")
def collisions_by_action(log: EpisodeLog) -> dict[str, int]:
    """Action name → robot–person contacts, by the person's action at the state ending the
    policy step in which the contact began."""
    steps, persons, _ = _human_events(log)
    return _count_by_action(log, steps, persons)


@register_metric("near_misses_by_action", kind="breakdown", label="near misses by action")
def near_misses_by_action(
    log: EpisodeLog, *, near_miss_distance: float = NEAR_MISS_DISTANCE
) -> dict[str, int]:
    """Action name → near misses (see :func:`n_near_misses`), by the person's action at
    the closest recorded state of the close interval."""
    persons, starts, stops = _near_miss_runs(log, near_miss_distance)
    dist = surface_distances(log)
    closest = np.array(
        [a + int(np.argmin(dist[a:b, p])) for p, a, b in zip(persons, starts, stops, strict=True)],
        dtype=np.int64,
    )
    return _count_by_action(log, closest, persons)


def _dot2(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(N,) row dot products of (N, 2) ``a`` and ``b``, summed as ``np.einsum("ij,ij->i")``
    sums them (``a0 b0 + a1 b1``, accumulated from +0.0: a -0.0 sum is +0.0)."""
    out = a[:, 0] * b[:, 0]
    out += a[:, 1] * b[:, 1]
    out += 0.0
    return out


@register_metric("min_ttc", kind="continuous", unit="s", label="min TTC", bounds=(0.0, math.inf))
def min_ttc(log: EpisodeLog) -> float | None:
    """Minimum constant-velocity time to collision [s] over states and visible people
    whose velocity is known (NaN velocities are skipped).

    With relative position ``r = p_person - p_robot`` and velocity ``v = v_person -
    v_robot`` at a state, the time to collision is the smallest ``τ >= 0`` with
    ``‖r + v τ‖ = robot_radius + people_radius``: 0 when the discs already touch or
    overlap, ``(-r·v - sqrt((r·v)² - ‖v‖²(‖r‖² - R²))) / ‖v‖²`` when the pair approaches
    (``r·v < 0``) on a course that reaches contact, undefined otherwise. None when no pair
    at any state reaches contact.
    """
    velocities = log.people_velocities
    seen = visible(log) & np.isfinite(velocities[..., 0]) & np.isfinite(velocities[..., 1])
    if not seen.any():
        return None
    # The (state, person) cells in C order, as boolean indexing takes them (a flat take
    # is several times faster).
    # (The differences of the taken cells only: the same elements.)
    cells = np.flatnonzero(seen)
    states = cells // log.n_people
    rel_pos = log.people_positions.reshape(-1, 2).take(cells, 0)
    rel_pos -= log.robot_positions.take(states, 0)
    rel_vel = velocities.reshape(-1, 2).take(cells, 0)
    rel_vel -= log.robot_velocities.take(states, 0)
    combined = log.robot_radius + log.people_radius
    gap = _dot2(rel_pos, rel_pos) - combined**2  # > 0: apart
    closing = _dot2(rel_pos, rel_vel)  # < 0: approaching
    speed_sq = _dot2(rel_vel, rel_vel)
    disc = closing**2 - speed_sq * gap
    hits = (gap > 0) & (closing < 0) & (disc >= 0)
    ttc = np.full(len(gap), np.inf)
    ttc[gap <= 0] = 0.0
    ttc[hits] = (-closing[hits] - np.sqrt(disc[hits])) / speed_sq[hits]
    best = float(ttc.min())
    return best if np.isfinite(best) else None


def _min_by_label(log: EpisodeLog, labels: np.ndarray, names: tuple[str, ...]) -> dict[str, float]:
    """name → min surface distance [m] over the (step, person) cells with that label at the
    state ending the step (labels (T, P) int, negative = none), distances over the step's
    substeps; only labels that occur."""
    mins_tp = substep_min_distances(log)
    seen = np.isfinite(mins_tp) & (labels >= 0)
    label, dist = labels[seen], mins_tp[seen]
    mins = np.full(len(names), np.inf)
    np.minimum.at(mins, label, dist)
    present = np.bincount(label, minlength=len(names)) > 0
    return {names[i]: float(mins[i]) for i in np.flatnonzero(present)}


@register_metric(
    "min_distance_by_action", kind="breakdown", unit="m", label="min distance by action"
)
def min_distance_by_action(log: EpisodeLog) -> dict[str, float]:
    """Action name → minimum surface distance [m] to visible people performing that action
    (label at the state ending each policy step, distance over the step's substeps); only
    actions that occurred, unlabelled states skipped."""
    return _min_by_label(log, log.people_actions, ACTIONS)


@register_metric(
    "min_distance_by_agent_class", kind="breakdown", unit="m", label="min distance by agent class"
)
def min_distance_by_agent_class(log: EpisodeLog) -> dict[str, float]:
    """Agent class name → minimum surface distance [m] to visible people of that class;
    only classes of people who were visible at least once."""
    labels = np.broadcast_to(log.people_agent_class, (log.n_steps, log.n_people))
    return _min_by_label(log, labels, AGENT_CLASSES)
