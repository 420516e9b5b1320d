"""The compiled decision of ``predictive-mpc`` in its plain form: the reference that
:func:`agents.planners.mpc.kernels.decide_flat` equals bit for bit.

:func:`decide_reference` is the plain loop: every sequence costed by :func:`_cost_reference`,
which reads the layout's fields through the field kernel's calls
(:func:`~thor_sim.world.fields.locate`, :func:`~thor_sim.world.fields.cell_value`) and
measures every relevant person at every step. :func:`decide` takes the same arguments as
records (:mod:`agents.planners.mpc.records`); the step-by-step planner path
(:meth:`agents.planners.mpc.planner.PredictiveMPC.act_reference`) decides through it, so
``tests/test_mpc_fast_path.py`` compares the fast decision with this one over whole
episodes. Shapes and units as in :mod:`agents.planners.mpc.kernels`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from agents.planners.mpc.kernels import _approach, _increments, _project, _relevant_people
from envs.dynamics import unicycle_displacement
from thor_sim.world.fields import CellField, cell_value, locate


@njit(cache=True)
def decide(
    start: tuple,
    samples_in: tuple,
    config: np.ndarray,
    steps: np.ndarray,
    field: CellField,
    frame: tuple,
    people_in: tuple,
) -> tuple[np.ndarray, np.ndarray]:
    """One decision: the executed plan (T, 2) and its robot-frame positions (T,) complex
    (:func:`decide_reference`; the same as :func:`agents.planners.mpc.kernels.decide_flat`).

    Args:
        start: :class:`~agents.planners.mpc.records.Start` (current command, shifted
            previous plan, whether it is used, the guide command).
        samples_in: :class:`~agents.planners.mpc.records.Samples` (noise, only read).
        config: (1,) :data:`~agents.planners.mpc.records.CONFIG`; steps: (T,)
            :data:`~agents.planners.mpc.records.STEP` (a person farther than
            ``people_far`` at every step t, and at step 0 now, cannot add to any cost and
            is left out).
        field: the layout's fields; frame: :class:`~agents.planners.mpc.records.Frame`.
        people_in: :class:`~agents.planners.mpc.records.People`.
    """
    u0, guess, warm, guide = start
    noises, n, iterations = samples_in
    rot, origin = frame
    return decide_reference(
        u0,
        guess,
        warm,
        guide[0],
        guide[1],
        noises,
        n,
        iterations,
        config,
        steps,
        field,
        rot,
        origin,
        people_in[0],
        people_in[1],
    )


@njit(cache=True)
def decide_reference(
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
    """:func:`decide` with its records' fields as arguments: the arguments and results of
    :func:`agents.planners.mpc.kernels.decide_flat`."""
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
            cost[s] = _cost_reference(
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
    final = _cost_reference(
        current, u0, config, steps, field, rot, origin, people, people_step, final_path
    )
    if final <= best_j:
        return current, final_path
    return best_u, best_path


@njit(cache=True)
def _cost_reference(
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
        k, fx, fy, beyond = locate(field, g_end.real, g_end.imag)
        clear_end = cell_value(field, k, fx, fy, beyond, 0)
        ctg = cell_value(field, k, fx, fy, beyond, 1)
        k, fx, fy, beyond = locate(field, g_mid.real, g_mid.imag)
        clear_mid = cell_value(field, k, fx, fy, beyond, 0)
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
