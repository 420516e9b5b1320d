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
one, bit for bit. The simulated tables are the single source of people positions for the
physics, the observation, the forecast history and the episode log.

Units: positions [m], velocities [m/s], times [s].
"""

from __future__ import annotations

from typing import Final

import numpy as np

from thor_sim.world.index import GridTables, HistoryBatch, RecordingIndex
from thor_sim.world.social_force import (
    SocialForceParams,
    Surroundings,
    nearest_boundary,
    social_force_update,
    wall_force_magnitude,
)
from thor_sim.world.static_map import StaticMap

HUMAN_MODELS: Final[tuple[str, ...]] = ("replay", "reactive")
"""``replay``: people follow the log exactly; ``reactive``: they make room for the robot."""

OBS: Final[int] = 8
"""Observed history steps (the forecast input window)."""


class ReactiveCrowd:
    """The simulated people of one recording for one episode (see module docstring).

    Attributes (replaced by new arrays at every :meth:`reset`, so an episode log built
    from them stays valid after the next reset):
        pos: (P, T, 2) simulated positions [m] (NaN where the person is not tracked).
        seg_vel: (P, T, 2) simulated segment velocities [m/s]; ``sample_vel`` (P, T, 2)
            the velocity on each sample, as in the recording index.
        pos_py, seg_vel_py: ``[k][row] -> (x, y)`` Python-float views for the physics.
        changed: (P, T) bool, True where the simulated position differs from the log.
        deviating: (P,) bool, the people currently moved by the social-force model.
        planned: the last sample whose simulated positions are decided.
    """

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
        self._starts = static_map.edge_starts
        self._ends = static_map.edge_ends
        # Boundary distance and away-vector of every logged sample (NaN where untracked).
        flat = index.positions.reshape(-1, 2)
        dist = np.full(len(flat), np.nan)
        away = np.zeros((len(flat), 2))
        ok = np.flatnonzero(np.isfinite(flat[:, 0]))
        for chunk in np.array_split(ok, max(1, len(ok) // 2048)):
            dist[chunk], away[chunk] = nearest_boundary(flat[chunk], self._starts, self._ends)
        self._ref_dist = dist.reshape(index.valid.shape)
        self._ref_away = away.reshape(*index.valid.shape, 2)
        self.reset(0)

    def reset(self, k0: int) -> None:
        """Start an episode at sample ``k0``: everyone back on the log."""
        idx = self.index
        self.pos = idx.positions.copy()
        self.seg_vel = idx.segment_velocities.copy()
        self.sample_vel = idx.sample_velocities.copy()
        self.pos_py = list(idx.positions_py)
        self.seg_vel_py = list(idx.segment_velocities_py)
        n_agents, n_steps = idx.valid.shape
        self.changed = np.zeros((n_agents, n_steps), dtype=bool)
        self._last_changed = np.full(n_agents, -(10**9))  # last sample written off the log
        self._any_changed = -(10**9)
        self.deviating = np.zeros(n_agents, dtype=bool)
        self._vel = np.zeros((n_agents, 2))  # model velocity of the deviating people
        self._wall_dist = np.zeros(n_agents)  # boundary distance of the deviating people [m]
        self._wall_away = np.zeros((n_agents, 2))
        self.planned = int(k0)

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
        idx, p = self.index, self.params
        self.planned = k + 1
        if k + 1 >= idx.n_steps:
            return False
        both = idx.valid[:, k] & idx.valid[:, k + 1]
        self.deviating &= both  # a deviating person whose log ends disappears with it
        if robot_x is None and not self.deviating.any():
            return False
        rows = np.asarray(idx.visible_rows[2 * k + 1], dtype=np.int64)
        if len(rows) == 0:
            return False
        x_now = self.pos[rows, k]
        log_v = idx.segment_velocities[rows, k]
        dev = self.deviating[rows]
        v_now = np.where(dev[:, None], self._vel[rows], log_v)
        stopped = np.hypot(log_v[:, 0], log_v[:, 1]) < p.stopped_speed
        if robot_x is None:
            rx, rv = np.full(2, np.inf), np.zeros(2)
            engaged = near = np.zeros(len(rows), dtype=bool)
        else:
            rx, rv = np.asarray(robot_x, dtype=np.float64), np.asarray(robot_v, dtype=np.float64)
            engaged, near = self._engaged(x_now, v_now, rx, rv, robot_radius, stopped)
        active = dev | engaged
        if not active.any():
            return False
        a_rows = rows[active]
        h = idx.dts_list[k]
        targets, target_time, logged_speed = self._targets(a_rows, k)
        # Hurry back to the log only once the robot no longer needs avoiding.
        hurry = p.catch_up * logged_speed + p.catch_up_extra
        desired = np.where(engaged[active], logged_speed, hurry)
        log_k1 = idx.positions[a_rows, k + 1]
        ref_k, away_k = self._reference(a_rows, k)
        ref_d = np.minimum(ref_k, self._reference(a_rows, k + 1)[0])
        was = dev[active]  # on the log until now: start at the logged sample's values
        start_dist = np.where(was, self._wall_dist[a_rows], ref_k)
        start_away = np.where(was[:, None], self._wall_away[a_rows], away_k)
        env = Surroundings(
            others_x=x_now,
            others_v=v_now,
            self_index=np.flatnonzero(active),
            robot_x=rx,
            robot_v=rv,
            robot_offset=float(robot_radius) - self.person_radius,
            robot_near=near[active],
            edge_starts=self._starts,
            edge_ends=self._ends,
            ref_wall_force=wall_force_magnitude(ref_d, p),
            start_dist=start_dist,
            start_away=start_away,
        )
        new_x, new_v, wall_dist, wall_away = social_force_update(
            x_now[active], v_now[active], targets, target_time, desired, env, h,
            self.person_radius, p,
        )  # fmt: skip
        # Back on the log: close to it in position and velocity, and not reacting any more.
        log_v1 = idx.segment_velocities[a_rows, k + 1]
        off = new_x - log_k1
        dv = new_v - log_v1
        back = (
            ~engaged[active]
            & (np.hypot(off[:, 0], off[:, 1]) < p.rejoin_distance)
            & (np.hypot(dv[:, 0], dv[:, 1]) < p.rejoin_speed)
        )
        new_x = np.where(back[:, None], log_k1, new_x)
        self.deviating[a_rows] = ~back
        self._vel[a_rows] = np.where(back[:, None], log_v1, new_v)
        self._wall_dist[a_rows] = wall_dist
        self._wall_away[a_rows] = wall_away
        self._write(a_rows, k, new_x)
        return True

    def _reference(self, rows: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
        """Boundary distance (M,) [m] and away-vector (M, 2) of the logged sample ``k`` of
        ``rows`` (computed once per recording)."""
        return self._ref_dist[rows, k], self._ref_away[rows, k]

    def _engaged(
        self,
        x: np.ndarray,
        v: np.ndarray,
        rx: np.ndarray,
        rv: np.ndarray,
        robot_radius: float,
        stopped: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """(M,) who starts reacting to the robot now, and (M,) who is within its range."""
        p = self.params
        reach = robot_radius + self.person_radius
        rel = x - rx
        dist = np.hypot(rel[:, 0], rel[:, 1])
        near = dist < p.interaction_range + robot_radius
        surface = dist - reach
        w = v - rv
        w2 = np.einsum("mk,mk->m", w, w)
        t_star = np.where(w2 > 1e-12, -np.einsum("mk,mk->m", rel, w) / np.maximum(w2, 1e-12), 0.0)
        walking_t = np.clip(t_star, 0.0, p.anticipation_time)
        closest = rel + walking_t[:, None] * w
        walking_gap = np.hypot(closest[:, 0], closest[:, 1]) - reach
        engage_walk = near & ((surface < p.engage_distance) | (walking_gap < p.course_margin))
        stopped_t = np.clip(t_star, 0.0, p.stopped_anticipation)
        closest = rel + stopped_t[:, None] * w
        stopped_gap = np.hypot(closest[:, 0], closest[:, 1]) - reach
        engage_stop = (surface < p.stopped_engage_distance) | (stopped_gap < 0.0)
        return np.where(stopped, engage_stop, engage_walk), near

    def _targets(self, rows: np.ndarray, k: int) -> tuple[np.ndarray, float, np.ndarray]:
        """The lookahead points (M, 2) on the log, the time until they are due [s] and the
        logged speeds (M,) [m/s] towards them of reacting ``rows``."""
        idx, p = self.index, self.params
        last = idx.n_steps - 1
        steps = int(min(p.lookahead, last - k))
        window = idx.valid[rows, k + 1 : k + 1 + steps]  # (M, steps), column 0 is True
        run = np.cumprod(window, axis=1).sum(axis=1)  # tracked steps ahead (>= 1)
        ahead = k + run
        targets = idx.positions[rows, ahead]
        # One time for all (the shortest run): the driving term divides by it.
        duration = idx.times[k + steps] - idx.times[k]
        times = idx.times[ahead] - idx.times[k]
        path = targets - idx.positions[rows, k]
        logged_speed = np.hypot(path[:, 0], path[:, 1]) / times
        # Targets of shorter runs are scaled to the common time along the same line.
        targets = idx.positions[rows, k] + path * (duration / times)[:, None]
        return targets, float(duration), logged_speed

    def _write(self, rows: np.ndarray, k: int, new_x: np.ndarray) -> None:
        """Store sample ``k + 1`` of ``rows`` and the velocities it changes."""
        idx = self.index
        self.pos[rows, k + 1] = new_x
        off = np.any(new_x != idx.positions[rows, k + 1], axis=1)
        self.changed[rows, k + 1] = off
        # Velocities at k + 1 differ from the log also when only sample k was off.
        touched = rows[off | self.changed[rows, k]]
        if len(touched):
            self._last_changed[touched] = k + 1
            self._any_changed = k + 1
        seg = (new_x - self.pos[rows, k]) / idx.dts_list[k]
        self.seg_vel[rows, k] = seg
        self.sample_vel[rows, k + 1] = seg
        pos_py = self.pos_py[k + 1] = list(self.pos_py[k + 1])
        seg_py = self.seg_vel_py[k] = list(self.seg_vel_py[k])
        for r, xy, vxy in zip(rows.tolist(), new_x.tolist(), seg.tolist(), strict=True):
            pos_py[r] = (xy[0], xy[1])
            seg_py[r] = (vxy[0], vxy[1])
        if k + 2 < idx.n_steps:  # the segment after k + 1 now starts elsewhere
            nxt = idx.valid[rows, k + 2]
            if nxt.any():
                r2 = rows[nxt]
                seg2 = (self.pos[r2, k + 2] - self.pos[r2, k + 1]) / idx.dts_list[k + 1]
                self.seg_vel[r2, k + 1] = seg2
                seg2_py = self.seg_vel_py[k + 1] = list(self.seg_vel_py[k + 1])
                for r, vxy in zip(r2.tolist(), seg2.tolist(), strict=True):
                    seg2_py[r] = (vxy[0], vxy[1])

    # ------------------------------------------------------------------ env views
    def history(self, batch: HistoryBatch, g: int, grid: GridTables, dt: float) -> HistoryBatch:
        """``batch`` (the logged history windows at grid step ``g``) with the simulated
        positions and velocities of the people whose window holds a simulated sample."""
        rows = batch.rows
        lo = g - OBS  # the velocity of the window's first step needs one more
        if self._any_changed < lo:
            return batch
        touched = self._last_changed[rows] >= lo
        if not touched.any():
            return batch
        sel = np.flatnonzero(touched)
        r = rows[sel]
        steps = np.arange(OBS)
        first = OBS - grid.run[g, r]  # (S,) window index of the first tracked step
        src = g - (OBS - 1) + np.maximum(steps[None, :], first[:, None])  # (S, 8)
        src = np.clip(src, 0, self.index.n_steps - 1)
        positions = batch.positions.copy()
        velocities = batch.velocities.copy()
        pos = self.pos[r[:, None], src]
        prev = self.pos[r[:, None], np.maximum(src - 1, 0)]
        ok = grid.back_valid[src, r[:, None]] & (steps[None, :] >= first[:, None])
        positions[sel] = pos
        velocities[sel] = np.where(ok[..., None], (pos - prev) / dt, 0.0)
        return HistoryBatch(rows, positions, velocities, batch.actions, batch.agent_class)

    def observed_people(
        self, g: int, people: list[tuple[int, float, float, float, float, int, int]], dt: float
    ) -> list[tuple[int, float, float, float, float, int, int]]:
        """``people`` (the grid tables' visible people at step ``g``) with simulated
        positions and backward-difference velocities where they differ from the log."""
        if self._any_changed < g:
            return people
        back_valid = self.index.grid.back_valid[g]
        last = self._last_changed
        out = []
        for entry in people:
            row = entry[0]
            if last[row] >= g:
                x, y = self.pos[row, g].tolist()
                vx = vy = 0.0
                if back_valid[row]:
                    vx, vy = ((self.pos[row, g] - self.pos[row, g - 1]) / dt).tolist()
                entry = (row, x, y, vx, vy, entry[5], entry[6])
            out.append(entry)
        return out
