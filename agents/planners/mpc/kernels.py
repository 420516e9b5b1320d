"""The compiled decision of ``predictive-mpc`` (:class:`agents.planners.mpc.planner.PredictiveMPC`).

One call runs a whole decision: the three deterministic sequences (warm start, braking,
along the cost-to-go), ``iterations`` MPPI rounds over the pre-drawn noise, the final
average and the choice between it and the best single sample. Each sequence is rolled
out with the env's step (:mod:`envs.dynamics`) and costed in one pass over its steps
and the relevant people, the layout's fields read as the field kernel of
:mod:`thor_sim.world.fields` reads them (:func:`_fields_at`: its
:func:`~thor_sim.world.fields.locate` and :func:`~thor_sim.world.fields.cell_value`
written out and inlined, so the loop counts no references on the field's arrays). The
rollouts, projections and costs are inlined into :func:`decide_flat` for the same reason.

Its plain form (:mod:`agents.planners.mpc.kernels_reference`: the field kernel's calls,
helpers called) is the reference this equals bit for bit (``tests/test_mpc_fast_kernel.py``,
whole episodes in ``tests/test_mpc_fast_path.py``). The numpy formulation of the same
decision (:func:`agents.planners.mpc.numpy_reference.plan_numpy`, with the cost of
:class:`agents.planners.mpc.cost.SequenceCost`) is the reference of the formulas
(``tests/test_mpc_kernels.py``): the same operations per element, summed in a different
order (plain loops here, BLAS and numpy's pairwise sums there), so the two agree to
rounding, not bit for bit. A decision is about 0.1 ms here against about 0.9 ms for the
numpy formulation, whose time is mostly numpy's per-call overhead on small arrays.

Layouts: commands (N, T, 2) (sequence, step, axis: speed [m/s] and turn rate [rad/s],
holonomic robot-frame velocity [m/s]); robot-frame positions (N, T) complex x + iy [m];
people (M, T) complex. The structured arguments (the decision's scalars, the per-step
weights, the start, the samples, the frame, the people) are those of
:mod:`agents.planners.mpc.records`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from envs.dynamics import approach, cap_norm, unicycle_displacement
from thor_sim.world.fields import CellField, field_at


@njit(cache=True, inline="always")
def _project(increments: np.ndarray, u0: np.ndarray, config: np.ndarray, out: np.ndarray) -> None:
    """Feasible commands (T, 2) into ``out`` from per-step increments (T, 2): each change
    within the acceleration limits, commands inside the command box."""
    cfg = config[0]
    holonomic = cfg.holonomic
    lo0, lo1, hi0, hi1, du0, du1 = cfg.lo_0, cfg.lo_1, cfg.hi_0, cfg.hi_1, cfg.du_0, cfg.du_1
    a0 = 0.0
    a1 = 0.0
    for t in range(increments.shape[0]):
        d0 = increments[t, 0]
        d1 = increments[t, 1]
        if holonomic:
            norm = max(math.sqrt(d0 * d0 + d1 * d1), 1e-12)
            f = min(1.0, du0 / norm)
            a0 += d0 * f
            a1 += d1 * f
            c0 = a0 + u0[0]
            c1 = a1 + u0[1]
            speed = max(math.sqrt(c0 * c0 + c1 * c1), 1e-12)
            g = min(1.0, hi0 / speed)
            out[t, 0] = c0 * g
            out[t, 1] = c1 * g
        else:
            a0 += min(max(d0, -du0), du0)
            a1 += min(max(d1, -du1), du1)
            out[t, 0] = min(max(a0 + u0[0], lo0), hi0)
            out[t, 1] = min(max(a1 + u0[1], lo1), hi1)


@njit(cache=True, inline="always")
def _approach(
    u0: np.ndarray, target0: float, target1: float, config: np.ndarray, out: np.ndarray
) -> None:
    """(T, 2) commands into ``out`` approaching the constant command (target0, target1) as
    fast as the acceleration limits allow (the env's step, :mod:`envs.dynamics`)."""
    cfg = config[0]
    c0, c1 = u0[0], u0[1]
    for t in range(out.shape[0]):
        if cfg.holonomic:
            d0, d1 = cap_norm(target0 - c0, target1 - c1, cfg.du_0)
            c0, c1 = c0 + d0, c1 + d1
        else:
            c0 = approach(c0, target0, cfg.du_0)
            c1 = approach(c1, target1, cfg.du_1)
        out[t, 0] = c0
        out[t, 1] = c1


@njit(cache=True, inline="always")
def _fields_at(
    coef: np.ndarray, cx: int, cy: int, outside: np.ndarray, gx: float, gy: float
) -> tuple[float, float]:
    """The clearance and the cost-to-go (channels 0 and 1) at the cell coordinates
    (gx, gy) of a :class:`~thor_sim.world.fields.CellField` (its coefficients, cells_x,
    cells_y, outside): :func:`~thor_sim.world.fields.locate` and
    :func:`~thor_sim.world.fields.cell_value` written out, the same operations. Inlined
    into the cost, whose loop then counts no references: a compiled call that passes the
    field counts two on each of its arrays, atomically, which was most of a rolled-out
    step's time."""
    ux = min(max(gx, 0.0), float(cx))
    uy = min(max(gy, 0.0), float(cy))
    ix = min(int(ux), cx - 1)
    iy = min(int(uy), cy - 1)
    k, fx, fy = ix * cy + iy, ux - ix, uy - iy
    clear = ((coef[k, 3, 0] * fx + coef[k, 2, 0]) * fy + coef[k, 0, 0]) + (coef[k, 1, 0] * fx)
    ctg = ((coef[k, 3, 1] * fx + coef[k, 2, 1]) * fy + coef[k, 0, 1]) + (coef[k, 1, 1] * fx)
    if ux != gx or uy != gy:
        beyond = math.hypot(gx - ux, gy - uy)
        if beyond > 0.0:
            clear += beyond * outside[0]
            ctg += beyond * outside[1]
    return clear, ctg


@njit(cache=True, inline="always")
def _cost(
    cmd: np.ndarray,
    u0: np.ndarray,
    config: np.ndarray,
    steps: np.ndarray,
    field: CellField,
    rot: complex,
    origin: complex,
    people: np.ndarray,
    people_step: np.ndarray,
    path: np.ndarray,
) -> float:
    """J of one feasible command sequence (T, 2); its robot-frame positions into ``path``
    (T,) complex. ``config`` (1,) and ``steps`` (T,): the records of
    :mod:`agents.planners.mpc.records`; robot frame → cell coordinates ``origin + rot · p``;
    ``people`` (R, T) and ``people_step`` as :func:`_relevant_people` returns them."""
    t_steps = cmd.shape[0]
    cfg = config[0]
    dt, goal_radius = cfg.dt, cfg.goal_radius
    static_short, static_contact = cfg.static_short, cfg.static_contact
    holonomic = cfg.holonomic
    m = people.shape[0]
    coef, cx, cy, outside = field.coefficients, field.cells_x, field.cells_y, field.outside
    j = 0.0
    pos = 0j
    heading = 0.0
    ctg_run = math.inf
    prev0, prev1 = u0[0], u0[1]
    for t in range(t_steps):
        st = steps[t]
        v, w = cmd[t, 0], cmd[t, 1]
        if holonomic:
            step = complex(v * dt, w * dt)
        else:
            dx, dy, heading = unicycle_displacement(heading, v, w, dt)
            step = complex(dx, dy)
        pos += step
        path[t] = pos
        mid = pos - 0.5 * step
        g_end = pos * rot + origin
        g_mid = mid * rot + origin
        clear_end, ctg = _fields_at(coef, cx, cy, outside, g_end.real, g_end.imag)
        clear_mid = _fields_at(coef, cx, cy, outside, g_mid.real, g_mid.imag)[0]
        ctg_run = min(ctg_run, ctg)
        if ctg_run >= goal_radius:
            j += st.goal * ctg_run
        static = min(clear_end, clear_mid)
        short = max(static_short - static, 0.0)
        j += st.static_short * (short * short)
        if static < static_contact:
            j += st.static_contact
        c0 = v - prev0
        c1 = w - prev1
        j += st.smooth_0 * (c0 * c0) + st.smooth_1 * (c1 * c1)
        prev0, prev1 = v, w
        if not holonomic:
            j += st.turn * (w * w)
            if v < 0.0:
                j += st.reverse * (-v)
        if m:
            near_sum = 0.0
            closest = math.inf
            reach = st.people_reach
            for p in range(m):
                seg = step - people_step[p, t]
                rel = pos - people[p, t]
                # closest approach within the step (both move linearly over it): at
                # rel − σ seg, σ = clip(Re(rel / seg), 0, 1) (σ = 1: the step's start)
                sx, sy = seg.real, seg.imag
                rx, ry = rel.real, rel.imag
                sigma = (rx * sx + ry * sy) / (sx * sx + sy * sy)
                sigma = min(max(sigma, 0.0), 1.0)
                ddx = rx - sigma * sx
                ddy = ry - sigma * sy
                d = math.sqrt(ddx * ddx + ddy * ddy)
                near = max(reach - d, 0.0)
                near_sum += near * near
                closest = min(closest, d)
            j += st.people_near * near_sum
            if closest < st.radius:
                j += st.people_contact
    return j


@njit(cache=True)
def decide_flat(
    u0: np.ndarray,
    guess: np.ndarray,
    warm: bool,
    guide0: float,
    guide1: float,
    noises: np.ndarray,
    n: int,
    iterations: int,
    config: np.ndarray,
    steps: np.ndarray,
    field: CellField,
    rot: complex,
    origin: complex,
    now: np.ndarray,
    future: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """One decision: the executed plan (T, 2) and its robot-frame positions (T,) complex.

    Args:
        u0, guess, warm, guide0, guide1: where it starts
            (:class:`~agents.planners.mpc.records.Start`: the current command, the shifted
            previous plan, whether it is used, the guide command).
        noises, n, iterations: :class:`~agents.planners.mpc.records.Samples` (the noise
            is only read).
        config: (1,) :data:`~agents.planners.mpc.records.CONFIG`; steps: (T,)
            :data:`~agents.planners.mpc.records.STEP` (a person farther than
            ``people_far`` at every step t, and at step 0 now, cannot add to any cost and
            is left out).
        field: the layout's fields; rot, origin: the robot frame in cell coordinates
            (:class:`~agents.planners.mpc.records.Frame`).
        now, future: :class:`~agents.planners.mpc.records.People`.
    """
    t_steps = guess.shape[0]
    people, people_step = _relevant_people(now, future, steps)
    inv_temperature = config[0].inv_temperature
    total = 3 + n
    samples = np.empty((total, t_steps, 2))
    paths = np.empty((total, t_steps), dtype=np.complex128)
    cost = np.empty(total)
    inc = np.empty((t_steps, 2))
    noisy = np.empty((t_steps, 2))  # one sample's increments: its noise + the round's
    if warm:
        _increments(guess, u0, inc)
    else:
        inc[:] = 0.0
    _project(inc, u0, config, samples[0])
    _approach(u0, 0.0, 0.0, config, samples[1])
    _approach(u0, guide0, guide1, config, samples[2])
    current = samples[0].copy()
    best_u = current.copy()
    best_path = np.zeros(t_steps, dtype=np.complex128)
    best_j = math.inf
    w = np.empty(total)
    for it in range(iterations):
        _increments(current, u0, inc)
        for s in range(n):
            col = it * n + s
            for t in range(t_steps):
                noisy[t, 0] = noises[t, 0, col] + inc[t, 0]
                noisy[t, 1] = noises[t, 1, col] + inc[t, 1]
            _project(noisy, u0, config, samples[3 + s])
        first = 0 if it == 0 else 3
        for s in range(first, total):
            cost[s] = _cost(
                samples[s], u0, config, steps, field, rot, origin, people, people_step, paths[s]
            )
        k = 0
        for s in range(1, total):
            if cost[s] < cost[k]:
                k = s
        if cost[k] < best_j:
            best_u[:] = samples[k]
            best_path[:] = paths[k]
            best_j = cost[k]
        w_sum = 0.0
        for s in range(total):
            w[s] = math.exp((cost[k] - cost[s]) * inv_temperature)
            w_sum += w[s]
        current[:] = 0.0
        for s in range(total):
            for t in range(t_steps):
                current[t, 0] += samples[s, t, 0] * w[s]
                current[t, 1] += samples[s, t, 1] * w[s]
        scale = 1.0 / w_sum
        for t in range(t_steps):
            current[t, 0] *= scale
            current[t, 1] *= scale
    final_path = np.empty(t_steps, dtype=np.complex128)
    final = _cost(current, u0, config, steps, field, rot, origin, people, people_step, final_path)
    if final <= best_j:
        return current, final_path
    return best_u, best_path


@njit(cache=True, inline="always")
def _increments(commands: np.ndarray, u0: np.ndarray, out: np.ndarray) -> None:
    """(T, 2) per-step changes of commands (T, 2) from the current command u0 (2,)."""
    out[0, 0] = commands[0, 0] - u0[0]
    out[0, 1] = commands[0, 1] - u0[1]
    for t in range(1, commands.shape[0]):
        out[t, 0] = commands[t, 0] - commands[t - 1, 0]
        out[t, 1] = commands[t, 1] - commands[t - 1, 1]


@njit(cache=True)
def _relevant_people(
    now: np.ndarray, future: np.ndarray, steps: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The people who could matter (see :func:`decide`): positions (R, T) complex and their
    displacement over each step less 1e-12 m (so a robot step minus it is never 0)."""
    far = steps.people_far
    m, t_steps = future.shape
    keep = np.zeros(m, dtype=np.bool_)
    for k in range(m):
        near = abs(now[k]) < far[0]
        for t in range(t_steps):
            near = near or abs(future[k, t]) < far[t]
        keep[k] = near
    idx = np.flatnonzero(keep)
    people = np.empty((len(idx), t_steps), dtype=np.complex128)
    step = np.empty((len(idx), t_steps), dtype=np.complex128)
    for r in range(len(idx)):
        k = idx[r]
        previous = now[k]
        for t in range(t_steps):
            people[r, t] = future[k, t]
            step[r, t] = (future[k, t] - previous) - 1e-12
            previous = future[k, t]
    return people, step


@njit(cache=True)
def observed_people(
    mask: np.ndarray,
    positions: np.ndarray,
    forecast: np.ndarray,
    forecast_mask: np.ndarray,
    t_steps: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Robot-frame positions (complex [m]) of the present people (``mask`` > 0.5) now (M,)
    and at each step (M, T): the forecast where one exists (``forecast_mask`` > 0.5), else
    held at the current position. ``positions`` (K·2,), ``forecast`` (K·H·2,) flat, H ≥ T."""
    k_slots = mask.size
    horizon = forecast.size // (2 * k_slots)
    m = 0
    for k in range(k_slots):
        m += mask[k] > 0.5
    now = np.empty(m, dtype=np.complex128)
    future = np.empty((m, t_steps), dtype=np.complex128)
    r = 0
    for k in range(k_slots):
        if not mask[k] > 0.5:
            continue
        q = complex(np.float64(positions[2 * k]), np.float64(positions[2 * k + 1]))
        now[r] = q
        held = forecast_mask[k] <= 0.5
        for t in range(t_steps):
            if held:
                future[r, t] = q
            else:
                at = 2 * (k * horizon + t)
                future[r, t] = complex(np.float64(forecast[at]), np.float64(forecast[at + 1]))
        r += 1
    return now, future


@njit(cache=True)
def guide(
    field: CellField,
    x: float,
    y: float,
    c: float,
    s: float,
    max_speed: float,
    max_turn_rate: float,
    holonomic: bool,
) -> tuple[float, float]:
    """Command along the cost-to-go descent (channel 1) at the robot at (x, y) [m],
    heading cos c, sin s: central differences 0.15 m apart; unicycle: full speed scaled
    by cos(bearing) ≥ 0, turn rate 2 · bearing (clipped); holonomic: full speed along
    the descent; (0, 0) on a flat field."""
    h = 0.15
    gx = field_at(field, x + h, y, 1) - field_at(field, x - h, y, 1)
    gy = field_at(field, x, y + h, 1) - field_at(field, x, y - h, 1)
    dx, dy = -(gx * c + gy * s), -(gy * c - gx * s)  # descent, robot frame
    norm = math.hypot(dx, dy)
    if norm < 1e-9:
        return 0.0, 0.0
    if holonomic:
        return dx * (max_speed / norm), dy * (max_speed / norm)
    bearing = math.atan2(dy, dx)
    turn = min(max(2.0 * bearing, -max_turn_rate), max_turn_rate)
    return max_speed * max(0.0, math.cos(bearing)), turn
