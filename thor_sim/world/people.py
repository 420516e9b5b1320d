"""People sources: where the people of an episode are, the log replayed or simulated.

A replay world holds one :class:`PeopleSource`, chosen by its ``human_model`` name
(:data:`HUMAN_MODELS`, :func:`people_source`, the one place that knows the names) and read
by everything that needs people: the physics (its agent-major tables, decided ahead by
:meth:`PeopleSource.plan_until` before each segment is played), the env's observation
(:meth:`PeopleSource.visible`), the forecast inputs (:meth:`PeopleSource.history`) and
the episode log (:meth:`PeopleSource.record`, the episode's people states).

- ``replay``: :class:`LogPeople`, people follow the log exactly and do not react; every
  table is the recording index's own (shared, read-only).
- ``reactive``: :class:`~thor_sim.world.people_simulated.SimulatedPeople`, people make room
  for the robot (the social-force crowd of :mod:`thor_sim.world.reactive`); its tables start
  as a copy of the log at each reset.

Units: positions [m], velocities [m/s], times [s].
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Final, Protocol

if TYPE_CHECKING:  # the names stay importable without numba (the env config reads them)
    import numpy as np

    from thor_sim.world.index import HistoryBatch, RecordingIndex
    from thor_sim.world.reactive import RobotNow
    from thor_sim.world.static_map import StaticMap


class PeopleRecord(Protocol):
    """The people of one episode, for its log (valid after the next reset too)."""

    def states(self, g0: int, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """Positions (n, P, 2) [m] and velocities (n, P, 2) [m/s] at grid steps
        ``g0 .. g0 + n - 1`` (NaN where untracked), and the logged positions (n, P, 2)
        when they differ in kind from the positions (simulated people), else None."""
        ...


class PeopleSource(Protocol):
    """Where the people of one recording are in the current episode.

    Attributes (replaced, never rewritten, at :meth:`reset`):
        name: the source's ``human_model`` name.
        index: the recording's index.
        pos: (P, T, 2) positions [m] (NaN where untracked); ``seg_vel`` (P, T, 2) segment
            and ``sample_vel`` (P, T, 2) sample velocities [m/s] (the index's rule).
        pos_py, seg_vel_py: ``[k][row] -> (x, y)`` Python-float views for the physics.
    """

    name: str
    index: RecordingIndex
    pos: np.ndarray
    seg_vel: np.ndarray
    sample_vel: np.ndarray
    pos_py: list[list[tuple[float, float]]]
    seg_vel_py: list[list[tuple[float, float]]]

    def reset(self, k0: int) -> None:
        """Start an episode at sample ``k0``: everyone on the log."""
        ...

    def plan_until(self, last: int, robot: Callable[[], RobotNow | None]) -> bool:
        """Decide the people's samples up to ``last`` (``robot()``: the robot now, or None
        without one); True when the tables changed."""
        ...

    def history(self, batch: HistoryBatch, g: int) -> HistoryBatch:
        """The history windows at grid step ``g``: ``batch`` (the logged ones) itself when
        nobody in it differs from the log, else a new batch."""
        ...

    def visible(self, g: int) -> np.ndarray:
        """(M, 7) ``(row, x, y, vx, vy, class, action)`` of the people visible at grid
        step ``g`` (the grid tables' rows; backward-difference velocities)."""
        ...

    def record(self) -> PeopleRecord:
        """This episode's people, for the episode log (call after :meth:`reset`)."""
        ...


class LogPeople:
    """People who follow the log exactly (``human_model: replay``): every table and view
    is the recording index's own, nothing to decide."""

    name = "replay"

    def __init__(self, index: RecordingIndex) -> None:
        self.index = index
        self.pos = index.positions
        self.seg_vel = index.segment_velocities
        self.sample_vel = index.sample_velocities
        self.pos_py = index.positions_py
        self.seg_vel_py = index.segment_velocities_py

    def reset(self, k0: int) -> None:
        """Nothing to reset: the log is the same in every episode."""

    def plan_until(self, last: int, robot: Callable[[], RobotNow | None]) -> bool:
        """The log has decided every sample: never changes."""
        return False

    def history(self, batch: HistoryBatch, g: int) -> HistoryBatch:
        """The logged windows themselves."""
        return batch

    def visible(self, g: int) -> np.ndarray:
        """The grid tables' visible people at ``g`` (read-only)."""
        return self.index.grid.visible_arrays[g]

    def record(self) -> LogPeople:
        """The log is its own record (immutable)."""
        return self

    def states(self, g0: int, n: int) -> tuple[np.ndarray, np.ndarray, None]:
        """The logged states (:meth:`RecordingIndex.logged_states`); no separate log."""
        positions, velocities, _, _ = self.index.logged_states(g0, n)
        return positions, velocities, None


def _log_people(index: RecordingIndex, static_map: StaticMap, person_radius: float) -> LogPeople:
    """``replay``: the log (needs neither the layout nor the radius)."""
    return LogPeople(index)


def _simulated_people(
    index: RecordingIndex, static_map: StaticMap, person_radius: float
) -> PeopleSource:
    """``reactive``: the social-force crowd (its compiled model imported on demand)."""
    from thor_sim.world.people_simulated import SimulatedPeople

    return SimulatedPeople(index, static_map, person_radius)


_SOURCES: Final[dict[str, Callable[..., PeopleSource]]] = {
    "replay": _log_people,
    "reactive": _simulated_people,
}

HUMAN_MODELS: Final[tuple[str, ...]] = tuple(_SOURCES)
"""The people sources by name: ``replay`` (:class:`LogPeople`: people follow the log
exactly) and ``reactive`` (``SimulatedPeople``: they make room for the robot)."""


def people_source(
    human_model: str, index: RecordingIndex, static_map: StaticMap, person_radius: float
) -> PeopleSource:
    """The people source named ``human_model`` (one of :data:`HUMAN_MODELS`) for the
    recording of ``index`` in a layout (``static_map``) with people of ``person_radius``
    [m]. Raises ValueError naming the allowed names."""
    make = _SOURCES.get(human_model) if isinstance(human_model, str) else None
    if make is None:
        raise ValueError(f"human_model must be one of {list(HUMAN_MODELS)}, got {human_model!r}")
    return make(index, static_map, person_radius)
