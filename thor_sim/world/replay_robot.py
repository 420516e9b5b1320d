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
    get_position,
    get_velocity,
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
    k: int,
    inside: bool,
    alpha: float,
    rows: np.ndarray,
    x: float,
    y: float,
    reach: float,
    mins: np.ndarray,
    touching: np.ndarray,
) -> int:
    """Surface distances robot (x, y) – the people ``rows`` (M,) at location (k, alpha)
    of ``pos`` (P, T, 2) [m] (interpolated inside segment k when ``inside``): lowers
    ``mins`` (P,) where closer and writes the rows in contact (distance < 0) into
    ``touching`` (M,); returns how many. Distances as the plain-Python loop computed
    them (CPython's hypot)."""
    n = 0
    for i in range(rows.shape[0]):
        row = rows[i]
        if inside:
            px = lerp(pos[row, k, 0], pos[row, k + 1, 0], alpha)
            py = lerp(pos[row, k, 1], pos[row, k + 1, 1], alpha)
        else:
            px, py = pos[row, k, 0], pos[row, k, 1]
        d = py_hypot(px - x, py - y) - reach
        if d < mins[row]:
            mins[row] = d
        if d < 0.0:
            touching[n] = row
            n += 1
    return n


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
        self._no_distances = np.full(n_agents, math.inf)  # (copied, never written)
        self._min_surface = self._no_distances.copy()  # per row since pop_min_distances [m]
        self._touch_rows = np.zeros(n_agents, dtype=np.int64)  # _measure_people's output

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
        robot = self._require_robot()
        assert self._control is not None
        command = (float(velocity[0]), float(velocity[1]))
        set_velocity(self._control_handle, command)
        robot.angular_velocity = float(angular)
        if self._touching == 0:
            set_velocity(self._robot_handle, command)

    def robot_pose(self) -> tuple[np.ndarray, float]:
        """Robot position (2,) [m] and heading [rad]."""
        robot = self._require_robot()
        p = get_position(self._robot_handle)
        return np.array((p.x, p.y)), float(robot.angle)

    def robot_velocity(self) -> np.ndarray:
        """Robot velocity (2,) [m/s] after the last substep."""
        self._require_robot()
        v = get_velocity(self._robot_handle)
        return np.array((v.x, v.y))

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
        """End-of-substep robot bookkeeping: keep the centre inside the walls, update the
        per-person minimum surface distances and record person contacts that begin now."""
        p = get_position(self._robot_handle)
        x, y = p.x, p.y
        xmin, ymin, xmax, ymax = self._bounds
        if not (xmin < x < xmax and ymin < y < ymax):
            self._clamp_robot(x, y)
            p = get_position(self._robot_handle)
            x, y = p.x, p.y
        # Positions are the interpolated log positions, computed as in _positions_at.
        present = self._present  # the rows visible at self.time (bodies are synced)
        previous = self._human_touching
        if not present:
            if previous:
                self._human_touching = set()
            return
        code, reach = self._code, self._robot_reach
        k = code >> 1
        n = _measure_people(
            self._pos,
            k,
            bool(code & 1),
            self._alpha,
            self._present_rows,
            x,
            y,
            reach,
            self._min_surface,
            self._touch_rows,
        )
        if n == 0 and not previous:
            return
        touching = set(self._touch_rows[:n].tolist())
        p0 = self._pos_py[k]
        if code & 1:
            a = self._alpha
            b = 1.0 - a
        if touching:
            for row in sorted(touching - previous):
                if code & 1:
                    (x0, y0), (x1, y1) = p0[row], self._pos_py[k + 1][row]
                    other = (b * x0 + a * x1, b * y0 + a * y1)
                else:
                    other = (p0[row][0], p0[row][1])
                self._contacts.append(
                    ContactEvent(
                        self._substep_end,
                        "human",
                        row,
                        self._substep_speed,
                        self._substep_velocity,
                        (x, y),
                        other,
                        row in self._entered,
                    )
                )
        if touching or previous:
            self._human_touching = touching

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
        out = self._min_surface
        self._min_surface = self._no_distances.copy()
        out[out == math.inf] = math.nan
        return out
