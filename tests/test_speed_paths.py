"""The fast paths of the env step give exactly what the plain ones give."""

from __future__ import annotations

import math

import numpy as np
import pymunk
from conftest import build_box_room

from thor_sim.world.geometry import RayCaster, cast_rays, ray_terms
from thor_sim.world.space import body_handle, get_position, get_velocity, set_position, set_velocity
from thor_sim.world.static_map import static_map


def test_direct_body_accessors_match_the_pymunk_properties() -> None:
    body = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
    handle = body_handle(body)
    set_velocity(handle, (0.1 + 0.2, -1e-300))
    set_position(handle, (3.0000000000000004, -7.25))
    assert tuple(body.velocity) == (0.1 + 0.2, -1e-300)
    assert tuple(body.position) == (3.0000000000000004, -7.25)
    body.velocity = (2.5, 1 / 3)
    body.position = (-0.0, 9.5)
    v, p = get_velocity(handle), get_position(handle)
    assert (v.x, v.y) == (2.5, 1 / 3) and (p.x, p.y) == (-0.0, 9.5)


def _reference_cast_rays(origin, angles, starts, terms, max_range):
    """The vectorised numpy ray cast the compiled one replaced (all rays × all segments)."""
    normal, offset = terms
    d = np.stack([np.cos(angles), np.sin(angles)], axis=-1)  # (R, 2)
    with np.errstate(divide="ignore", invalid="ignore"):
        denom = d @ normal
        denom[denom == 0.0] = np.nan
        t = (offset - origin @ normal) / denom
        ao = starts - origin
        u = (d[:, 1:2] * ao[:, 0] - d[:, 0:1] * ao[:, 1]) / denom
    t[~((t >= 0) & (np.abs(u - 0.5) <= 0.5))] = np.inf
    return np.minimum(t.min(axis=1, initial=np.inf), max_range)


def test_ray_caster_matches_the_vectorised_reference() -> None:
    walls = static_map(build_box_room())
    angles = 2 * np.pi * np.arange(16) / 16
    caster = RayCaster(walls.edge_starts, walls.ray_terms, angles, 5.0)
    rng = np.random.default_rng(0)
    xmin, ymin, xmax, ymax = walls.layout.bounds
    for i in range(500):
        origin = np.array([rng.uniform(xmin, xmax), rng.uniform(ymin, ymax)])
        heading = 0.0 if i % 5 == 0 else float(rng.uniform(-7.0, 7.0))  # 0: rays along walls
        expected = _reference_cast_rays(
            origin, angles + heading, walls.edge_starts, walls.ray_terms, 5.0
        )
        got = caster.cast(origin, heading)
        # numpy's matrix products may round differently (fused multiply-adds): 1e-12 m.
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12)
        assert np.array_equal(got == 5.0, expected == 5.0)  # the same rays hit
        assert np.array_equal(
            cast_rays(origin, angles + heading, walls.edge_starts, walls.ray_terms, 5.0), got
        )


def test_ray_distances_in_a_box_by_hand() -> None:
    """A 2 m x 1 m box, no obstacles: from (0.5, 0.25) the walls are hit at hand-computed
    distances; beyond max_range nothing is hit."""
    box = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 1.0], [0.0, 1.0]])
    starts, ends = box, np.roll(box, -1, axis=0)
    terms = ray_terms(starts, ends)
    angles = np.array([0.0, np.pi / 2, np.pi, 3 * np.pi / 2, np.arctan2(0.75, 1.5)])
    got = cast_rays(np.array([0.5, 0.25]), angles, starts, terms, 10.0)
    np.testing.assert_allclose(got, [1.5, 0.75, 0.5, 0.25, math.hypot(1.5, 0.75)], atol=1e-15)
    short = cast_rays(np.array([0.5, 0.25]), angles, starts, terms, 0.6)
    np.testing.assert_array_equal(short, [0.6, 0.6, 0.5, 0.25, 0.6])


def test_compiled_cvm_equals_the_numpy_extrapolation() -> None:
    from predictors.baselines import _extrapolate_last

    rng = np.random.default_rng(1)
    k = np.arange(1, 13, dtype=np.float64)
    for dtype in (np.float64, np.float32):
        for b in (0, 1, 9):
            pos = rng.uniform(-10, 10, (b, 8, 2)).astype(dtype)
            d = pos[:, -1] - pos[:, -2]
            expected = pos[:, -1, None, :] + k[None, :, None] * d[:, None]
            got = _extrapolate_last(pos, 12)
            assert got.dtype == expected.dtype and np.array_equal(got, expected)


def test_segments_near_points_equals_the_distance_matrix_test() -> None:
    from thor_sim.world.geometry import point_segment_distances, segments_near_points

    rng = np.random.default_rng(2)
    for n, s in ((0, 3), (1, 1), (50, 7), (400, 20)):
        points = rng.uniform(-5, 5, (n, 2))
        starts, ends = rng.uniform(-5, 5, (s, 2)), rng.uniform(-5, 5, (s, 2))
        ends[0] = starts[0]  # a zero-length segment
        expected = (point_segment_distances(points, starts, ends) < 1.0).any(axis=0)
        assert np.array_equal(segments_near_points(points, starts, ends, 1.0), expected)


def test_compiled_hypot_rounds_as_cpython() -> None:
    from thor_sim.world.pyfloat import py_hypot

    rng = np.random.default_rng(3)
    for scale in (1e-3, 1.0, 30.0, 1e-300, 1e300):
        xs = rng.uniform(-1, 1, 20_000) * scale
        ys = rng.uniform(-1, 1, 20_000) * scale * rng.choice([1.0, 1e-8, 1e8, 0.0], 20_000)
        for x, y in zip(xs.tolist(), ys.tolist(), strict=True):
            assert py_hypot(x, y) == math.hypot(x, y), (x, y)
    for x, y in ((0.0, 0.0), (-0.0, 3.0), (3.0, 4.0), (1e308, 1e308), (math.inf, 1.0)):
        assert py_hypot(x, y) == math.hypot(x, y)
    assert math.isnan(py_hypot(math.nan, 1.0))
