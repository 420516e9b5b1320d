"""One reactive-people step compiled: :meth:`ReactiveCrowd.plan`'s arithmetic in one call.

:func:`plan_kernel` does, on the crowd's and the recording index's arrays, what the
Python-float path of :meth:`thor_sim.world.reactive.ReactiveCrowd.plan` does between
finding the visible people and writing the tables: who engages with the robot
(``_engaged``), the reacting people's lookahead targets and speed caps (``_people``),
the social-force update (:func:`thor_sim.world.social_force_kernels.advance_people`) and
the back-on-the-log test; with the same IEEE double operations in the same order (see
:mod:`thor_sim.world.social_force_kernels` for what that takes), so the tables are
bit-identical (``tests/test_social_force_kernels.py``, whole episodes).

Units: positions [m], velocities [m/s], times [s].
"""

from __future__ import annotations

import math
from typing import Final

import numpy as np
from numba import njit

from thor_sim.world.index import GridTables
from thor_sim.world.pyfloat import py_hypot
from thor_sim.world.social_force import BoundaryGrid, SocialForceParams
from thor_sim.world.social_force_kernels import (
    N_CONSTANTS,
    _max,
    _min,
    advance_people,
    kernel_constants,
)

# Layout of plan_constants.
_NEAR, _HORIZON, _STOP_HORIZON, _ENGAGE, _STOP_ENGAGE, _MARGIN = 0, 1, 2, 3, 4, 5
_LOOKAHEAD, _CATCH_UP, _CATCH_UP_EXTRA, _REJOIN_D, _REJOIN_V, _WALL_A, _WALL_R = range(6, 13)
_N_PLAN = 13

OBS: Final[int] = 8
"""Observed history steps (the forecast input window)."""

RecordingTables = tuple[
    np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray
]
"""The recording's arguments of :func:`plan_kernel` (``log`` .. ``cells``)."""


def plan_constants(p: SocialForceParams) -> np.ndarray:
    """The engagement, target and rejoin parameters :func:`plan_kernel` reads (13,)."""
    return np.array(
        [
            p.interaction_range,
            p.anticipation_time,
            p.stopped_anticipation,
            p.engage_distance,
            p.stopped_engage_distance,
            p.course_margin,
            int(p.lookahead),
            p.catch_up,
            p.catch_up_extra,
            p.rejoin_distance,
            p.rejoin_speed,
            p.wall_strength / p.wall_range,
            p.wall_range,
        ],
        dtype=np.float64,
    )


def recording_tables(
    log_pos: np.ndarray,
    log_vel: np.ndarray,
    valid: np.ndarray,
    stopped: np.ndarray,
    times: np.ndarray,
    ref_dist: np.ndarray,
    ref_away: np.ndarray,
    params: SocialForceParams,
    person_radius: float,
    boundary: BoundaryGrid,
) -> RecordingTables:
    """:func:`plan_kernel`'s recording arguments, packed once per crowd: the logged
    positions and segment velocities (P, T, 2), ``valid`` / ``stopped`` (P, T), the
    times (T,) [s], the logged samples' boundary distance (P, T) [m] and away-vector
    (P, T, 2), the model's parameters, the person radius [m] and the boundary grid."""
    clock = np.zeros((2, len(times)))
    clock[0] = times
    clock[1, :-1] = np.diff(times)
    segs, cell_start, cell_segs, grid = boundary.arrays
    consts = np.concatenate(
        [plan_constants(params), kernel_constants(params), [float(person_radius)], grid]
    )
    return (
        np.stack([log_pos, log_vel]),
        np.concatenate([ref_dist[..., None], ref_away], axis=-1),
        np.stack([valid, stopped]),
        clock,
        consts,
        np.ascontiguousarray(segs, dtype=np.float64),
        np.concatenate([cell_start, cell_segs]).astype(np.int64),
    )


@njit(cache=True)
def plan_kernel(
    k: int,
    has_robot: bool,
    robot_radius: float,
    rx: float,
    ry: float,
    rvx: float,
    rvy: float,
    any_changed: int,
    sim: np.ndarray,
    state: np.ndarray,
    changed: np.ndarray,
    last_changed: np.ndarray,
    deviating: np.ndarray,
    log: np.ndarray,
    ref: np.ndarray,
    flags: np.ndarray,
    clock: np.ndarray,
    consts: np.ndarray,
    segs: np.ndarray,
    cells: np.ndarray,
) -> tuple[int, int]:
    """:meth:`ReactiveCrowd.plan` of sample ``k + 1`` on arrays: the reacting people among
    those visible on segment ``k`` (tracked at ``k`` and ``k + 1``, in row order), written
    into the simulated tables.

    Per call: the robot's radius [m], centre and velocity (read when ``has_robot``) and
    ``any_changed``, the last sample written off the log so far. The episode's tables
    (:func:`episode_tables`), updated in place: ``sim`` (3, P, T, 2) the simulated
    positions, segment and sample velocities, ``state`` (P, 5) ``(vx, vy, dist, ax, ay)``
    of the ``deviating`` (P,) people, ``changed`` (P, T) and ``last_changed`` (P,)
    (written as :meth:`ReactiveCrowd._write` writes them). The recording's
    (:func:`recording_tables`): ``log`` (2, P, T, 2) the logged positions and segment
    velocities, ``ref`` (P, T, 3) the logged samples' boundary distance and away-vector,
    ``flags`` (2, P, T) tracked and stopped in the log, ``clock`` (2, T) the times and
    the steps after them [s], ``consts`` :func:`plan_constants`, the social-force
    constants, the person radius and the boundary grid's ``(x0, y0, cell, nx, ny)``,
    ``segs`` (E, 5) and ``cells`` the grid's cell offsets followed by its cells' segments.

    Returns the number of people written (0: the tables did not change) and the new
    ``any_changed``."""
    pos, seg_vel, sample_vel = sim[0], sim[1], sim[2]
    log_pos, log_vel = log[0], log[1]
    valid, stopped = flags[0], flags[1]
    times, dts = clock[0], clock[1]
    pc, c = consts[:_N_PLAN], consts[_N_PLAN : _N_PLAN + N_CONSTANTS]
    person_radius = consts[_N_PLAN + N_CONSTANTS]
    grid = consts[_N_PLAN + N_CONSTANTS + 1 :]
    n_cells = int(grid[3]) * int(grid[4])
    cell_start, cell_segs = cells[: n_cells + 1], cells[n_cells + 1 :]
    # A deviating person whose log ends disappears with it.
    for r in range(len(deviating)):
        if deviating[r] and not (valid[r, k] and valid[r, k + 1]):
            deviating[r] = False
    if not (has_robot or deviating.any()):
        return 0, any_changed
    rows = np.empty(len(deviating), dtype=np.int64)
    n = 0
    for r in range(len(deviating)):
        if valid[r, k] and valid[r, k + 1]:
            rows[n] = r
            n += 1
    if n == 0:
        return 0, any_changed
    others = np.empty((n, 4))
    for i in range(n):
        r = rows[i]
        others[i, 0], others[i, 1] = pos[r, k, 0], pos[r, k, 1]
        if deviating[r]:
            others[i, 2], others[i, 3] = state[r, 0], state[r, 1]
        else:
            others[i, 2], others[i, 3] = log_vel[r, k, 0], log_vel[r, k, 1]
    engaged = np.zeros(n, dtype=np.bool_)
    near = np.zeros(n, dtype=np.bool_)
    if has_robot:
        reach = robot_radius + person_radius
        near_range = pc[_NEAR] + robot_radius
        for i in range(n):
            x, y, vx, vy = others[i, 0], others[i, 1], others[i, 2], others[i, 3]
            ex, ey = x - rx, y - ry
            dist = py_hypot(ex, ey)
            close = dist < near_range
            near[i] = close
            still = stopped[rows[i], k]
            if not (close or still):
                continue
            surface = dist - reach
            wx, wy = vx - rvx, vy - rvy
            w2 = wx * wx + wy * wy
            t = -(ex * wx + ey * wy) / w2 if w2 > 1e-12 else 0.0
            t = _min(_max(t, 0.0), pc[_STOP_HORIZON] if still else pc[_HORIZON])
            gap = py_hypot(ex + t * wx, ey + t * wy) - reach
            if still:
                engaged[i] = surface < pc[_STOP_ENGAGE] or gap < 0.0
            else:
                engaged[i] = surface < pc[_ENGAGE] or gap < pc[_MARGIN]
    n_active = 0
    for i in range(n):
        if engaged[i] or deviating[rows[i]]:
            n_active += 1
    if n_active == 0:
        return 0, any_changed
    # The reacting people (ReactiveCrowd._people).
    n_steps = times.shape[0]
    steps = int(_min(pc[_LOOKAHEAD], float(n_steps - 1 - k)))
    duration = times[k + steps] - times[k]
    wall_a, wall_r = pc[_WALL_A], pc[_WALL_R]
    people = np.empty((n_active, 13))
    active = np.empty(n_active, dtype=np.int64)
    a = 0
    for i in range(n):
        r = rows[i]
        if not (engaged[i] or deviating[r]):
            continue
        active[a] = i
        run = 1
        while run < steps and valid[r, k + 1 + run]:
            run += 1
        tx, ty = log_pos[r, k + run, 0], log_pos[r, k + run, 1]
        lx, ly = log_pos[r, k, 0], log_pos[r, k, 1]
        span = times[k + run] - times[k]
        px, py = tx - lx, ty - ly
        logged_speed = py_hypot(px, py) / span
        scale = duration / span
        q = people[a]
        q[0], q[1], q[2], q[3] = others[i, 0], others[i, 1], others[i, 2], others[i, 3]
        q[4], q[5] = lx + px * scale, ly + py * scale
        q[6] = logged_speed if engaged[i] else pc[_CATCH_UP] * logged_speed + pc[_CATCH_UP_EXTRA]
        q[7] = i
        q[8] = 1.0 if near[i] else 0.0
        ref_k = ref[r, k, 0]
        q[9] = wall_a * math.exp(-_min(ref_k, ref[r, k + 1, 0]) / wall_r)
        if deviating[r]:
            q[10], q[11], q[12] = state[r, 2], state[r, 3], state[r, 4]
        else:
            q[10], q[11], q[12] = ref_k, ref[r, k, 1], ref[r, k, 2]
        a += 1
    robot4 = np.array([rx, ry, rvx, rvy])
    offset = robot_radius - person_radius
    moved = advance_people(
        people,
        duration,
        dts[k],
        others,
        has_robot,
        robot4,
        offset,
        person_radius,
        c,
        segs,
        cell_start,
        cell_segs,
        grid,
    )
    # Back on the log: close to it in position and velocity, and not reacting any more.
    for a in range(n_active):
        i = active[a]
        r = rows[i]
        x, y, vx, vy = moved[a, 0], moved[a, 1], moved[a, 2], moved[a, 3]
        lx, ly = log_pos[r, k + 1, 0], log_pos[r, k + 1, 1]
        lvx, lvy = log_vel[r, k + 1, 0], log_vel[r, k + 1, 1]
        if (
            not engaged[i]
            and py_hypot(x - lx, y - ly) < pc[_REJOIN_D]
            and py_hypot(vx - lvx, vy - lvy) < pc[_REJOIN_V]
        ):
            deviating[r] = False
            x, y = lx, ly
        else:
            for m in range(5):
                state[r, m] = moved[a, 2 + m]
            deviating[r] = True
        if _write_row(r, k, x, y, lx, ly, dts, pos, valid, seg_vel, sample_vel, changed):
            last_changed[r] = any_changed = k + 1
    return n_active, any_changed


@njit(cache=True)
def _write_row(
    r: int,
    k: int,
    x: float,
    y: float,
    lx: float,
    ly: float,
    dts: np.ndarray,
    pos: np.ndarray,
    valid: np.ndarray,
    seg_vel: np.ndarray,
    sample_vel: np.ndarray,
    changed: np.ndarray,
) -> bool:
    """Store sample ``k + 1`` of row ``r`` at ``(x, y)`` (logged ``(lx, ly)``) and the
    velocities it changes, as :meth:`ReactiveCrowd._write` does. Returns True when the
    velocities at ``k + 1`` differ from the log (the sample or the one before is off it)."""
    k1 = k + 1
    off = x != lx or y != ly
    changed[r, k1] = off
    pos[r, k1, 0], pos[r, k1, 1] = x, y
    dt = dts[k]
    vx, vy = (x - pos[r, k, 0]) / dt, (y - pos[r, k, 1]) / dt
    seg_vel[r, k, 0] = sample_vel[r, k1, 0] = vx
    seg_vel[r, k, 1] = sample_vel[r, k1, 1] = vy
    if k + 2 < pos.shape[1] and valid[r, k + 2]:
        # The segment after k + 1 now starts elsewhere.
        dt1 = dts[k1]
        vx, vy = (pos[r, k + 2, 0] - x) / dt1, (pos[r, k + 2, 1] - y) / dt1
        seg_vel[r, k1, 0], seg_vel[r, k1, 1] = vx, vy
    # Velocities at k + 1 differ from the log also when only sample k was off.
    return off or changed[r, k]


def history_rows(
    pos_py: list[list[tuple[float, float]]],
    pos: np.ndarray,
    sel: list[int],
    rows: list[int],
    g: int,
    dt: float,
    grid: GridTables,
    positions: np.ndarray,
    velocities: np.ndarray,
) -> None:
    """Write the simulated history windows at grid step ``g`` of the batch entries ``sel``
    (recording rows ``rows[i]``) into ``positions`` / ``velocities`` (M, OBS, 2): Python
    floats (the reference of :func:`history_rows_compiled`); ``pos`` (P, T, 2) and
    ``pos_py`` (``[k][row] -> (x, y)``) the same simulated positions [m]."""
    top = len(pos_py) - 1
    for i in sel:
        r = rows[i]
        first = OBS - int(grid.run[g, r])  # window index of the first tracked step
        if first == 0 and g >= OBS:  # tracked all through the window: one slice
            span = pos[r, g - OBS : g + 1]  # (OBS + 1, 2), the first one before
            positions[i] = span[1:]
            velocities[i] = (span[1:] - span[:-1]) / dt
            if not grid.back_valid[g - OBS + 1, r]:
                velocities[i, 0] = 0.0
            continue
        back_valid = grid.back_valid[:, r]
        window, speeds = [], []
        for step in range(OBS):
            src = min(max(g - (OBS - 1) + max(step, first), 0), top)
            x, y = pos_py[src][r]
            window.append((x, y))
            if step >= first and back_valid[src]:
                px, py = pos_py[max(src - 1, 0)][r]
                speeds.append(((x - px) / dt, (y - py) / dt))
            else:
                speeds.append((0.0, 0.0))
        positions[i] = window
        velocities[i] = speeds


@njit(cache=True)
def history_rows_compiled(
    pos: np.ndarray,
    sel: np.ndarray,
    rows: np.ndarray,
    g: int,
    dt: float,
    run: np.ndarray,
    back_valid: np.ndarray,
    positions: np.ndarray,
    velocities: np.ndarray,
) -> None:
    """:func:`history_rows` compiled, bit for bit (``run`` / ``back_valid`` (T, P): the
    grid tables')."""
    top = pos.shape[1] - 1
    for i in sel:
        r = rows[i]
        first = OBS - int(run[g, r])
        full = first == 0 and g >= OBS
        for step in range(OBS):
            src = (
                min(max(g - (OBS - 1) + max(step, first), 0), top)
                if not full
                else g - (OBS - 1) + step
            )
            x, y = pos[r, src, 0], pos[r, src, 1]
            positions[i, step, 0], positions[i, step, 1] = x, y
            if full or (step >= first and back_valid[src, r]):
                prev = max(src - 1, 0)
                velocities[i, step, 0] = (x - pos[r, prev, 0]) / dt
                velocities[i, step, 1] = (y - pos[r, prev, 1]) / dt
            else:
                velocities[i, step, 0], velocities[i, step, 1] = 0.0, 0.0
        if full and not back_valid[g - OBS + 1, r]:
            velocities[i, 0, 0], velocities[i, 0, 1] = 0.0, 0.0
