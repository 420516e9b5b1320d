"""The one bilinear field kernel (thor_sim/world/fields.py): hand-computed values on a
tiny grid, and the kernel against the direct numpy formulation on random points,
the grid's edges and corners and points beyond it."""

from __future__ import annotations

import numpy as np
import pytest

from thor_sim.world.fields import GridField, cell_value, field_at, locate


def _numpy_lookup(field: GridField, z: np.ndarray) -> np.ndarray:
    """(C, P) the bilinear formula in direct numpy at complex cell coordinates z (P,)."""
    cx, cy = field.cells
    gx, gy = z.real, z.imag
    ux, uy = np.clip(gx, 0.0, cx), np.clip(gy, 0.0, cy)
    ix = np.minimum(ux.astype(np.intp), cx - 1)
    iy = np.minimum(uy.astype(np.intp), cy - 1)
    fx, fy = ux - ix, uy - iy
    g = field.coefficients[ix * cy + iy]  # (P, 4, C)
    out = ((g[:, 3] * fx[:, None] + g[:, 2]) * fy[:, None] + g[:, 0]) + g[:, 1] * fx[:, None]
    beyond = np.hypot(gx - ux, gy - uy)
    outside = (ux != gx) | (uy != gy)
    out[outside] += beyond[outside, None] * field.outside_per_cell
    return out.T


def _field() -> GridField:
    """4 × 3 centres 0.5 m apart from (1, 2): channel 0 = x + 2y, channel 1 = xy."""
    x = 1.0 + 0.5 * np.arange(4)[:, None]
    y = 2.0 + 0.5 * np.arange(3)[None, :]
    values = np.stack(np.broadcast_arrays(x + 2 * y, x * y), axis=-1)
    return GridField(np.array([1.0, 2.0]), 0.5, values, np.array([-1.0, 2.0]))


def test_hand_computed_values_inside_and_beyond() -> None:
    field = _field()
    # inside: bilinear is exact for x + 2y and for xy
    assert field.value_at(1.7, 2.3) == pytest.approx([1.7 + 4.6, 1.7 * 2.3], abs=1e-12)
    # the last centre (2.5, 3.0) exactly
    assert field.value_at(2.5, 3.0) == pytest.approx([8.5, 7.5], abs=1e-12)
    # 1 m beyond the last centre in x: the value there plus outside · 1 m
    assert field.value_at(3.5, 3.0) == pytest.approx([8.5 - 1.0, 7.5 + 2.0], abs=1e-12)
    # 3-4-5 beyond the first centre (1, 2): clamped to it, plus outside · 5 m
    assert field.value_at(1.0 - 3.0, 2.0 - 4.0) == pytest.approx([5.0 - 5.0, 2.0 + 10.0])
    k, fx, fy, beyond = locate(field.kernel, 1.4, 0.6)
    assert (k, beyond) == (1 * 2 + 0, 0.0) and (fx, fy) == pytest.approx((0.4, 0.6))
    assert cell_value(field.kernel, k, fx, fy, beyond, 0) == field.lookup_cells(1.4 + 0.6j)[0]


def test_kernel_equals_the_numpy_formulation_on_random_points_and_edges() -> None:
    field = _field()
    cx, cy = field.cells
    rng = np.random.default_rng(0)
    pts = rng.uniform(-2.0, 5.0, (500, 2))  # many beyond the grid
    edges = [(0.0, 0.0), (cx, cy), (cx, 0.0), (0.0, cy), (cx, 1.5), (1.5, cy), (cx - 1e-12, cy)]
    edges += [(-1e-12, 1.0), (cx + 1e-9, 1.0), (2.0, 1.0), (1.0, 1.0)]  # on cell borders
    z = np.concatenate([pts[:, 0] + 1j * pts[:, 1], [complex(*e) for e in edges]])
    got = field.lookup_cells(z)
    np.testing.assert_array_equal(got, _numpy_lookup(field, z))
    # the per-point kernel in world coordinates is the same arithmetic
    for i, p in enumerate(z[:50]):
        x = float(field.origin[0]) + p.real * field.resolution
        y = float(field.origin[1]) + p.imag * field.resolution
        gx, gy = (x - field.origin[0]) / field.resolution, (y - field.origin[1]) / field.resolution
        want = _numpy_lookup(field, np.array([gx + 1j * gy]))[:, 0]
        assert [field_at(field.kernel, x, y, ch) for ch in (0, 1)] == want.tolist(), i
    assert got.shape == (2, len(z)) and field.lookup_cells(z.reshape(-1, 1)).shape == (2, len(z), 1)
