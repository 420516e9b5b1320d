"""The social-force update of the reacting people, compiled (numba).

:func:`social_force_update_compiled` is a drop-in for
:func:`thor_sim.world.social_force.social_force_update` (the Python-float reference,
kept as the test oracle): the kernel performs the same IEEE double operations in the
same order, so its results are bit-identical (``tests/test_social_force_kernels.py``
compares single updates and whole reactive episodes). What that takes:

* ``math.hypot`` is CPython's algorithm (:func:`thor_sim.world.pyfloat.py_hypot`), not
  libm's, which differs in the last bit in some cases;
* ``v ** 2`` in the reference is libm's ``pow(v, 2.0)``, which is not always ``v * v``
  (about 0.1 % of doubles differ in the last bit); the kernel calls ``math.pow`` with the
  exponent read from the constants array, so the compiler cannot turn it into ``v * v``
  (:func:`py_square`);
* Python's ``max(a, b)`` / ``min(a, b)`` keep ``a`` unless ``b`` is strictly larger /
  smaller (:func:`_max`, :func:`_min`), which matters for NaN;
* ``math.exp``, ``math.atan2`` and ``math.sqrt`` are libm's in both; no fast-math, so no
  fused multiply-adds.

The nearest boundary point uses the :class:`~thor_sim.world.social_force.BoundaryGrid`'s
cells flattened into arrays (:attr:`BoundaryGrid.arrays`), scanned in the same order.

Units: positions [m], velocities [m/s], times [s], accelerations [m/s²].
"""

from __future__ import annotations

import math
from itertools import chain

import numpy as np
from numba import njit

from thor_sim.world.pyfloat import py_hypot
from thor_sim.world.social_force import (
    Reacting,
    SocialForceParams,
    Surroundings,
)

# Layout of the constants array (kernel_constants).
_N_SUB, _REACH, _STRENGTH, _ROBOT_STRENGTH, _TAU, _MAX_SPEED = 0, 1, 2, 3, 4, 5
_WALL_A, _WALL_R, _LAM, _GAMMA, _N, _N_PRIME, _TWO = 6, 7, 8, 9, 10, 11, 12
N_CONSTANTS = 13

HEAD = 11
"""Length of the head of the kernel's packed scene (see :func:`social_force_kernel`)."""
_chain = chain.from_iterable

# Layout of a person's row (the fields of Reacting, in order).
_X, _Y, _VX, _VY, _TX, _TY, _DESIRED, _ME, _NEAR, _REF_WALL, _DIST, _AX, _AY = range(13)


def kernel_constants(p: SocialForceParams) -> np.ndarray:
    """The parameters the kernel reads, as a (N_CONSTANTS,) float64 array (computed as
    the reference computes them: ``wall_a = U0 / R``)."""
    out = np.empty(N_CONSTANTS)
    out[_N_SUB] = int(p.n_substeps)
    out[_REACH] = p.interaction_range
    out[_STRENGTH] = p.strength
    out[_ROBOT_STRENGTH] = p.robot_strength
    out[_TAU] = p.tau
    out[_MAX_SPEED] = p.max_speed
    out[_WALL_A] = p.wall_strength / p.wall_range
    out[_WALL_R] = p.wall_range
    out[_LAM] = p.lam
    out[_GAMMA] = p.gamma
    out[_N] = p.n
    out[_N_PRIME] = p.n_prime
    out[_TWO] = 2.0  # the exponent of ``v ** 2``, opaque to the compiler
    return out


@njit(cache=True, inline="always")
def _max(a: float, b: float) -> float:
    """Python's ``max(a, b)``: ``b`` only when strictly larger."""
    return b if b > a else a


@njit(cache=True, inline="always")
def _min(a: float, b: float) -> float:
    """Python's ``min(a, b)``: ``b`` only when strictly smaller."""
    return b if b < a else a


@njit(cache=True, inline="always")
def py_square(v: float, two: float) -> float:
    """Python's ``v ** 2``: libm's ``pow(v, two)`` with ``two == 2.0`` read at run time
    (a constant exponent would be compiled to ``v * v``, which rounds differently for
    about 0.1 % of doubles)."""
    return math.pow(v, two)


@njit(cache=True)
def nearest_compiled(
    x: float,
    y: float,
    segs: np.ndarray,
    cell_start: np.ndarray,
    cell_segs: np.ndarray,
    grid: np.ndarray,
) -> tuple[float, float, float]:
    """:meth:`BoundaryGrid.nearest`: distance [m] from (x, y) to the nearest segment and
    the unit vector from that point towards (x, y); ``segs`` (E, 5) rows ``(sx, sy, dx,
    dy, length2)``, cell ``c``'s segments ``cell_segs[cell_start[c]:cell_start[c + 1]]``,
    ``grid`` = ``(x0, y0, cell, nx, ny)``."""
    x0, y0, cell = grid[0], grid[1], grid[2]
    nx, ny = grid[3], grid[4]
    fi = math.floor((x - x0) / cell)
    fj = math.floor((y - y0) / cell)
    inside = fi >= 0.0 and fi < nx and fj >= 0.0 and fj < ny
    if inside:
        c = int(fi) * int(ny) + int(fj)
        lo, hi = cell_start[c], cell_start[c + 1]
    else:
        lo, hi = 0, len(segs)
    best, bx, by = math.inf, 0.0, 0.0
    for m in range(lo, hi):
        s = cell_segs[m] if inside else m
        sx, sy, dx, dy, length2 = segs[s, 0], segs[s, 1], segs[s, 2], segs[s, 3], segs[s, 4]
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
    inv = 1.0 / _max(dist, 1e-12)
    return dist, bx * inv, by * inv


@njit(cache=True, inline="always")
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
    c: np.ndarray,
) -> tuple[float, float]:
    """:func:`thor_sim.world.social_force._pair_force` (``c``: the constants)."""
    lam, two = c[_LAM], c[_TWO]
    inv = 1.0 / _max(dist, 1e-9)
    ex, ey = (ox - x) * inv, (oy - y) * inv
    dx = lam * (vx - ovx) + ex
    dy = lam * (vy - ovy) + ey
    dlen = _max(py_hypot(dx, dy), 1e-9)
    tx, ty = dx / dlen, dy / dlen
    b = c[_GAMMA] * dlen
    theta = math.atan2(tx * ey - ty * ex, tx * ex + ty * ey)
    base = strength * math.exp(-_max(dist - offset, 0.0) / b)
    bt = b * theta
    along = base * math.exp(-py_square(c[_N_PRIME] * bt, two))
    side = base * math.exp(-py_square(c[_N] * bt, two))
    if theta < 0.0:
        side = -side
    return side * ty - along * tx, -(along * ty + side * tx)


@njit(cache=True)
def social_force_kernel(
    scene: np.ndarray,
    c: np.ndarray,
    segs: np.ndarray,
    cell_start: np.ndarray,
    cell_segs: np.ndarray,
    grid: np.ndarray,
) -> np.ndarray:
    """:func:`thor_sim.world.social_force.social_force_update` on arrays. ``scene`` packs
    the update's inputs in one float64 array (one conversion, one argument): the
    :data:`HEAD` ``(N, M, target_time, duration, robot_offset, person_radius, has_robot,
    robot x, y, vx, vy)``, then N rows of the 13 :class:`Reacting` fields (``me`` and
    ``near`` as floats), then the M ``(x, y, vx, vy)`` of the others. ``c``: the
    :func:`kernel_constants`; the rest: :attr:`BoundaryGrid.arrays`. Returns (N, 7)
    ``(x, y, vx, vy, dist, ax, ay)``."""
    n_people, n_others = int(scene[0]), int(scene[1])
    people = scene[HEAD : HEAD + 13 * n_people].reshape(n_people, 13)
    others = scene[HEAD + 13 * n_people : HEAD + 13 * n_people + 4 * n_others].reshape(n_others, 4)
    return advance_people(
        people,
        scene[2],
        scene[3],
        others,
        scene[6] != 0.0,
        scene[7:HEAD],
        scene[4],
        scene[5],
        c,
        segs,
        cell_start,
        cell_segs,
        grid,
    )


@njit(cache=True)
def advance_people(
    people: np.ndarray,
    target_time: float,
    duration: float,
    others: np.ndarray,
    has_robot: bool,
    robot: np.ndarray,
    robot_offset: float,
    person_radius: float,
    c: np.ndarray,
    segs: np.ndarray,
    cell_start: np.ndarray,
    cell_segs: np.ndarray,
    grid: np.ndarray,
) -> np.ndarray:
    """The update itself: ``people`` (N, 13) :class:`Reacting` rows, ``others`` (M, 4),
    ``robot`` (4,) ``(x, y, vx, vy)`` (read when ``has_robot``). Returns (N, 7)."""
    n_sub = int(c[_N_SUB])
    h = duration / n_sub
    reach, strength, tau, max_speed = c[_REACH], c[_STRENGTH], c[_TAU], c[_MAX_SPEED]
    wall_a, wall_r = c[_WALL_A], c[_WALL_R]
    out = np.empty((len(people), 7))
    for i in range(len(people)):
        q = people[i]
        x, y, vx, vy = q[_X], q[_Y], q[_VX], q[_VY]
        dist, ax, ay = q[_DIST], q[_AX], q[_AY]
        me = int(q[_ME])
        for s in range(n_sub):
            t0 = s * h
            span = _max(target_time - t0, h)
            wx, wy = (q[_TX] - x) / span, (q[_TY] - y) / span
            scale = _min(1.0, q[_DESIRED] / _max(py_hypot(wx, wy), 1e-12))
            fx = (wx * scale - vx) / tau
            fy = (wy * scale - vy) / tau
            for j in range(len(others)):
                if j == me:
                    continue
                ox, oy, ovx, ovy = others[j, 0], others[j, 1], others[j, 2], others[j, 3]
                if s:
                    ox, oy = ox + t0 * ovx, oy + t0 * ovy
                d = py_hypot(ox - x, oy - y)
                if d < reach:
                    gx, gy = _pair_force(x, y, vx, vy, ox, oy, ovx, ovy, d, 0.0, strength, c)
                    fx += gx
                    fy += gy
            if q[_NEAR] != 0.0 and has_robot:
                ovx, ovy = robot[2], robot[3]
                ox, oy = robot[0] + t0 * ovx, robot[1] + t0 * ovy
                d = py_hypot(ox - x, oy - y)
                gx, gy = _pair_force(
                    x, y, vx, vy, ox, oy, ovx, ovy, d, robot_offset, c[_ROBOT_STRENGTH], c
                )
                fx += gx
                fy += gy
            extra = wall_a * math.exp(-dist / wall_r) - q[_REF_WALL]
            if extra > 0.0:
                fx += extra * ax
                fy += extra * ay
            vx += h * fx
            vy += h * fy
            cap = _min(1.0, max_speed / _max(py_hypot(vx, vy), 1e-12))
            vx, vy = vx * cap, vy * cap
            # The constrained move (social_force._constrained_move).
            floor = _min(dist, person_radius) - 1e-9
            nx, ny = x + h * vx, y + h * vy
            nd, nax, nay = nearest_compiled(nx, ny, segs, cell_start, cell_segs, grid)
            if nd >= floor:
                x, y, dist, ax, ay = nx, ny, nd, nax, nay
                continue
            into = _min(vx * ax + vy * ay, 0.0)
            svx, svy = vx - into * ax, vy - into * ay
            sx, sy = x + h * svx, y + h * svy
            sd, sax, say = nearest_compiled(sx, sy, segs, cell_start, cell_segs, grid)
            if sd >= floor:
                x, y, vx, vy, dist, ax, ay = sx, sy, svx, svy, sd, sax, say
            else:
                vx, vy = 0.0, 0.0
        out[i, 0], out[i, 1], out[i, 2], out[i, 3] = x, y, vx, vy
        out[i, 4], out[i, 5], out[i, 6] = dist, ax, ay
    return out


_NO_ROBOT = (0.0, 0.0, 0.0, 0.0, 0.0)


def social_force_update_compiled(
    people: list[Reacting],
    target_time: float,
    duration: float,
    env: Surroundings,
    person_radius: float,
    p: SocialForceParams,
    constants: np.ndarray | None = None,
) -> list[list[float]]:
    """:func:`thor_sim.world.social_force.social_force_update`, compiled, bit for bit:
    per person the new ``[x, y, vx, vy, dist, ax, ay]`` (Python floats). ``constants``:
    :func:`kernel_constants` of ``p``, precomputed (computed here when None)."""
    if not people:
        return []
    c = kernel_constants(p) if constants is None else constants
    robot = _NO_ROBOT if env.robot is None else (1.0, *env.robot)
    head = (len(people), len(env.others), target_time, duration, env.robot_offset, person_radius)
    size = HEAD + 13 * len(people) + 4 * len(env.others)
    scene = np.fromiter(_chain((head, robot, *people, *env.others)), np.float64, size)
    segs, cell_start, cell_segs, grid = env.boundary.arrays
    return social_force_kernel(scene, c, segs, cell_start, cell_segs, grid).tolist()
