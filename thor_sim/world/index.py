"""The per-recording index: every lookup table the replay physics and the env read.

One :class:`RecordingIndex` per recording and process (:func:`recording_index`, cached by
identity; the tables depend on the recording only and are never mutated). The replay
world reads the agent-major tables (positions, segment and sample velocities, visible
rows per location on the time grid); the env reads the time-major :class:`GridTables`
(observation lookups and padded 8-step history windows), built on first use because they
only make sense on a regular grid.

Velocities from position differences are computed here only, by one rule
(:func:`differenced_velocities`): per log segment with the segment's own duration
(``segment_velocities``, any grid) and on each sample the backward difference, falling back
to the forward one (``RecordingIndex.sample_velocities``, what the replay reports) or to 0
(``GridTables.velocities``, on a regular grid with the recording's step ``dt``: what the
env observes and logs). Positions between two samples are blended by :func:`lerp` only.

Units: positions [m], velocities [m/s], times [s] on the recording clock.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Final

import numpy as np
from numba.extending import register_jitable

from thor_sim.data.model import OBSERVATION_LENGTH, Recording
from thor_sim.data.vocab import ACTIONS, AGENT_CLASSES, NO_ACTION
from thor_sim.world.cache import by_identity

TIME_EPS: Final[float] = 1e-9
"""Times closer than this [s] to a log sample count as on the sample."""
OUTSIDE: Final[int] = -1
"""Location code of a time outside the recording."""


NO_PREVIOUS: Final[tuple[str, ...]] = ("zero", "forward")
"""What :func:`differenced_velocities` gives on a sample whose previous one is missing."""


def _readonly(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


@register_jitable
def lerp(p0: Any, p1: Any, alpha: Any) -> Any:
    """The one interpolation between two log samples: ``(1 - alpha) * p0 + alpha * p1``
    (positions [m]: numbers or arrays; ``alpha`` in [0, 1] broadcasts against them);
    callable from compiled (numba) code too."""
    return (1.0 - alpha) * p0 + alpha * p1


def differenced_velocities(
    positions: np.ndarray, valid: np.ndarray, step: float | np.ndarray, *, no_previous: str
) -> tuple[np.ndarray, np.ndarray]:
    """The one velocity rule: differences of consecutive tracked samples.

    Arguments:
        positions: (P, T, 2) [m]; read only where ``valid`` (P, T) is True.
        step: the time between samples [s]: one number, or (T-1,) per segment.
        no_previous: on a sample whose previous sample is missing, ``"zero"`` gives 0 and
            ``"forward"`` the forward difference (0 when the next sample is missing too).

    Returns ``(segment, sample)`` velocities (P, T, 2) [m/s]: ``segment[:, k]`` is
    ``(positions[:, k + 1] - positions[:, k]) / step[k]`` where both samples are tracked
    (0 elsewhere and at the last sample); ``sample[:, k]`` is the backward difference
    ``segment[:, k - 1]`` where samples k - 1 and k are tracked, else per ``no_previous``.
    """
    if no_previous not in NO_PREVIOUS:
        raise ValueError(f"no_previous must be one of {list(NO_PREVIOUS)}, got {no_previous!r}")
    step = np.asarray(step, dtype=np.float64) if np.ndim(step) else step
    if np.ndim(step):
        step = step[None, :, None]
    both = valid[:, :-1] & valid[:, 1:]
    with np.errstate(invalid="ignore"):
        diff = np.where(both[..., None], np.diff(positions, axis=1) / step, 0.0)
    segment = np.zeros(positions.shape, dtype=diff.dtype)
    segment[:, :-1] = diff
    backward = np.zeros_like(segment)
    backward[:, 1:] = diff
    back_ok = np.zeros(valid.shape, dtype=bool)
    back_ok[:, 1:] = both
    if no_previous == "zero":
        return segment, np.where(back_ok[..., None], backward, 0.0)
    fwd_ok = np.zeros(valid.shape, dtype=bool)
    fwd_ok[:, :-1] = both
    fallback = np.where(fwd_ok[..., None], segment, 0.0)
    return segment, np.where(back_ok[..., None], backward, fallback)


def people_array(people: Sequence[tuple[int, float, float, float, float, int, int]]) -> np.ndarray:
    """(M, 7) float64 rows ``(row, x, y, vx, vy, class, action)`` of ``people`` (the
    ``visible_py`` entries; the form ``GridTables.visible_arrays`` holds)."""
    return np.array(people, dtype=np.float64).reshape(len(people), 7)


@dataclass(frozen=True, eq=False)
class HistoryBatch:
    """The padded history windows of the M people qualifying at one grid step (read-only).

    Attributes:
        rows: (M,) recording rows; positions (M, 8, 2) [m]; velocities (M, 8, 2) [m/s];
        actions (M, 8); agent_class (M,).
    """

    rows: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    actions: np.ndarray
    agent_class: np.ndarray


@dataclass(frozen=True, eq=False)
class GridTables:
    """Time-major tables on the recording's grid, for observations and forecast inputs.

    Attributes:
        positions: (T, P, 2) [m] logged positions.
        velocities: (T, P, 2) [m/s] backward differences over ``dt``; 0 where the previous
            sample is missing.
        back_valid: (T, P) bool, True where ``velocities`` is a real difference.
        visible: per grid step, the rows (M,) of the people tracked then.
        run: (T, P) consecutive tracked steps ending at each grid step, capped at 8.
        history_positions: (T, P, 8, 2) [m] the 8-step window ending at each step; steps
            before a person's first tracked one (run < 8) repeat that first position.
        history_velocities: (T, P, 8, 2) [m/s] likewise, 0 on the padded steps.
        history_actions: (T, P, 8) action indices, padded with the first tracked action.
        class_onehot: (P, 7) float32 one-hot agent class.
        action_onehot: (15, 14) float32 one-hot rows indexed by action; NO_ACTION (-1)
            selects the last row, all zeros.
        agent_class: (P,) agent class indices.
        visible_py: per grid step, ``(row, x, y, vx, vy, class, action)`` of every visible
            person as Python numbers; ``visible_arrays`` the same as (M, 7) float64
            arrays (what the compiled observation builder reads).
        interpolated: (T, P) bool, True on samples filled in a tracking gap
            (:mod:`thor_sim.world.gap_fill`); ``history_interpolated`` (T, P, 8) the same
            per history window step. A window's filled steps hold the action of the
            tracked sample before them (an action holds until the next sample).

    History windows are only meaningful where ``run >= 1``.
    """

    positions: np.ndarray
    velocities: np.ndarray
    back_valid: np.ndarray
    visible: tuple[np.ndarray, ...]
    run: np.ndarray
    history_positions: np.ndarray
    history_velocities: np.ndarray
    history_actions: np.ndarray
    class_onehot: np.ndarray
    action_onehot: np.ndarray
    agent_class: np.ndarray
    visible_py: tuple[list[tuple[int, float, float, float, float, int, int]], ...]
    visible_arrays: tuple[np.ndarray, ...]
    interpolated: np.ndarray
    history_interpolated: np.ndarray
    _batches: dict[int, tuple[HistoryBatch, ...]] = field(default_factory=dict, repr=False)

    def history_batches(self, min_history: int) -> tuple[HistoryBatch, ...]:
        """Per grid step, the :class:`HistoryBatch` of the people tracked for at least
        ``min_history`` consecutive steps up to then (built once per ``min_history``)."""
        found = self._batches.get(min_history)
        if found is None:
            found = []
            for g in range(len(self.run)):
                rows = np.flatnonzero(self.run[g] >= min_history)
                found.append(
                    HistoryBatch(
                        _readonly(rows),
                        _readonly(self.history_positions[g, rows]),
                        _readonly(self.history_velocities[g, rows]),
                        _readonly(self.history_actions[g, rows]),
                        _readonly(self.agent_class[rows]),
                    )
                )
            found = self._batches[min_history] = tuple(found)
        return found

    @staticmethod
    def build(rec: Recording, interpolated: np.ndarray | None = None) -> GridTables:
        """The tables of ``rec``; ``interpolated`` (P, T) marks its filled samples."""
        n_obs = OBSERVATION_LENGTH
        if interpolated is None:
            interpolated = np.zeros(rec.valid.shape, dtype=bool)
        positions = np.ascontiguousarray(rec.positions.transpose(1, 0, 2))  # (T, P, 2)
        valid = np.asarray(rec.valid, dtype=bool)
        back_valid = np.zeros((rec.n_steps, rec.n_agents), dtype=bool)
        back_valid[1:] = (valid[:, 1:] & valid[:, :-1]).T  # (T-1, P)
        _, sample = differenced_velocities(rec.positions, valid, rec.dt, no_previous="zero")
        velocities = np.ascontiguousarray(sample.transpose(1, 0, 2))  # (T, P, 2)
        visible = tuple(np.flatnonzero(rec.valid[:, g]) for g in range(rec.n_steps))
        run = np.zeros((rec.n_steps, rec.n_agents), dtype=np.int64)
        count = np.zeros(rec.n_agents, dtype=np.int64)
        for g in range(rec.n_steps):
            count = np.where(rec.valid[:, g], np.minimum(count + 1, n_obs), 0)
            run[g] = count
        # Window step s of (g, p) is grid step g - 7 + max(s, 8 - run): the steps before
        # the first tracked one repeat it.
        steps = np.arange(n_obs)
        first = n_obs - run  # (T, P) window index of the first tracked step
        source = np.arange(rec.n_steps)[:, None, None] - (n_obs - 1)
        source = source + np.maximum(steps[None, None, :], first[..., None])  # (T, P, 8)
        source = np.clip(source, 0, rec.n_steps - 1)
        people = np.arange(rec.n_agents)[None, :, None]
        history_positions = positions[source, people]
        history_velocities = velocities[source, people]
        history_velocities[steps[None, None, :] < first[..., None]] = 0.0
        # Filled samples hold the action of the tracked sample before them.
        steps_p = np.arange(rec.n_steps)[None, :]
        held = np.maximum.accumulate(np.where(interpolated, 0, steps_p), axis=1)  # (P, T)
        actions = np.take_along_axis(np.asarray(rec.actions, dtype=np.int64), held, axis=1)
        history_actions = actions[people, source]
        history_interpolated = np.ascontiguousarray(interpolated.T)[source, people]
        class_onehot = np.eye(len(AGENT_CLASSES), dtype=np.float32)[rec.agent_class]
        # Index len(ACTIONS) (reached by NO_ACTION = -1) is an all-zero row.
        n_actions = len(ACTIONS)
        action_onehot = np.vstack(
            [np.eye(n_actions, dtype=np.float32), np.zeros((1, n_actions), np.float32)]
        )
        arrays = (
            positions,
            velocities,
            back_valid,
            run,
            history_positions,
            history_velocities,
            history_actions,
        )
        for a in arrays:
            _readonly(a)
        visible_py = tuple(
            [
                (r, *positions[g, r].tolist(), *velocities[g, r].tolist(), c, a)
                for r, c, a in zip(
                    rows.tolist(),
                    np.asarray(rec.agent_class)[rows].tolist(),
                    np.asarray(rec.actions)[rows, g].tolist(),
                    strict=True,
                )
            ]
            for g, rows in enumerate(visible)
        )
        return GridTables(
            positions,
            velocities,
            back_valid,
            visible,
            run,
            history_positions,
            history_velocities,
            history_actions,
            _readonly(class_onehot),
            _readonly(action_onehot),
            _readonly(np.array(rec.agent_class)),
            visible_py,
            tuple(_readonly(people_array(people)) for people in visible_py),
            _readonly(np.ascontiguousarray(interpolated.T)),
            _readonly(history_interpolated),
        )


@dataclass(frozen=True, eq=False)
class RecordingIndex:
    """Agent-major lookup tables of one recording (P people, T samples).

    Attributes:
        recording: the recording.
        times: (T,) [s]; ``times_list``/``dts_list`` the same as Python floats (and the
            (T-1,) sample steps), for the per-substep bisection.
        valid: (P, T) bool.
        positions: (P, T, 2) [m], NaN where invalid.
        segment_velocities: (P, T, 2) [m/s] velocity of the segment starting at each
            sample (0 where the segment is not fully valid, and at the last sample).
        sample_velocities: (P, T, 2) [m/s] on a sample: the backward difference, the
            forward one if the previous sample is invalid, 0 if both neighbours are.
        actions: (P, T) int action indices; ``agent_class`` (P,) int.
        interpolated: (P, T) bool, True on samples filled in a tracking gap (the
            recording is then the filled one, :func:`thor_sim.world.gap_fill.gap_filled_index`).
        visible_rows: per location code (2k on sample k, 2k+1 inside segment k), the
            ascending rows visible there.
        positions_py, segment_velocities_py: ``[k][row] -> (x, y)`` Python floats for the
            per-body pymunk setters.
    """

    recording: Recording
    times: np.ndarray
    times_list: list[float]
    dts_list: list[float]
    valid: np.ndarray
    positions: np.ndarray
    segment_velocities: np.ndarray
    sample_velocities: np.ndarray
    actions: np.ndarray
    agent_class: np.ndarray
    interpolated: np.ndarray
    visible_rows: list[tuple[int, ...]]
    positions_py: list[list[tuple[float, float]]]
    segment_velocities_py: list[list[tuple[float, float]]]
    _grid: list[GridTables] = field(default_factory=list, repr=False)

    @property
    def n_steps(self) -> int:
        return len(self.times)

    @staticmethod
    def build(rec: Recording, interpolated: np.ndarray | None = None) -> RecordingIndex:
        """The index of ``rec``; ``interpolated`` (P, T): its filled samples (none)."""
        if interpolated is None:
            interpolated = np.zeros(rec.valid.shape, dtype=bool)
        times = np.asarray(rec.times, dtype=np.float64)
        valid = np.asarray(rec.valid, dtype=bool)
        pos = np.where(valid[..., None], np.asarray(rec.positions, dtype=np.float64), np.nan)
        n_agents, n_steps = valid.shape
        dts = np.diff(times)
        both = valid[:, :-1] & valid[:, 1:]
        seg_vel, sample_vel = differenced_velocities(pos, valid, dts, no_previous="forward")
        # Visibility per location code: 2k = exactly on sample k, 2k+1 = inside segment k.
        vis = np.zeros((2 * n_steps - 1, n_agents), dtype=bool)
        vis[0::2] = valid.T
        vis[1::2] = both.T
        rows, cols = np.nonzero(vis)
        splits = np.searchsorted(rows, np.arange(1, len(vis)))
        visible_rows = [tuple(c.tolist()) for c in np.split(cols, splits)]
        positions_py = [[tuple(p) for p in step] for step in pos.transpose(1, 0, 2).tolist()]
        seg_vel_py = [[tuple(v) for v in step] for step in seg_vel.transpose(1, 0, 2).tolist()]
        return RecordingIndex(
            recording=rec,
            times=_readonly(times),
            times_list=times.tolist(),
            dts_list=dts.tolist(),
            valid=_readonly(valid),
            positions=_readonly(pos),
            segment_velocities=_readonly(seg_vel),
            sample_velocities=_readonly(sample_vel),
            actions=_readonly(np.asarray(rec.actions, dtype=np.int64)),
            agent_class=_readonly(np.asarray(rec.agent_class, dtype=np.int64)),
            interpolated=_readonly(np.array(interpolated, dtype=bool)),
            visible_rows=visible_rows,
            positions_py=positions_py,  # type: ignore[arg-type]
            segment_velocities_py=seg_vel_py,  # type: ignore[arg-type]
        )

    @property
    def grid(self) -> GridTables:
        """The time-major :class:`GridTables` (built on first use)."""
        if not self._grid:
            self._grid.append(GridTables.build(self.recording, self.interpolated))
        return self._grid[0]

    def logged_states(
        self, g0: int, n: int
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The log at grid steps ``g0 .. g0 + n - 1`` (an episode's states), time-major.

        Returns positions (n, P, 2) [m] and backward-difference velocities (n, P, 2) [m/s]
        (``GridTables.velocities``: the first step's previous sample may lie before
        ``g0``), NaN where untracked, where the previous sample is untracked (velocities)
        and past the recording's end; and, for the m steps inside the recording, the
        tracked mask (m, P) and the mask (m, P) of the velocities that are differences.
        """
        rec, tables = self.recording, self.grid
        m = min(n, rec.n_steps - g0)
        positions = np.full((n, rec.n_agents, 2), np.nan)
        velocities = np.full_like(positions, np.nan)
        valid = rec.valid[:, g0 : g0 + m].T  # (m, P)
        # (np.where copies the same values as a masked assignment, several times faster)
        positions[:m] = np.where(valid[..., None], tables.positions[g0 : g0 + m], np.nan)
        back = valid & tables.back_valid[g0 : g0 + m]
        velocities[:m] = np.where(back[..., None], tables.velocities[g0 : g0 + m], np.nan)
        return positions, velocities, valid, back

    def interpolate(
        self, rows: np.ndarray, times: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Logged positions (M, n, 2) [m] of ``rows`` (M,) at ``times`` (n,) [s], linearly
        interpolated (NaN where not visible), their validity (M, n) and the floor sample
        index (n,) of each time."""
        rows = np.asarray(rows, dtype=np.int64)
        ts = np.asarray(times, dtype=np.float64)
        grid, last = self.times, self.n_steps - 1
        k = np.searchsorted(grid, ts + TIME_EPS, side="right") - 1
        kc = np.clip(k, 0, last)
        on = np.abs(ts - grid[kc]) <= TIME_EPS
        inside = (k >= 0) & (on | (k < last))
        k1 = np.minimum(kc + 1, last)
        span = np.where(k1 > kc, grid[k1] - grid[kc], 1.0)
        alpha = np.where(on, 0.0, (ts - grid[kc]) / span)[None, :, None]
        p0 = self.positions[rows[:, None], kc[None, :]]
        p1 = self.positions[rows[:, None], k1[None, :]]
        positions = np.where(on[None, :, None], p0, lerp(p0, p1, alpha))
        valid = inside[None, :] & self.valid[rows[:, None], kc[None, :]]
        valid &= on[None, :] | self.valid[rows[:, None], k1[None, :]]
        positions[~valid] = np.nan
        return positions, valid, kc

    def actions_at(self, rows: np.ndarray, times: np.ndarray) -> np.ndarray:
        """Logged actions (M, n) at ``times``: the label of the latest sample at or before
        each time (an action holds until the next sample); ``NO_ACTION`` where the person
        is not visible."""
        _, valid, kc = self.interpolate(rows, times)
        actions = self.actions[np.asarray(rows, dtype=np.int64)[:, None], kc[None, :]]
        return np.where(valid, actions, NO_ACTION)


@by_identity
def recording_index(rec: Recording) -> RecordingIndex:
    """The :class:`RecordingIndex` of ``rec`` (one per recording and process)."""
    return RecordingIndex.build(rec)
