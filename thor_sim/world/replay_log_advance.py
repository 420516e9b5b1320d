"""The replay world's substeps when the people follow the log and a robot is in the world.

:class:`LogAdvanceMixin` is :meth:`ReplayWorld.advance`'s loop for the common case (people
source ``replay`` or ``reactive`` with the tables' vector views, a robot, measurements
deferred to the end of the advance): each substep that stays inside one log segment is played inline, with the
operations of ``ReplayWorld._substep`` and ``RobotMixin._robot_substep_end`` in their
order (so the results are bit-identical; ``tests/test_replay_fast_paths.py`` compares
whole episodes); any other substep goes through ``_substep``.
"""

from __future__ import annotations

from bisect import bisect_right
from collections.abc import Callable
from typing import Any

import numpy as np
import pymunk

from thor_sim.world.index import OUTSIDE, TIME_EPS
from thor_sim.world.space import direct_step, get_position, get_velocity, step_tail


class LogAdvanceMixin:
    """The inline substep loop of a :class:`~thor_sim.world.replay.ReplayWorld`."""

    space: pymunk.Space
    time: float
    _code: int
    _alpha: float
    _times_list: list[float]
    _dts_list: list[float]
    _n_steps: int
    _visible_rows: list[tuple[int, ...]]
    _present: tuple[int, ...]
    _entered: frozenset[int]
    _body_segment: int | None
    _robot_handle: Any
    _bounds: tuple[float, float, float, float]
    _substep_end: float
    _substep_velocity: tuple[float, float]
    _pending: list[tuple[Any, ...]]
    _pending_params: list[float]
    _contacts: list[Any]
    _plan_until: Callable[[int, Callable[[], Any]], bool] | None
    _planned_to: int
    _robot_probe: Callable[[], Any]

    def _flush_measurements(self) -> None: ...
    def _people_changed(self) -> None: ...
    def _substep(self, t_end: float) -> None: ...
    def _set_segment(self, segment: int, snap: bool) -> None: ...
    def _sync_bodies(self, target: tuple[int, ...], positions: np.ndarray) -> None: ...
    def _positions_at(self, code: int, alpha: float) -> np.ndarray: ...
    def _clamp_robot(self, x: float, y: float) -> None: ...

    def _advance_log(self, start: float, duration: float, n_sub: int) -> None:
        """``n_sub`` substeps ending at ``start + duration * i / n_sub`` [s], i = 1..n_sub
        (log people, vector views, a robot, deferred measurements)."""
        times, dts, last = self._times_list, self._dts_list, self._n_steps - 1
        visible_rows, space, handle = self._visible_rows, self.space, self._robot_handle
        xmin, ymin, xmax, ymax = self._bounds
        # = step_space, inlined: cpSpaceStep directly while no body waits for its check.
        cp_step, raw, removed = direct_step(space), space._space, space._removed_shapes
        plan, probe = self._plan_until, self._robot_probe
        for i in range(1, n_sub + 1):
            t_end = start + duration * i / n_sub
            code_a = self._code
            k = bisect_right(times, t_end + TIME_EPS) - 1
            if code_a == OUTSIDE or k < 0:
                self._substep(t_end)
                continue
            if t_end - times[k] <= TIME_EPS:
                code_b, alpha_b = 2 * k, 0.0
            elif k >= last:
                self._substep(t_end)
                continue
            else:
                code_b, alpha_b = 2 * k + 1, (t_end - times[k]) / dts[k]
            inside = code_a | 1
            if code_b != inside and code_b != inside + 1:  # leaves the segment
                self._substep(t_end)
                continue
            # = _substep: the people source decides up to the segment's end (once per
            # sample), then one segment, constant kinematic velocities set once per segment.
            if plan is not None:
                upto = code_b // 2 + (code_b & 1)
                if upto > self._planned_to:
                    self._planned_to = upto
                    if plan(upto, probe):
                        self._flush_measurements()  # measured on the tables before the change
                        self._people_changed()
            h = t_end - self.time
            segment = code_a // 2
            if self._body_segment != segment:
                self._set_segment(segment, code_a % 2 == 0)
            self._substep_end = t_end
            v = get_velocity(handle)
            velocity = self._substep_velocity = (v.x, v.y)
            if cp_step is None or space._bodies_to_check:
                space.step(h)
            else:
                try:
                    space._locked = True
                    cp_step(raw, h)
                    removed.clear()
                finally:
                    space._locked = False
                if space._add_later or space._remove_later or space._post_step_callbacks:
                    step_tail(space)
            self.time = t_end
            self._code, self._alpha = code_b, alpha_b
            present = self._present
            target = visible_rows[code_b]
            if target != present:
                self._sync_bodies(target, self._positions_at(code_b, alpha_b))
                self._entered = frozenset(target).difference(present)
            elif self._entered:
                self._entered = frozenset()
            # = _robot_substep_end
            p = get_position(handle)
            x, y = p.x, p.y
            if not (xmin < x < xmax and ymin < y < ymax):
                self._clamp_robot(x, y)
                p = get_position(handle)
                x, y = p.x, p.y
            # (self's lists: a flush in _sync_bodies replaces them)
            self._pending_params.extend((code_b >> 1, code_b & 1, alpha_b, x, y))
            self._pending.append(
                ((code_b, alpha_b, t_end, velocity, self._entered, x, y), len(self._contacts))
            )
