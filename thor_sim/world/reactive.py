"""Reactive people: the simulated positions of a recording's people in one episode.

Under ``human_model: reactive`` a :class:`ReactiveCrowd` holds the episode's simulated
positions on the recording's time grid, agent-major like the recording index (P, T, 2),
starting as a copy of the log. Before the replay world plays segment k → k+1 it asks the
crowd to decide sample k+1 (:meth:`ReactiveCrowd.plan`, once per segment, i.e. once per
env step). A person follows their log until the robot is close or on a collision course
(see :class:`~thor_sim.world.social_force.SocialForceParams`); from then on they move by
the social-force model (:mod:`thor_sim.world.social_force`) towards a point some steps
ahead on their logged path, avoiding the robot, other people and the static boundary,
until they are back on the log, where they snap onto it exactly and follow it again.
People who are stopped in the log react only when the robot is about to touch them.

Only people who react are computed; everyone else's simulated position is their logged
one, bit for bit. :class:`~thor_sim.world.people_simulated.SimulatedPeople` (the
``reactive`` people source) makes these tables the single source of people positions for
the physics, the observation, the forecast history and the episode log.

Cost: once per env step one compiled call (:func:`~thor_sim.world.reactive_kernels.plan_kernel`:
the engagement test over the visible people, the social-force update of the reacting ones
only, and the writes of their entries of the array tables) on tables packed once per
recording and per episode. The physics reads the arrays themselves; the Python-float
views ``pos_py`` / ``seg_vel_py`` are built from them on demand
(:class:`~thor_sim.world.people_rows.SampleRows`). ``compiled = False`` runs the same
model in Python floats, the reference the kernel is tested against: it keeps the views
as lists (the recording index's lists are shared and copied per sample on first write,
never modified).

Units: positions [m], velocities [m/s], times [s].
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from thor_sim.world.index import RecordingIndex
from thor_sim.world.people_rows import SampleRows
from thor_sim.world.reactive_kernels import plan_kernel, recording_tables
from thor_sim.world.social_force import (
    BoundaryGrid,
    Reacting,
    SocialForceParams,
    Surroundings,
    nearest_boundary,
    social_force_update,
)
from thor_sim.world.static_map import StaticMap

RobotNow = tuple[tuple[float, float], tuple[float, float], float]
"""The robot as people see it: centre (x, y) [m], velocity (vx, vy) [m/s], radius [m]."""


class ReactiveCrowd:
    """The simulated people of one recording for one episode (see module docstring).

    Attributes (replaced by new arrays at every :meth:`reset`, so an episode log built
    from them stays valid after the next reset):
        pos: (P, T, 2) simulated positions [m] (NaN where the person is not tracked).
        seg_vel: (P, T, 2) simulated segment velocities [m/s]; ``sample_vel`` (P, T, 2)
            the velocity on each sample, as in the recording index.
        pos_py, seg_vel_py: ``[k][row] -> (x, y)`` Python-float views of ``pos`` and
            ``seg_vel`` (:class:`~thor_sim.world.people_rows.SampleRows` when compiled).
        changed: (P, T) bool, True where the simulated position differs from the log.
        deviating: (P,) bool, the people currently moved by the social-force model.
        planned: the last sample whose simulated positions are decided.
        compiled: (read at :meth:`reset`) the step and the table writes run compiled
            (:func:`~thor_sim.world.reactive_kernels.plan_kernel`, the default; also
            :class:`~thor_sim.world.people_simulated.SimulatedPeople`'s history windows
            and visible rows, :mod:`thor_sim.world.people_kernels`) or in Python floats
            (False, the reference); the results are the same bit for bit.
    """

    compiled: bool = True

    def __init__(
        self,
        index: RecordingIndex,
        static_map: StaticMap,
        person_radius: float,
        params: SocialForceParams | None = None,
    ) -> None:
        self.index = index
        self.params = params if params is not None else SocialForceParams()
        self.person_radius = float(person_radius)
        self.boundary = BoundaryGrid(static_map.edge_starts, static_map.edge_ends)
        # Boundary distance and away-vector of every logged sample (NaN where untracked).
        flat = index.positions.reshape(-1, 2)
        dist = np.full(len(flat), np.nan)
        away = np.zeros((len(flat), 2))
        ok = np.flatnonzero(np.isfinite(flat[:, 0]))
        starts, ends = static_map.edge_starts, static_map.edge_ends
        for chunk in np.array_split(ok, max(1, len(ok) // 2048)):
            dist[chunk], away[chunk] = nearest_boundary(flat[chunk], starts, ends)
        # [k][row] -> distance, (ax, ay) (the per-step path reads Python floats).
        ref_dist, ref_away = dist.reshape(index.valid.shape), away.reshape(*index.valid.shape, 2)
        self._ref_dist = ref_dist.T.tolist()
        self._ref_away = [
            [tuple(a) for a in step]
            for step in away.reshape(*index.valid.shape, 2).transpose(1, 0, 2).tolist()
        ]
        self._valid = index.valid.tolist()  # [row][k] bool
        stopped = (
            np.hypot(index.segment_velocities[..., 0], index.segment_velocities[..., 1])
            < self.params.stopped_speed
        )  # (P, T)
        self._stopped = stopped.T.tolist()  # [k][row]: stopped in the log on segment k
        self._n_steps = index.n_steps
        self._grid, self._dt = index.grid, index.recording.dt  # read every step
        self._recording_tables = recording_tables(
            index.positions,
            index.segment_velocities,
            index.valid,
            stopped,
            index.times,
            ref_dist,
            ref_away,
            self.params,
            self.person_radius,
            self.boundary,
        )
        self.reset(0)

    def reset(self, k0: int) -> None:
        """Start an episode at sample ``k0``: everyone back on the log."""
        idx = self.index
        self._compiled = self.compiled
        # The simulated positions, segment and sample velocities in one buffer.
        self._sim = np.stack([idx.positions, idx.segment_velocities, idx.sample_velocities])
        self.pos, self.seg_vel, self.sample_vel = self._sim
        self.pos_py: Sequence[list[tuple[float, float]]]
        self.seg_vel_py: Sequence[list[tuple[float, float]]]
        if self._compiled:  # views of the arrays, built on demand
            self.pos_py = SampleRows(self.pos, idx.positions, idx.positions_py)
            self.seg_vel_py = SampleRows(
                self.seg_vel, idx.segment_velocities, idx.segment_velocities_py
            )
        else:  # rows' lists are copied when first written
            self.pos_py = list(idx.positions_py)
            self.seg_vel_py = list(idx.segment_velocities_py)
        self._own_pos: set[int] = set()
        self._own_seg: set[int] = set()
        n_agents, n_steps = idx.valid.shape
        self.changed = np.zeros((n_agents, n_steps), dtype=bool)
        # Last sample written off the log, per person.
        self._last_changed = np.full(n_agents, -(10**9), dtype=np.int64)
        self._any_changed = -(10**9)
        self.deviating = np.zeros(n_agents, dtype=bool)
        # Model state of the deviating people: row -> (vx, vy, wall dist, away x, away y)
        # in the Python path; (P, 5) rows of the ``deviating`` people in the compiled one.
        self._state_py: dict[int, tuple[float, float, float, float, float]] = {}
        self._state_arr = np.zeros((n_agents, 5))
        self.planned = int(k0)
        # (g, visible rows at g) made with the history windows of g; void once planned on.
        self._visible_at: tuple[int, np.ndarray] | None = None
        # plan_kernel's arguments after the robot: this episode's tables, the recording's.
        self._kernel_tables = (
            self._sim,
            self._state_arr,
            self.changed,
            self._last_changed,
            self.deviating,
            *self._recording_tables,
        )

    @property
    def _state(self) -> dict[int, tuple[float, float, float, float, float]]:
        """The model state of the deviating people: row -> (vx, vy, wall distance [m],
        away-vector x, y) (built from the arrays in the compiled path)."""
        if not self._compiled:
            return self._state_py
        rows = np.flatnonzero(self.deviating).tolist()
        return dict(zip(rows, map(tuple, self._state_arr[rows].tolist()), strict=True))

    # ------------------------------------------------------------------ the model
    def plan(
        self,
        k: int,
        robot_x: tuple[float, float] | None,
        robot_v: tuple[float, float],
        robot_radius: float,
    ) -> bool:
        """Decide the simulated positions at sample ``k + 1`` from the state at sample ``k``
        and the robot's centre and velocity now (None: no robot). Returns True when the
        tables changed (someone reacted)."""
        self.planned = k + 1
        self._visible_at = None
        if k + 1 >= self._n_steps:
            return False
        if self._compiled:  # one call writes the arrays (the Python-float views read them)
            (rx, ry), (rvx, rvy) = (0.0, 0.0) if robot_x is None else robot_x, robot_v
            n, self._any_changed = plan_kernel(
                k,
                robot_x is not None,
                robot_radius,
                rx,
                ry,
                rvx,
                rvy,
                self._any_changed,
                *self._kernel_tables,
            )
            return n > 0
        idx, p = self.index, self.params
        state = self._state_py
        if state:  # a deviating person whose log ends disappears with it
            valid = self._valid
            for row in [r for r in state if not (valid[r][k] and valid[r][k + 1])]:
                del state[row]
                self.deviating[row] = False
        if robot_x is None and not state:
            return False
        rows = idx.visible_rows[2 * k + 1]
        if not rows:
            return False
        pos_k = self.pos_py[k]
        log_v = idx.segment_velocities_py[k]
        if state:
            others = [
                (*pos_k[r], *(log_v[r] if (st := state.get(r)) is None else st[:2])) for r in rows
            ]
        else:
            others = [(*pos_k[r], *log_v[r]) for r in rows]
        if robot_x is None:
            engaged = near = [False] * len(rows)
        else:
            engaged, near = self._engaged(others, rows, k, robot_x, robot_v, robot_radius)
        active = [i for i, row in enumerate(rows) if engaged[i] or row in state]
        if not active:
            return False
        duration, people, log_k1 = self._people(rows, active, k, others, engaged, near)
        robot = None if robot_x is None else (*robot_x, *robot_v)
        env = Surroundings(others, robot, float(robot_radius) - self.person_radius, self.boundary)
        moved = social_force_update(people, duration, idx.dts_list[k], env, self.person_radius, p)
        # Back on the log: close to it in position and velocity, and not reacting any more.
        log_v1 = idx.segment_velocities_py[k + 1]
        written = []
        for i, (x, y, vx, vy, dist, ax, ay) in zip(active, moved, strict=True):
            row = rows[i]
            lx, ly = log_k1[row]
            lvx, lvy = log_v1[row]
            if (
                not engaged[i]
                and math.hypot(x - lx, y - ly) < p.rejoin_distance
                and math.hypot(vx - lvx, vy - lvy) < p.rejoin_speed
            ):
                state.pop(row, None)
                self.deviating[row] = False
                written.append((row, lx, ly))
            else:
                state[row] = (vx, vy, dist, ax, ay)
                self.deviating[row] = True
                written.append((row, x, y))
        self._write(written, k)
        return True

    def _engaged(
        self,
        others: list[tuple[float, float, float, float]],
        rows: tuple[int, ...],
        k: int,
        robot_x: tuple[float, float],
        robot_v: tuple[float, float],
        robot_radius: float,
    ) -> tuple[list[bool], list[bool]]:
        """Per visible person (``others``, ``(x, y, vx, vy)``): who starts reacting to the
        robot now, and who is within its range."""
        p = self.params
        reach = robot_radius + self.person_radius
        near_range = p.interaction_range + robot_radius
        rx, ry = robot_x
        rvx, rvy = robot_v
        stopped_k = self._stopped[k]
        horizon, stop_horizon = p.anticipation_time, p.stopped_anticipation
        engage, stop_engage, margin = p.engage_distance, p.stopped_engage_distance, p.course_margin
        hypot = math.hypot
        engaged, near = [], []
        for row, (x, y, vx, vy) in zip(rows, others, strict=True):
            ex, ey = x - rx, y - ry
            dist = hypot(ex, ey)
            close = dist < near_range
            near.append(close)
            stopped = stopped_k[row]
            if not (close or stopped):
                engaged.append(False)
                continue
            surface = dist - reach
            wx, wy = vx - rvx, vy - rvy
            w2 = wx * wx + wy * wy
            t = -(ex * wx + ey * wy) / w2 if w2 > 1e-12 else 0.0
            t = min(max(t, 0.0), stop_horizon if stopped else horizon)
            gap = hypot(ex + t * wx, ey + t * wy) - reach
            if stopped:
                engaged.append(surface < stop_engage or gap < 0.0)
            else:
                engaged.append(surface < engage or gap < margin)
        return engaged, near

    def _people(
        self,
        rows: tuple[int, ...],
        active: list[int],
        k: int,
        others: list[tuple[float, float, float, float]],
        engaged: list[bool],
        near: list[bool],
    ) -> tuple[float, list[Reacting], list[tuple[float, float]]]:
        """The reacting people (``active`` indices into ``rows``) at sample ``k``: their
        lookahead points on the log (all due at the returned common time [s]), speed caps
        and boundary state; and the logged positions at ``k + 1``."""
        idx, p = self.index, self.params
        times, log = idx.times_list, idx.positions_py
        steps = int(min(p.lookahead, idx.n_steps - 1 - k))
        duration = times[k + steps] - times[k]
        log_k, log_k1 = log[k], log[k + 1]
        wall_a = p.wall_strength / p.wall_range
        ref_now, ref_next, away_now = self._ref_dist[k], self._ref_dist[k + 1], self._ref_away[k]
        people = []
        for i in active:
            row = rows[i]
            valid = self._valid[row]
            run = 1  # tracked steps ahead (sample k + 1 is tracked)
            while run < steps and valid[k + 1 + run]:
                run += 1
            tx, ty = log[k + run][row]
            lx, ly = log_k[row]
            span = times[k + run] - times[k]
            px, py = tx - lx, ty - ly
            logged_speed = math.hypot(px, py) / span
            # Targets of shorter runs are scaled to the common time along the same line.
            scale = duration / span
            tx, ty = lx + px * scale, ly + py * scale
            # Hurry back to the log only once the robot no longer needs avoiding.
            desired = logged_speed if engaged[i] else p.catch_up * logged_speed + p.catch_up_extra
            ref_k = ref_now[row]
            ref_wall = wall_a * math.exp(-min(ref_k, ref_next[row]) / p.wall_range)
            st = self._state_py.get(row)
            if st is None:  # on the log until now: start at the logged sample's values
                dist, (ax, ay) = ref_k, away_now[row]
            else:
                dist, ax, ay = st[2:]
            x, y, vx, vy = others[i]
            people.append(
                Reacting(x, y, vx, vy, tx, ty, desired, i, near[i], ref_wall, dist, ax, ay)
            )
        return duration, people, log_k1

    def _write(self, written: list[tuple[int, float, float]], k: int) -> None:
        """Store sample ``k + 1`` of the ``(row, x, y)`` in ``written`` and the velocities
        it changes."""
        idx = self.index
        n_steps, dts = idx.n_steps, idx.dts_list
        log_k1 = idx.positions_py[k + 1]
        pos_k, pos, seg_vel, changed = self.pos_py[k], self.pos, self.seg_vel, self.changed
        pos_py = self._own(self.pos_py, self._own_pos, k + 1)
        seg_py = self._own(self.seg_vel_py, self._own_seg, k)
        nxt = k + 2 < n_steps
        seg2_py = self._own(self.seg_vel_py, self._own_seg, k + 1) if nxt else None
        sample_vel, valid, last_changed = self.sample_vel, self._valid, self._last_changed
        dt, dt1 = dts[k], dts[k + 1] if nxt else 0.0
        k1 = k + 1
        for row, x, y in written:
            lx, ly = log_k1[row]
            off = x != lx or y != ly
            changed[row, k1] = off
            # Velocities at k + 1 differ from the log also when only sample k was off.
            if off or changed[row, k]:
                last_changed[row] = k1
                self._any_changed = k1
            pos[row, k1, 0] = x
            pos[row, k1, 1] = y
            px, py = pos_k[row]
            vx, vy = (x - px) / dt, (y - py) / dt
            seg_vel[row, k, 0] = sample_vel[row, k1, 0] = vx
            seg_vel[row, k, 1] = sample_vel[row, k1, 1] = vy
            pos_py[row] = (x, y)
            seg_py[row] = (vx, vy)
            if seg2_py is not None and valid[row][k + 2]:
                # The segment after k + 1 now starts elsewhere.
                nx, ny = self.pos_py[k + 2][row]
                vx, vy = (nx - x) / dt1, (ny - y) / dt1
                seg_vel[row, k1, 0] = vx
                seg_vel[row, k1, 1] = vy
                seg2_py[row] = (vx, vy)

    @staticmethod
    def _own(
        table: list[list[tuple[float, float]]], owned: set[int], k: int
    ) -> list[tuple[float, float]]:
        """Entry ``k`` of a ``[k][row]`` table as this episode's own copy (the index's
        lists are shared and never written)."""
        if k not in owned:
            table[k] = list(table[k])
            owned.add(k)
        return table[k]
