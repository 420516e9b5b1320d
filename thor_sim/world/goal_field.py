"""A goal's planning-field arrays in one compiled pass (:func:`thor_sim.world.fields.planning_fields`).

From the grid Dijkstra's lengths to the goal (NX, NY) (inf where unreached), the layout's
clearance (NX, NY) and its bilinear coefficients (cells, 4, 1), :func:`goal_arrays` writes
the fields' values (NX, NY, 2) (clearance, cost-to-go) and their bilinear coefficients
(cells, 4, 2) (flat cell index ix · (NY − 1) + iy): unreached cells take the length of the
nearest reached cell plus ``outside_slope`` times the distance to it. The same float
operations, in the same order per element, as the numpy formulation
:func:`goal_arrays_numpy` (``tests/test_fields.py`` compares them bit for bit), without
its dozen temporaries of the grid's size.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def goal_arrays(
    dist: np.ndarray,
    gap: np.ndarray,
    jx: np.ndarray,
    jy: np.ndarray,
    slope: float,
    resolution: float,
    clearance: np.ndarray,
    static: np.ndarray,
    values: np.ndarray,
    coefficients: np.ndarray,
) -> None:
    """Fill ``values`` (NX, NY, 2) and ``coefficients`` ((NX−1)(NY−1), 4, 2) (NX, NY >= 2).

    Args:
        dist: (NX, NY) lengths [m] to the goal, inf where unreached.
        gap, jx, jy: (NX, NY) distance [cells] to the nearest reached cell and its indices
            (read only where ``dist`` is inf).
        slope: the cost-to-go's rise per metre off the reached cells; resolution [m].
        clearance: (NX, NY) [m]; static: (cells, 4, 1) its bilinear coefficients.
    """
    nx, ny = dist.shape
    for i in range(nx):
        for j in range(ny):
            d = dist[i, j]
            if not np.isfinite(d):
                d = dist[jx[i, j], jy[i, j]] + slope * gap[i, j] * resolution
            values[i, j, 0] = clearance[i, j]
            values[i, j, 1] = d
    cy = ny - 1
    for i in range(nx - 1):
        for j in range(cy):
            k = i * cy + j
            for q in range(4):
                coefficients[k, q, 0] = static[k, q, 0]
            v00 = values[i, j, 1]
            v10 = values[i + 1, j, 1]
            v01 = values[i, j + 1, 1]
            v11 = values[i + 1, j + 1, 1]
            coefficients[k, 0, 1] = v00
            coefficients[k, 1, 1] = v10 - v00
            coefficients[k, 2, 1] = v01 - v00
            coefficients[k, 3, 1] = v11 - v10 - v01 + v00


def goal_arrays_numpy(
    dist: np.ndarray,
    gap: np.ndarray,
    jx: np.ndarray,
    jy: np.ndarray,
    slope: float,
    resolution: float,
    clearance: np.ndarray,
    static: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """(values, coefficients) of :func:`goal_arrays` as numpy computes them (the reference)."""
    reached = np.isfinite(dist)
    ctg = np.where(reached, dist, dist[jx, jy] + slope * gap * resolution)
    values = np.stack([clearance, ctg], axis=-1)
    v = ctg[..., None]
    v00, v10, v01, v11 = v[:-1, :-1], v[1:, :-1], v[:-1, 1:], v[1:, 1:]
    own = np.stack([v00, v10 - v00, v01 - v00, v11 - v10 - v01 + v00], axis=2)
    coefficients = np.empty(static.shape[:2] + (2,))
    coefficients[:, :, :1] = static
    coefficients[:, :, 1:] = own.reshape(-1, 4, 1)
    return values, coefficients
