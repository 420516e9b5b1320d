"""The observation builder's compiled kernels: :func:`fill` (one observation into a
buffer) and :func:`observe_step`, the tail of the env's step in one call.

:func:`observe_step` runs the same compiled functions the separate calls run: the range
readings (:func:`thor_sim.world.geometry.cast_fan`), :func:`fill`, and the reward's
discomfort and predicted-collision terms (:mod:`envs.reward`), so its results are
bit-identical to theirs (``tests/test_step_kernel.py`` compares them on whole episodes);
one call instead of four saves their argument boxing and the Python between them.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from envs.reward import _discomfort, _predicted_collision
from thor_sim.data.vocab import ACTIONS, AGENT_CLASSES
from thor_sim.world.geometry import cast_fan

N_ACTIONS = len(ACTIONS)
N_CLASSES = len(AGENT_CLASSES)


@njit(cache=True)
def fill(
    out: np.ndarray,
    offsets: np.ndarray,
    n_people: int,
    people: np.ndarray,
    robot: np.ndarray,
    forecast_rows: np.ndarray,
    forecast_positions: np.ndarray,
    forecast_probs: np.ndarray,
    ranges: np.ndarray,
    interpolated: np.ndarray,
    low: np.ndarray,
    high: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Compiled body of :meth:`envs.observation.RobotObservation.observe`: write one observation into the
    zeroed float32 buffer ``out`` and clip it into [``low``, ``high``].

    ``offsets``: buffer offsets of robot, people_position, people_velocity, people_class,
    people_action, people_mask, forecast, forecast_mask, forecast_action_probs, ranges,
    pose, people_interpolated. ``people`` (M, 7): row, x, y, vx, vy, class, action;
    ``interpolated`` (P,) bool per recording row, True where that row's position is
    filled in a gap now (empty: nobody is). ``robot``
    (11,): x, y, cos, sin of the heading, goal x, y, velocity x, y, turn rate, wrapped
    heading, and 1.0 when ``forecast_probs`` (F, 12, 14) holds action probabilities (else it is
    unused). A forecast row whose positions are not all finite (a predictor without a
    trajectory) gets no forecast positions nor mask, only its action probabilities.
    Returns the squared centre distances (M,) [m²] and, per forecast row (F,), whether
    its forecast is all finite.
    """
    px, py, c, s = robot[0], robot[1], robot[2], robot[3]
    o_pos, o_vel, o_cls, o_act, o_mask = offsets[1], offsets[2], offsets[3], offsets[4], offsets[5]
    # World → robot frame: (x, y) -> (x c + y s, -x s + y c).
    gx, gy, vx, vy = robot[4] - px, robot[5] - py, robot[6], robot[7]
    out[0] = gx * c + gy * s
    out[1] = gx * -s + gy * c
    out[2] = vx * c + vy * s
    out[3] = vx * -s + vy * c
    out[4] = robot[8]
    m = people.shape[0]
    d2 = np.empty(m)
    for j in range(m):
        dx, dy = people[j, 1] - px, people[j, 2] - py
        d2[j] = dx * dx + dy * dy
    order = np.argsort(d2, kind="mergesort")[:n_people]  # nearest first, ties by order
    k = order.shape[0]
    slot_rows = np.empty(k, dtype=np.int64)
    for i in range(k):
        j = order[i]
        slot_rows[i] = int(people[j, 0])
        dx, dy = people[j, 1] - px, people[j, 2] - py
        pvx, pvy = people[j, 3], people[j, 4]
        out[o_pos + 2 * i] = dx * c + dy * s
        out[o_pos + 2 * i + 1] = dx * -s + dy * c
        out[o_vel + 2 * i] = pvx * c + pvy * s
        out[o_vel + 2 * i + 1] = pvx * -s + pvy * c
        out[o_cls + N_CLASSES * i + int(people[j, 5])] = 1.0
        act = int(people[j, 6])
        if act >= 0:  # NO_ACTION: all zeros
            out[o_act + N_ACTIONS * i + act] = 1.0
        out[o_mask + i] = 1.0
        if interpolated.shape[0] and interpolated[slot_rows[i]]:
            out[offsets[11] + i] = 1.0
    n_f, horizon = forecast_positions.shape[0], forecast_positions.shape[1]
    finite = np.ones(n_f, dtype=np.bool_)
    o_f, o_fmask, o_fprob = offsets[6], offsets[7], offsets[8]
    for j in range(n_f):
        for t in range(horizon):
            if not (
                np.isfinite(forecast_positions[j, t, 0])
                and np.isfinite(forecast_positions[j, t, 1])
            ):
                finite[j] = False
                break
        slot = -1
        for i in range(k):
            if slot_rows[i] == forecast_rows[j]:
                slot = i
                break
        if slot < 0:
            continue
        if not finite[j]:  # no trajectory (an action-only predictor): its actions only
            if robot[10] > 0.0:
                base = o_fprob + slot * horizon * N_ACTIONS
                for t in range(horizon):
                    for a in range(N_ACTIONS):
                        out[base + N_ACTIONS * t + a] = forecast_probs[j, t, a]
            continue
        base = o_f + slot * horizon * 2
        for t in range(horizon):
            dx = forecast_positions[j, t, 0] - px
            dy = forecast_positions[j, t, 1] - py
            out[base + 2 * t] = dx * c + dy * s
            out[base + 2 * t + 1] = dx * -s + dy * c
        out[o_fmask + slot] = 1.0
        if robot[10] > 0.0:
            base = o_fprob + slot * horizon * N_ACTIONS
            for t in range(horizon):
                for a in range(N_ACTIONS):
                    out[base + N_ACTIONS * t + a] = forecast_probs[j, t, a]
    o_r = offsets[9]
    for i in range(ranges.shape[0]):
        out[o_r + i] = ranges[i]
    o_pose = offsets[10]
    out[o_pose], out[o_pose + 1], out[o_pose + 2] = px, py, robot[9]
    for i in range(out.shape[0]):  # clip; NaN stays NaN (a select, so it vectorises)
        v, lo, hi = out[i], low[i], high[i]
        out[i] = lo if v < lo else (hi if v > hi else v)
    return d2, finite


@njit(cache=True)
def observe_step(
    out: np.ndarray,
    offsets: np.ndarray,
    n_people: int,
    people: np.ndarray,
    robot: np.ndarray,
    forecast_rows: np.ndarray,
    forecast_positions: np.ndarray,
    forecast_probs: np.ndarray,
    interpolated: np.ndarray,
    bounds: np.ndarray,
    angles: np.ndarray,
    walls: np.ndarray,
    max_range: float,
    horizon_times: np.ndarray,
    reach: float,
) -> tuple[np.ndarray, np.ndarray, float, float, int]:
    """One env step's observation, range readings and distance reward terms.

    ``out`` (N,) float32 (any content: zeroed here), ``offsets``, ``n_people``,
    ``people``, ``forecast_*`` and ``interpolated`` as :func:`fill` takes them, ``robot``
    (12,) :func:`fill`'s robot row and the heading [rad] (unwrapped); ``bounds`` (2, N)
    float32: the low and high bounds. The range readings are cast from the robot's
    position along ``angles`` (R,) [rad] turned by its heading against the segments
    ``walls`` (5, E)
    (``RayCaster.walls``: normals x, y, offsets, starts x, y) up to ``max_range`` [m].
    The reward's terms take the robot-person ``reach`` [m] and the forecast's
    ``horizon_times`` (12,) [s].

    Returns :func:`fill`'s squared distances (M,) [m²] and finite flags (F,), the
    discomfort [m] and the predicted collision (0.0 or 1.0), as
    :func:`envs.reward.discomfort` and :func:`envs.reward.predicted_collision` give them
    (of the finite forecasts), and how many flags are True.
    """
    out[:] = 0.0
    px, py = robot[0], robot[1]
    ranges = np.empty(angles.shape[0])
    nx, ny, offset, sx, sy = walls[0], walls[1], walls[2], walls[3], walls[4]
    cast_fan(px, py, angles, robot[11], nx, ny, offset, sx, sy, max_range, ranges)
    d2, finite = fill(
        out,
        offsets,
        n_people,
        people,
        robot,
        forecast_rows,
        forecast_positions,
        forecast_probs,
        ranges,
        interpolated,
        bounds[0],
        bounds[1],
    )
    discomfort = _discomfort(d2, reach)
    n_finite = 0
    for j in range(finite.shape[0]):
        if finite[j]:
            n_finite += 1
    collision = 0.0
    vx, vy, reach2 = robot[6], robot[7], reach * reach
    if n_finite == finite.shape[0] and n_finite > 0:
        collision = _predicted_collision(forecast_positions, px, py, vx, vy, horizon_times, reach2)
    elif n_finite > 0:
        world = forecast_positions[finite]
        collision = _predicted_collision(world, px, py, vx, vy, horizon_times, reach2)
    return d2, finite, discomfort, collision, n_finite
