"""The ``reactive`` people source: the social-force crowd as the episode's people.

:class:`SimulatedPeople` is the :class:`~thor_sim.world.reactive.ReactiveCrowd` (the
simulated tables and their model) seen as a :class:`~thor_sim.world.people.PeopleSource`:
the physics plays its tables, and the env reads from it the people it observes, their
history windows for the predictor and the episode's people for the log — the simulated
positions wherever they differ from the log, the log's own tables everywhere else.

Units: positions [m], velocities [m/s], times [s].
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from thor_sim.world.index import HistoryBatch, RecordingIndex, people_array
from thor_sim.world.people_kernels import simulated_views_into, simulated_visible_into
from thor_sim.world.reactive import ReactiveCrowd, RobotNow
from thor_sim.world.reactive_kernels import OBS, history_rows


class SimulatedRecord:
    """The simulated people of one episode for its log: the crowd's position table of
    that episode (a reset replaces the table, so this stays valid)."""

    def __init__(self, index: RecordingIndex, positions: np.ndarray) -> None:
        self.index = index
        self.positions = positions  # (P, T, 2) [m]

    def states(self, g0: int, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Simulated positions (n, P, 2) [m] and their backward differences (n, P, 2)
        [m/s] at grid steps ``g0 .. g0 + n - 1`` (NaN where the log is untracked), and the
        logged positions (n, P, 2) [m] alongside (for the human-deviation metrics)."""
        logged, _, valid, back = self.index.logged_states(g0, n)
        m = len(valid)
        positions = np.full_like(logged, np.nan)
        simulated = self.positions[:, g0 : g0 + m].transpose(1, 0, 2)  # (m, P, 2)
        positions[:m] = np.where(valid[..., None], simulated, np.nan)
        # Backward differences of the simulated positions (the first state's previous
        # sample may lie before the episode: the tables hold it).
        previous = self.positions[:, max(g0 - 1, 0) : g0 - 1 + m].transpose(1, 0, 2)
        if g0 == 0:
            previous = np.concatenate([simulated[:1], previous], axis=0)
        velocities = np.full_like(logged, np.nan)
        differences = (simulated - previous) / self.index.recording.dt
        velocities[:m] = np.where(back[..., None], differences, np.nan)
        return positions, velocities, logged


class SimulatedPeople(ReactiveCrowd):
    """People who make room for the robot (``human_model: reactive``; see
    :mod:`thor_sim.world.reactive` for the model and its tables)."""

    name = "reactive"

    def plan_until(self, last: int, robot: Callable[[], RobotNow | None]) -> bool:
        """Decide every sample up to ``last`` (once per segment) from the robot's state
        now (``robot()``; None without a robot); True when someone reacted."""
        if self.planned >= last:
            return False
        now = robot()
        changed = False
        while self.planned < last:
            if now is None:
                changed |= self.plan(self.planned, None, (0.0, 0.0), 0.0)
            else:
                changed |= self.plan(self.planned, *now)
        return changed

    def record(self) -> SimulatedRecord:
        """This episode's simulated people, for the episode log."""
        return SimulatedRecord(self.index, self.pos)

    def history(self, batch: HistoryBatch, g: int) -> HistoryBatch:
        """``batch`` (the logged history windows at grid step ``g``) with the simulated
        positions and velocities of the people whose window holds a simulated sample
        (``batch`` itself when there are none)."""
        lo = g - OBS  # the velocity of the window's first step needs one more
        if self._any_changed < lo:
            return batch
        grid, dt = self._grid, self._dt
        if self._compiled:  # the visible rows of g too, for the observation that follows
            table = grid.visible_arrays[g]
            positions, velocities, visible = (
                batch.positions.copy(),
                batch.velocities.copy(),
                table.copy(),
            )
            m, n = simulated_views_into(
                self.pos,
                batch.rows,
                g,
                dt,
                grid.run,
                grid.back_valid,
                self._last_changed,
                positions,
                velocities,
                visible,
            )
            self._visible_at = (g, visible if n else table)
            if not m:
                return batch
        else:
            last = self._last_changed
            rows = batch.rows.tolist()
            sel = [i for i, r in enumerate(rows) if last[r] >= lo]
            if not sel:
                return batch
            positions = batch.positions.copy()
            velocities = batch.velocities.copy()
            history_rows(self.pos_py, self.pos, sel, rows, g, dt, grid, positions, velocities)
        return HistoryBatch(batch.rows, positions, velocities, batch.actions, batch.agent_class)

    def visible(self, g: int) -> np.ndarray:
        """(M, 7) the grid tables' visible people at step ``g`` with simulated positions
        and backward-difference velocities where they differ from the log (the tables'
        own read-only array when nobody does)."""
        table = self._grid.visible_arrays[g]
        if self._any_changed < g:
            return table
        if self._compiled:
            found = self._visible_at  # made with the history windows of g
            if found is not None and found[0] == g:
                return found[1]
            out = table.copy()
            n = simulated_visible_into(
                out, self.pos, g, self._dt, self._grid.back_valid, self._last_changed
            )
            return out if n else table
        return self._visible_py(g)

    def _visible_py(self, g: int) -> np.ndarray:
        """:meth:`visible` in Python floats (the reference of
        :func:`~thor_sim.world.people_kernels.simulated_visible`)."""
        grid = self.index.grid
        back_valid = grid.back_valid[g]
        last, now, before = self._last_changed, self.pos_py[g], self.pos_py[g - 1]
        dt = self.index.recording.dt
        out = []
        changed = False
        for entry in grid.visible_py[g]:
            row = entry[0]
            if last[row] >= g:
                x, y = now[row]
                vx = vy = 0.0
                if back_valid[row]:
                    px, py = before[row]
                    vx, vy = (x - px) / dt, (y - py) / dt
                entry = (row, x, y, vx, vy, entry[5], entry[6])
                changed = True
            out.append(entry)
        return people_array(out) if changed else grid.visible_arrays[g]
