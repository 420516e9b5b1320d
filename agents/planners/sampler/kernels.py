"""Compiled pieces of ``predictive-sampler`` (:class:`agents.planners.sampler.planner.PredictiveSampler`).

Each kernel performs the floating-point operations of the direct numpy formulation in
the same order (``tests/test_sampler_kernels.py`` checks the scores bit for bit against
:meth:`PredictiveSampler.scores_numpy`), in one pass without the (C, T, P) and
(C, T, M, 2) temporaries; the candidates' paths are the env's step repeated
(:func:`envs.dynamics.unicycle_constant_paths`). The sampler is the reference planner of
the residual training recipe (:mod:`agents.models.planner_entry`), called once per env
step, so its cost is training throughput.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from envs.dynamics import unicycle_constant_paths


@njit(cache=True)
def obstacle_points_compiled(
    ranges: np.ndarray, ray_range: float, subdivisions: int, max_gap: float
) -> np.ndarray:
    """:func:`agents.planners.sampler.planner.obstacle_points`: hit points (P, 2) [m] in the robot frame,
    then the points interpolated between neighbouring hits closer than ``max_gap``."""
    r = len(ranges)
    xs = np.empty(r)
    ys = np.empty(r)
    hit = np.empty(r, dtype=np.bool_)
    for i in range(r):
        angle = 2 * np.pi * i / r
        xs[i] = ranges[i] * math.cos(angle)
        ys[i] = ranges[i] * math.sin(angle)
        hit[i] = ranges[i] < ray_range - 1e-6
    n_hit = 0
    n_pair = 0
    pair = np.zeros(r, dtype=np.bool_)
    for i in range(r):
        j = (i + 1) % r
        if hit[i]:
            n_hit += 1
            if hit[j] and math.hypot(xs[j] - xs[i], ys[j] - ys[i]) < max_gap:
                pair[i] = True
                n_pair += 1
    out = np.empty((n_hit + n_pair * subdivisions, 2))
    at = 0
    for i in range(r):
        if hit[i]:
            out[at, 0] = xs[i]
            out[at, 1] = ys[i]
            at += 1
    for i in range(r):
        if pair[i]:
            j = (i + 1) % r
            for s in range(1, subdivisions + 1):
                t = s / (subdivisions + 1)
                out[at, 0] = xs[i] + t * (xs[j] - xs[i])
                out[at, 1] = ys[i] + t * (ys[j] - ys[i])
                at += 1
    return out


@njit(cache=True)
def goal_progress(paths: np.ndarray, gx: float, gy: float, d0: float, scale: float) -> np.ndarray:
    """(C,) ``(d0 − max(0, min_t |path(t) − goal|)) / scale`` of paths (C, T, 2)."""
    n_c, n_t = paths.shape[0], paths.shape[1]
    out = np.empty(n_c)
    for c in range(n_c):
        best = math.inf
        for t in range(n_t):
            d = math.hypot(paths[c, t, 0] - gx, paths[c, t, 1] - gy)
            if d < best:
                best = d
        out[c] = (d0 - max(best, 0.0)) / scale
    return out


@njit(cache=True)
def static_terms(
    paths: np.ndarray, points: np.ndarray, robot_radius: float, margin: float
) -> tuple[np.ndarray, np.ndarray]:
    """(C,) clearance cost ``max(0, margin − clearance) / margin`` and (C,) contact flag
    (clearance < 0) of paths (C, T, 2) against obstacle points (P, 2) [m]; clearance =
    nearest point distance − ``robot_radius`` (squared distances expanded as
    ``|a|² + |b|² − 2 a·b``, as the numpy formulation computes them)."""
    n_c, n_t, n_p = paths.shape[0], paths.shape[1], points.shape[0]
    cost = np.zeros(n_c)
    collide = np.zeros(n_c, dtype=np.bool_)
    if n_p == 0:
        return cost, collide
    norms = np.empty(n_p)
    for p in range(n_p):
        norms[p] = points[p, 0] * points[p, 0] + points[p, 1] * points[p, 1]
    for c in range(n_c):
        nearest = math.inf
        for t in range(n_t):
            fx, fy = paths[c, t, 0], paths[c, t, 1]
            own = fx * fx + fy * fy
            for p in range(n_p):
                sq = own + norms[p] - 2.0 * (fx * points[p, 0] + fy * points[p, 1])
                if sq < nearest:
                    nearest = sq
        clear = math.sqrt(max(nearest, 0.0)) - robot_radius
        cost[c] = max(0.0, margin - clear) / margin
        collide[c] = clear < 0
    return cost, collide


@njit(cache=True)
def people_terms(
    paths: np.ndarray,
    future: np.ndarray,
    radius_sum: float,
    margin: float,
    gamma_pow: np.ndarray,
    kappa_pow: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """The people terms of C candidate paths (C, T, 2) against M people's positions
    (M, T, 2) [m]: (C,) proximity cost ``max_t max_j γ^t · max(0, margin − clearance) /
    margin`` and (C,) contact weight ``κ^t₀`` at the first step t₀ with a negative
    clearance (0 without one); ``gamma_pow``/``kappa_pow`` (T,) are γ^t and κ^t.
    Clearance = centre distance − ``radius_sum``."""
    n_c, n_t, n_m = paths.shape[0], paths.shape[1], future.shape[0]
    cost = np.zeros(n_c)
    hit = np.zeros(n_c)
    for c in range(n_c):
        best = 0.0
        first = n_t
        for t in range(n_t):
            px, py = paths[c, t, 0], paths[c, t, 1]
            for m in range(n_m):
                dx = px - future[m, t, 0]
                dy = py - future[m, t, 1]
                clear = math.sqrt(dx * dx + dy * dy) - radius_sum
                proximity = gamma_pow[t] * max(0.0, margin - clear) / margin
                if proximity > best:
                    best = proximity
                if clear < 0 and first == n_t:
                    first = t
        cost[c] = best
        if first < n_t:
            hit[c] = kappa_pow[first]
    return cost, hit


@njit(cache=True)
def grid_decisions(
    speed_cmd: np.ndarray,
    turn_cmd: np.ndarray,
    robot: np.ndarray,
    ranges: np.ndarray,
    people_position: np.ndarray,
    forecast: np.ndarray,
    forecast_mask: np.ndarray,
    people_mask: np.ndarray,
    geometry: np.ndarray,
    weights: np.ndarray,
    gamma_pow: np.ndarray,
    kappa_pow: np.ndarray,
    subdivisions: int,
) -> np.ndarray:
    """Index (N,) of the best of C fixed unicycle commands (speed [m/s], turn [rad/s])
    for each of N observations: :meth:`agents.planners.sampler.planner.PredictiveSampler.scores` and its
    first argmax, per observation, in one call (the same kernels, in the same order).

    Observation arrays (float64): ``robot`` (N, 5), ``ranges`` (N, R),
    ``people_position`` (N, K, 2), ``forecast`` (N, K, ≥T, 2), ``forecast_mask`` and
    ``people_mask`` (N, K). ``geometry``: dt, max_acceleration, max_angular_acceleration,
    progress scale, ray_range, max_gap, robot_radius, static_margin, robot + person
    radius, people_margin; ``weights``: progress, static, people, collision penalty;
    ``gamma_pow``/``kappa_pow`` (T,).
    """
    n = robot.shape[0]
    n_t = gamma_pow.shape[0]
    n_c = speed_cmd.shape[0]
    dt, acc, ang, scale = geometry[0], geometry[1], geometry[2], geometry[3]
    ray_range, max_gap, robot_radius, static_margin = (
        geometry[4],
        geometry[5],
        geometry[6],
        geometry[7],
    )
    radius_sum, people_margin = geometry[8], geometry[9]
    best = np.empty(n, dtype=np.int64)
    for i in range(n):
        paths = unicycle_constant_paths(
            speed_cmd, turn_cmd, robot[i, 2], robot[i, 4], acc * dt, ang * dt, dt, n_t
        )
        gx, gy = robot[i, 0], robot[i, 1]
        d0 = np.hypot(gx, gy)
        progress = goal_progress(paths, gx, gy, d0, scale)
        points = obstacle_points_compiled(ranges[i], ray_range, subdivisions, max_gap)
        static_cost, collide = static_terms(paths, points, robot_radius, static_margin)
        k = people_mask.shape[1]
        rows = 0
        for j in range(k):
            if people_mask[i, j] > 0.5:
                rows += 1
        if rows > 0:
            future = np.empty((rows, n_t, 2))
            at = 0
            for j in range(k):
                if people_mask[i, j] > 0.5:
                    held = not forecast_mask[i, j] > 0.5
                    for t in range(n_t):
                        if held:
                            future[at, t, 0] = people_position[i, j, 0]
                            future[at, t, 1] = people_position[i, j, 1]
                        else:
                            future[at, t, 0] = forecast[i, j, t, 0]
                            future[at, t, 1] = forecast[i, j, t, 1]
                    at += 1
            people_cost, people_hit = people_terms(
                paths, future, radius_sum, people_margin, gamma_pow, kappa_pow
            )
        else:
            people_cost = np.zeros(n_c)
            people_hit = np.zeros(n_c)
        top = 0
        top_score = 0.0
        for c in range(n_c):
            score = (
                weights[0] * progress[c]
                - weights[1] * static_cost[c]
                - weights[2] * people_cost[c]
                - weights[3] * ((1.0 if collide[c] else 0.0) + people_hit[c])
            )
            if math.isnan(score):  # np.argmax: the first NaN
                top = c
                break
            if c == 0 or score > top_score:
                top, top_score = c, score
        best[i] = top
    return best
