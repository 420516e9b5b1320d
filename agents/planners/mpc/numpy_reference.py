"""The numpy formulation of one ``predictive-mpc`` decision: the reference of the compiled
one (:func:`agents.planners.mpc.kernels.decide_flat`, ``tests/test_mpc_kernels.py``).

Arrays are time-major, (T, 2, N) commands and (T, N) complex positions, with the cost of
:class:`agents.planners.mpc.cost.SequenceCost` (a few dozen numpy calls per batch of sequences).
It computes what the kernel computes, in the order the :mod:`agents.planners.mpc.planner` docstring
describes, at about 20 times its cost.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from agents.planners.mpc.cost import T_STEPS

if TYPE_CHECKING:
    from agents.planners.mpc.planner import PredictiveMPC
    from thor_sim.world.fields import PlanningFields


def plan_numpy(
    mpc: PredictiveMPC,
    fields: PlanningFields,
    pose: tuple[float, float, float],
    u0: np.ndarray,
    guess: np.ndarray | None,
    guide: tuple[float, float],
    noises: np.ndarray,
    now: np.ndarray,
    future: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """The executed plan (T, 2) and its robot-frame positions (T,) complex of one decision,
    from the arguments of :func:`agents.planners.mpc.kernels_reference.decide` (``guess``
    None: no warm start; ``noises`` (T, 2, iterations · n) is overwritten)."""
    n = mpc.n_samples
    now, future = relevant(mpc, now, future)
    ctx = mpc._cost.decision(fields, pose, u0, now, future)
    samples = np.empty((T_STEPS, 2, 3 + n))
    if guess is not None:
        project(mpc, increments(guess, u0)[:, :, None], u0, out=samples[:, :, :1])
    else:
        project(mpc, np.zeros((T_STEPS, 2, 1)), u0, out=samples[:, :, :1])
    approach(mpc, guide, u0, out=samples[:, :, 1:3])
    current = samples[:, :, 0].copy()
    best_u, best_path, best_j = current, None, math.inf
    cost = np.empty(3 + n)
    paths = np.empty((T_STEPS, 3 + n), dtype=np.complex128)
    for i in range(mpc.iterations):
        noise = noises[:, :, i * n : (i + 1) * n]
        noise += increments(current, u0)[:, :, None]
        project(mpc, noise, u0, out=samples[:, :, 3:])
        # the deterministic sequences are the same in every round: costed once
        first = 0 if i == 0 else 3
        cost[first:], paths[:, first:] = mpc._cost(samples[:, :, first:], ctx)
        k = int(cost.argmin())
        if cost[k] < best_j:
            best_u, best_path = samples[:, :, k].copy(), paths[:, k].copy()
            best_j = float(cost[k])
        w = np.exp((cost[k] - cost) * (1.0 / mpc.temperature))
        current = samples @ w
        current *= 1.0 / w.sum()
    final, final_path = mpc._cost(current[:, :, None], ctx)
    return (current, final_path[:, 0]) if final[0] <= best_j else (best_u, best_path)


def relevant(mpc: PredictiveMPC, now: np.ndarray, future: np.ndarray):
    """The people (now (M,), at each step (M, T), robot frame) the robot could reach
    within the horizon: only they can add to a sequence's cost."""
    if not len(now):
        return now, future
    reach = mpc._cost.reach
    near = np.logical_or.reduce(np.abs(future) < reach, axis=1)
    near |= np.abs(now) < reach[0]
    return now[near], future[near]


def project(mpc: PredictiveMPC, increments: np.ndarray, u0: np.ndarray, out: np.ndarray):
    """Feasible commands (T, 2, N), written to ``out``, from raw per-step increments
    (T, 2, N): each step's change within the acceleration limits, commands inside the
    command box (projections onto convex sets: the clipped commands keep the
    increment bound). ``increments`` is overwritten."""
    lo, hi, du = mpc._lo, mpc._hi, mpc._du
    if mpc.limits.robot_model == "holonomic":
        x, y = increments[:, 0], increments[:, 1]
        norm = np.maximum(np.sqrt(x * x + y * y), 1e-12)
        increments *= np.minimum(1.0, du[0] / norm)[:, None]
        cmd = np.add.accumulate(increments, axis=0, out=out)
        cmd += u0[:, None]
        x, y = cmd[:, 0], cmd[:, 1]
        speed = np.maximum(np.sqrt(x * x + y * y), 1e-12)
        cmd *= np.minimum(1.0, hi[0] / speed)[:, None]
        return cmd
    np.clip(increments, -du, du, out=increments)
    cmd = np.add.accumulate(increments, axis=0, out=out)
    cmd += u0[:, None]
    return np.clip(cmd, lo, hi, out=cmd)


def approach(mpc: PredictiveMPC, guide: tuple[float, float], u0: np.ndarray, out: np.ndarray):
    """(T, 2, 2) commands, written to ``out``, approaching as fast as allowed a stop and
    the constant command ``guide`` (inside the command box)."""
    v, w = float(u0[0]), float(u0[1])
    delta = np.array([[-v, guide[0] - v], [-w, guide[1] - w]])  # (2 axes, 2 targets)
    reach = mpc._reach
    if mpc.limits.robot_model == "holonomic":
        norm = np.maximum(np.sqrt(delta[0] * delta[0] + delta[1] * delta[1]), 1e-12)
        np.multiply(np.minimum(1.0, reach[:, :1] / norm), delta, out=out)
    else:
        np.minimum(np.maximum(delta, -reach), reach, out=out)
    out += u0[:, None]
    return out


def increments(commands: np.ndarray, u0: np.ndarray) -> np.ndarray:
    """(T, 2) per-step changes of commands (T, 2) from the current command u0 (2,)."""
    out = np.empty_like(commands)
    np.subtract(commands[0], u0, out=out[0])
    np.subtract(commands[1:], commands[:-1], out=out[1:])
    return out
