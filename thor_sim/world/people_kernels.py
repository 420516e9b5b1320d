"""The simulated people as the env reads them each step, compiled (numba).

:class:`~thor_sim.world.people_simulated.SimulatedPeople` hands the env two views of its
tables every step: the history windows of the people it forecasts
(:func:`simulated_history`) and the visible people of the observation
(:func:`simulated_visible`), both in one call when the env asks for the windows
(:func:`simulated_views`). Both start from the log's precomputed, read-only tables and
copy them only when someone in them was simulated off the log. They are bit-identical to
the Python-float paths of ``SimulatedPeople`` (``ReactiveCrowd.compiled = False``; the
same IEEE double operations: a difference and a division) and are tested against them
(``tests/test_people_kernels.py``).

Units: positions [m], velocities [m/s], times [s].
"""

from __future__ import annotations

import numpy as np
from numba import njit

from thor_sim.world.reactive_kernels import history_rows_compiled


@njit(cache=True)
def simulated_history_into(
    pos: np.ndarray,
    rows: np.ndarray,
    g: int,
    dt: float,
    run: np.ndarray,
    back_valid: np.ndarray,
    last_changed: np.ndarray,
    positions: np.ndarray,
    velocities: np.ndarray,
) -> int:
    """Write into ``positions`` / ``velocities`` (M, 8, 2), the logged history windows at
    grid step ``g`` of recording ``rows`` (M,), the simulated positions ``pos`` (P, T, 2)
    [m] and their differences over ``dt`` [s] of every person written off the log
    (``last_changed`` (P,): the last such sample) at ``g - 8`` or later (``run`` /
    ``back_valid`` (T, P) the grid tables'). Returns the number of such people (0: the
    windows are untouched)."""
    lo = g - positions.shape[1]  # the velocity of the window's first step needs one more
    n = len(rows)
    sel = np.empty(n, dtype=np.int64)
    m = 0
    for i in range(n):
        if last_changed[rows[i]] >= lo:
            sel[m] = i
            m += 1
    if m:
        history_rows_compiled(pos, sel[:m], rows, g, dt, run, back_valid, positions, velocities)
    return m


@njit(cache=True)
def simulated_history(
    pos: np.ndarray,
    rows: np.ndarray,
    g: int,
    dt: float,
    run: np.ndarray,
    back_valid: np.ndarray,
    last_changed: np.ndarray,
    positions: np.ndarray,
    velocities: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`simulated_history_into` on copies of the logged windows ``positions`` /
    ``velocities``: the copies, or two empty (0, 8, 2) arrays when nobody in them was
    simulated (the logged windows stand)."""
    new_positions, new_velocities = positions.copy(), velocities.copy()
    m = simulated_history_into(
        pos, rows, g, dt, run, back_valid, last_changed, new_positions, new_velocities
    )
    if m == 0:
        return positions[:0].copy(), velocities[:0].copy()
    return new_positions, new_velocities


@njit(cache=True)
def simulated_visible_into(
    out: np.ndarray,
    pos: np.ndarray,
    g: int,
    dt: float,
    back_valid: np.ndarray,
    last_changed: np.ndarray,
) -> int:
    """Write into ``out`` (M, 7), the log's visible people ``(row, x, y, vx, vy, class,
    action)`` of grid step ``g``, the simulated position ``pos[row, g]`` (P, T, 2) [m] and
    backward difference over ``dt`` [s] (0 where the grid table ``back_valid`` (T, P) is
    False) of everyone written off the log (``last_changed`` (P,)) at ``g`` or later.
    Returns the number of such entries (0: ``out`` is untouched)."""
    n = 0
    for i in range(out.shape[0]):
        r = int(out[i, 0])
        if last_changed[r] < g:
            continue
        n += 1
        x, y = pos[r, g, 0], pos[r, g, 1]
        vx = vy = 0.0
        if back_valid[g, r]:
            vx, vy = (x - pos[r, g - 1, 0]) / dt, (y - pos[r, g - 1, 1]) / dt
        out[i, 1], out[i, 2], out[i, 3], out[i, 4] = x, y, vx, vy
    return n


@njit(cache=True)
def simulated_visible(
    table: np.ndarray,
    pos: np.ndarray,
    g: int,
    dt: float,
    back_valid: np.ndarray,
    last_changed: np.ndarray,
) -> np.ndarray:
    """:func:`simulated_visible_into` on a copy of the log's visible people ``table``
    (M, 7): the copy, or an empty (0, 7) array when nobody in it was simulated (the log's
    table stands)."""
    out = table.copy()
    if simulated_visible_into(out, pos, g, dt, back_valid, last_changed) == 0:
        return table[:0].copy()
    return out


@njit(cache=True)
def simulated_views_into(
    pos: np.ndarray,
    rows: np.ndarray,
    g: int,
    dt: float,
    run: np.ndarray,
    back_valid: np.ndarray,
    last_changed: np.ndarray,
    positions: np.ndarray,
    velocities: np.ndarray,
    visible: np.ndarray,
) -> tuple[int, int]:
    """:func:`simulated_history_into` and :func:`simulated_visible_into` of grid step
    ``g`` in one call, written into copies of the logged windows ``positions`` /
    ``velocities`` (M, 8, 2) and of the log's visible people ``visible`` (M', 7) made by
    the caller (allocated in Python: a compiled function returning arrays pays for
    building each array object). Returns the numbers of entries written into each."""
    m = simulated_history_into(
        pos, rows, g, dt, run, back_valid, last_changed, positions, velocities
    )
    return m, simulated_visible_into(visible, pos, g, dt, back_valid, last_changed)
