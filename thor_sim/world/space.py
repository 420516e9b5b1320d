"""The pymunk side of the replay world: collision categories, static shapes, person bodies.

Walls are boxes of :data:`WALL_THICKNESS` just outside the layout bounds; obstacles are
split into convex parts. People are KINEMATIC circles, the robot a DYNAMIC one; people
and static shapes collide with the robot only.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Final

import numpy as np
import pymunk
from pymunk._chipmunk_cffi import ffi as _ffi
from pymunk._chipmunk_cffi import lib as _chipmunk

from thor_sim.world.geometry import convex_parts
from thor_sim.world.layout import Layout

CAT_STATIC: Final[int] = 0b001
"""ShapeFilter category of walls and obstacles."""
CAT_HUMAN: Final[int] = 0b010
"""ShapeFilter category of replayed people."""
CAT_ROBOT: Final[int] = 0b100
"""ShapeFilter category of the robot."""

COLLISION_STATIC: Final[int] = 1
"""``Shape.collision_type`` of walls and obstacles."""
COLLISION_HUMAN: Final[int] = 2
"""``Shape.collision_type`` of people."""
COLLISION_ROBOT: Final[int] = 3
"""``Shape.collision_type`` of the robot."""

STATIC_FILTER: Final[pymunk.ShapeFilter] = pymunk.ShapeFilter(mask=CAT_STATIC)
"""Query filter that sees only static geometry."""

WALL_THICKNESS: Final[float] = 1.0
"""Outer walls are boxes of this thickness [m] just outside the layout bounds."""

COLLISION_SLOP: Final[float] = 0.005
"""Overlap [m] the contact solver tolerates (pymunk's default 0.1 suits pixels, not metres)."""


def _wall_boxes(bounds: tuple[float, float, float, float]) -> list[np.ndarray]:
    """Four boxes (4, 2) of ``WALL_THICKNESS`` whose inner faces are the layout bounds."""
    xmin, ymin, xmax, ymax = bounds
    w = WALL_THICKNESS
    rects = [
        (xmin - w, ymin - w, xmax + w, ymin),  # south
        (xmin - w, ymax, xmax + w, ymax + w),  # north
        (xmin - w, ymin, xmin, ymax),  # west
        (xmax, ymin, xmax + w, ymax),  # east
    ]
    return [
        np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=np.float64)
        for x0, y0, x1, y1 in rects
    ]


def static_parts(layout: Layout) -> list[np.ndarray]:
    """Convex pieces (V, 2) of the outer wall boxes and every obstacle of ``layout``."""
    return [p for b in _wall_boxes(layout.bounds) for p in convex_parts(b)] + [
        p for o in layout.obstacles for p in convex_parts(np.asarray(o.polygon))
    ]


def static_space(parts: Sequence[np.ndarray]) -> pymunk.Space:
    """A fresh pymunk space (no gravity, no damping) holding ``parts`` (convex (V, 2)
    polygons, see :func:`static_parts`) as frictionless, inelastic CAT_STATIC shapes that
    collide with the robot only."""
    space = pymunk.Space()
    space.iterations = 10
    space.gravity = (0.0, 0.0)
    space.damping = 1.0
    space.collision_slop = COLLISION_SLOP
    static_filter = pymunk.ShapeFilter(categories=CAT_STATIC, mask=CAT_ROBOT)
    for part in parts:
        shape = pymunk.Poly(space.static_body, [tuple(v) for v in part.tolist()])
        shape.filter = static_filter
        shape.collision_type = COLLISION_STATIC
        shape.friction = 0.0
        shape.elasticity = 0.0
        space.add(shape)
    return space


def person_body(radius: float) -> tuple[pymunk.Body, pymunk.Circle]:
    """A KINEMATIC body with a frictionless circle of ``radius`` [m] (CAT_HUMAN, collides
    with the robot only); not yet in a space."""
    body = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
    shape = pymunk.Circle(body, radius)
    shape.filter = _HUMAN_FILTER
    shape.collision_type = COLLISION_HUMAN
    shape.friction = 0.0
    shape.elasticity = 0.0
    return body, shape


_HUMAN_FILTER: Final[pymunk.ShapeFilter] = pymunk.ShapeFilter(categories=CAT_HUMAN, mask=CAT_ROBOT)


# Direct body accessors for the per-substep hot path. ``body.velocity = v`` runs two Python
# layers (pymunk's typing ``__setattr__`` and the property) around the same Chipmunk call;
# these call it directly on the body's handle (:func:`body_handle`), with the same values,
# so results are identical (``tests/test_replay.py`` checks them against the properties).
set_velocity: Final[Any] = _chipmunk.cpBodySetVelocity
"""``set_velocity(handle, (vx, vy))``: as ``body.velocity = (vx, vy)`` [m/s]."""
set_position: Final[Any] = _chipmunk.cpBodySetPosition
"""``set_position(handle, (x, y))``: as ``body.position = (x, y)`` [m]."""
get_velocity: Final[Any] = _chipmunk.cpBodyGetVelocity
"""``get_velocity(handle)`` → a struct with ``.x``, ``.y`` [m/s]: ``body.velocity``."""
get_position: Final[Any] = _chipmunk.cpBodyGetPosition
"""``get_position(handle)`` → a struct with ``.x``, ``.y`` [m]: ``body.position``."""
get_angle: Final[Any] = _chipmunk.cpBodyGetAngle
"""``get_angle(handle)`` → ``body.angle`` [rad]."""
set_angular_velocity: Final[Any] = _chipmunk.cpBodySetAngularVelocity
"""``set_angular_velocity(handle, w)``: as ``body.angular_velocity = w`` [rad/s]."""


def vector_view(a: np.ndarray) -> Any:
    """A Chipmunk ``cpVect[]`` view of the float64 array ``a`` (..., 2) [m or m/s], or None
    when ``a`` is not C-contiguous float64 (or Chipmunk's float is not a double).

    Item ``i`` is the vector ``a.reshape(-1, 2)[i]`` (the same two doubles, no copy): the
    setters above take it as they take ``(x, y)``, without converting a tuple. ``a`` must
    not change while the view is used (the recording index's arrays are read-only).
    """
    if a.dtype != np.float64 or not a.flags.c_contiguous or a.shape[-1:] != (2,):
        return None
    if _ffi.sizeof("cpFloat") != 8:
        return None
    return _ffi.from_buffer("cpVect[]", a)


def body_handle(body: pymunk.Body) -> Any:
    """The Chipmunk handle of ``body`` the direct accessors take (valid while it lives)."""
    return body._body


_space_step: Final[Any] = _chipmunk.cpSpaceStep
_STEP_STATE: Final[tuple[str, ...]] = (
    "_space",
    "_locked",
    "_bodies_to_check",
    "_removed_shapes",
    "_add_later",
    "_remove_later",
    "_post_step_callbacks",
    "threaded",
)
_DIRECT_STEP: Final[bool] = all(hasattr(pymunk.Space(), name) for name in _STEP_STATE)
"""pymunk keeps the step state :func:`step_space` reads (else it calls ``space.step``)."""


def step_space(space: pymunk.Space, dt: float) -> None:
    """``space.step(dt)`` [s], without its Python bookkeeping when there is none to do.

    :meth:`pymunk.Space.step` checks bodies added since the last step, locks the space
    around ``cpSpaceStep`` (adds and removes asked for by callbacks wait for the unlock),
    forgets the shapes removed before the step, then does the waiting adds, removes and
    post-step callbacks. This does the same: it hands over to ``space.step`` whenever a
    body waits for its check or the space is threaded, and runs the tail only when a
    callback left work in it.
    """
    if not _DIRECT_STEP or space._bodies_to_check or space.threaded:
        space.step(dt)
        return
    try:
        space._locked = True
        _space_step(space._space, dt)
        space._removed_shapes.clear()
    finally:
        space._locked = False
    if space._add_later or space._remove_later or space._post_step_callbacks:
        step_tail(space)


def direct_step(space: pymunk.Space) -> Any:
    """``cpSpaceStep`` when :func:`step_space` may call it directly on ``space`` (a space
    that is not threaded; then while no body waits for its check), else None (always
    ``space.step``). For loops that inline :func:`step_space`."""
    return _space_step if _DIRECT_STEP and not space.threaded else None


def step_tail(space: pymunk.Space) -> None:
    """The end of :meth:`pymunk.Space.step` after ``cpSpaceStep``: the adds, removes and
    post-step callbacks the step's callbacks asked for."""
    space.add(*space._add_later)
    space._add_later.clear()
    removed = set()
    while space._remove_later:
        to_remove, _ = space._remove_later.popitem()
        if to_remove not in removed:
            removed.add(to_remove)
            space._remove(to_remove)
    for key in space._post_step_callbacks:
        space._post_step_callbacks[key](space)
    space._post_step_callbacks.clear()
