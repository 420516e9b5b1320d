"""A social-force model for people making room for the robot.

The acceleration of a person ``i`` (mass-normalised, [m/s²]) is the sum of

* a driving term ``(v_des - v) / tau`` (Helbing & Molnár 1995, relaxation time
  ``tau = 0.5 s``), where ``v_des`` heads for a point on the person's logged path a few
  steps ahead (so they keep going where their log goes and rejoin it), capped at a
  desired speed derived from their logged speed;
* an interaction with the robot and with every other visible person ``j`` within
  ``interaction_range``, in the calibrated form of Moussaïd et al. 2009 (Proc. R. Soc. B
  276, 2755-2762): with ``D = lambda (v_i - v_j) + e_ij`` (``e_ij`` the unit vector from
  ``i`` to ``j``), ``t = D / |D|``, ``B = gamma |D|`` and ``theta`` the signed angle from
  ``t`` to ``e_ij``::

      f_ij = -A exp(-d / B) [exp(-(n' B theta)^2) t + sign(theta) exp(-(n B theta)^2) n_t]

  (``n_t`` the left normal of ``t``; ``d`` the centre distance, for the robot corrected
  by the radius difference; ``theta = 0``, exactly head-on, passes on the right), with
  ``A = 4.5 m/s²``, ``gamma = 0.35``, ``n = 2``, ``n' = 3``, ``lambda = 2`` (Moussaïd et
  al. 2009, Table 1). The velocity dependence makes the interaction anticipatory: a
  person walking towards the robot reacts metres ahead and turns aside;
* a repulsion from walls and obstacles, ``U0 / R exp(-d_B / R)`` away from the nearest
  boundary point at distance ``d_B`` (Helbing & Molnár 1995: ``U0 = 10 m²/s²``,
  ``R = 0.2 m``), counted only beyond the repulsion the logged position itself feels (the
  log already keeps clear of the shelves; otherwise a path along a shelf would not be an
  equilibrium and people would never rejoin their log).

Integration is semi-implicit Euler in ``n_substeps`` equal substeps per update, the speed
capped at ``max_speed``. A hard constraint keeps people out of shelves: a substep may not
bring a person's centre closer than ``person_radius`` to the static boundary (or closer
than it already was); the move is first slid along the boundary, and dropped if that
still violates it.

The per-step update works on Python floats, person by person: only the few people near
the robot react, and for a handful of people and pairs scalar arithmetic is several times
cheaper than numpy's per-call overhead. The nearest boundary point comes from a
:class:`BoundaryGrid` (exact: the same segment as a scan of all of them).

Units: positions [m], velocities [m/s], times [s], accelerations [m/s²].
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import NamedTuple

import numpy as np


@dataclass(frozen=True)
class SocialForceParams:
    """Parameters of the reactive-people model (defaults from the literature, see module).

    Literature values:
        tau: relaxation time [s] (Helbing & Molnár 1995).
        strength: interaction strength A [m/s²]; gamma, n, n_prime, lam: the shape
            parameters of the interaction (Moussaïd et al. 2009).
        wall_strength: U0 [m²/s²]; wall_range: R [m] (Helbing & Molnár 1995).
        anticipation_time: horizon of the collision-course test [s] (the 3 s
            anticipation horizon of Karamouzas, Skinner & Guy 2014, PRL 113, 238701).
    Modelling choices (this simulator's, not from the literature):
        robot_strength: A [m/s²] of the robot's interaction; the person does all the
            avoiding (a robot that ignores people does not yield as a pedestrian would),
            so it is a multiple of ``strength`` (4 A, chosen so that a goal-seeker's
            collisions on the built-in warehouse at least halve; 2 A left 53 %).
        interaction_range: people farther than this [m] exert no force.
        engage_distance: surface distance [m] to the robot at which a walking person
            starts reacting regardless of the collision course.
        course_margin: a walking person reacts when, at constant velocities, the robot's
            and their surfaces would come within this distance [m] in the next
            ``anticipation_time`` s.
        stopped_speed: logged speed [m/s] below which a person counts as stopped in the log.
        stopped_engage_distance, stopped_anticipation: a stopped person reacts only when
            the robot's surface is within this distance [m] or would touch them within
            this time [s] (the robot forces them to step aside).
        lookahead: grid steps ahead on the logged path a deviating person heads for.
        catch_up: a deviating person who no longer reacts to the robot walks back to
            their log at most ``catch_up`` times their logged speed plus
            ``catch_up_extra`` [m/s] (they hurry back a little); while reacting, at most
            at their logged speed.
        max_speed: speed cap [m/s].
        rejoin_distance, rejoin_speed: a deviating person whose position is within this
            distance [m] and velocity within this speed [m/s] of the log, and who no
            longer reacts to the robot, is back on the log.
        n_substeps: integration substeps per update.
    """

    tau: float = 0.5
    strength: float = 4.5
    robot_strength: float = 18.0
    gamma: float = 0.35
    n: float = 2.0
    n_prime: float = 3.0
    lam: float = 2.0
    wall_strength: float = 10.0
    wall_range: float = 0.2
    anticipation_time: float = 3.0
    interaction_range: float = 4.0
    engage_distance: float = 1.0
    course_margin: float = 0.5
    stopped_speed: float = 0.1
    stopped_engage_distance: float = 0.15
    stopped_anticipation: float = 2.0
    lookahead: int = 5
    catch_up: float = 1.3
    catch_up_extra: float = 0.3
    max_speed: float = 2.0
    rejoin_distance: float = 0.05
    rejoin_speed: float = 0.2
    n_substeps: int = 1

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ValueError(f"social force {f.name}: expected a number, got {value!r}")
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(
                    f"social force {f.name}: expected a finite number >= 0, got {value}"
                )
        for name in ("tau", "gamma", "wall_range", "max_speed"):
            if getattr(self, name) <= 0:
                raise ValueError(f"social force {name} must be > 0, got {getattr(self, name)}")
        for name in ("lookahead", "n_substeps"):
            if int(getattr(self, name)) != getattr(self, name) or getattr(self, name) < 1:
                raise ValueError(f"social force {name} must be an integer >= 1")


def nearest_boundary(
    points: np.ndarray, starts: np.ndarray, ends: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Distance (M,) [m] from points (M, 2) to the nearest of the segments (E, 2)-(E, 2) and
    the unit vector (M, 2) from that nearest point towards the point (vectorised; the
    per-recording tables)."""
    if len(starts) == 0:
        return np.full(len(points), np.inf), np.zeros_like(points)
    seg = ends - starts
    length2 = np.maximum(np.einsum("sk,sk->s", seg, seg), 1e-18)
    rel = points[:, None, :] - starts[None]
    u = np.clip(np.einsum("nsk,sk->ns", rel, seg) / length2, 0.0, 1.0)
    diff = rel - u[..., None] * seg
    d2 = np.einsum("nsk,nsk->ns", diff, diff)
    j = np.argmin(d2, axis=1)
    rows = np.arange(len(points))
    away = diff[rows, j]
    dist = np.sqrt(d2[rows, j])
    return dist, away / np.maximum(dist, 1e-12)[:, None]


class BoundaryGrid:
    """Nearest static-boundary point of single points, in Python floats (the per-step path).

    The bounding box of the segments (plus ``margin``) is cut into square cells of side
    ``cell`` [m]; each cell keeps, in their original order, the segments that can be the
    nearest one for some point of the cell (those within the cell centre's nearest distance
    plus the cell diagonal), so a query scans a handful of segments and returns the same
    segment as a scan of all of them (ties: the first). Points outside the grid scan all.
    :attr:`arrays` holds the same grid for the compiled kernel
    (:mod:`thor_sim.world.social_force_kernels`).
    """

    def __init__(
        self, starts: np.ndarray, ends: np.ndarray, cell: float = 0.5, margin: float = 2.0
    ) -> None:
        segs = [
            (
                float(sx),
                float(sy),
                float(ex - sx),
                float(ey - sy),
                max(float((ex - sx) ** 2 + (ey - sy) ** 2), 1e-18),
            )
            for (sx, sy), (ex, ey) in zip(starts.tolist(), ends.tolist(), strict=True)
        ]
        self._all = segs
        self.cell = float(cell)
        if not segs:
            self._x0 = self._y0 = 0.0
            self._nx = self._ny = 0
            self._cells: list[list[tuple[float, float, float, float, float]]] = []
            self.arrays = self._flatten([])
            return
        pts = np.concatenate([starts, ends])
        self._x0, self._y0 = (float(v) for v in pts.min(axis=0) - margin)
        span = pts.max(axis=0) - pts.min(axis=0) + 2.0 * margin
        nx, ny = (int(v) for v in np.ceil(span / cell))
        self._nx, self._ny = nx, ny
        cx = self._x0 + (np.arange(nx) + 0.5) * cell
        cy = self._y0 + (np.arange(ny) + 0.5) * cell
        centres = np.stack(np.meshgrid(cx, cy, indexing="ij"), axis=-1).reshape(-1, 2)
        seg = ends - starts
        length2 = np.maximum(np.einsum("sk,sk->s", seg, seg), 1e-18)
        rel = centres[:, None, :] - starts[None]
        u = np.clip(np.einsum("nsk,sk->ns", rel, seg) / length2, 0.0, 1.0)
        diff = rel - u[..., None] * seg
        d = np.sqrt(np.einsum("nsk,nsk->ns", diff, diff))  # (cells, E)
        # Any point of a cell is within half a diagonal of its centre; 1e-6 m of slack.
        keep = d <= d.min(axis=1, keepdims=True) + cell * math.sqrt(2.0) + 1e-6
        self._cells = [[segs[j] for j in np.flatnonzero(row)] for row in keep]
        self.arrays = self._flatten([np.flatnonzero(row) for row in keep])

    def _flatten(
        self, cells: list[np.ndarray]
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The grid as arrays for the compiled kernel: segments (E, 5) ``(sx, sy, dx, dy,
        length2)`` (the same floats), cell offsets (C + 1,) and the cells' segment
        indices, in order, and ``(x0, y0, cell, nx, ny)`` (5,)."""
        segs = np.array(self._all, dtype=np.float64).reshape(-1, 5)
        sizes = np.array([len(c) for c in cells], dtype=np.int64)
        cell_start = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
        cell_segs = np.concatenate(cells).astype(np.int64) if cells else np.zeros(0, dtype=np.int64)
        grid = np.array([self._x0, self._y0, self.cell, self._nx, self._ny], dtype=np.float64)
        return segs, cell_start, cell_segs, grid

    def nearest(self, x: float, y: float) -> tuple[float, float, float]:
        """Distance [m] from (x, y) to the nearest segment and the unit vector (ax, ay) from
        that nearest point towards (x, y) (``inf, 0, 0`` without segments)."""
        i = math.floor((x - self._x0) / self.cell)
        j = math.floor((y - self._y0) / self.cell)
        if 0 <= i < self._nx and 0 <= j < self._ny:
            segs = self._cells[i * self._ny + j]
        else:
            segs = self._all
        best, bx, by = math.inf, 0.0, 0.0
        for sx, sy, dx, dy, length2 in segs:
            rx, ry = x - sx, y - sy
            u = (rx * dx + ry * dy) / length2
            u = 0.0 if u < 0.0 else (1.0 if u > 1.0 else u)
            ex, ey = rx - u * dx, ry - u * dy
            d2 = ex * ex + ey * ey
            if d2 < best:
                best, bx, by = d2, ex, ey
        if best == math.inf:
            return math.inf, 0.0, 0.0
        dist = math.sqrt(best)
        inv = 1.0 / max(dist, 1e-12)
        return dist, bx * inv, by * inv


def wall_force_magnitude(distance: np.ndarray, p: SocialForceParams) -> np.ndarray:
    """Helbing & Molnár 1995 border repulsion ``U0 / R exp(-d / R)`` [m/s²] at distance d [m]."""
    return p.wall_strength / p.wall_range * np.exp(-distance / p.wall_range)


class Reacting(NamedTuple):
    """One reacting person at the start of an update (Python floats).

    Attributes:
        x, y, vx, vy: position [m] and velocity [m/s].
        tx, ty: the point on their logged path [m] due ``target_time`` s after the start.
        desired: speed cap of the driving term [m/s].
        me: their index in :attr:`Surroundings.others` (they do not repel themselves).
        near: the robot counts for them.
        ref_wall: the wall repulsion magnitude at their logged position [m/s²].
        dist, ax, ay: distance [m] to the nearest boundary point and the unit vector from it.
    """

    x: float
    y: float
    vx: float
    vy: float
    tx: float
    ty: float
    desired: float
    me: int
    near: bool
    ref_wall: float
    dist: float
    ax: float
    ay: float


@dataclass(frozen=True, eq=False)
class Surroundings:
    """What the reacting people respond to during one update.

    Attributes:
        others: ``(x, y, vx, vy)`` of every visible person at the start [m, m/s]
            (extrapolated at constant velocity).
        robot: the robot's ``(x, y, vx, vy)`` (constant velocity), or None.
        robot_offset: robot radius − person radius [m].
        boundary: the static boundary.
    """

    others: list[tuple[float, float, float, float]]
    robot: tuple[float, float, float, float] | None
    robot_offset: float
    boundary: BoundaryGrid


def _pair_force(
    x: float,
    y: float,
    vx: float,
    vy: float,
    ox: float,
    oy: float,
    ovx: float,
    ovy: float,
    dist: float,
    offset: float,
    strength: float,
    p: SocialForceParams,
) -> tuple[float, float]:
    """Moussaïd et al. 2009 force [m/s²] on a person at (x, y) moving at (vx, vy) from one
    at (ox, oy) moving at (ovx, ovy), ``dist`` apart (centres) [m]."""
    inv = 1.0 / max(dist, 1e-9)
    ex, ey = (ox - x) * inv, (oy - y) * inv
    dx = p.lam * (vx - ovx) + ex
    dy = p.lam * (vy - ovy) + ey
    dlen = max(math.hypot(dx, dy), 1e-9)
    tx, ty = dx / dlen, dy / dlen
    b = p.gamma * dlen
    # Signed angle from t to e (positive: the other lies to the left of the interaction).
    theta = math.atan2(tx * ey - ty * ex, tx * ex + ty * ey)
    base = strength * math.exp(-max(dist - offset, 0.0) / b)
    bt = b * theta
    along = base * math.exp(-((p.n_prime * bt) ** 2))
    side = base * math.exp(-((p.n * bt) ** 2))
    if theta < 0.0:  # exactly head-on: pass on the right
        side = -side
    # f = -(along t + side n_t), n_t = (-ty, tx) the left normal of t.
    return side * ty - along * tx, -(along * ty + side * tx)


def social_force_update(
    people: list[Reacting],
    target_time: float,
    duration: float,
    env: Surroundings,
    person_radius: float,
    p: SocialForceParams,
) -> list[tuple[float, float, float, float, float, float, float]]:
    """Advance the reacting ``people`` by ``duration`` [s] (each independently: the others
    and the robot move at constant velocity from the start).

    Returns per person the new ``(x, y, vx, vy, dist, ax, ay)``: position [m], velocity
    [m/s], and the distance [m] to the nearest boundary point and the unit vector from it.
    """
    n_sub = int(p.n_substeps)
    h = duration / n_sub
    reach, strength, tau, max_speed = p.interaction_range, p.strength, p.tau, p.max_speed
    wall_a, wall_r = p.wall_strength / p.wall_range, p.wall_range
    hypot, exp = math.hypot, math.exp
    out = []
    for q in people:
        x, y, vx, vy, dist, ax, ay = q.x, q.y, q.vx, q.vy, q.dist, q.ax, q.ay
        for s in range(n_sub):
            t0 = s * h
            # Driving term towards the lookahead point on the log.
            span = max(target_time - t0, h)
            wx, wy = (q.tx - x) / span, (q.ty - y) / span
            scale = min(1.0, q.desired / max(hypot(wx, wy), 1e-12))
            fx = (wx * scale - vx) / tau
            fy = (wy * scale - vy) / tau
            # Other people within range and the robot, extrapolated at constant velocity.
            for j, (ox, oy, ovx, ovy) in enumerate(env.others):
                if j == q.me:
                    continue
                if s:
                    ox, oy = ox + t0 * ovx, oy + t0 * ovy
                d = hypot(ox - x, oy - y)
                if d < reach:
                    gx, gy = _pair_force(x, y, vx, vy, ox, oy, ovx, ovy, d, 0.0, strength, p)
                    fx += gx
                    fy += gy
            if q.near and env.robot is not None:
                ox, oy, ovx, ovy = env.robot
                ox, oy = ox + t0 * ovx, oy + t0 * ovy
                d = hypot(ox - x, oy - y)
                gx, gy = _pair_force(
                    x, y, vx, vy, ox, oy, ovx, ovy, d, env.robot_offset, p.robot_strength, p
                )
                fx += gx
                fy += gy
            # Walls and obstacles, beyond what the logged position feels.
            extra = wall_a * exp(-dist / wall_r) - q.ref_wall
            if extra > 0.0:
                fx += extra * ax
                fy += extra * ay
            vx += h * fx
            vy += h * fy
            cap = min(1.0, max_speed / max(hypot(vx, vy), 1e-12))
            vx, vy = vx * cap, vy * cap
            x, y, vx, vy, dist, ax, ay = _constrained_move(
                x, y, vx, vy, h, dist, ax, ay, env.boundary, person_radius
            )
        out.append((x, y, vx, vy, dist, ax, ay))
    return out


def _constrained_move(
    x: float,
    y: float,
    vx: float,
    vy: float,
    h: float,
    dist: float,
    ax: float,
    ay: float,
    boundary: BoundaryGrid,
    radius: float,
) -> tuple[float, float, float, float, float, float, float]:
    """Move (x, y) by ``v h`` unless that brings the centre closer than ``radius`` to the
    static boundary (or closer than it already was): slide along the boundary, else stay.
    Returns the new position, velocity, boundary distance and away-vector."""
    floor = min(dist, radius) - 1e-9
    nx, ny = x + h * vx, y + h * vy
    new = boundary.nearest(nx, ny)
    if new[0] >= floor:
        return nx, ny, vx, vy, *new
    into = min(vx * ax + vy * ay, 0.0)
    svx, svy = vx - into * ax, vy - into * ay  # drop the component towards the boundary
    sx, sy = x + h * svx, y + h * svy
    slid = boundary.nearest(sx, sy)
    if slid[0] >= floor:
        return sx, sy, svx, svy, *slid
    return x, y, 0.0, 0.0, dist, ax, ay
