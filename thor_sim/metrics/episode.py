"""What one episode records for the metrics: :class:`EpisodeLog`, its collisions and forecasts.

Index convention: the log holds T recorded states at the policy step ``dt``; state 0 is
the reset state (t = 0) and state k the state after policy step k (t = k·dt). A forecast
made at state ``s`` predicts the people's positions at states ``s+1 .. s+H``. A
:class:`CollisionEvent` with ``step = k`` happened during policy step k, i.e. between
states k-1 and k (``time`` is the contact time itself).

The log does not copy its arrays; do not mutate them after building it (metrics cache
derived quantities per log).
"""

from __future__ import annotations

import functools
import weakref
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Final, Literal, TypeVar

import numpy as np

from thor_sim.data.vocab import ACTIONS, AGENT_CLASSES, NO_ACTION

INTIMATE_DISTANCE: Final[float] = 0.45
"""Intimate-space radius, surface to surface [m] (Hall's proxemics)."""
PERSONAL_DISTANCE: Final[float] = 1.2
"""Personal-space radius, surface to surface [m]."""
NEAR_MISS_DISTANCE: Final[float] = 0.2
"""Default surface distance below which a robot–person approach is a near miss [m]."""
STATIONARY_SPEED: Final[float] = 0.05
"""Default robot speed below which the robot counts as standing still [m/s]."""

CollisionKind = Literal["human", "static"]
_KINDS: Final[tuple[str, ...]] = ("human", "static")


def _array(value: Any, name: str, shape: tuple[int | None, ...], dtype: type) -> np.ndarray:
    """``value`` as a read-only array view of ``dtype`` with the given shape (None: any)."""
    try:
        arr = np.asarray(value, dtype=dtype)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: cannot convert to a {dtype.__name__} array: {exc}") from None
    if arr.ndim != len(shape) or any(
        e is not None and e != a for e, a in zip(shape, arr.shape, strict=True)
    ):
        want = "(" + ", ".join("*" if e is None else str(e) for e in shape) + ")"
        raise ValueError(f"{name} has shape {arr.shape}, expected {want}")
    arr = arr.view()
    arr.setflags(write=False)
    return arr


def _finite(arr: np.ndarray, name: str) -> None:
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite (no NaN/inf)")


def _non_negative(value: float, name: str) -> float:
    value = float(value)
    if not (np.isfinite(value) and value >= 0.0):
        raise ValueError(f"{name} must be a finite number >= 0, got {value}")
    return value


@dataclass(frozen=True)
class CollisionEvent:
    """One contact of the robot with a person or a static obstacle.

    Attributes:
        step: policy step during which the contact began (between states step-1 and step).
        time: episode time of the contact [s].
        kind: ``"human"`` or ``"static"``.
        person: index of the person (axis P of the log); -1 for a static obstacle.
        robot_speed: robot speed at the contact [m/s].
        robot_velocity: (2,) robot velocity at the first contact [m/s], or None (unknown).
        robot_position: (2,) robot centre at the first contact [m], or None.
        person_position: (2,) the person's position at the first contact [m], or None
            (always None for static contacts). Without all three a person contact is
            attributed ``"unknown"`` (see :mod:`thor_sim.metrics.attribution`).
        person_appeared: the contact began as the person appeared (entered the log or
            came back from a tracking gap) on the robot: ``"person_into_robot"``.
    """

    step: int
    time: float
    kind: CollisionKind
    person: int
    robot_speed: float
    robot_velocity: tuple[float, float] | None = None
    robot_position: tuple[float, float] | None = None
    person_position: tuple[float, float] | None = None
    person_appeared: bool = False

    def __post_init__(self) -> None:
        if self.kind not in _KINDS:
            raise ValueError(f"CollisionEvent.kind must be one of {_KINDS}, got {self.kind!r}")
        if int(self.step) != self.step or self.step < 0:
            raise ValueError(f"CollisionEvent.step must be an int >= 0, got {self.step!r}")
        if self.kind == "human" and self.person < 0:
            raise ValueError(f"human CollisionEvent needs a person index >= 0, got {self.person}")
        if self.kind == "static" and self.person != -1:
            raise ValueError(f"static CollisionEvent must have person -1, got {self.person}")
        if not np.isfinite(self.time):
            raise ValueError(f"CollisionEvent.time must be finite, got {self.time}")
        speed = _non_negative(self.robot_speed, "CollisionEvent.robot_speed")
        for name, value in (
            ("step", int(self.step)),
            ("time", float(self.time)),
            ("person", int(self.person)),
            ("robot_speed", speed),
        ):
            object.__setattr__(self, name, value)
        for name in ("robot_velocity", "robot_position", "person_position"):
            vec = getattr(self, name)
            if vec is None:
                continue
            arr = _array(vec, f"CollisionEvent.{name}", (2,), np.float64)
            _finite(arr, f"CollisionEvent.{name}")
            object.__setattr__(self, name, (float(arr[0]), float(arr[1])))
        if self.kind == "static" and self.person_position is not None:
            raise ValueError("static CollisionEvent must have person_position None")
        if not isinstance(self.person_appeared, bool):
            raise ValueError(
                f"CollisionEvent.person_appeared must be a bool, got {self.person_appeared!r}"
            )
        if self.kind == "static" and self.person_appeared:
            raise ValueError("static CollisionEvent must have person_appeared False")


@dataclass(frozen=True, eq=False)
class ForecastLog:
    """All forecasts made during an episode, stacked along F.

    Attributes:
        step: (F,) int, state index at which each forecast was made.
        person: (F,) int, index of the forecast person (axis P of the log).
        positions: (F, H, 2) [m], predicted positions at states step+1 .. step+H.
        action_probs: (F, H, A) predicted action probabilities over the A = 14 global
            ``ACTIONS``, or None when the predictor forecasts no actions.
    """

    step: np.ndarray
    person: np.ndarray
    positions: np.ndarray
    action_probs: np.ndarray | None = None

    def __post_init__(self) -> None:
        positions = _array(self.positions, "ForecastLog.positions", (None, None, 2), np.float64)
        n, horizon = positions.shape[:2]
        if horizon < 1:
            raise ValueError("ForecastLog.positions needs a horizon H >= 1")
        _finite(positions, "ForecastLog.positions")
        object.__setattr__(self, "positions", positions)
        for name in ("step", "person"):
            object.__setattr__(
                self, name, _array(getattr(self, name), f"ForecastLog.{name}", (n,), np.int64)
            )
        if self.action_probs is not None:
            probs = _array(
                self.action_probs,
                "ForecastLog.action_probs",
                (n, horizon, len(ACTIONS)),
                np.float64,
            )
            _finite(probs, "ForecastLog.action_probs")
            object.__setattr__(self, "action_probs", probs)

    @property
    def n_forecasts(self) -> int:
        return len(self.step)

    @property
    def horizon(self) -> int:
        return self.positions.shape[1]

    @staticmethod
    def concatenate(parts: Sequence[ForecastLog]) -> ForecastLog:
        """Join forecast logs of one horizon (all with action probabilities, or none)."""
        if not parts:
            raise ValueError("ForecastLog.concatenate needs at least one part")
        if len({p.horizon for p in parts}) > 1:
            raise ValueError(f"cannot join horizons {sorted({p.horizon for p in parts})}")
        with_probs = {p.action_probs is not None for p in parts}
        if len(with_probs) > 1:
            raise ValueError("cannot join forecast logs with and without action_probs")
        return ForecastLog(
            step=np.concatenate([p.step for p in parts]),
            person=np.concatenate([p.person for p in parts]),
            positions=np.concatenate([p.positions for p in parts]),
            action_probs=(
                np.concatenate([p.action_probs for p in parts])  # type: ignore[misc]
                if with_probs == {True}
                else None
            ),
        )


@dataclass(frozen=True, eq=False)
class EpisodeLog:
    """Everything recorded during one episode, at the policy step ``dt``.

    Attributes:
        dt: policy step [s].
        times: (T,) episode time of each recorded state [s], spaced by ``dt``.
        robot_positions: (T, 2) robot centre [m].
        robot_velocities: (T, 2) robot velocity [m/s].
        robot_radius: [m].
        goal: (2,) goal position [m].
        goal_radius: success radius around the goal for the robot centre [m].
        people_positions: (T, P, 2) [m], NaN where person p is not visible.
        people_velocities: (T, P, 2) [m/s]; NaN where unknown (not visible, or no previous
            sample to difference against); ignored where the person is not visible.
        people_radius: [m].
        people_actions: (T, P) int, global ``ACTIONS`` index or ``NO_ACTION`` (-1).
        people_agent_class: (P,) int, global ``AGENT_CLASSES`` index.
        collisions: contacts in time order of recording.
        success: the episode ended with the robot at the goal.
        timeout: the episode ended at the time limit.
        forecasts: all forecasts made, or None when no predictor ran.
        people_min_distances: (T, P) [m] or None: the minimum robot-person surface distance
            over the physics substeps of the policy step ending at each state (state 0: the
            reset instant), NaN where the person was not visible at any of them. None: the
            distances at the recorded states stand in (a log built without the physics).
        people_logged_positions: (T, P, 2) [m] or None: the people's logged positions when
            they were simulated (``human_model: reactive``; then ``people_positions`` are
            the simulated ones), NaN exactly where ``people_positions`` is. None: the
            people followed the log (``people_positions`` are the logged ones).
        n_forecasts_expected: forecasts asked of the predictor (one per person with
            enough history per state), or None when unknown (a log built without the env).
        people_interpolated: (T, P) bool or None: True where ``people_positions`` is filled
            in a short tracking gap (interpolated, not recorded: no ground truth for the
            prediction metrics); None: nothing was filled.
        n_forecasts_implausible: of them, forecasts implying a step speed or a position
            no person reaches (``predictors.contract``), or None when unknown.
    """

    dt: float
    times: np.ndarray
    robot_positions: np.ndarray
    robot_velocities: np.ndarray
    robot_radius: float
    goal: np.ndarray
    goal_radius: float
    people_positions: np.ndarray
    people_velocities: np.ndarray
    people_radius: float
    people_actions: np.ndarray
    people_agent_class: np.ndarray
    collisions: tuple[CollisionEvent, ...]
    success: bool
    timeout: bool
    forecasts: ForecastLog | None = None
    people_min_distances: np.ndarray | None = None
    people_logged_positions: np.ndarray | None = None
    n_forecasts_expected: int | None = None
    n_forecasts_implausible: int | None = None
    people_interpolated: np.ndarray | None = None

    def __post_init__(self) -> None:
        dt = float(self.dt)
        if not (np.isfinite(dt) and dt > 0):
            raise ValueError(f"EpisodeLog.dt must be a finite number > 0, got {self.dt}")
        object.__setattr__(self, "dt", dt)
        times = _array(self.times, "EpisodeLog.times", (None,), np.float64)
        n_steps = len(times)
        if n_steps < 1:
            raise ValueError("EpisodeLog.times needs at least one recorded state")
        _finite(times, "EpisodeLog.times")
        # (= not np.allclose(np.diff(times), dt, rtol=0.0, atol=1e-6): the times are finite)
        if n_steps > 1 and not np.all(np.abs(np.diff(times) - dt) <= 1e-6):
            raise ValueError(f"EpisodeLog.times must be spaced by dt = {dt} s")
        object.__setattr__(self, "times", times)
        for name in ("robot_positions", "robot_velocities"):
            arr = _array(getattr(self, name), f"EpisodeLog.{name}", (n_steps, 2), np.float64)
            _finite(arr, f"EpisodeLog.{name}")
            object.__setattr__(self, name, arr)
        goal = _array(self.goal, "EpisodeLog.goal", (2,), np.float64)
        _finite(goal, "EpisodeLog.goal")
        object.__setattr__(self, "goal", goal)
        for name in ("robot_radius", "goal_radius", "people_radius"):
            object.__setattr__(self, name, _non_negative(getattr(self, name), f"EpisodeLog.{name}"))

        positions = _array(
            self.people_positions, "EpisodeLog.people_positions", (n_steps, None, 2), np.float64
        )
        n_people = positions.shape[1]
        if np.any(np.isinf(positions)):
            raise ValueError("EpisodeLog.people_positions must be finite or NaN (not visible)")
        finite = np.isfinite(positions)
        if np.any(finite[..., 0] != finite[..., 1]):
            raise ValueError("EpisodeLog.people_positions: x and y must be NaN together")
        velocities = _array(
            self.people_velocities,
            "EpisodeLog.people_velocities",
            (n_steps, n_people, 2),
            np.float64,
        )
        if np.any(np.isinf(velocities)):
            raise ValueError("EpisodeLog.people_velocities must be finite or NaN (unknown)")
        actions = _array(
            self.people_actions, "EpisodeLog.people_actions", (n_steps, n_people), np.int64
        )
        if actions.size and (actions.min() < NO_ACTION or actions.max() >= len(ACTIONS)):
            raise ValueError(
                f"EpisodeLog.people_actions must hold ACTIONS indices 0..{len(ACTIONS) - 1} "
                f"or NO_ACTION ({NO_ACTION})"
            )
        classes = _array(
            self.people_agent_class, "EpisodeLog.people_agent_class", (n_people,), np.int64
        )
        if classes.size and (classes.min() < 0 or classes.max() >= len(AGENT_CLASSES)):
            raise ValueError(
                f"EpisodeLog.people_agent_class must hold AGENT_CLASSES indices "
                f"0..{len(AGENT_CLASSES) - 1}"
            )
        for name, arr in (
            ("people_positions", positions),
            ("people_velocities", velocities),
            ("people_actions", actions),
            ("people_agent_class", classes),
        ):
            object.__setattr__(self, name, arr)

        if self.people_min_distances is not None:
            mins = _array(
                self.people_min_distances,
                "EpisodeLog.people_min_distances",
                (n_steps, n_people),
                np.float64,
            )
            if np.any(np.isinf(mins)):
                raise ValueError("EpisodeLog.people_min_distances must be finite or NaN")
            object.__setattr__(self, "people_min_distances", mins)
        if self.people_logged_positions is not None:
            logged = _array(
                self.people_logged_positions,
                "EpisodeLog.people_logged_positions",
                (n_steps, n_people, 2),
                np.float64,
            )
            if np.any(np.isinf(logged)) or np.any(np.isnan(logged) != np.isnan(positions)):
                raise ValueError(
                    "EpisodeLog.people_logged_positions must be finite exactly where "
                    "people_positions is (NaN elsewhere)"
                )
            object.__setattr__(self, "people_logged_positions", logged)
        if self.people_interpolated is not None:
            filled = _array(
                self.people_interpolated,
                "EpisodeLog.people_interpolated",
                (n_steps, n_people),
                np.bool_,
            )
            object.__setattr__(self, "people_interpolated", filled)

        collisions = tuple(self.collisions)
        for i, event in enumerate(collisions):
            if not isinstance(event, CollisionEvent):
                raise ValueError(f"EpisodeLog.collisions[{i}] is not a CollisionEvent")
            if event.step >= n_steps:
                raise ValueError(
                    f"EpisodeLog.collisions[{i}].step = {event.step} is outside 0..{n_steps - 1}"
                )
            if event.person >= n_people:
                raise ValueError(
                    f"EpisodeLog.collisions[{i}].person = {event.person} is outside "
                    f"0..{n_people - 1}"
                )
        object.__setattr__(self, "collisions", collisions)
        for name in ("success", "timeout"):
            if not isinstance(getattr(self, name), bool | np.bool_):
                raise ValueError(f"EpisodeLog.{name} must be a bool")
            object.__setattr__(self, name, bool(getattr(self, name)))
        if self.success and self.timeout:
            raise ValueError("EpisodeLog cannot end both with success and timeout")
        if self.success and not self.inside_goal().any():
            raise ValueError(
                "EpisodeLog.success is True but no recorded robot position lies within "
                f"goal_radius = {self.goal_radius} m of the goal"
            )

        if self.forecasts is not None:
            if not isinstance(self.forecasts, ForecastLog):
                raise ValueError("EpisodeLog.forecasts must be a ForecastLog or None")
            fc = self.forecasts
            if fc.n_forecasts and (fc.step.min() < 0 or fc.step.max() >= n_steps):
                raise ValueError(f"ForecastLog.step must lie in 0..{n_steps - 1}")
            if fc.n_forecasts and (fc.person.min() < 0 or fc.person.max() >= n_people):
                raise ValueError(f"ForecastLog.person must lie in 0..{n_people - 1}")

    @property
    def n_steps(self) -> int:
        """Number of recorded states T."""
        return len(self.times)

    @property
    def n_people(self) -> int:
        """Number of people P."""
        return self.people_positions.shape[1]

    def inside_goal(self) -> np.ndarray:
        """(T,) bool, robot centre within ``goal_radius`` of the goal at each state."""
        offset = self.goal - self.robot_positions
        return np.hypot(offset[:, 0], offset[:, 1]) <= self.goal_radius


_T = TypeVar("_T")


def per_log_cache(fn: Callable[[EpisodeLog], _T]) -> Callable[[EpisodeLog], _T]:
    """Memoise a derived quantity of a log (kept while the log lives; logs are immutable)."""
    cache: weakref.WeakKeyDictionary[EpisodeLog, _T] = weakref.WeakKeyDictionary()

    @functools.wraps(fn)
    def wrapper(log: EpisodeLog) -> _T:
        try:
            return cache[log]
        except KeyError:
            value = cache[log] = fn(log)
            if isinstance(value, np.ndarray):
                value.setflags(write=False)  # shared by every metric of this log
            return value

    return wrapper
