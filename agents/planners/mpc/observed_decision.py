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
    memory: tuple,
    pose: tuple,
    u0: np.ndarray,
    guess: np.ndarray,
    warm: bool,
    noises: np.ndarray,
    sampling: tuple,
    config: np.ndarray,
    steps: np.ndarray,
    field: CellField,
    frame: tuple,
    scales: tuple,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The plan (T, 2), its robot-frame positions (T,) complex, the next warm start (T, 2),
    the memory's new tracks (P, T) and ages (P,) and the normalised action (2,).

    Args:
        mask, positions, forecast, forecast_mask: the observation's flat entries.
        tracks, ages: the track memory (:class:`~agents.planners.mpc.memory.TrackMemory`).
        memory: (steps, gate [m]); steps 0: no memory (tracks and ages come back as given).
        pose: (x [m], y [m], cos, sin of the heading) of the robot in the world.
        u0, guess, warm, noises: as :func:`~agents.planners.mpc.kernels.decide_flat`.
        sampling: (n_samples, iterations).
        config, steps, field: the decision's records and the layout's fields.
        frame: (rot, origin) robot frame → cell coordinates.
        scales: (max speed [m/s], max reverse speed, max turn rate [rad/s]) of the
            action's normalisation (holonomic: both axes by the max speed).
    """
    t_steps = guess.shape[0]
    x, y, c, s = pose
    now, future = observed_people(mask, positions, forecast, forecast_mask, t_steps)
    memory_steps, gate = memory
    if memory_steps:
        now, future, tracks, ages = _remember(
            tracks, ages, memory_steps, gate, now, future, complex(x, y), complex(c, s)
        )
    holonomic = config[0].holonomic
    max_speed, max_reverse, max_turn = scales
    guide0, guide1 = guide(field, x, y, c, s, max_speed, max_turn, holonomic)
    plan, path = decide_flat(
        u0,
        guess,
        warm,
        guide0,
        guide1,
        noises,
        sampling[0],
        sampling[1],
        config,
        steps,
        field,
        frame[0],
        frame[1],
        now,
        future,
    )
    shifted = np.empty_like(plan)
    shifted[:-1] = plan[1:]
    shifted[-1] = plan[-1]
    v, w = plan[0, 0], plan[0, 1]
    if holonomic:
        scale = max(max_speed, 1e-9)
        a0, a1 = v / scale, w / scale
    else:
        a0 = v / max_speed if v >= 0 else v / max(max_reverse, 1e-9)
        a1 = w / max(max_turn, 1e-9)
    action = np.empty(2)
    action[0] = _clip_unit(a0)
    action[1] = _clip_unit(a1)
    return plan, path, shifted, tracks, ages, action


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
    if lim.robot_model == "holonomic":
        u0 = np.array([rvx, rvy])
    else:
        u0 = np.array([math.copysign(math.hypot(rvx, rvy), rvx), rw])
    grid = st.fields.field
    memory = st.memory
    tracks = memory.tracks if len(memory.tracks) else mpc._no_tracks
    guess = st.guess
    inv = 1.0 / grid.resolution
    plan, path, shifted, tracks, ages, action = observe_and_decide(
        np.asarray(observation["people_mask"]).ravel(),
        np.asarray(observation["people_position"]).ravel(),
        np.asarray(observation["forecast"]).ravel(),
        np.asarray(observation["forecast_mask"]).ravel(),
        tracks,
        memory.ages,
        (mpc.memory_steps, float(mpc.memory_gate)),
        (px, py, c, s),
        u0,
        mpc._no_guess if guess is None else guess,
        guess is not None,
        mpc._next_noise(),
        (mpc.n_samples, mpc.iterations),
        mpc._config,
        mpc._cost.steps,
        grid.kernel,
        (
            complex(c, s) * inv,
            complex(px - float(grid.origin[0]), py - float(grid.origin[1])) * inv,
        ),
        mpc._scales,
    )
    if mpc.memory_steps:
        memory.tracks, memory.ages = tracks, ages
    # the world-frame path (numpy's complex product) is made when read (planned_path)
    st.planned_path, st.path_terms = None, (px, py, c, s, path)
    st.plan = plan
    st.guess = shifted
    st.warm_started = guess is not None
    st.steps += 1
    return action
