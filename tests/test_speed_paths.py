"""The fast paths of the env step give exactly what the plain ones give."""

from __future__ import annotations

import numpy as np
import pymunk
from conftest import build_box_room

from thor_sim.world.geometry import RayCaster, cast_rays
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


def test_ray_caster_equals_cast_rays_bit_for_bit() -> None:
    walls = static_map(build_box_room())
    angles = 2 * np.pi * np.arange(16) / 16
    caster = RayCaster(walls.edge_starts, walls.ray_terms, angles, 5.0)
    rng = np.random.default_rng(0)
    xmin, ymin, xmax, ymax = walls.layout.bounds
    for i in range(500):
        origin = np.array([rng.uniform(xmin, xmax), rng.uniform(ymin, ymax)])
        heading = 0.0 if i % 5 == 0 else float(rng.uniform(-7.0, 7.0))  # 0: rays along walls
        expected = cast_rays(origin, angles + heading, walls.edge_starts, walls.ray_terms, 5.0)
        assert np.array_equal(caster.cast(origin, heading), expected)
