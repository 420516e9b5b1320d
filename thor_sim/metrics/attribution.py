"""Collision attribution: who ran into whom at the first contact.

Every contact gets one of four kinds (:data:`ATTRIBUTIONS`):

- ``static``: the robot touched a shelf, wall or other static obstacle;
- ``robot_into_person``: at the first contact the robot moved faster than
  :data:`ROBOT_MOVING_SPEED` (0.1 m/s) and its velocity had a positive component towards
  the person (``v · (p_person - p_robot) > 0``);
- ``person_into_robot``: any other person contact: the robot stood (almost) still, moved
  away from or tangentially to the person, or a replayed person's log jumped onto it
  (the contact began in the substep in which the person appeared: entered the log, or
  came back from a tracking gap, on top of the robot; ``CollisionEvent.person_appeared``).
  Replayed people do not react, so these contacts are unavoidable for the robot;
- ``unknown``: a person contact recorded without the robot velocity or the positions.

``avoidable_collision`` is true when an episode has a static or robot-into-person contact.
"""

from __future__ import annotations

import math
from typing import Final, Literal

import numpy as np

from thor_sim.metrics.episode import CollisionEvent, EpisodeLog, per_log_cache
from thor_sim.metrics.registry import register_metric

Attribution = Literal["static", "robot_into_person", "person_into_robot", "unknown"]
ATTRIBUTIONS: Final[tuple[str, ...]] = (
    "static",
    "robot_into_person",
    "person_into_robot",
    "unknown",
)
ROBOT_MOVING_SPEED: Final[float] = 0.1
"""Robot speed above which a person contact can be the robot's doing [m/s]."""


def _vec2(value: object, name: str) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != (2,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be a finite (2,) vector, got {value!r}")
    return arr


def classify_contact(
    robot_velocity: np.ndarray | tuple[float, float],
    robot_position: np.ndarray | tuple[float, float],
    person_position: np.ndarray | tuple[float, float],
    *,
    moving_speed: float = ROBOT_MOVING_SPEED,
) -> Literal["robot_into_person", "person_into_robot"]:
    """Attribute one robot–person contact from the state at its first instant.

    Args:
        robot_velocity: (2,) robot velocity [m/s].
        robot_position: (2,) robot centre [m].
        person_position: (2,) person centre [m].
        moving_speed: robot speed that must be exceeded (strictly) [m/s].

    Returns:
        ``"robot_into_person"`` when ``‖v‖ > moving_speed`` and ``v · (p_person -
        p_robot) > 0``, else ``"person_into_robot"`` (also when the centres coincide).
    """
    v = _vec2(robot_velocity, "robot_velocity")
    towards = _vec2(person_position, "person_position") - _vec2(robot_position, "robot_position")
    if float(np.hypot(v[0], v[1])) > moving_speed and float(v @ towards) > 0.0:
        return "robot_into_person"
    return "person_into_robot"


def attribute(event: CollisionEvent, *, moving_speed: float = ROBOT_MOVING_SPEED) -> Attribution:
    """The :data:`ATTRIBUTIONS` kind of one recorded contact."""
    if event.kind == "static":
        return "static"
    if event.person_appeared:
        return "person_into_robot"
    if (
        event.robot_velocity is None
        or event.robot_position is None
        or event.person_position is None
    ):
        return "unknown"
    return classify_contact(
        event.robot_velocity, event.robot_position, event.person_position, moving_speed=moving_speed
    )


@per_log_cache
def _counts(log: EpisodeLog) -> tuple[int, ...]:
    """Contacts per kind, in :data:`ATTRIBUTIONS` order (computed once per log: four
    metrics read it)."""
    counts = dict.fromkeys(ATTRIBUTIONS, 0)
    for event in log.collisions:
        counts[attribute(event)] += 1
    return tuple(counts.values())


def attribution_counts(log: EpisodeLog) -> dict[str, int]:
    """Kind → number of contacts of the episode (every kind of :data:`ATTRIBUTIONS`)."""
    return dict(zip(ATTRIBUTIONS, _counts(log), strict=True))


@register_metric(
    "n_collisions_robot_into_person",
    kind="continuous",
    label="robot-into-person contacts",
    bounds=(0.0, math.inf),
)
def n_collisions_robot_into_person(log: EpisodeLog) -> int:
    """Person contacts the robot drove into (see :func:`classify_contact`)."""
    return attribution_counts(log)["robot_into_person"]


@register_metric(
    "n_collisions_person_into_robot",
    kind="continuous",
    label="person-into-robot contacts",
    bounds=(0.0, math.inf),
)
def n_collisions_person_into_robot(log: EpisodeLog) -> int:
    """Person contacts the robot did not drive into (unavoidable under replay)."""
    return attribution_counts(log)["person_into_robot"]


@register_metric(
    "n_collisions_unattributed",
    kind="continuous",
    label="unattributed contacts",
    bounds=(0.0, math.inf),
)
def n_collisions_unattributed(log: EpisodeLog) -> int:
    """Person contacts recorded without the data to attribute them."""
    return attribution_counts(log)["unknown"]


@register_metric(
    "avoidable_collision",
    kind="binary",
    label="avoidable collision",
    bounds=(0.0, 1.0),
    headline=2,
    paired=2,
)
def avoidable_collision(log: EpisodeLog) -> bool | None:
    """True when the episode has a static or a robot-into-person contact; None when it has
    none of those but an unattributed person contact (undecidable); else False."""
    counts = attribution_counts(log)
    if counts["static"] or counts["robot_into_person"]:
        return True
    return None if counts["unknown"] else False
