"""The robot's step, defined once: speed, turn-rate and acceleration limits and the
integration at the mid-step heading, as compiled (numba) primitives.

The env (:class:`envs.robot.UnicycleModel` / :class:`~envs.robot.HolonomicModel`), the
free-space rollouts of :mod:`envs.robot`, the planners' rollouts and costs
(``agents/planners``) all call these functions, so a planned path is the env's step
repeated, to the last bit.

Unicycle, one step of ``dt`` [s] from heading ``h`` [rad] with speed ``v`` [m/s] and
turn rate ``w`` [rad/s] (both after the acceleration limits, :func:`approach`)::

    mid = h + w dt / 2                      (mid-step heading)
    velocity = v (cos mid, sin mid)         (what the env hands to the physics)
    displacement = v dt (cos mid, sin mid), heading after = h + w dt

Holonomic: the commanded velocity's norm is capped at ``max_speed``, the change of the
velocity per step at ``max_acceleration · dt`` (:func:`cap_norm`); the heading stays.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def approach(current: float, target: float, max_change: float) -> float:
    """``target`` approached from ``current`` by at most ``max_change`` (one step)."""
    return current + min(max(target - current, -max_change), max_change)


@njit(cache=True)
def mid_heading(heading: float, turn: float, dt: float) -> float:
    """The heading [rad] halfway through a step of ``dt`` [s] at turn rate ``turn``."""
    return heading + 0.5 * turn * dt


@njit(cache=True)
def unicycle_target(
    a0: float, a1: float, max_speed: float, max_reverse_speed: float, max_turn_rate: float
) -> tuple[float, float]:
    """Commanded (speed [m/s], turn rate [rad/s]) of a normalised action in [-1, 1]²:
    ``a0 ≥ 0`` scales ``max_speed``, ``a0 < 0`` ``max_reverse_speed``; ``a1`` the turn."""
    return a0 * (max_speed if a0 >= 0 else max_reverse_speed), a1 * max_turn_rate


@njit(cache=True)
def unicycle_command(
    a0: float,
    a1: float,
    speed: float,
    turn: float,
    heading: float,
    max_speed: float,
    max_reverse_speed: float,
    max_turn_rate: float,
    max_dv: float,
    max_dw: float,
    dt: float,
) -> tuple[float, float, float, float]:
    """The env's unicycle step: (vx, vy) [m/s] world velocity at the mid-step heading,
    the new turn rate [rad/s] and speed [m/s], from the action (a0, a1) (in [-1, 1]),
    the current ``speed``, ``turn`` and ``heading``; ``max_dv``, ``max_dw``: the largest
    change of speed and turn rate in one step (acceleration limits · dt)."""
    target_speed, target_turn = unicycle_target(a0, a1, max_speed, max_reverse_speed, max_turn_rate)
    speed = approach(speed, target_speed, max_dv)
    turn = approach(turn, target_turn, max_dw)
    mid = mid_heading(heading, turn, dt)
    return speed * math.cos(mid), speed * math.sin(mid), turn, speed


@njit(cache=True)
def unicycle_displacement(
    heading: float, speed: float, turn: float, dt: float
) -> tuple[float, float, float]:
    """(dx, dy) [m] of one step of ``dt`` at ``speed`` and ``turn`` (reached: after the
    limits) from ``heading``, and the heading after it [rad]."""
    mid = mid_heading(heading, turn, dt)
    step = speed * dt
    return step * math.cos(mid), step * math.sin(mid), heading + turn * dt


@njit(cache=True)
def cap_norm(x: float, y: float, limit: float) -> tuple[float, float]:
    """(x, y) scaled down to norm ``limit`` when longer."""
    norm = math.hypot(x, y)
    if norm > limit:
        f = limit / norm
        return x * f, y * f
    return x, y


@njit(cache=True)
def holonomic_command(
    a0: float,
    a1: float,
    heading: float,
    vx: float,
    vy: float,
    max_speed: float,
    max_change: float,
) -> tuple[float, float, float]:
    """The env's holonomic step: the new world velocity (vx, vy) [m/s] and its norm
    from the action (forward a0, left a1) in [-1, 1] (scaled by ``max_speed``, norm
    capped at it) in the frame of ``heading``, approached from (vx, vy) by at most
    ``max_change`` [m/s]."""
    lx, ly = cap_norm(a0 * max_speed, a1 * max_speed, max_speed)
    c, s = math.cos(heading), math.sin(heading)
    dx, dy = cap_norm(c * lx - s * ly - vx, s * lx + c * ly - vy, max_change)
    vx, vy = vx + dx, vy + dy
    return vx, vy, math.hypot(vx, vy)


@njit(cache=True)
def unicycle_paths(
    speed_cmd: np.ndarray,
    turn_cmd: np.ndarray,
    speed0: float,
    turn0: float,
    max_dv: float,
    max_dw: float,
    dt: float,
    reachable: bool,
) -> tuple[np.ndarray, np.ndarray]:
    """Robot-frame positions (C, T, 2) [m] and headings after each step (C, T) [rad] of
    C command sequences (C, T) [m/s, rad/s], from the origin heading +x with ``speed0``,
    ``turn0``: each step's command approached under the limits from the previous one
    (``reachable``: the commands are within them and used as they are)."""
    n_c, n_t = speed_cmd.shape
    positions = np.empty((n_c, n_t, 2))
    headings = np.empty((n_c, n_t))
    for c in range(n_c):
        v, w = speed0, turn0
        x = y = h = 0.0
        for t in range(n_t):
            if reachable:
                v, w = speed_cmd[c, t], turn_cmd[c, t]
            else:
                v = approach(v, speed_cmd[c, t], max_dv)
                w = approach(w, turn_cmd[c, t], max_dw)
            dx, dy, h = unicycle_displacement(h, v, w, dt)
            x += dx
            y += dy
            positions[c, t, 0] = x
            positions[c, t, 1] = y
            headings[c, t] = h
    return positions, headings


@njit(cache=True)
def unicycle_constant_paths(
    speed_cmd: np.ndarray,
    turn_cmd: np.ndarray,
    speed0: float,
    turn0: float,
    max_dv: float,
    max_dw: float,
    dt: float,
    n_steps: int,
) -> np.ndarray:
    """:func:`unicycle_paths` of C constant commands (C,): positions (C, n_steps, 2) [m]."""
    n_c = len(speed_cmd)
    speed = np.empty((n_c, n_steps))
    turn = np.empty((n_c, n_steps))
    for c in range(n_c):
        speed[c, :] = speed_cmd[c]
        turn[c, :] = turn_cmd[c]
    return unicycle_paths(speed, turn, speed0, turn0, max_dv, max_dw, dt, False)[0]


@njit(cache=True)
def holonomic_paths(
    velocity_cmd: np.ndarray,
    vx0: float,
    vy0: float,
    max_change: float,
    dt: float,
    reachable: bool,
) -> np.ndarray:
    """Robot-frame positions (C, T, 2) [m] of C velocity-command sequences (C, T, 2)
    [m/s] from velocity (vx0, vy0), each step's command approached by at most
    ``max_change`` [m/s] (``reachable``: used as they are)."""
    n_c, n_t = velocity_cmd.shape[0], velocity_cmd.shape[1]
    positions = np.empty((n_c, n_t, 2))
    for c in range(n_c):
        vx, vy = vx0, vy0
        x = y = 0.0
        for t in range(n_t):
            if reachable:
                vx, vy = velocity_cmd[c, t, 0], velocity_cmd[c, t, 1]
            else:
                dx, dy = cap_norm(
                    velocity_cmd[c, t, 0] - vx, velocity_cmd[c, t, 1] - vy, max_change
                )
                vx, vy = vx + dx, vy + dy
            x += vx * dt
            y += vy * dt
            positions[c, t, 0] = x
            positions[c, t, 1] = y
    return positions


@njit(cache=True)
def unicycle_targets(
    actions: np.ndarray, max_speed: float, max_reverse_speed: float, max_turn_rate: float
) -> tuple[np.ndarray, np.ndarray]:
    """(C,) speeds [m/s] and (C,) turn rates [rad/s] of normalised actions (C, 2)
    (:func:`unicycle_target` of each)."""
    n = actions.shape[0]
    speed = np.empty(n)
    turn = np.empty(n)
    for i in range(n):
        speed[i], turn[i] = unicycle_target(
            actions[i, 0], actions[i, 1], max_speed, max_reverse_speed, max_turn_rate
        )
    return speed, turn


@njit(cache=True)
def holonomic_targets(actions: np.ndarray, max_speed: float) -> np.ndarray:
    """(C, 2) robot-frame velocities [m/s] of normalised actions (C, 2): scaled by
    ``max_speed``, the norm capped at it (as :func:`holonomic_command`)."""
    out = np.empty((actions.shape[0], 2))
    for i in range(actions.shape[0]):
        out[i, 0], out[i, 1] = cap_norm(
            actions[i, 0] * max_speed, actions[i, 1] * max_speed, max_speed
        )
    return out


@njit(cache=True)
def unicycle_displacements(speed: np.ndarray, turn: np.ndarray, dt: float) -> np.ndarray:
    """Per-step robot-frame displacements (C, T, 2) [m] of C reached command sequences
    (C, T) [m/s, rad/s] from heading 0 (:func:`unicycle_displacement` step by step; the
    positions are their running sums, as in :func:`unicycle_paths`)."""
    n_c, n_t = speed.shape
    out = np.empty((n_c, n_t, 2))
    for c in range(n_c):
        h = 0.0
        for t in range(n_t):
            out[c, t, 0], out[c, t, 1], h = unicycle_displacement(h, speed[c, t], turn[c, t], dt)
    return out
