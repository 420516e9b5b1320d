"""Episode sampling: which recording, start time, robot start pose and goal.

Everything is drawn from the env's ``np_random`` generator, so the same seed gives the
same episodes. Fixed values (config or ``reset`` options) are checked instead of drawn.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Final

import numpy as np

from envs.config import EnvConfig
from envs.episode_checks import check_reachable
from envs.sampling_kernels import first_valid_routes
from envs.sources import report_empty_window, report_snapped_start, select_recordings
from thor_sim.data.model import OBSERVATION_LENGTH, Recording
from thor_sim.world.gap_fill import gap_filled_index
from thor_sim.world.geometry import segments_near_points
from thor_sim.world.layout import Layout
from thor_sim.world.static_map import static_map

ROUTE_NEAR: Final[float] = 1.0  # [m] a logged position this close to the route "crosses" it


@dataclass(frozen=True, eq=False)
class Episode:
    """One sampled episode: the recording, the start grid index, the robot's start
    position (2,) [m] and heading [rad], and the goal (2,) [m]."""

    recording: Recording
    start_index: int
    position: np.ndarray
    heading: float
    goal: np.ndarray


class EpisodeSampler:
    """Samples episodes of ``config`` in ``layout`` over ``recordings``."""

    def __init__(self, config: EnvConfig, layout: Layout, recordings: Sequence[Recording]) -> None:
        self.config = config
        self.layout = layout
        self.recordings = tuple(recordings)
        self.candidates = select_recordings(self.recordings, config.recording)
        """The recordings ``config.recording`` selects (all for None), in data order."""

    def free(self, point: np.ndarray, clearance: float) -> bool:
        """True when a disc of ``clearance`` [m] at ``point`` (2,) is inside the walls and
        off every obstacle (exact distance to the layout's walls and polygon edges)."""
        return (
            float(self.layout.clearance(np.asarray(point, dtype=np.float64)[None])[0]) > clearance
        )

    def sample(self, rng: np.random.Generator, options: dict[str, Any]) -> Episode:
        """Choose recording, start grid index, robot start pose and goal (from ``rng``);
        ``options`` may pin ``recording`` (a selection as ``config.recording``),
        ``start_time``, ``robot_start``, ``goal``.

        The recording is drawn uniformly among the selected ones (one ``rng.integers``
        draw); a selection of one recording draws nothing (a name pins it)."""
        c = self.config
        candidates = (
            select_recordings(self.recordings, options["recording"])
            if "recording" in options
            else self.candidates
        )
        rec = (
            candidates[0]
            if len(candidates) == 1
            else candidates[int(rng.integers(len(candidates)))]
        )
        first = OBSERVATION_LENGTH - 1
        start_time = options.get("start_time", c.start_time)
        if start_time is None:
            last = max(first, rec.n_steps - 1 - c.max_steps)
            start_index = int(rng.integers(first, last + 1))
        else:
            start_index = int(round((float(start_time) - rec.times[0]) / rec.dt))
            if (
                not (0 <= start_index < rec.n_steps - 1)
                or abs(rec.times[0] + start_index * rec.dt - float(start_time)) > rec.dt / 4
            ):
                raise ValueError(
                    f"start_time {start_time} s is outside recording {rec.name!r} "
                    f"({rec.times[0]:.1f}–{rec.times[-1]:.1f} s) or off its {rec.dt:.3g} s grid"
                )
            report_snapped_start(rec, float(start_time), start_index)
        start_pose = options.get("robot_start", c.robot_start)
        goal = options.get("goal", c.goal)
        clearance = c.robot_radius + 0.05
        if start_pose is not None:
            start_pose = np.asarray(start_pose, dtype=np.float64)
            if start_pose.shape != (3,) or not np.all(np.isfinite(start_pose)):
                raise ValueError(f"robot_start must be finite (x, y, heading), got {start_pose}")
            if not self.free(start_pose[:2], c.robot_radius):
                raise ValueError(
                    f"robot start {start_pose[:2].tolist()} is in collision with the layout"
                )
            tracks = gap_filled_index(rec, c.gap_fill).recording  # people in short gaps too
            people = tracks.positions[tracks.valid[:, start_index], start_index]
            gap = np.hypot(*(people - start_pose[:2]).T) - c.robot_radius - c.person_radius
            if len(gap) and gap.min() < 0:
                raise ValueError(
                    f"robot start {start_pose[:2].tolist()} overlaps a person at "
                    f"t = {rec.times[start_index]:.1f} s"
                )
        if goal is not None:
            goal = np.asarray(goal, dtype=np.float64)
            if goal.shape != (2,) or not np.all(np.isfinite(goal)):
                raise ValueError(f"goal must be finite (x, y), got {goal}")
            if not self.free(goal, 0.0):
                raise ValueError(f"goal {goal.tolist()} is inside an obstacle or outside the walls")
            if start_pose is not None and ("robot_start" in options or "goal" in options):
                # (the config's own pair is checked when the env is made)
                check_reachable(self.layout, start_pose, goal, c.robot_radius)
        if start_pose is None or goal is None:
            start_pose, goal = self._sample_route(
                rng, rec, start_index, start_pose, goal, clearance
            )
        report_empty_window(rec, start_index, c.max_steps)
        return Episode(rec, start_index, start_pose[:2].copy(), float(start_pose[2]), goal)

    def _sample_route(
        self,
        rng: np.random.Generator,
        rec: Recording,
        start_index: int,
        fixed_start: np.ndarray | None,
        fixed_goal: np.ndarray | None,
        clearance: float,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Draw candidate routes in batches until ``sampling_tries`` valid ones are found
        (at most 50 batches); pick one at random among those that cross people's paths
        (pass within 1 m of a position logged during the episode), or the first valid one
        when none does.

        A valid route starts and ends on free space (robot radius + 5 cm from walls and
        obstacles, on a 5 cm clearance grid), starts at least 1 m (surface to surface) from
        every position logged in the first ``safe_start_time`` seconds, is at least
        ``min_route_length`` long (unless both ends are fixed) and is straight-line clear of
        static obstacles.
        """
        c = self.config
        xmin, ymin, xmax, ymax = self.layout.bounds
        low, high = np.array([xmin, ymin]), np.array([xmax, ymax])
        horizon = slice(start_index, min(rec.n_steps, start_index + c.max_steps))
        tracks = gap_filled_index(rec, c.gap_fill).recording  # people in short gaps too
        logged = tracks.positions[:, horizon][tracks.valid[:, horizon]]  # (Q, 2)
        # Everyone logged during the first safe_start_time seconds must stay 1 m away.
        early = slice(
            start_index, min(rec.n_steps, start_index + 1 + int(round(c.safe_start_time / rec.dt)))
        )
        present = tracks.positions[:, early][tracks.valid[:, early]]  # (M, 2)
        start_gap = 1.0 + c.robot_radius + c.person_radius
        batch = 256  # candidates per draw (the checks cost per call, not per point)
        statics = static_map(self.layout)
        grid = statics.clearance_grid
        edge_starts, edge_ends = statics.obstacle_starts, statics.obstacle_ends
        no_people = np.zeros((0, 2))
        valid_routes: list[tuple[np.ndarray, np.ndarray]] = []
        crossing: list[int] = []
        for _ in range(50):
            starts = (
                np.repeat(fixed_start[None, :2], batch, axis=0)
                if fixed_start is not None
                else rng.uniform(low, high, size=(batch, 2))
            )
            goals = (
                np.repeat(fixed_goal[None], batch, axis=0)
                if fixed_goal is not None
                else rng.uniform(low, high, size=(batch, 2))
            )
            free = grid.free(np.concatenate([starts, goals]), clearance)  # one call, (2B,)
            ok = free[:batch] & free[batch:]
            if fixed_start is None or fixed_goal is None:
                ok &= np.hypot(*(goals - starts).T) >= c.min_route_length
            # The start gap and the straight line of the candidates that passed the cheap
            # checks only (the others are out anyway), in order, until enough are valid
            # (envs/sampling_kernels.py): the same routes as checking them all.
            chosen = first_valid_routes(
                starts,
                goals,
                np.flatnonzero(ok),
                present if fixed_start is None else no_people,
                start_gap,
                edge_starts,
                edge_ends,
                clearance,
                c.sampling_tries - len(valid_routes),
            )
            if len(chosen):
                valid_routes.extend(zip(starts[chosen], goals[chosen], strict=True))
            if len(valid_routes) >= c.sampling_tries or (
                valid_routes and fixed_start is not None and fixed_goal is not None
            ):
                break
        if not valid_routes:
            raise ValueError(
                "could not sample a collision-free robot start and goal "
                f"(min_route_length={c.min_route_length} m) in layout {self.layout.name!r}"
            )
        if len(logged):  # the routes that cross people's paths, in one call
            route_starts, route_goals = (np.array(side) for side in zip(*valid_routes, strict=True))
            near = segments_near_points(logged, route_starts, route_goals, ROUTE_NEAR)
            crossing = np.flatnonzero(near).tolist()
        pick = int(crossing[int(rng.integers(len(crossing)))]) if crossing else 0
        start_xy, goal = valid_routes[pick]
        if fixed_start is not None:
            return fixed_start, np.array(goal, dtype=np.float64)
        d = goal - start_xy
        start = np.array([start_xy[0], start_xy[1], math.atan2(d[1], d[0])])  # face the goal
        return start, np.array(goal, dtype=np.float64)


@dataclass(frozen=True, eq=False)
class AheadDraw:
    """The episode of an env's next reset without seed and options, drawn before that
    reset (:meth:`envs.warehouse_nav.WarehouseNavEnv.prepare_reset`): the generator's
    ``state`` before the draw, and the :class:`Episode` drawn or the ValueError the draw
    raised (the reset raises it, after the same draws)."""

    state: dict[str, Any]
    outcome: Episode | ValueError

    @classmethod
    def draw(cls, sampler: EpisodeSampler, rng: np.random.Generator) -> AheadDraw:
        state = rng.bit_generator.state
        try:
            return cls(state, sampler.sample(rng, {}))
        except ValueError as exc:
            return cls(state, exc)

    def episode(
        self, sampler: EpisodeSampler, rng: np.random.Generator, options: dict[str, Any]
    ) -> Episode:
        """The episode of an unseeded reset with ``options``: this draw when there are
        none, else a fresh draw from the generator put back where this one started."""
        if options:
            rng.bit_generator.state = self.state
            return sampler.sample(rng, options)
        if isinstance(self.outcome, ValueError):
            raise self.outcome
        return self.outcome
