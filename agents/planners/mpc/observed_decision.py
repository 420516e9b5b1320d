"""One ``predictive-mpc`` decision from an observation in one compiled call.

:func:`act` is :meth:`agents.planners.mpc.planner.PredictiveMPC.act`: the observed people
(:func:`~agents.planners.mpc.kernels.observed_people`), the track memory
(:mod:`agents.planners.mpc.memory`), the guide command, the decision
(:func:`~agents.planners.mpc.kernels.decide_flat`), the next warm start and the normalised
action run in :func:`observe_and_decide`; Python keeps what must round as CPython and numpy
do (the robot's signed speed with CPython's ``math.hypot``, the heading's cosine and sine,
the world-frame planned path with numpy's complex product, made when it is read). The
same decisions, bit for bit, as the step-by-step path
:meth:`~agents.planners.mpc.planner.PredictiveMPC.act_reference`
(``tests/test_mpc_fast_path.py``), without its dozen small calls and records per decision.
The call's arguments are plain and few (numba's dispatcher reads a named tuple several
times slower than a plain one): the field's constants are taken once per goal, the
planner's once per planner, and the plan, the next warm start and the action come back
as the rows of one array.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit

from agents.planners.mpc.kernels import decide_flat, guide, observed_people
from agents.planners.mpc.memory import _remember
from thor_sim.world.fields import CellField, planning_fields


@njit(cache=True)
def observe_and_decide(
    mask: np.ndarray,
    positions: np.ndarray,
    forecast: np.ndarray,
    forecast_mask: np.ndarray,
    tracks: np.ndarray,
    ages: np.ndarray,
    robot: tuple,
    guess: np.ndarray,
    warm: bool,
    noises: np.ndarray,
    constants: tuple,
    config: np.ndarray,
    steps: np.ndarray,
    cell: tuple,
    frame: tuple,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The decision's rows (2T + 1, 2): the plan (T rows), the next warm start (T rows) and
    the normalised action (the last row); the plan's robot-frame positions (T,) complex;
    the memory's new tracks (P, T) and ages (P,).

    Args:
        mask, positions, forecast, forecast_mask: the observation's flat entries.
        tracks, ages: the track memory (:class:`~agents.planners.mpc.memory.TrackMemory`).
        robot: (x [m], y [m], cos, sin of the heading, u0_0, u0_1): the robot's pose in
            the world and its current command (``u0`` of
            :func:`~agents.planners.mpc.kernels.decide_flat`).
        guess, warm, noises: as :func:`~agents.planners.mpc.kernels.decide_flat`.
        constants: (memory steps, memory gate [m], n_samples, iterations, max speed
            [m/s], max reverse speed, max turn rate [rad/s]): memory steps 0: no memory
            (tracks and ages come back as given); the last three scale the action
            (holonomic: both axes by the max speed).
        config, steps: the decision's records.
        cell: the fields of the layout's :class:`~thor_sim.world.fields.CellField` as a
            plain tuple (read faster from Python than the named tuple).
        frame: (rot, origin) robot frame → cell coordinates.
    """
    t_steps = guess.shape[0]
    x, y, c, s, u0_0, u0_1 = robot
    memory_steps, gate, n_samples, iterations, max_speed, max_reverse, max_turn = constants
    field = CellField(cell[0], cell[1], cell[2], cell[3], cell[4], cell[5], cell[6])
    u0 = np.empty(2)
    u0[0] = u0_0
    u0[1] = u0_1
    now, future = observed_people(mask, positions, forecast, forecast_mask, t_steps)
    if memory_steps:
        now, future, tracks, ages = _remember(
            tracks, ages, memory_steps, gate, now, future, complex(x, y), complex(c, s)
        )
    holonomic = config[0].holonomic
    guide0, guide1 = guide(field, x, y, c, s, max_speed, max_turn, holonomic)
    plan, path = decide_flat(
        u0,
        guess,
        warm,
        guide0,
        guide1,
        noises,
        n_samples,
        iterations,
        config,
        steps,
        field,
        frame[0],
        frame[1],
        now,
        future,
    )
    rows = np.empty((2 * t_steps + 1, 2))
    rows[:t_steps] = plan
    rows[t_steps : 2 * t_steps - 1] = plan[1:]
    rows[2 * t_steps - 1] = plan[-1]
    v, w = plan[0, 0], plan[0, 1]
    if holonomic:
        scale = max(max_speed, 1e-9)
        a0, a1 = v / scale, w / scale
    else:
        a0 = v / max_speed if v >= 0 else v / max(max_reverse, 1e-9)
        a1 = w / max(max_turn, 1e-9)
    rows[2 * t_steps, 0] = _clip_unit(a0)
    rows[2 * t_steps, 1] = _clip_unit(a1)
    return rows, path, tracks, ages


@njit(cache=True)
def _clip_unit(a: float) -> float:
    """``min(max(a, -1.0), 1.0)`` as CPython's builtins evaluate it."""
    low = -1.0 if a < -1.0 else a
    return 1.0 if low > 1.0 else low


def _floats(entry: Any) -> list[float]:
    """An observation entry's values as Python floats (of their float64 values)."""
    if type(entry) is np.ndarray and entry.dtype in _FLOATS:
        return entry.ravel().tolist()  # float32 → Python float is exact, as via float64
    return np.asarray(entry, dtype=np.float64).ravel().tolist()


_FLOATS = (np.dtype(np.float32), np.dtype(np.float64))


def act(mpc: Any, observation: Any) -> np.ndarray:
    """The normalised action (2,) of the planner ``mpc`` (a :class:`PredictiveMPC`) for one
    observation (flat or structured entries); the episode state advances as in
    :meth:`PredictiveMPC.act_reference`."""
    st, lim = mpc._state, mpc.limits
    rx, ry, rvx, rvy, rw = _floats(observation["robot"])
    px, py, heading = _floats(observation["pose"])
    c, s = math.cos(heading), math.sin(heading)
    gx, gy = px + rx * c - ry * s, py + rx * s + ry * c
    goal = st.goal
    if st.fields is None or goal is None or abs(gx - goal[0]) > 0.02 or abs(gy - goal[1]) > 0.02:
        st.fields = planning_fields(mpc.layout, np.array((gx, gy)))
        st.goal = (gx, gy)
    fields = st.fields
    terms = st.field_terms
    if terms is None or terms[0] is not fields:  # the fields' constants, once per goal
        grid = fields.field
        terms = (
            fields,
            tuple(grid.kernel),
            float(grid.origin[0]),
            float(grid.origin[1]),
            1.0 / grid.resolution,
        )
        st.field_terms = terms
    _, cell, ox, oy, inv = terms
    if lim.robot_model == "holonomic":
        u0_0, u0_1 = rvx, rvy
    else:
        u0_0, u0_1 = math.copysign(math.hypot(rvx, rvy), rvx), rw
    memory = st.memory
    tracks = memory.tracks if len(memory.tracks) else mpc._no_tracks
    guess = st.guess
    rows, path, tracks, ages = observe_and_decide(
        np.asarray(observation["people_mask"]).ravel(),
        np.asarray(observation["people_position"]).ravel(),
        np.asarray(observation["forecast"]).ravel(),
        np.asarray(observation["forecast_mask"]).ravel(),
        tracks,
        memory.ages,
        (px, py, c, s, u0_0, u0_1),
        mpc._no_guess if guess is None else guess,
        guess is not None,
        mpc._next_noise(),
        mpc._constants,
        mpc._config,
        mpc._cost.steps,
        cell,
        (complex(c, s) * inv, complex(px - ox, py - oy) * inv),
    )
    if mpc.memory_steps:
        memory.tracks, memory.ages = tracks, ages
    # the world-frame path (numpy's complex product) is made when read (planned_path)
    st.planned_path, st.path_terms = None, (px, py, c, s, path)
    t_steps = len(path)
    st.plan = rows[:t_steps]
    st.guess = rows[t_steps : 2 * t_steps]
    st.warm_started = guess is not None
    st.steps += 1
    return rows[2 * t_steps]
