"""The robot of the replay world: adding it, commanding it, its contacts and distances.

:class:`RobotMixin` is the robot half of :class:`thor_sim.world.replay.ReplayWorld` (it
reads the world's space, bodies, clock and visible rows); see that module's docstring
for how contacts and distances are measured.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pymunk
from numba import njit

from thor_sim.world.index import lerp
from thor_sim.world.layout import Layout
from thor_sim.world.pyfloat import py_hypot
from thor_sim.world.space import (
    CAT_HUMAN,
    CAT_ROBOT,
    CAT_STATIC,
    COLLISION_ROBOT,
    body_handle,
    get_angle,
    get_position,
    get_velocity,
    set_angular_velocity,
    set_velocity,
)

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class ContactEvent:
    """A robot contact that began during :meth:`ReplayWorld.advance`.

    Attributes:
        time: end of the physics substep in which the contact began [s].
        kind: ``"human"`` or ``"static"``.
        other: person row in the recording, or -1 for static geometry.
        robot_speed: robot speed at the start of that substep [m/s].
        robot_velocity: (vx, vy) robot velocity at the start of that substep [m/s]
            (person contacts; None for static ones).
        robot_position: (x, y) robot centre at the end of that substep [m] (person
            contacts; None for static ones).
        other_position: (x, y) the person's logged position at the end of that substep [m]
            (person contacts; None for static ones).
        person_appeared: the person was not in the world at the start of that substep
            (entered the log, or came back from a tracking gap) and began the contact by
            appearing: their log jumped onto the robot.
    """

    time: float
    kind: str
    other: int
    robot_speed: float
    robot_velocity: tuple[float, float] | None = None
    robot_position: tuple[float, float] | None = None
    other_position: tuple[float, float] | None = None
    person_appeared: bool = False


@njit(cache=True)
def _measure_people(
    pos: np.ndarray,
    substeps: np.ndarray,
    rows: np.ndarray,
    reach: float,
    mins: np.ndarray,
    touching: np.ndarray,
    counts: np.ndarray,
) -> int:
    """Surface distances robot – the people ``rows`` (M,) at the ends of S substeps
    ``substeps`` (5 S,): per substep the location (k, inside, alpha) in ``pos`` (P, T, 2)
    [m] (interpolated inside segment k when ``inside`` is 1) and the robot centre (x, y)
    [m].
    Lowers ``mins`` (P,) where closer (NaN: none yet; infinite distances never count),
    writes the rows in contact (distance < 0) at
    substep s into ``touching[s]`` (S, M) and their number into ``counts`` (S,); returns
    the total. Distances as the plain-Python loop computed them (CPython's hypot)."""
    total = 0
    for s in range(counts.shape[0]):
        k = int(substeps[5 * s])
        inside = substeps[5 * s + 1] != 0.0
        alpha, x, y = substeps[5 * s + 2], substeps[5 * s + 3], substeps[5 * s + 4]
        n = 0
        for i in range(rows.shape[0]):
            row = rows[i]
            if inside:
                px = lerp(pos[row, k, 0], pos[row, k + 1, 0], alpha)
                py = lerp(pos[row, k, 1], pos[row, k + 1, 1], alpha)
            else:
                px, py = pos[row, k, 0], pos[row, k, 1]
            d = py_hypot(px - x, py - y) - reach
            m = mins[row]
            if d < m or (m != m and d < math.inf):  # NaN: no distance yet
                mins[row] = d
            if d < 0.0:
                touching[s, n] = row
                n += 1
        counts[s] = n
        total += n
    return total


class RobotMixin:
    """Robot state and bookkeeping of a :class:`~thor_sim.world.replay.ReplayWorld`."""

    layout: Layout
    space: pymunk.Space
    time: float
    person_radius: float
    n_wall_clamps: int
    _bounds: tuple[float, float, float, float]
    _present: tuple[int, ...]
    _present_rows: np.ndarray
    _pos: np.ndarray
    _code: int
    _alpha: float
    _pos_py: list[list[tuple[float, float]]]
    _entered: frozenset[int]
    _n_agents: int

    def _init_robot(self, n_agents: int) -> None:
        self._n_agents = n_agents
        self._robot: pymunk.Body | None = None
        self._robot_shape: pymunk.Circle | None = None
        self._control: tuple[pymunk.Body, pymunk.PivotJoint] | None = None
        self._robot_handle: Any = None  # Chipmunk handles of the robot and control bodies
        self._control_handle: Any = None
        self._touching = 0  # robot contacts currently active (pymunk arbiters)
        self._static_touching = 0  # of which with static geometry
        self._contacts: list[ContactEvent] = []
        self._substep_end = self.time
        self._substep_velocity = (0.0, 0.0)  # robot velocity at the substep's start [m/s]
        self._robot_reach = 0.0  # robot radius + person radius [m]
        self._human_touching: set[int] = set()  # rows overlapping the robot now
        self._no_distances = np.full(n_agents, math.nan)  # (copied, never written)
        self._min_surface = self._no_distances.copy()  # per row since pop_min_distances [m]
        # Substeps noted by _robot_substep_end, measured by _flush_measurements.
        self._pending: list[tuple[Any, ...]] = []
        self._pending_params: list[float] = []  # theirs for _measure_people, flat
        # _flush_measurements' outputs of _measure_people (grown when a flush needs more)
        self._touch_buffer = np.empty((4, n_agents), dtype=np.int64)
        self._count_buffer = np.empty(4, dtype=np.int64)

    def add_robot(
        self,
        radius: float,
        position: Sequence[float] | np.ndarray,
        heading: float = 0.0,
        mass: float = 50.0,
        max_force: float = 5000.0,
    ) -> pymunk.Body:
        """Add (or replace) the DYNAMIC robot: a circle of ``radius`` [m] and ``mass`` [kg] at
        ``position`` (2,) [m] facing ``heading`` [rad].

        The robot is driven through a pivot joint (at most ``max_force`` [N]) to a kinematic
        control body that moves at the commanded velocity, so contacts push it back instead
        of being overridden. Its moment of inertia is infinite: contacts never spin it; it
        turns only at the commanded angular velocity.
        """
        if not (radius > 0 and mass > 0 and max_force > 0):
            raise ValueError(
                f"robot radius, mass and max_force must be positive, got {radius} m, {mass} kg, "
                f"{max_force} N"
            )
        xmin, ymin, xmax, ymax = self._bounds
        px, py = float(position[0]), float(position[1])
        if not (xmin < px < xmax and ymin < py < ymax):
            raise ValueError(
                f"robot position ({px}, {py}) m is outside the walls of layout "
                f"{self.layout.name!r} (x {xmin}..{xmax}, y {ymin}..{ymax} m)"
            )
        self.remove_robot()
        body = pymunk.Body(mass, math.inf)
        body.position = (float(position[0]), float(position[1]))
        body.angle = float(heading)
        shape = pymunk.Circle(body, float(radius))
        shape.filter = pymunk.ShapeFilter(categories=CAT_ROBOT, mask=CAT_STATIC | CAT_HUMAN)
        shape.collision_type = COLLISION_ROBOT
        shape.friction = 0.0
        shape.elasticity = 0.0
        control = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        control.position = body.position
        pivot = pymunk.PivotJoint(control, body, (0.0, 0.0), (0.0, 0.0))
        pivot.max_bias = 0.0  # match velocities only, never pull towards the control body
        pivot.max_force = float(max_force)
        self.space.add(body, shape, control, pivot)
        self._robot, self._robot_shape, self._control = body, shape, (control, pivot)
        self._robot_handle, self._control_handle = body_handle(body), body_handle(control)
        self._touching = self._static_touching = 0
        self._robot_reach = float(radius) + self.person_radius
        self._human_touching = set()
        self._min_surface = self._no_distances.copy()
        self._substep_end = self.time
        self._substep_velocity = (0.0, 0.0)
        self._measure_robot()  # people already overlapping the robot are contacts now
        return body

    def remove_robot(self) -> None:
        """Remove the robot if there is one."""
        if self._robot is not None and self._control is not None:
            control, pivot = self._control
            self.space.remove(pivot, control, self._robot, self._robot_shape)
        self._robot = self._robot_shape = self._control = None
        self._robot_handle = self._control_handle = None
        self._touching = self._static_touching = 0
        self._human_touching = set()
        self._min_surface = self._no_distances.copy()
        self._pending, self._pending_params = [], []

    @property
    def robot(self) -> pymunk.Body | None:
        """The robot body, or None."""
        return self._robot

    def _require_robot(self) -> pymunk.Body:
        if self._robot is None:
            raise RuntimeError("no robot in the world: call add_robot() first")
        return self._robot

    def set_robot_velocity(self, velocity: Sequence[float] | np.ndarray, angular: float) -> None:
        """Command the robot's world-frame velocity (2,) [m/s] and angular velocity [rad/s].

        The command holds until changed. A robot in free space takes the new velocity at
        once; one in contact reaches it through the control joint, so it cannot be driven
        into a wall or a person.
        """
        if self._robot is None:
            self._require_robot()
        vx, vy = velocity
        command = (float(vx), float(vy))
        set_velocity(self._control_handle, command)
        set_angular_velocity(self._robot_handle, float(angular))
        if self._touching == 0:
            set_velocity(self._robot_handle, command)

    def robot_pose(self) -> tuple[np.ndarray, float]:
        """Robot position (2,) [m] and heading [rad]."""
        self._require_robot()
        p = get_position(self._robot_handle)
        return np.array((p.x, p.y)), get_angle(self._robot_handle)

    def robot_velocity(self) -> np.ndarray:
        """Robot velocity (2,) [m/s] after the last substep."""
        self._require_robot()
        v = get_velocity(self._robot_handle)
        return np.array((v.x, v.y))

    def robot_kinematics(self) -> tuple[float, float, float, float, float]:
        """Robot position x, y [m], heading [rad] and velocity x, y [m/s] after the last
        substep: the values of :meth:`robot_pose` and :meth:`robot_velocity`."""
        handle = self._robot_handle
        if handle is None:
            self._require_robot()
        p, v = get_position(handle), get_velocity(handle)
        return p.x, p.y, get_angle(handle), v.x, v.y

    def robot_in_contact(self) -> bool:
        """True while the robot touches a person or static geometry."""
        return self._touching > 0

    @property
    def _substep_speed(self) -> float:
        """Robot speed at the start of the current substep [m/s]."""
        return math.hypot(*self._substep_velocity)

    def pop_contacts(self) -> list[ContactEvent]:
        """Robot contacts (human or static) that began since the last call, in order."""
        contacts, self._contacts = self._contacts, []
        return contacts

    # Person contacts are measured geometrically in _measure_robot(); the pymunk callbacks
    # only track whether the robot is pushed (see set_robot_velocity) and static contacts.
    def _on_human_contact(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: Any) -> None:
        self._touching += 1

    def _on_static_contact(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: Any) -> None:
        self._touching += 1
        self._static_touching += 1
        self._contacts.append(ContactEvent(self._substep_end, "static", -1, self._substep_speed))

    # A space dropped by reset() is freed later by the garbage collector, and pymunk then
    # fires `separate` for its still-active contacts: those must not touch the counters of
    # the current space (they did, at GC-dependent moments, so runs differed by hash seed).
    def _on_separate(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: Any) -> None:
        if space is self.space:
            self._touching -= 1

    def _on_static_separate(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: Any) -> None:
        if space is self.space:
            self._touching -= 1
            self._static_touching -= 1

    def _measure_robot(self) -> None:
        """End-of-substep robot bookkeeping now: see :meth:`_robot_substep_end` and
        :meth:`_flush_measurements`."""
        self._robot_substep_end()
        self._flush_measurements()

    def _robot_substep_end(self) -> None:
        """End-of-substep robot bookkeeping: keep the centre inside the walls and note
        the substep (location, robot centre, clock, velocity, who appeared) for the
        distances and person contacts :meth:`_flush_measurements` works out, as if
        measured now (the world flushes before its rows or tables change)."""
        p = get_position(self._robot_handle)
        x, y = p.x, p.y
        xmin, ymin, xmax, ymax = self._bounds
        if not (xmin < x < xmax and ymin < y < ymax):
            self._clamp_robot(x, y)
            p = get_position(self._robot_handle)
            x, y = p.x, p.y
        code, alpha = self._code, self._alpha
        self._pending_params.extend((code >> 1, code & 1, alpha, x, y))
        self._pending.append(
            (
                (code, alpha, self._substep_end, self._substep_velocity, self._entered, x, y),
                len(self._contacts),  # where this substep's person contacts go
            )
        )

    def _flush_measurements(self) -> None:
        """Per-person minimum surface distances and the person contacts that began at the
        substep ends noted since the last flush (all with the rows present now), in one
        compiled pass; contacts are put in order among the static ones."""
        pending, params = self._pending, self._pending_params
        if not pending:
            return
        self._pending, self._pending_params = [], []
        previous = self._human_touching
        rows = self._present_rows
        if not len(rows):
            if previous:
                self._human_touching = set()
            return
        n_sub = len(pending)
        touch = self._touch_buffer  # (S, P) rows in contact per substep (reused)
        if touch.shape[0] < n_sub:
            touch = self._touch_buffer = np.empty((n_sub, self._n_agents), dtype=np.int64)
            self._count_buffer = np.empty(n_sub, dtype=np.int64)
        counts = self._count_buffer[:n_sub]
        total = _measure_people(
            self._pos,
            np.array(params, dtype=np.float64),
            rows,
            self._robot_reach,
            self._min_surface,
            touch,
            counts,
        )
        if total == 0 and not previous:
            return
        shift = 0  # contacts inserted so far
        for s, ((code, a, end, velocity, entered, x, y), mark) in enumerate(pending):
            touching = set(touch[s, : counts[s]].tolist())
            new = sorted(touching - previous)
            if new:
                k = code >> 1
                p0, b = self._pos_py[k], 1.0 - a
                speed = math.hypot(*velocity)
                for row in new:
                    if code & 1:
                        (x0, y0), (x1, y1) = p0[row], self._pos_py[k + 1][row]
                        other = (b * x0 + a * x1, b * y0 + a * y1)
                    else:
                        other = (p0[row][0], p0[row][1])
                    event = ContactEvent(
                        end, "human", row, speed, velocity, (x, y), other, row in entered
                    )
                    self._contacts.insert(mark + shift, event)
                    shift += 1
            previous = touching
        self._human_touching = previous

    def _clamp_robot(self, x: float, y: float) -> None:
        """Put a robot whose centre crossed a wall back inside, at its radius from the walls;
        its velocity is zeroed and a static contact counted (unless one is active)."""
        robot = self._robot
        assert robot is not None and self._robot_shape is not None
        r = self._robot_shape.radius
        xmin, ymin, xmax, ymax = self._bounds
        inside = (min(max(x, xmin + r), xmax - r), min(max(y, ymin + r), ymax - r))
        logger.warning(
            "robot centre (%.3f, %.3f) m crossed the walls of %r at t = %.3f s; put back at "
            "(%.3f, %.3f) m and counted as a static contact",
            x,
            y,
            self.layout.name,
            self.time,
            *inside,
        )
        robot.position = inside
        robot.velocity = (0.0, 0.0)
        self.n_wall_clamps += 1
        if self._static_touching == 0:
            self._contacts.append(
                ContactEvent(self._substep_end, "static", -1, self._substep_speed)
            )

    def pop_min_distances(self) -> np.ndarray:
        """(P,) minimum robot-person surface distance [m] per recording row over the substep
        ends since the last call (or since :meth:`add_robot`); NaN for people not visible at
        any of them. Negative values always come with a person contact."""
        out = self._min_surface  # NaN where nobody was measured (see _measure_people)
        self._min_surface = self._no_distances.copy()
        return out
