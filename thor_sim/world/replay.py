"""Replay a :class:`~thor_sim.data.model.Recording` in a pymunk space built from a layout.

People are KINEMATIC circles that follow the positions of the world's people source
(:mod:`thor_sim.world.people`: the log, or simulated people who react), linearly
interpolated between the samples at the physics rate. A person is visible at time ``t`` when ``t``
falls on a valid sample, or strictly between two valid samples; bodies are added to the
space when a person becomes visible and removed when they disappear. An optional DYNAMIC
robot (a circle) is velocity-commanded and collides with people and static geometry.

Robot contacts and robot-person distances are measured at the end of every physics
substep, after the people's bodies are synchronised with the log (so a person appearing
on top of the robot is a contact at once): a person contact begins when the surface
distance (centre distance - both radii) becomes negative, so a negative minimum distance
always comes with a contact. Static contacts come from pymunk's collision callbacks. The
robot centre can never leave the walled area: should it cross a wall (pushed by a person
whose log jumps), it is put back inside and a static contact is counted.

Units: positions [m], velocities [m/s], angles [rad], times [s] on the recording clock.
"""

from __future__ import annotations

import logging
import math
from bisect import bisect_right
from collections.abc import Sequence
from typing import Any

import numpy as np
import pymunk

from thor_sim.data.model import Recording
from thor_sim.world.gap_fill import gap_filled_index
from thor_sim.world.index import OUTSIDE, TIME_EPS, lerp
from thor_sim.world.layout import Layout
from thor_sim.world.people import LogPeople, PeopleSource, people_source
from thor_sim.world.people_state import PeopleState, PeopleStateMixin
from thor_sim.world.reactive import RobotNow
from thor_sim.world.replay_log_advance import LogAdvanceMixin
from thor_sim.world.replay_robot import ContactEvent, RobotMixin
from thor_sim.world.space import (
    CAT_HUMAN,
    CAT_ROBOT,
    CAT_STATIC,
    COLLISION_HUMAN,
    COLLISION_ROBOT,
    COLLISION_SLOP,
    COLLISION_STATIC,
    STATIC_FILTER,
    WALL_THICKNESS,
    body_handle,
    get_position,
    get_velocity,
    person_body,
    set_position,
    set_velocity,
    static_parts,
    static_space,
    step_space,
    vector_view,
)
from thor_sim.world.static_map import static_map

__all__ = [
    "CAT_HUMAN",
    "CAT_ROBOT",
    "CAT_STATIC",
    "COLLISION_HUMAN",
    "COLLISION_ROBOT",
    "COLLISION_SLOP",
    "COLLISION_STATIC",
    "STATIC_FILTER",
    "WALL_THICKNESS",
    "ContactEvent",
    "PeopleState",
    "ReplayWorld",
    "person_body",
    "static_parts",
    "static_space",
]

logger = logging.getLogger(__name__)


class ReplayWorld(RobotMixin, PeopleStateMixin, LogAdvanceMixin):
    """A pymunk space from a :class:`Layout` with the people of a :class:`Recording` replayed.

    Arguments:
        layout: walls (``bounds``) and obstacle polygons become static shapes (CAT_STATIC).
        recording: the people to replay; positions (P, T, 2) [m] on ``recording.times``.
        physics_dt: longest physics substep [s]; ``advance(d)`` takes ``ceil(d / physics_dt)``
            equal substeps.
        person_radius: radius of each person's circle [m].
        human_model: the people source's name (:data:`thor_sim.world.people.HUMAN_MODELS`):
            ``replay`` (people follow the log exactly) or ``reactive`` (people make room
            for the robot); the source (:attr:`people`) holds the tables the physics and
            the env read.
        gap_fill: tracking gaps up to this span [s] filled by linear interpolation
            (:mod:`thor_sim.world.gap_fill`; 0 = none); :attr:`index` is then the filled one.

    The world starts at the recording's first sample. :meth:`reset` builds a fresh space
    (so a replay after a reset is bit-identical to one in a new world) and removes the
    robot. The time grid may be irregular (e.g. raw 100 Hz tracks); one bisection per
    substep locates the bracketing samples for all people at once.
    """

    def __init__(
        self,
        layout: Layout,
        recording: Recording,
        *,
        physics_dt: float = 0.1,
        person_radius: float = 0.27,
        human_model: str = "replay",
        gap_fill: float = 0.0,
    ) -> None:
        if not (physics_dt > 0 and math.isfinite(physics_dt)):
            raise ValueError(f"physics_dt must be a positive number of seconds, got {physics_dt}")
        if not (person_radius > 0 and math.isfinite(person_radius)):
            raise ValueError(f"person_radius must be a positive length in m, got {person_radius}")
        if recording.n_steps < 2:
            raise ValueError(
                f"recording {recording.name!r} has {recording.n_steps} samples; replay needs at least 2"
            )
        self.layout = layout
        self.recording = recording
        self.physics_dt = float(physics_dt)
        self.person_radius = float(person_radius)
        self._static_parts = static_parts(layout)
        self.static_map = static_map(layout)
        self.index = index = gap_filled_index(recording, float(gap_fill))
        # Aliases of the per-recording index read on every substep.
        self._times_list = index.times_list
        self._dts_list = index.dts_list
        self._n_steps = index.n_steps
        self._pos = index.positions
        self._pos_py = index.positions_py
        self._seg_vel_py = index.segment_velocities_py
        self._visible_rows = index.visible_rows
        self._sample_vel = index.sample_velocities
        self._seg_vel = index.segment_velocities
        self.people: PeopleSource = people_source(
            human_model, index, self.static_map, self.person_radius
        )
        """Where the people are: the log or the simulated people (chosen by name)."""
        # Bound once (called every substep); None for the log, which decides nothing.
        self._plan_until = None if isinstance(self.people, LogPeople) else self.people.plan_until
        self._measure_now = False
        """Measure at every substep's end instead of once per :meth:`advance` (the same
        distances and contacts in one compiled call; flushed before the rows or tables
        change, so also with people who plan): the reference, for tests."""
        # The setters read their vectors straight from the people source's (P, T, 2)
        # arrays (item row * T + k of each view; made again at each reset).
        self._vectors: tuple[Any, Any] | None = None
        self._inline = True
        """Log people with a robot: substeps inline (:mod:`thor_sim.world.replay_log_advance`);
        False: each through ``_substep`` (the reference, for tests)."""
        self._robot_probe = self._robot_now
        self.space: pymunk.Space
        self.time = float(recording.times[0])
        self._code = 0
        self._alpha = 0.0
        xmin, ymin, xmax, ymax = (float(v) for v in layout.bounds)
        self._bounds = (xmin, ymin, xmax, ymax)
        self._init_robot(recording.n_agents)
        self.n_wall_clamps = 0
        """Times the robot centre was put back inside the walls (should stay 0)."""
        self._state_cache: dict[int, tuple[Any, ...]] = {}
        self._next_space: tuple[Any, ...] | None = None  # built ahead by prepare_space
        self.reset(self.time)
        logger.debug(
            "replay world %r on %r: %d static parts, %d people, %d samples",
            recording.name,
            layout.name,
            len(self._static_parts),
            recording.n_agents,
            recording.n_steps,
        )

    # ------------------------------------------------------------------ time grid
    def _locate(self, t: float) -> tuple[int, float]:
        """Location code of time ``t`` (2k on sample k, 2k+1 inside segment k, -1 outside) and alpha."""
        times = self._times_list
        k = bisect_right(times, t + TIME_EPS) - 1
        if k < 0:
            return OUTSIDE, 0.0
        if t - times[k] <= TIME_EPS:
            return 2 * k, 0.0
        if k >= self._n_steps - 1:
            return OUTSIDE, 0.0
        return 2 * k + 1, (t - times[k]) / self._dts_list[k]

    def _positions_at(self, code: int, alpha: float) -> np.ndarray:
        """(P, 2) logged positions at a location (NaN where not visible)."""
        if code == OUTSIDE:
            return np.full((self.recording.n_agents, 2), np.nan)
        k = code // 2
        if code % 2 == 0:
            return self._pos[:, k]
        return lerp(self._pos[:, k], self._pos[:, k + 1], alpha)

    def _visible(self, code: int) -> tuple[int, ...]:
        return () if code == OUTSIDE else self._visible_rows[code]

    # ------------------------------------------------------------------ space
    def prepare_space(self) -> None:
        """Build now the fresh space the next :meth:`reset` installs (a vectorised env
        calls this while it waits for actions); no-op when one is waiting."""
        if self._next_space is None:
            self._next_space = self._new_space()

    def _new_space(self) -> tuple[Any, ...]:
        """A fresh space with the static geometry and the contact handlers, and a body
        and circle per recording row (not in the space yet)."""
        space = static_space(self._static_parts)
        bodies: list[pymunk.Body] = []
        shapes: list[pymunk.Circle] = []
        row_of_shape: dict[pymunk.Shape, int] = {}
        for row in range(self.recording.n_agents):
            body, shape = person_body(self.person_radius)
            bodies.append(body)
            shapes.append(shape)
            row_of_shape[shape] = row
        handles = [body_handle(body) for body in bodies]
        space.on_collision(
            COLLISION_ROBOT,
            COLLISION_HUMAN,
            begin=self._on_human_contact,
            separate=self._on_separate,
        )
        space.on_collision(
            COLLISION_ROBOT,
            COLLISION_STATIC,
            begin=self._on_static_contact,
            separate=self._on_static_separate,
        )
        return space, bodies, shapes, row_of_shape, handles

    def _build_space(self) -> None:
        built = self._next_space if self._next_space is not None else self._new_space()
        self._next_space = None
        self.space, self._bodies, self._shapes, self._row_of_shape, self._handles = built

    def _sync_bodies(self, target: tuple[int, ...], positions: np.ndarray) -> None:
        """Add/remove person bodies so exactly ``target`` rows are in the space."""
        if target == self._present:
            return
        self._flush_measurements()  # the substeps noted so far saw the rows present now
        present, wanted = set(self._present), set(target)
        for row in sorted(present - wanted):
            self.space.remove(self._bodies[row], self._shapes[row])
        for row in sorted(wanted - present):
            handle = self._handles[row]
            set_position(handle, (float(positions[row, 0]), float(positions[row, 1])))
            set_velocity(handle, (0.0, 0.0))
            self.space.add(self._bodies[row], self._shapes[row])
        self._present = target
        self._present_rows = np.array(target, dtype=np.int64)
        self._body_segment = None  # velocities must be set again

    # ------------------------------------------------------------------ public API
    def reset(self, time: float) -> None:
        """Build a fresh space with the people at their logged positions at ``time`` [s].

        Removes the robot and clears pending contacts. Raises ValueError when ``time`` is
        outside the recording.
        """
        t0, t1 = self._times_list[0], self._times_list[-1]
        if not (t0 - TIME_EPS <= time <= t1 + TIME_EPS):
            raise ValueError(
                f"reset time {time} s is outside recording {self.recording.name!r} [{t0}, {t1}] s"
            )
        self._build_space()
        self._init_robot(self.recording.n_agents)
        self._present: tuple[int, ...] = ()
        self._present_rows = np.zeros(0, dtype=np.int64)  # the same rows, for kernels
        self._entered: frozenset[int] = frozenset()  # rows that appeared in the last substep
        self._body_segment: int | None = None
        self.time = float(time)
        self._code, self._alpha = self._locate(self.time)
        self._reset_people()
        self._sync_bodies(self._visible(self._code), self._positions_at(self._code, self._alpha))

    def advance(self, duration: float) -> None:
        """Advance ``duration`` [s] in ``ceil(duration / physics_dt)`` equal substeps.

        In each substep every visible person's kinematic velocity is set so that it reaches
        its interpolated logged position at the end of the substep, the robot's commanded
        velocity is applied, and the space is stepped. Past the end of the recording
        nobody is visible.
        """
        if not (duration >= 0 and math.isfinite(duration)):
            raise ValueError(f"advance duration must be a non-negative number of s, got {duration}")
        n_sub = max(1, math.ceil(duration / self.physics_dt - 1e-9)) if duration > 0 else 0
        start = self.time
        inline = self._inline and not self._measure_now and self._robot is not None
        if inline and self._vectors is not None:
            self._advance_log(start, duration, n_sub)  # the same substeps, inline
        else:
            for i in range(1, n_sub + 1):
                self._substep(start + duration * i / n_sub)
        self._flush_measurements()

    def _reset_people(self) -> None:
        """Everyone back on the log; the physics reads the people source's fresh tables."""
        people = self.people
        people.reset(max(self._code, 0) // 2)
        self._planned_to = -1  # the last sample the world had the people source decide
        self._pos, self._pos_py, self._seg_vel_py = people.pos, people.pos_py, people.seg_vel_py
        self._sample_vel, self._seg_vel = people.sample_vel, people.seg_vel
        self._state_cache.clear()
        pos, vel = vector_view(people.pos), vector_view(people.seg_vel)
        same = people.pos.shape == people.seg_vel.shape
        self._vectors = None if pos is None or vel is None or not same else (pos, vel)

    def _robot_now(self) -> RobotNow | None:
        """The robot's centre [m], velocity [m/s] and radius as the people see it [m]
        (None without a robot)."""
        if self._robot is None:
            return None
        x, v = get_position(self._robot_handle), get_velocity(self._robot_handle)
        return (x.x, x.y), (v.x, v.y), self._robot_reach - self.person_radius

    def _people_changed(self) -> None:
        """The people source rewrote its tables: re-read them, set velocities again."""
        self._pos_py, self._seg_vel_py = self.people.pos_py, self.people.seg_vel_py
        self._body_segment = None
        self._state_cache.clear()

    def _substep(self, t_end: float) -> None:
        h = t_end - self.time
        code_a = self._code
        times = self._times_list  # = self._locate(t_end), inlined (every substep)
        k = bisect_right(times, t_end + TIME_EPS) - 1
        if k < 0:
            code_b, alpha_b = OUTSIDE, 0.0
        elif t_end - times[k] <= TIME_EPS:
            code_b, alpha_b = 2 * k, 0.0
        elif k >= self._n_steps - 1:
            code_b, alpha_b = OUTSIDE, 0.0
        else:
            code_b, alpha_b = 2 * k + 1, (t_end - times[k]) / self._dts_list[k]
        # The people source decides every sample up to the end of the segment(s) this
        # substep plays (the log has nothing to decide), from the robot's state now.
        # (Once per sample: after plan_until(last) everything up to last is decided.)
        plan = self._plan_until
        if plan is not None and code_a != OUTSIDE:
            last = code_b // 2 + (code_b & 1) if code_b != OUTSIDE else self._n_steps - 1
            if last > self._planned_to:
                self._planned_to = last
                if plan(last, self._robot_probe):
                    self._flush_measurements()  # measured on the tables before the change
                    self._people_changed()
        handles = self._handles
        present = self._present
        if code_a != OUTSIDE and code_b in (code_a | 1, (code_a | 1) + 1):
            # The substep stays inside one log segment: constant kinematic velocity, set
            # once per segment.
            segment = code_a // 2
            if self._body_segment == segment:
                pass
            elif self._vectors is not None:
                self._set_segment(segment, code_a % 2 == 0)
            else:
                velocities = self._seg_vel_py[segment]
                if code_a % 2 == 0:  # starting on a sample: snap to it exactly
                    positions = self._pos_py[segment]
                    for row in present:
                        handle = handles[row]
                        set_position(handle, positions[row])
                        set_velocity(handle, velocities[row])
                else:
                    for row in present:
                        set_velocity(handles[row], velocities[row])
                self._body_segment = segment
        elif present:
            pos_a = self._positions_at(code_a, self._alpha)
            pos_b = self._positions_at(code_b, alpha_b)
            vel = np.nan_to_num((pos_b - pos_a) / h, nan=0.0).tolist()
            for row in present:
                set_velocity(handles[row], tuple(vel[row]))
            self._body_segment = None
        self._substep_end = t_end
        robot = self._robot
        if robot is not None:
            v = get_velocity(self._robot_handle)
            self._substep_velocity = (v.x, v.y)
        step_space(self.space, h)
        self.time = t_end
        self._code, self._alpha = code_b, alpha_b
        target = self._visible_rows[code_b] if code_b != OUTSIDE else ()
        if target != present:
            self._sync_bodies(target, self._positions_at(code_b, alpha_b))
            self._entered = frozenset(target).difference(present)  # appeared this substep
        elif self._entered:
            self._entered = frozenset()
        if robot is not None:
            self._robot_substep_end()
            if self._measure_now:
                self._flush_measurements()

    def _set_segment(self, segment: int, snap: bool) -> None:
        """Every present body's velocity for log ``segment`` (and, with ``snap``, its
        position at the segment's first sample), read from the index's arrays: the
        values of the tuple path of :meth:`_substep`."""
        handles, (pos, vel), n = self._handles, self._vectors, self._n_steps
        if snap:
            for row in self._present:
                handle, i = handles[row], row * n + segment
                set_position(handle, pos[i])
                set_velocity(handle, vel[i])
        else:
            for row in self._present:
                set_velocity(handles[row], vel[row * n + segment])
        self._body_segment = segment

    # ------------------------------------------------------------------ geometry queries
    def ray_distances(
        self, origin: Sequence[float] | np.ndarray, angles: np.ndarray, max_range: float
    ) -> np.ndarray:
        """Distance (R,) [m] along each world-frame ray ``angles`` (R,) [rad] from ``origin``
        to the first wall/obstacle boundary; ``max_range`` where nothing is hit (exact
        ray–segment intersection with the static boundary, see
        :meth:`thor_sim.world.static_map.StaticMap.ray_distances`)."""
        return self.static_map.ray_distances(
            np.asarray(origin, dtype=np.float64), angles, max_range
        )

    def static_distance(
        self, point: Sequence[float] | np.ndarray, radius: float = 0.0, max_distance: float = 100.0
    ) -> float:
        """Clearance [m] from a disc of ``radius`` at ``point`` to the nearest static shape
        (negative when overlapping); ``max_distance - radius`` when nothing is that close."""
        info = self.space.point_query_nearest(
            (float(point[0]), float(point[1])), float(max_distance), STATIC_FILTER
        )
        distance = float(max_distance) if info is None else float(info.distance)
        return distance - float(radius)
