"""Replay a :class:`~thor_sim.data.model.Recording` in a pymunk space built from a layout.

People are KINEMATIC circles that follow their logged positions, linearly interpolated
between the log samples at the physics rate. A person is visible at time ``t`` when ``t``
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
import time as _time
import weakref
from bisect import bisect_right
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Final

import numpy as np
import pymunk

from thor_sim.data.model import Recording
from thor_sim.data.vocab import NO_ACTION
from thor_sim.world.layout import Layout

logger = logging.getLogger(__name__)

CAT_STATIC: Final[int] = 0b001
"""ShapeFilter category of walls and obstacles."""
CAT_HUMAN: Final[int] = 0b010
"""ShapeFilter category of replayed people."""
CAT_ROBOT: Final[int] = 0b100
"""ShapeFilter category of the robot."""

COLLISION_STATIC: Final[int] = 1
"""``Shape.collision_type`` of walls and obstacles."""
COLLISION_HUMAN: Final[int] = 2
"""``Shape.collision_type`` of people."""
COLLISION_ROBOT: Final[int] = 3
"""``Shape.collision_type`` of the robot."""

STATIC_FILTER: Final[pymunk.ShapeFilter] = pymunk.ShapeFilter(mask=CAT_STATIC)
"""Query filter that sees only static geometry."""

WALL_THICKNESS: Final[float] = 1.0
"""Outer walls are boxes of this thickness [m] just outside the layout bounds."""

_TIME_EPS: Final[float] = 1e-9
"""Times closer than this [s] to a log sample count as on the sample."""
_OUTSIDE: Final[int] = -1
"""Location code of a time outside the recording."""
COLLISION_SLOP: Final[float] = 0.005
"""Overlap [m] the contact solver tolerates (pymunk's default 0.1 suits pixels, not metres)."""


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
    """

    time: float
    kind: str
    other: int
    robot_speed: float
    robot_velocity: tuple[float, float] | None = None
    robot_position: tuple[float, float] | None = None
    other_position: tuple[float, float] | None = None


@dataclass(frozen=True, eq=False)
class PeopleState:
    """The people visible at one instant (M of them).

    Attributes:
        index: (M,) int rows into the recording's per-agent arrays, ascending.
        ag_ids: (M,) agent ids.
        positions: (M, 2) interpolated logged positions [m].
        velocities: (M, 2) logged velocities [m/s]: the current log segment's velocity;
            exactly on a sample, the backward difference (forward if the previous sample
            is invalid, 0 if both neighbours are).
        actions: (M,) int action index (into ``ACTIONS``) of the latest sample, or
            ``NO_ACTION``.
        agent_class: (M,) int agent class index.
    """

    index: np.ndarray
    ag_ids: tuple[str, ...]
    positions: np.ndarray
    velocities: np.ndarray
    actions: np.ndarray
    agent_class: np.ndarray

    def __len__(self) -> int:
        return len(self.index)


def _readonly(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


def _signed_area(polygon: np.ndarray) -> float:
    x, y = polygon[:, 0], polygon[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def _is_convex(polygon: np.ndarray) -> bool:
    edges = np.roll(polygon, -1, axis=0) - polygon
    cross = edges[:, 0] * np.roll(edges[:, 1], -1) - edges[:, 1] * np.roll(edges[:, 0], -1)
    return bool(np.all(cross >= 0) or np.all(cross <= 0))


def convex_parts(polygon: np.ndarray) -> list[np.ndarray]:
    """Split a simple polygon (V, 2) into convex pieces: itself if convex, else ear-clipped triangles."""
    poly = np.asarray(polygon, dtype=np.float64)
    if _is_convex(poly):
        return [poly]
    if _signed_area(poly) < 0:
        poly = poly[::-1]
    remaining = list(range(len(poly)))
    triangles: list[np.ndarray] = []

    def cross(o: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
        return float((a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]))

    while len(remaining) > 3:
        n = len(remaining)
        for i in range(n):
            ia, ib, ic = remaining[i - 1], remaining[i], remaining[(i + 1) % n]
            a, b, c = poly[ia], poly[ib], poly[ic]
            if cross(a, b, c) <= 0:
                continue  # reflex or degenerate corner
            inside = any(
                cross(a, b, poly[j]) >= 0
                and cross(b, c, poly[j]) >= 0
                and cross(c, a, poly[j]) >= 0
                for j in remaining
                if j not in (ia, ib, ic)
            )
            if not inside:
                triangles.append(poly[[ia, ib, ic]])
                del remaining[i]
                break
        else:
            raise ValueError("polygon is not simple: no ear found while triangulating")
    triangles.append(poly[remaining])
    return triangles


def static_edges(layout: Layout) -> np.ndarray:
    """Boundary segments of the walls' inner faces and every obstacle: (E, 2, 2) [m]."""
    xmin, ymin, xmax, ymax = layout.bounds
    room = np.array([[xmin, ymin], [xmax, ymin], [xmax, ymax], [xmin, ymax]], dtype=np.float64)
    edges = [np.stack([room, np.roll(room, -1, axis=0)], axis=1)]
    for obstacle in layout.obstacles:
        poly = np.asarray(obstacle.polygon, dtype=np.float64)
        edges.append(np.stack([poly, np.roll(poly, -1, axis=0)], axis=1))
    return np.concatenate(edges, axis=0)


def _wall_boxes(bounds: tuple[float, float, float, float]) -> list[np.ndarray]:
    """Four boxes (4, 2) of ``WALL_THICKNESS`` whose inner faces are the layout bounds."""
    xmin, ymin, xmax, ymax = bounds
    w = WALL_THICKNESS
    rects = [
        (xmin - w, ymin - w, xmax + w, ymin),  # south
        (xmin - w, ymax, xmax + w, ymax + w),  # north
        (xmin - w, ymin, xmin, ymax),  # west
        (xmax, ymin, xmax + w, ymax),  # east
    ]
    return [
        np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=np.float64)
        for x0, y0, x1, y1 in rects
    ]


_PRECOMPUTED: weakref.WeakKeyDictionary[Recording, dict[str, Any]] = weakref.WeakKeyDictionary()
"""Lookup tables of :meth:`ReplayWorld._compute_tables`, per recording (by identity)."""


class ReplayWorld:
    """A pymunk space from a :class:`Layout` with the people of a :class:`Recording` replayed.

    Arguments:
        layout: walls (``bounds``) and obstacle polygons become static shapes (CAT_STATIC).
        recording: the people to replay; positions (P, T, 2) [m] on ``recording.times``.
        physics_dt: longest physics substep [s]; ``advance(d)`` takes ``ceil(d / physics_dt)``
            equal substeps.
        person_radius: radius of each person's circle [m].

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
        self._static_parts = [p for b in _wall_boxes(layout.bounds) for p in convex_parts(b)] + [
            p for o in layout.obstacles for p in convex_parts(np.asarray(o.polygon))
        ]
        self._edges = static_edges(layout)
        start, direction = self._edges[:, 0], self._edges[:, 1] - self._edges[:, 0]
        self._edge_start = start  # (E, 2)
        self._edge_normal = np.stack([direction[:, 1], -direction[:, 0]])  # (2, E): v·n = v × e
        self._edge_offset = start[:, 0] * direction[:, 1] - start[:, 1] * direction[:, 0]  # a × e
        self._precompute()
        self.space: pymunk.Space
        self.time = float(recording.times[0])
        self._code = 0
        self._alpha = 0.0
        self._robot: pymunk.Body | None = None
        self._robot_shape: pymunk.Circle | None = None
        self._control: tuple[pymunk.Body, pymunk.PivotJoint] | None = None
        self._touching = 0  # robot contacts currently active (pymunk arbiters)
        self._static_touching = 0  # of which with static geometry
        self._contacts: list[ContactEvent] = []
        self._substep_end = self.time
        self._substep_speed = 0.0  # robot speed at the start of the current substep [m/s]
        self._substep_velocity = (0.0, 0.0)  # robot velocity then [m/s]
        xmin, ymin, xmax, ymax = (float(v) for v in layout.bounds)
        self._bounds = (xmin, ymin, xmax, ymax)
        n_agents = recording.n_agents
        self._robot_reach = 0.0  # robot radius + person radius [m]
        self._human_touching: set[int] = set()  # rows overlapping the robot now
        self._min_surface = [math.inf] * n_agents  # per row since pop_min_distances [m]
        self.n_wall_clamps = 0
        """Times the robot centre was put back inside the walls (should stay 0)."""
        self._state_cache: dict[int, tuple[Any, ...]] = {}
        self.reset(self.time)
        logger.debug(
            "replay world %r on %r: %d static parts, %d people, %d samples",
            recording.name,
            layout.name,
            len(self._static_parts),
            recording.n_agents,
            recording.n_steps,
        )

    # ------------------------------------------------------------------ precompute
    def _precompute(self) -> None:
        """Per-recording lookup tables; computed once per recording and process (they
        depend on the recording only and are never mutated), then shared by every world."""
        cached = _PRECOMPUTED.get(self.recording)
        if cached is None:
            before = set(self.__dict__)
            self._compute_tables()
            cached = {k: v for k, v in self.__dict__.items() if k not in before}
            _PRECOMPUTED[self.recording] = cached
        self.__dict__.update(cached)

    def _compute_tables(self) -> None:
        rec = self.recording
        times = np.asarray(rec.times, dtype=np.float64)
        valid = np.asarray(rec.valid, dtype=bool)
        pos = np.where(valid[..., None], np.asarray(rec.positions, dtype=np.float64), np.nan)
        n_agents, n_steps = valid.shape
        dts = np.diff(times)
        both = valid[:, :-1] & valid[:, 1:]
        seg_vel = np.zeros((n_agents, n_steps, 2))
        with np.errstate(invalid="ignore"):
            seg_vel[:, :-1] = np.where(
                both[..., None], np.diff(pos, axis=1) / dts[None, :, None], 0.0
            )
        back = np.zeros_like(seg_vel)
        back[:, 1:] = seg_vel[:, :-1]
        back_ok = np.zeros((n_agents, n_steps), dtype=bool)
        back_ok[:, 1:] = both
        fwd_ok = np.zeros((n_agents, n_steps), dtype=bool)
        fwd_ok[:, :-1] = both
        sample_vel = np.where(back_ok[..., None], back, np.where(fwd_ok[..., None], seg_vel, 0.0))

        # Visibility per location code: 2k = exactly on sample k, 2k+1 = inside segment k.
        vis = np.zeros((2 * n_steps - 1, n_agents), dtype=bool)
        vis[0::2] = valid.T
        vis[1::2] = both.T
        rows, cols = np.nonzero(vis)
        splits = np.searchsorted(rows, np.arange(1, len(vis)))
        self._visible_rows: list[tuple[int, ...]] = [
            tuple(c.tolist()) for c in np.split(cols, splits)
        ]

        self._times = times
        self._times_list: list[float] = times.tolist()
        self._dts_list: list[float] = dts.tolist()
        self._n_steps = n_steps
        self._valid = valid
        self._pos = pos  # (P, T, 2), NaN where invalid
        self._seg_vel = seg_vel  # (P, T, 2), 0 where a segment is not fully valid
        self._sample_vel = sample_vel  # (P, T, 2)
        self._actions = np.asarray(rec.actions, dtype=np.int64)
        self._agent_class = np.asarray(rec.agent_class, dtype=np.int64)
        # Python-float copies for the per-body setters: [k][row] -> (x, y)
        self._pos_py: list[list[tuple[float, float]]] = [
            [tuple(p) for p in step] for step in pos.transpose(1, 0, 2).tolist()
        ]
        self._seg_vel_py: list[list[tuple[float, float]]] = [
            [tuple(v) for v in step] for step in seg_vel.transpose(1, 0, 2).tolist()
        ]

    # ------------------------------------------------------------------ time grid
    def _locate(self, t: float) -> tuple[int, float]:
        """Location code of time ``t`` (2k on sample k, 2k+1 inside segment k, -1 outside) and alpha."""
        times = self._times_list
        k = bisect_right(times, t + _TIME_EPS) - 1
        if k < 0:
            return _OUTSIDE, 0.0
        if t - times[k] <= _TIME_EPS:
            return 2 * k, 0.0
        if k >= self._n_steps - 1:
            return _OUTSIDE, 0.0
        return 2 * k + 1, (t - times[k]) / self._dts_list[k]

    def _positions_at(self, code: int, alpha: float) -> np.ndarray:
        """(P, 2) logged positions at a location (NaN where not visible)."""
        if code == _OUTSIDE:
            return np.full((self.recording.n_agents, 2), np.nan)
        k = code // 2
        if code % 2 == 0:
            return self._pos[:, k]
        return (1.0 - alpha) * self._pos[:, k] + alpha * self._pos[:, k + 1]

    def _visible(self, code: int) -> tuple[int, ...]:
        return () if code == _OUTSIDE else self._visible_rows[code]

    # ------------------------------------------------------------------ space
    def _build_space(self) -> None:
        space = pymunk.Space()
        space.iterations = 10
        space.gravity = (0.0, 0.0)
        space.damping = 1.0
        space.collision_slop = COLLISION_SLOP
        static_filter = pymunk.ShapeFilter(categories=CAT_STATIC, mask=CAT_ROBOT)
        for part in self._static_parts:
            shape = pymunk.Poly(space.static_body, [tuple(v) for v in part.tolist()])
            shape.filter = static_filter
            shape.collision_type = COLLISION_STATIC
            shape.friction = 0.0
            shape.elasticity = 0.0
            space.add(shape)
        human_filter = pymunk.ShapeFilter(categories=CAT_HUMAN, mask=CAT_ROBOT)
        self._bodies: list[pymunk.Body] = []
        self._shapes: list[pymunk.Circle] = []
        self._row_of_shape: dict[pymunk.Shape, int] = {}
        for row in range(self.recording.n_agents):
            body = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
            shape = pymunk.Circle(body, self.person_radius)
            shape.filter = human_filter
            shape.collision_type = COLLISION_HUMAN
            shape.friction = 0.0
            shape.elasticity = 0.0
            self._bodies.append(body)
            self._shapes.append(shape)
            self._row_of_shape[shape] = row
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
        self.space = space

    # Person contacts are measured geometrically in _measure_robot(); the pymunk callbacks
    # only track whether the robot is pushed (see set_robot_velocity) and static contacts.
    def _on_human_contact(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: Any) -> None:
        self._touching += 1

    def _on_static_contact(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: Any) -> None:
        self._touching += 1
        self._static_touching += 1
        self._contacts.append(ContactEvent(self._substep_end, "static", -1, self._substep_speed))

    def _on_separate(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: Any) -> None:
        self._touching -= 1

    def _on_static_separate(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: Any) -> None:
        self._touching -= 1
        self._static_touching -= 1

    def _measure_robot(self) -> None:
        """End-of-substep robot bookkeeping: keep the centre inside the walls, update the
        per-person minimum surface distances and record person contacts that begin now."""
        robot = self._robot
        assert robot is not None
        x, y = robot.position
        xmin, ymin, xmax, ymax = self._bounds
        if not (xmin < x < xmax and ymin < y < ymax):
            self._clamp_robot(x, y)
            x, y = robot.position
        # Plain-Python loop over the visible people (a handful): cheaper than numpy here.
        # Positions are the interpolated log positions, computed as in _positions_at.
        present = self._present  # the rows visible at self.time (bodies are synced)
        previous = self._human_touching
        if not present:
            if previous:
                self._human_touching = set()
            return
        code, reach, hypot = self._code, self._robot_reach, math.hypot
        mins = self._min_surface
        touching: set[int] = set()
        k = code >> 1
        p0 = self._pos_py[k]
        if code & 1:
            a = self._alpha
            b = 1.0 - a
            p1 = self._pos_py[k + 1]
            for row in present:
                (x0, y0), (x1, y1) = p0[row], p1[row]
                d = hypot(b * x0 + a * x1 - x, b * y0 + a * y1 - y) - reach
                if d < mins[row]:
                    mins[row] = d
                if d < 0.0:
                    touching.add(row)
        else:
            for row in present:
                px, py = p0[row]
                d = hypot(px - x, py - y) - reach
                if d < mins[row]:
                    mins[row] = d
                if d < 0.0:
                    touching.add(row)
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
        out = np.array(self._min_surface)
        out[out == math.inf] = np.nan
        self._min_surface = [math.inf] * len(out)
        return out

    def _sync_bodies(self, target: tuple[int, ...], positions: np.ndarray) -> None:
        """Add/remove person bodies so exactly ``target`` rows are in the space."""
        if target == self._present:
            return
        present, wanted = set(self._present), set(target)
        for row in sorted(present - wanted):
            self.space.remove(self._bodies[row], self._shapes[row])
        for row in sorted(wanted - present):
            body = self._bodies[row]
            body.position = (float(positions[row, 0]), float(positions[row, 1]))
            body.velocity = (0.0, 0.0)
            self.space.add(body, self._shapes[row])
        self._present = target
        self._body_segment = None  # velocities must be set again

    # ------------------------------------------------------------------ public API
    def reset(self, time: float) -> None:
        """Build a fresh space with the people at their logged positions at ``time`` [s].

        Removes the robot and clears pending contacts. Raises ValueError when ``time`` is
        outside the recording.
        """
        t0, t1 = self._times_list[0], self._times_list[-1]
        if not (t0 - _TIME_EPS <= time <= t1 + _TIME_EPS):
            raise ValueError(
                f"reset time {time} s is outside recording {self.recording.name!r} [{t0}, {t1}] s"
            )
        self._build_space()
        self._robot = None
        self._robot_shape = None
        self._control = None
        self._touching = 0
        self._static_touching = 0
        self._contacts = []
        self._human_touching = set()
        self._min_surface = [math.inf] * self.recording.n_agents
        self._present: tuple[int, ...] = ()
        self._body_segment: int | None = None
        self.time = float(time)
        self._code, self._alpha = self._locate(self.time)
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
        for i in range(1, n_sub + 1):
            self._substep(start + duration * i / n_sub)

    def _substep(self, t_end: float) -> None:
        h = t_end - self.time
        code_a = self._code
        code_b, alpha_b = self._locate(t_end)
        bodies = self._bodies
        present = self._present
        if code_a != _OUTSIDE and code_b in (code_a | 1, (code_a | 1) + 1):
            # The substep stays inside one log segment: constant kinematic velocity.
            segment = code_a // 2
            if self._body_segment != segment:
                velocities = self._seg_vel_py[segment]
                if code_a % 2 == 0:  # starting on a sample: snap to it exactly
                    positions = self._pos_py[segment]
                    for row in present:
                        body = bodies[row]
                        body.position = positions[row]
                        body.velocity = velocities[row]
                else:
                    for row in present:
                        bodies[row].velocity = velocities[row]
                self._body_segment = segment
        elif present:
            pos_a = self._positions_at(code_a, self._alpha)
            pos_b = self._positions_at(code_b, alpha_b)
            vel = np.nan_to_num((pos_b - pos_a) / h, nan=0.0).tolist()
            for row in present:
                bodies[row].velocity = tuple(vel[row])
            self._body_segment = None
        self._substep_end = t_end
        robot = self._robot
        if robot is not None:
            vx, vy = robot.velocity
            self._substep_speed = math.hypot(vx, vy)
            self._substep_velocity = (vx, vy)
        self.space.step(h)
        self.time = t_end
        self._code, self._alpha = code_b, alpha_b
        target = self._visible(code_b)
        if target != present:
            self._sync_bodies(target, self._positions_at(code_b, alpha_b))
        if robot is not None:
            self._measure_robot()

    # ------------------------------------------------------------------ robot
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
        self._touching = self._static_touching = 0
        self._robot_reach = float(radius) + self.person_radius
        self._human_touching = set()
        self._min_surface = [math.inf] * self.recording.n_agents
        self._substep_end, self._substep_speed = self.time, 0.0
        self._substep_velocity = (0.0, 0.0)
        self._measure_robot()  # people already overlapping the robot are contacts now
        return body

    def remove_robot(self) -> None:
        """Remove the robot if there is one."""
        if self._robot is not None and self._control is not None:
            control, pivot = self._control
            self.space.remove(pivot, control, self._robot, self._robot_shape)
        self._robot = self._robot_shape = self._control = None
        self._touching = self._static_touching = 0
        self._human_touching = set()
        self._min_surface = [math.inf] * self.recording.n_agents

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
        self._control[0].velocity = command
        robot.angular_velocity = float(angular)
        if self._touching == 0:
            robot.velocity = command

    def robot_pose(self) -> tuple[np.ndarray, float]:
        """Robot position (2,) [m] and heading [rad]."""
        robot = self._require_robot()
        return np.array(robot.position), float(robot.angle)

    def robot_velocity(self) -> np.ndarray:
        """Robot velocity (2,) [m/s] after the last substep."""
        return np.array(self._require_robot().velocity)

    def robot_in_contact(self) -> bool:
        """True while the robot touches a person or static geometry."""
        return self._touching > 0

    def pop_contacts(self) -> list[ContactEvent]:
        """Robot contacts (human or static) that began since the last call, in order."""
        contacts, self._contacts = self._contacts, []
        return contacts

    # ------------------------------------------------------------------ people
    def people_state(self) -> PeopleState:
        """The people visible at :attr:`time`."""
        code = self._code
        cached = self._state_cache.get(code)
        if cached is None:
            rows = self._visible(code)
            index = np.array(rows, dtype=np.int64)
            if code == _OUTSIDE:
                k, p0, p1 = 0, np.zeros((0, 2)), np.zeros((0, 2))
                vel, actions = np.zeros((0, 2)), np.zeros(0, dtype=np.int64)
            else:
                k = code // 2
                p0 = self._pos[index, k]
                p1 = p0 if code % 2 == 0 else self._pos[index, k + 1]
                vel = (self._sample_vel if code % 2 == 0 else self._seg_vel)[index, k]
                actions = self._actions[index, k]
            ag_ids = tuple(self.recording.ag_ids[r] for r in rows)
            cached = (
                _readonly(index),
                ag_ids,
                p0,
                p1,
                _readonly(vel),
                _readonly(actions),
                _readonly(self._agent_class[index]),
            )
            if len(self._state_cache) > 64:
                self._state_cache.clear()
            self._state_cache[code] = cached
        index, ag_ids, p0, p1, vel, actions, agent_class = cached
        alpha = self._alpha
        positions = p0.copy() if alpha == 0.0 else (1.0 - alpha) * p0 + alpha * p1
        return PeopleState(index, ag_ids, positions, vel, actions, agent_class)

    def _interpolate(
        self, index: np.ndarray | Sequence[int], times: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Positions (M, n, 2), validity (M, n), floor sample (n,) and inside mask (n,) at ``times``."""
        rows = np.asarray(index, dtype=np.int64)
        ts = np.asarray(times, dtype=np.float64)
        grid = self._times
        k = np.searchsorted(grid, ts + _TIME_EPS, side="right") - 1
        kc = np.clip(k, 0, self._n_steps - 1)
        on = np.abs(ts - grid[kc]) <= _TIME_EPS
        inside = (k >= 0) & (on | (k < self._n_steps - 1))
        k1 = np.minimum(kc + 1, self._n_steps - 1)
        span = np.where(k1 > kc, grid[k1] - grid[kc], 1.0)
        alpha = np.where(on, 0.0, (ts - grid[kc]) / span)[None, :, None]
        p0 = self._pos[rows[:, None], kc[None, :]]
        p1 = self._pos[rows[:, None], k1[None, :]]
        positions = np.where(on[None, :, None], p0, (1.0 - alpha) * p0 + alpha * p1)
        valid = inside[None, :] & self._valid[rows[:, None], kc[None, :]]
        valid &= on[None, :] | self._valid[rows[:, None], k1[None, :]]
        positions[~valid] = np.nan
        return positions, valid, kc, inside

    def history_times(self, n_steps: int = 8, dt: float = 0.4) -> np.ndarray:
        """(n_steps,) times t-(n-1)dt … t [s]."""
        return self.time - dt * np.arange(n_steps - 1, -1, -1, dtype=np.float64)

    def future_times(self, n_steps: int = 12, dt: float = 0.4) -> np.ndarray:
        """(n_steps,) times t+dt … t+n dt [s]."""
        return self.time + dt * np.arange(1, n_steps + 1, dtype=np.float64)

    def history(
        self, index: np.ndarray | Sequence[int], n_steps: int = 8, dt: float = 0.4
    ) -> tuple[np.ndarray, np.ndarray]:
        """Logged positions (M, n, 2) [m] at t-(n-1)dt … t and their validity (M, n).

        Invalid entries (untracked, or before the recording starts) are NaN.
        """
        positions, valid, _, _ = self._interpolate(index, self.history_times(n_steps, dt))
        return positions, valid

    def logged_future(
        self, index: np.ndarray | Sequence[int], n_steps: int = 12, dt: float = 0.4
    ) -> tuple[np.ndarray, np.ndarray]:
        """Logged positions (M, n, 2) [m] at t+dt … t+n dt and their validity (M, n)."""
        positions, valid, _, _ = self._interpolate(index, self.future_times(n_steps, dt))
        return positions, valid

    def logged_actions(
        self, index: np.ndarray | Sequence[int], times: np.ndarray | Sequence[float]
    ) -> np.ndarray:
        """Logged actions (M, n) at ``times``: the label of the latest sample at or before
        each time (an action holds until the next sample); ``NO_ACTION`` where the person
        is not visible."""
        _, valid, kc, _ = self._interpolate(index, np.asarray(times, dtype=np.float64))
        rows = np.asarray(index, dtype=np.int64)
        actions = self._actions[rows[:, None], kc[None, :]]
        return np.where(valid, actions, NO_ACTION)

    # ------------------------------------------------------------------ geometry queries
    def ray_distances(
        self, origin: Sequence[float] | np.ndarray, angles: np.ndarray, max_range: float
    ) -> np.ndarray:
        """Distance (R,) [m] along each world-frame ray ``angles`` (R,) [rad] from ``origin``
        to the first wall/obstacle boundary; ``max_range`` where nothing is hit.

        Exact ray–segment intersection against the static boundary edges (the same geometry
        as the CAT_STATIC shapes), vectorised over rays and edges.
        """
        o = np.asarray(origin, dtype=np.float64)
        ang = np.asarray(angles, dtype=np.float64)
        d = np.stack([np.cos(ang), np.sin(ang)], axis=-1)  # (R, 2)
        normal, offset = self._edge_normal, self._edge_offset  # (2, E), (E,)
        # Ray o + t d meets edge a + u e where t = (ao × e) / (d × e), u = (ao × d) / (d × e).
        denom = d @ normal  # (R, E): d × e
        denom[denom == 0.0] = np.nan  # parallel: no hit (NaN compares False, no warning)
        t = (offset - o @ normal) / denom  # (ao × e) = a × e - o × e
        ao = self._edge_start - o  # (E, 2)
        u = (d[:, 1:2] * ao[:, 0] - d[:, 0:1] * ao[:, 1]) / denom  # (R, E): ao × d
        t[~((t >= 0) & (np.abs(u - 0.5) <= 0.5))] = np.inf  # misses: behind, or off the edge
        dist = t.min(axis=1, initial=np.inf)
        return np.minimum(dist, float(max_range))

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


# ---------------------------------------------------------------------- benchmarking
def replay_steps_per_s(
    recording: Recording,
    layout: Layout,
    *,
    step: float = 0.4,
    physics_dt: float = 0.1,
    person_radius: float = 0.27,
    repeats: int = 3,
) -> float:
    """Env-style steps/s of the full replay loop: ``advance(step)`` + ``people_state()``
    over the whole recording (best of ``repeats``)."""
    world = ReplayWorld(layout, recording, physics_dt=physics_dt, person_radius=person_radius)
    n_steps = int((recording.times[-1] - recording.times[0]) / step + 1e-9)
    best = math.inf
    for _ in range(repeats):
        world.reset(float(recording.times[0]))
        start = _time.perf_counter()
        for _ in range(n_steps):
            world.advance(step)
            world.people_state()
        best = min(best, _time.perf_counter() - start)
    return n_steps / best


def bare_replay_steps_per_s(
    recording: Recording,
    layout: Layout,
    *,
    step: float = 0.4,
    physics_dt: float = 0.1,
    person_radius: float = 0.27,
    repeats: int = 3,
) -> float:
    """Steps/s of a bare pymunk loop moving the same kinematic bodies (best of ``repeats``).

    Everything is precomputed as Python lists: per substep, the rows to add/remove and
    every present body's velocity; the timed loop only adds/removes bodies, sets
    velocities and calls ``space.step``. The space holds the same static shapes as
    :class:`ReplayWorld`.
    """
    world = ReplayWorld(layout, recording, physics_dt=physics_dt, person_radius=person_radius)
    n_steps = int((recording.times[-1] - recording.times[0]) / step + 1e-9)
    n_sub = max(1, math.ceil(step / physics_dt - 1e-9))
    h = step / n_sub
    t0 = float(recording.times[0])
    sub_times = t0 + h * np.arange(n_steps * n_sub + 1)
    positions, valid, _, _ = world._interpolate(np.arange(recording.n_agents), sub_times)
    with np.errstate(invalid="ignore"):
        vel = np.nan_to_num(np.diff(positions, axis=1) / h, nan=0.0)  # (P, S, 2)
    plan: list[tuple[list[int], list[int], list[tuple[int, tuple[float, float]]]]] = []
    vel_py = vel.transpose(1, 0, 2).tolist()
    pos_py = positions.transpose(1, 0, 2).tolist()
    for s in range(n_steps * n_sub):
        before, after = valid[:, s], valid[:, s + 1]
        present = np.flatnonzero(before).tolist()
        plan.append(
            (
                np.flatnonzero(before & ~after).tolist(),
                np.flatnonzero(after & ~before).tolist(),
                [(r, tuple(vel_py[s][r])) for r in present],
            )
        )
    best = math.inf
    for _ in range(repeats):
        world.reset(t0)
        space, bodies, shapes = world.space, world._bodies, world._shapes
        start = _time.perf_counter()
        for s, (leaving, entering, moves) in enumerate(plan):
            for row, v in moves:
                bodies[row].velocity = v
            space.step(h)
            for row in leaving:
                space.remove(bodies[row], shapes[row])
            for row in entering:
                bodies[row].position = tuple(pos_py[s + 1][row])
                space.add(bodies[row], shapes[row])
        best = min(best, _time.perf_counter() - start)
    return n_steps / best
