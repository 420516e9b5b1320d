"""``ThorSim/WarehouseNav-v1``: a mobile robot among replayed people, with a predictor in the loop."""

from __future__ import annotations

import math
import weakref
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Final

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from envs.config import REWARD_TERMS, EnvConfig
from envs.geometry import layout_geometry, point_segment_distances, segment_distances
from envs.robot import RobotState, make_robot_model
from envs.sources import check_inside_layout, find_recording, get_layout, get_recordings
from predictors import Forecast, ObservedBatch, get_predictor
from thor_sim.data.model import OBSERVATION_LENGTH, PREDICTION_LENGTH, Recording
from thor_sim.data.vocab import ACTIONS, AGENT_CLASSES, NO_ACTION
from thor_sim.metrics import CollisionEvent, EpisodeLog, ForecastLog, compute_episode_metrics
from thor_sim.world.layout import Layout
from thor_sim.world.replay import ContactEvent, ReplayWorld

POSITION_BOUND: Final[float] = 50.0  # [m] observation bound on relative positions
VELOCITY_BOUND: Final[float] = 10.0  # [m/s] observation bound on velocities
PERSONAL_DISTANCE: Final[float] = 1.2  # [m] discomfort starts inside this surface distance
ROUTE_NEAR: Final[float] = 1.0  # [m] a logged position this close to the route "crosses" it
N_ACTIONS: Final[int] = len(ACTIONS)
N_CLASSES: Final[int] = len(AGENT_CLASSES)


def observation_layout(
    n_people: int, n_rays: int, ray_range: float
) -> dict[str, tuple[float, float, tuple[int, ...]]]:
    """Name → (low, high, logical shape) of every observation entry."""
    k, h, pb, vb = n_people, PREDICTION_LENGTH, POSITION_BOUND, VELOCITY_BOUND
    return {
        "robot": (-pb, pb, (5,)),
        "people_position": (-pb, pb, (k, 2)),
        "people_velocity": (-vb, vb, (k, 2)),
        "people_class": (0.0, 1.0, (k, N_CLASSES)),
        "people_action": (0.0, 1.0, (k, N_ACTIONS)),
        "people_mask": (0.0, 1.0, (k,)),
        "forecast": (-pb, pb, (k, h, 2)),
        "forecast_mask": (0.0, 1.0, (k,)),
        "forecast_action_probs": (0.0, 1.0, (k, h, N_ACTIONS)),
        "ranges": (0.0, ray_range, (n_rays,)),
    }


def structured_observation(
    obs: dict[str, np.ndarray], n_people: int, n_rays: int
) -> dict[str, np.ndarray]:
    """Reshape flat observation entries to their logical shapes.

    Works on one observation or a batch (leading axes kept): ``forecast`` (..., K, 12, 2) etc.
    """
    out = {}
    for name, (_, _, shape) in observation_layout(n_people, n_rays, 1.0).items():
        v = np.asarray(obs[name])
        out[name] = v.reshape(*v.shape[:-1], *shape)
    return out


GRID_TOLERANCE: Final[float] = 1e-4
"""Largest difference [s] between a recording step and ``dt`` that counts as equal."""


def check_time_grid(rec: Recording, dt: float) -> None:
    """Refuse a recording whose time grid is not regular with step ``dt`` [s].

    The env advances the recording one sample per policy step while the physics advances
    ``dt``: with any other step the observed people drift away from their physical bodies.
    """
    steps = np.diff(rec.times)
    if not len(steps):
        return
    if abs(rec.dt - dt) > GRID_TOLERANCE:
        raise ValueError(
            f"dt = {dt:g} s does not match the step of recording {rec.name!r} "
            f"({rec.dt:g} s); set dt to {rec.dt:g} (the env does not resample the data)"
        )
    worst = float(np.max(np.abs(steps - dt)))
    if worst > GRID_TOLERANCE:
        i = int(np.argmax(np.abs(steps - dt)))
        raise ValueError(
            f"recording {rec.name!r} is not on a regular {dt:g} s grid: the step from "
            f"t = {rec.times[i]:g} s to {rec.times[i + 1]:g} s is {steps[i]:g} s"
        )


def _rotate(vectors: np.ndarray, cos_h: float, sin_h: float) -> np.ndarray:
    """World-frame vectors (..., 2) into the robot frame of heading h."""
    return vectors @ np.array([[cos_h, -sin_h], [sin_h, cos_h]])


class WarehouseNavEnv(gym.Env):
    """A mobile robot crosses the THÖR-MAGNI warehouse among replayed people.

    ## Description
    People are replayed from a recording (the built-in synthetic warehouse by default) as
    kinematic pymunk bodies; they do not react to the robot. Every 0.4 s step a trajectory
    predictor forecasts every visible person with a full 3.2 s history in one batched call,
    and the forecasts of the K nearest people are part of the robot's observation.

    ## Action Space
    ``Box(-1, 1, (2,), float32)``. Unicycle (default): (forward speed, turn rate) scaled by
    ``max_speed`` (``max_reverse_speed`` when negative) and ``max_turn_rate``. Holonomic:
    (forward, left) velocity scaled by ``max_speed``. Out-of-range values are clipped to
    [-1, 1]; NaN/inf raise ``ValueError``. Acceleration limits apply.

    ## Observation Space
    ``Dict`` of 1-D float32 ``Box`` entries (robot frame: x forward, y left). Each entry is
    a C-order flattened array of the logical shape below (1-D because SB3 treats 3-D boxes
    as images and warns on 2-D ones); :func:`structured_observation` restores the shapes.
    - ``robot`` (5,): goal (x, y) [m], robot velocity (x, y) [m/s], turn rate [rad/s].
    - ``people_position`` (K, 2) [m], ``people_velocity`` (K, 2) [m/s] of the K nearest
      visible people, nearest first; ``people_class`` (K, 7) and ``people_action`` (K, 14)
      one-hot (all zeros when unlabelled); ``people_mask`` (K,) 1 where a person is present.
    - ``forecast`` (K, 12, 2) [m] forecast positions; ``forecast_mask`` (K,) 1 where a
      forecast exists; ``forecast_action_probs`` (K, 12, 14) over the 14 actions, zeros
      when the predictor forecasts no actions.
    - ``ranges`` (R,) [m]: ray casts to static obstacles, angle ``2πi/R`` from the heading.

    ## Rewards
    ``sum(weight[name] * term[name])`` over the terms progress, goal, collision, discomfort,
    predicted_collision (see :class:`envs.config.RewardWeights`); each step's terms and
    weighted values are in ``info["rewards"]``.

    ## Episode End
    Terminated when the robot reaches the goal (centre within ``goal_radius``) or, with
    ``terminate_on_collision``, at the first contact. Truncated at ``time_limit`` or when
    the recording runs out. At episode end ``info["episode_metrics"]`` holds the
    per-episode report of :func:`thor_sim.metrics.compute_episode_metrics`.

    ## Arguments
    Every field of :class:`envs.config.EnvConfig` as a keyword, or ``config=EnvConfig(...)``;
    ``scene_layout`` / ``scene_recordings`` give a Layout / Recordings directly instead of
    the config's file paths.
    ``reset(options=...)`` accepts ``recording``, ``start_time``, ``robot_start``, ``goal``
    to pin one episode.

    ## Info
    ``reset`` and every ``step`` return ``info["robot_pose"]`` = (x [m], y [m], heading
    [rad]); ``reset`` also the recording and start time, ``step`` the reward terms, the goal
    distance and the number of contacts so far.

    ## Physics and time
    ``dt`` must equal the recordings' step (refused otherwise: the people's observed and
    physical positions would drift apart). Each policy step runs :attr:`EnvConfig.substeps`
    pymunk substeps, enough for the robot to move less than its radius per substep.
    Person contacts and robot-person distances are measured at the end of every substep;
    the robot centre can never leave the walled area.

    ## Version History
    - v1: ``dt`` must match the data's step; substeps are raised so the robot moves less
      than its radius per substep (a fast robot no longer passes through walls) and the
      robot is kept inside the walls; person contacts are detected geometrically at every
      substep, also when a person appears on top of the robot, and collision times are
      the substep's time (not the policy step's); ``min_distance_to_human`` and the
      per-label minimum distances are taken at every substep (a negative minimum always
      comes with a contact); ``info["robot_pose"]`` on reset and step; strict config types.
    - v0: initial version.
    """

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 5}

    def __init__(
        self,
        config: EnvConfig | None = None,
        render_mode: str | None = None,
        *,
        scene_layout: Layout | None = None,
        scene_recordings: Sequence[Recording] | None = None,
        **kwargs: Any,
    ) -> None:
        if config is None:
            config = EnvConfig.from_kwargs(**kwargs)
        elif kwargs:
            raise ValueError("pass either config= or keyword config, not both")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']}")
        self.config = config
        self.render_mode = render_mode
        # Programmatic scenes (tests, notebooks) override the config's file paths.
        self.layout = scene_layout if scene_layout is not None else get_layout(config.layout)
        self.recordings = (
            tuple(scene_recordings) if scene_recordings is not None else get_recordings(config.data)
        )
        for rec in self.recordings:
            check_time_grid(rec, config.dt)
        check_inside_layout(self.recordings, self.layout, refuse=scene_recordings is None)
        if config.recording is not None:
            find_recording(self.recordings, config.recording)
        self.predictor = get_predictor(config.predictor)
        self.robot_model = make_robot_model(config)
        k, r, h = config.n_people, config.n_rays, PREDICTION_LENGTH
        self.ray_angles = 2 * np.pi * np.arange(r) / r

        def box(low: float, high: float, shape: tuple[int, ...]) -> spaces.Box:
            return spaces.Box(low=low, high=high, shape=shape, dtype=np.float32)

        entries = observation_layout(k, r, config.ray_range)
        self.observation_space = spaces.Dict(
            {
                name: box(low, high, (int(np.prod(shape)),))
                for name, (low, high, shape) in entries.items()
            }
        )
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        # Observation entries as slices of one flat buffer, in observation_layout order.
        self._obs_slices: dict[str, tuple[int, int, tuple[int, ...]]] = {}
        offset = 0
        for name, (_, _, shape) in entries.items():
            size = int(np.prod(shape))
            self._obs_slices[name] = (offset, offset + size, shape)
            offset += size
        self._obs_buffer = np.zeros(offset, dtype=np.float32)
        boxes = self.observation_space.spaces
        self._obs_low = np.concatenate([boxes[name].low for name in self._obs_slices])
        self._obs_high = np.concatenate([boxes[name].high for name in self._obs_slices])
        self._obs_views = {
            name: self._obs_buffer[a:b].reshape(shape)
            for name, (a, b, shape) in self._obs_slices.items()
        }
        self._horizon_times = np.arange(1, h + 1) * config.dt  # (12,) [s]
        self._last_forecast_world: np.ndarray | None = None
        self._world: ReplayWorld | None = None
        self._worlds: dict[int, ReplayWorld] = {}

    # ------------------------------------------------------------------ episode sampling
    def _free(self, point: np.ndarray, clearance: float) -> bool:
        """True when a disc of ``clearance`` [m] at ``point`` (2,) is inside the walls and
        off every obstacle (exact distance to the layout's walls and polygon edges)."""
        return (
            float(self.layout.clearance(np.asarray(point, dtype=np.float64)[None])[0]) > clearance
        )

    def _sample_episode(
        self, options: dict[str, Any]
    ) -> tuple[Recording, int, np.ndarray, float, np.ndarray]:
        """Choose recording, start grid index, robot start pose and goal (from np_random)."""
        c = self.config
        rng = self.np_random
        name = options.get("recording", c.recording)
        rec = (
            find_recording(self.recordings, name)
            if name is not None
            else self.recordings[int(rng.integers(len(self.recordings)))]
        )
        self._ensure_world(rec)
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
        self._world.reset(float(rec.times[start_index]))
        start_pose = options.get("robot_start", c.robot_start)
        goal = options.get("goal", c.goal)
        clearance = c.robot_radius + 0.05
        if start_pose is not None:
            start_pose = np.asarray(start_pose, dtype=np.float64)
            if start_pose.shape != (3,) or not np.all(np.isfinite(start_pose)):
                raise ValueError(f"robot_start must be finite (x, y, heading), got {start_pose}")
            if not self._free(start_pose[:2], c.robot_radius):
                raise ValueError(
                    f"robot start {start_pose[:2].tolist()} is in collision with the layout"
                )
            people = rec.positions[rec.valid[:, start_index], start_index]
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
            if not self._free(goal, 0.0):
                raise ValueError(f"goal {goal.tolist()} is inside an obstacle or outside the walls")
        if start_pose is None or goal is None:
            start_pose, goal = self._sample_route(rec, start_index, start_pose, goal, clearance)
        return rec, start_index, start_pose[:2].copy(), float(start_pose[2]), goal

    def _sample_route(
        self,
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
        rng = self.np_random
        xmin, ymin, xmax, ymax = self.layout.bounds
        low, high = np.array([xmin, ymin]), np.array([xmax, ymax])
        horizon = slice(start_index, min(rec.n_steps, start_index + c.max_steps))
        logged = rec.positions[:, horizon][rec.valid[:, horizon]]  # (Q, 2)
        # Everyone logged during the first safe_start_time seconds must stay 1 m away.
        early = slice(
            start_index, min(rec.n_steps, start_index + 1 + int(round(c.safe_start_time / rec.dt)))
        )
        present = rec.positions[:, early][rec.valid[:, early]]  # (M, 2)
        start_gap = 1.0 + c.robot_radius + c.person_radius
        batch = 256  # candidates per draw (the checks cost per call, not per point)
        grid, edge_starts, edge_ends = layout_geometry(self.layout)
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
            ok = grid.free(starts, clearance) & grid.free(goals, clearance)
            if fixed_start is None and len(present):
                gap = np.hypot(*(starts[:, None] - present[None]).transpose(2, 0, 1)).min(axis=1)
                ok &= gap >= start_gap
            if fixed_start is None or fixed_goal is None:
                ok &= np.hypot(*(goals - starts).T) >= c.min_route_length
            chosen = np.flatnonzero(ok)
            if len(chosen) and len(edge_starts):
                gap = segment_distances(starts[chosen], goals[chosen], edge_starts, edge_ends)
                chosen = chosen[gap.min(axis=1) > clearance]
            chosen = chosen[: c.sampling_tries - len(valid_routes)]
            if len(chosen):
                near = (
                    (
                        point_segment_distances(logged, starts[chosen], goals[chosen]) < ROUTE_NEAR
                    ).any(axis=0)
                    if len(logged)
                    else np.zeros(len(chosen), dtype=bool)
                )
                crossing.extend(len(valid_routes) + np.flatnonzero(near))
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
        pick = int(crossing[int(rng.integers(len(crossing)))]) if crossing else 0
        start_xy, goal = valid_routes[pick]
        if fixed_start is not None:
            return fixed_start, np.array(goal, dtype=np.float64)
        d = goal - start_xy
        start = np.array([start_xy[0], start_xy[1], math.atan2(d[1], d[0])])  # face the goal
        return start, np.array(goal, dtype=np.float64)

    def _ensure_world(self, rec: Recording) -> None:
        """Make ``self._world`` replay ``rec`` (one cached world per recording: building one
        precomputes the whole log; ``ReplayWorld.reset`` gives a fresh space each episode)."""
        world = self._worlds.get(id(rec))
        if world is None:
            world = ReplayWorld(
                self.layout,
                rec,
                physics_dt=self.config.dt / self.config.substeps,
                person_radius=self.config.person_radius,
            )
            self._worlds[id(rec)] = world
        self._world = world
        tables = _TABLES.get(rec)
        if tables is None:
            tables = _TABLES[rec] = _RecordingTables.build(rec)
        self._tables = tables

    # ------------------------------------------------------------------ gym API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = set(options) - {"recording", "start_time", "robot_start", "goal"}
        if unknown:
            raise ValueError(f"unknown reset option(s) {sorted(unknown)}")
        rec, start_index, position, heading, goal = self._sample_episode(options)
        c = self.config
        world = self._world
        assert world is not None
        world.add_robot(c.robot_radius, position, heading)
        self._t0 = float(rec.times[start_index])
        self.recording = rec
        self.start_index = start_index
        self.goal = goal
        self.robot = RobotState(position=position.copy(), heading=heading, velocity=np.zeros(2))
        self.steps = 0
        self.n_contacts = 0
        self._prev_goal_distance = float(np.hypot(*(goal - position)))
        # Episode log (per recorded state, t = 0 at reset).
        self._log_positions = [position.copy()]
        self._log_velocities = [np.zeros(2)]
        self._collisions: list[CollisionEvent] = []
        self._log_min_distances = [world.pop_min_distances()]
        self._record_contacts(world.pop_contacts(), step=0)
        self._forecast_steps: list[np.ndarray] = []
        self._forecast_people: list[np.ndarray] = []
        self._forecast_positions: list[np.ndarray] = []
        self._forecast_probs: list[np.ndarray] = []
        self._done = False
        forecast, index = self._forecast()
        obs = self._observe(forecast, index)
        return obs, {
            "recording": rec.name,
            "start_time": self._t0,
            "robot_pose": (float(position[0]), float(position[1]), float(heading)),
        }

    def step(
        self, action: np.ndarray
    ) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        """apply action → physics substeps (people replayed) → forecast → observe → reward →
        terminated/truncated → info."""
        self.advance(action)
        batch, index = self.forecast_inputs()
        forecast = self.predictor.predict(batch) if batch is not None else None
        return self.finish_step(forecast, index)

    # The three phases of step(), public so that a vectorised env can batch the forecasts
    # of many envs into one predictor call (see agents.vec).
    def advance(self, action: np.ndarray) -> None:
        """Phase 1: apply the action and run the physics substeps with people replayed."""
        if self._done:
            raise RuntimeError("step() called after the episode ended; call reset()")
        world = self._world
        assert world is not None
        velocity, turn, speed = self.robot_model.command(np.asarray(action), self.robot)
        world.set_robot_velocity(velocity, turn)
        world.advance(self.config.dt)
        self.steps += 1
        position, heading = world.robot_pose()
        self.robot = RobotState(
            position=position,
            heading=heading,
            velocity=world.robot_velocity(),
            speed=speed,
            turn_rate=turn,
        )
        self._log_positions.append(position.copy())
        self._log_velocities.append(self.robot.velocity.copy())
        self._log_min_distances.append(world.pop_min_distances())
        self._new_contacts = world.pop_contacts()
        self._record_contacts(self._new_contacts, step=self.steps)

    def _record_contacts(self, contacts: list[ContactEvent], step: int) -> None:
        """Log world contacts as :class:`CollisionEvent` of policy ``step`` (episode time
        of the substep in which each began)."""
        for ev in contacts:
            self._collisions.append(
                CollisionEvent(
                    step=step,
                    time=ev.time - self._t0,
                    kind=ev.kind,
                    person=ev.other,
                    robot_speed=ev.robot_speed,
                    robot_velocity=ev.robot_velocity,
                    robot_position=ev.robot_position,
                    person_position=ev.other_position,
                )
            )

    @property
    def grid_index(self) -> int:
        """Index of the current time on the recording's 0.4 s grid."""
        return self.start_index + self.steps

    def forecast_inputs(self) -> tuple[ObservedBatch | None, np.ndarray]:
        """Phase 2 input: the observed batch of every visible person tracked for at least
        ``min_history`` consecutive steps up to now.

        A person tracked for fewer than the 8 observed steps (just appeared, or back from a
        tracking gap) has the missing early steps padded with their first tracked position
        (velocity 0) and first tracked action. The oracle's logged future holds the last
        tracked position where the person is not tracked.

        Returns ``(batch or None when nobody qualifies, person rows (M,))``.
        """
        rec = self.recording
        tables = self._tables
        g = self.grid_index
        n_obs = OBSERVATION_LENGTH
        if g >= rec.n_steps:
            return None, np.zeros(0, dtype=np.int64)
        run = tables.run[g]  # (P,) consecutive tracked steps ending now (capped at 8)
        index = np.flatnonzero(run >= self.config.min_history)
        if len(index) == 0:
            return None, index
        lo = max(0, g - n_obs + 1)
        # Time-major tables: (W, M, ...) windows, transposed to (M, W, ...).
        positions = tables.positions[lo : g + 1, index].transpose(1, 0, 2)
        velocities = tables.velocities[lo : g + 1, index].transpose(1, 0, 2)
        actions = rec.actions[index, lo : g + 1]
        run = run[index]
        if run.min() < n_obs:  # pad short histories with the first tracked sample
            width = g + 1 - lo
            first = n_obs - run  # (M,) index of the first tracked step in the 8-step window
            steps = np.arange(n_obs)
            source = np.maximum(steps[None, :], first[:, None]) - (n_obs - width)  # (M, 8)
            positions = np.take_along_axis(positions, source[..., None], axis=1)
            actions = np.take_along_axis(actions, source, axis=1)
            velocities = np.take_along_axis(velocities, source[..., None], axis=1)
            velocities[steps[None, :] < first[:, None]] = 0.0
        future_positions = future_actions = None
        if self.predictor.needs_future:
            h = PREDICTION_LENGTH
            n = max(0, min(h, rec.n_steps - (g + 1)))
            fut = np.full((len(index), h, 2), np.nan)
            fut_a = np.full((len(index), h), NO_ACTION, dtype=np.int64)
            fut[:, :n] = rec.positions[index, g + 1 : g + 1 + n]
            fut_a[:, :n] = rec.actions[index, g + 1 : g + 1 + n]
            # Hold the last tracked position (the current one at first) where untracked:
            # forward-fill along time from a frame whose column 0 is the current position.
            filled = np.concatenate([positions[:, -1:], fut], axis=1)  # (M, 1 + H, 2)
            tracked = ~np.isnan(filled[..., 0])
            last = np.maximum.accumulate(np.where(tracked, np.arange(h + 1), 0), axis=1)
            fut = np.take_along_axis(filled, last[..., None], axis=1)[:, 1:]
            future_positions, future_actions = fut, fut_a
        batch = ObservedBatch(
            positions=positions,
            velocities=velocities,
            actions=actions,
            agent_class=rec.agent_class[index],
            dt=rec.dt,
            future_positions=future_positions,
            future_actions=future_actions,
        )
        return batch, index

    def _forecast(self) -> tuple[Forecast | None, np.ndarray]:
        batch, index = self.forecast_inputs()
        return (self.predictor.predict(batch) if batch is not None else None), index

    def finish_step(
        self, forecast: Forecast | None, index: np.ndarray
    ) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        """Phase 3: observe, reward, terminated/truncated, info."""
        c = self.config
        obs = self._observe(forecast, index)
        goal_distance = float(np.hypot(*(self.goal - self.robot.position)))
        reached = goal_distance <= c.goal_radius
        n_new = len(self._new_contacts)
        self.n_contacts += n_new
        terms = {
            "progress": self._prev_goal_distance - goal_distance,
            "goal": 1.0 if reached else 0.0,
            "collision": float(n_new),
            "discomfort": self._discomfort(),
            "predicted_collision": self._predicted_collision(forecast),
        }
        self._prev_goal_distance = goal_distance
        weights = c.reward
        weighted = {name: getattr(weights, name) * terms[name] for name in REWARD_TERMS}
        reward = float(sum(weighted.values()))
        collided = n_new > 0 and c.terminate_on_collision
        terminated = reached or collided
        out_of_log = self.grid_index >= self.recording.n_steps - 1
        truncated = not terminated and (self.steps >= c.max_steps or out_of_log)
        info: dict[str, Any] = {
            "rewards": {"terms": terms, "weighted": weighted},
            "goal_distance": goal_distance,
            "n_collisions": self.n_contacts,
            "robot_pose": (
                float(self.robot.position[0]),
                float(self.robot.position[1]),
                float(self.robot.heading),
            ),
        }
        if terminated or truncated:
            self._done = True
            info["episode_metrics"] = self.episode_metrics(success=reached, timeout=truncated)
        return obs, reward, terminated, truncated, info

    # ------------------------------------------------------------------ observation
    def _observe(self, forecast: Forecast | None, index: np.ndarray) -> dict[str, np.ndarray]:
        """Build the observation: one float32 buffer per step, returned as per-entry views."""
        c = self.config
        rec = self.recording
        g = min(self.grid_index, rec.n_steps - 1)
        k = c.n_people
        pos, heading = self.robot.position, self.robot.heading
        cos_h, sin_h = math.cos(heading), math.sin(heading)
        rot = np.array([[cos_h, -sin_h], [sin_h, cos_h]])  # world → robot frame (row vectors)
        buf, out = self._obs_buffer, self._obs_views
        buf[:] = 0.0
        tables = self._tables
        visible = tables.visible[g]
        rel = tables.positions[g, visible] - pos
        d2 = rel[:, 0] ** 2 + rel[:, 1] ** 2  # (M,) squared centre distances [m²]
        self._people_d2 = d2
        order = np.argsort(d2, kind="stable")[:k]
        rows = visible[order]
        m = len(rows)
        if m:
            out["people_position"][:m] = rel[order] @ rot
            out["people_velocity"][:m] = tables.velocities[g, rows] @ rot
            out["people_class"][:m] = tables.class_onehot[rows]
            out["people_action"][:m] = tables.action_onehot[rec.actions[rows, g]]
            out["people_mask"][:m] = 1.0
        self._last_forecast_world = None
        if forecast is not None and len(index):
            # A NaN/inf anywhere in a forecast makes its sum non-finite (one reduction).
            finite = np.isfinite(forecast.positions.sum(axis=(1, 2)))
            self._record_forecast(forecast, index, finite)
            if finite.any():
                self._last_forecast_world = forecast.positions[finite]
            # Slot of each forecast person among the K observed (or -1).
            slot_of = np.full(rec.n_agents, -1, dtype=np.int64)
            slot_of[rows] = np.arange(m)
            slots = slot_of[index]
            use = np.flatnonzero((slots >= 0) & finite)
            if len(use):
                out["forecast"][slots[use]] = (forecast.positions[use] - pos) @ rot
                out["forecast_mask"][slots[use]] = 1.0
                if forecast.action_probs is not None:
                    out["forecast_action_probs"][slots[use]] = forecast.action_probs[use]
        out["robot"][:2] = (self.goal - pos) @ rot
        out["robot"][2:4] = self.robot.velocity @ rot
        out["robot"][4] = self.robot.turn_rate
        assert self._world is not None
        out["ranges"][:] = self._world.ray_distances(pos, self.ray_angles + heading, c.ray_range)
        # Keep every entry inside its Box (positions far outside the lab are clipped).
        fresh = np.clip(buf, self._obs_low, self._obs_high)
        return {name: fresh[a:b] for name, (a, b, _) in self._obs_slices.items()}

    def _record_forecast(self, forecast: Forecast, index: np.ndarray, finite: np.ndarray) -> None:
        """Log this step's finite forecasts for the closed-loop prediction metrics."""
        n = int(finite.sum())
        if n == 0:
            return
        # Copies, so a predictor that reuses its output buffers cannot rewrite the log.
        keep = slice(None) if n == len(finite) else finite
        self._forecast_steps.append(np.full(n, self.steps, dtype=np.int64))
        self._forecast_people.append(index[keep].copy())
        self._forecast_positions.append(forecast.positions[keep].copy())
        if forecast.action_probs is not None:
            self._forecast_probs.append(forecast.action_probs[keep].copy())

    # ------------------------------------------------------------------ reward pieces
    def _discomfort(self) -> float:
        """Sum over visible people of ``max(0, 1.2 m - surface distance)`` [m] (uses the
        squared centre distances of everyone visible computed by ``_observe``)."""
        surface = np.sqrt(self._people_d2) - (self.config.robot_radius + self.config.person_radius)
        return float(np.sum(np.maximum(0.0, PERSONAL_DISTANCE - surface)))

    def _predicted_collision(self, forecast: Forecast | None) -> float:
        """1.0 when the robot's constant-velocity rollout meets a forecast position."""
        fc = self._last_forecast_world  # (M, 12, 2) or None
        if forecast is None or fc is None:
            return 0.0
        rollout = self.robot.position + self._horizon_times[:, None] * self.robot.velocity
        diff = fc - rollout  # (M, 12, 2)
        reach = self.config.robot_radius + self.config.person_radius
        return float((np.einsum("mtk,mtk->mt", diff, diff) < reach * reach).any())

    # ------------------------------------------------------------------ metrics, render
    def episode_log(self, *, success: bool, timeout: bool) -> EpisodeLog:
        """Everything recorded in the episode so far, for :mod:`thor_sim.metrics`."""
        rec = self.recording
        n = len(self._log_positions)
        sl = slice(self.start_index, self.start_index + n)
        positions = np.full((rec.n_agents, n, 2), np.nan)
        valid = np.zeros((rec.n_agents, n), dtype=bool)
        actions = np.full((rec.n_agents, n), NO_ACTION, dtype=np.int64)
        m = min(n, rec.n_steps - self.start_index)
        positions[:, :m] = rec.positions[:, sl][:, :m]
        valid[:, :m] = rec.valid[:, sl][:, :m]
        actions[:, :m] = rec.actions[:, sl][:, :m]
        positions[~valid] = np.nan
        velocities = np.full_like(positions, np.nan)
        both = valid[:, 1:] & valid[:, :-1]
        diff = np.diff(positions, axis=1) / rec.dt
        velocities[:, 1:][both] = diff[both]
        g0 = self.start_index
        if g0 > 0:
            first_ok = valid[:, 0] & rec.valid[:, g0 - 1]
            velocities[first_ok, 0] = (
                positions[first_ok, 0] - rec.positions[first_ok, g0 - 1]
            ) / rec.dt
        forecasts = None
        if self._forecast_steps:
            forecasts = ForecastLog(
                step=np.concatenate(self._forecast_steps),
                person=np.concatenate(self._forecast_people),
                positions=np.concatenate(self._forecast_positions),
                action_probs=np.concatenate(self._forecast_probs) if self._forecast_probs else None,
            )
        return EpisodeLog(
            dt=self.config.dt,
            times=np.arange(n) * self.config.dt,
            robot_positions=np.array(self._log_positions),
            robot_velocities=np.array(self._log_velocities),
            robot_radius=self.config.robot_radius,
            goal=self.goal.copy(),
            goal_radius=self.config.goal_radius,
            people_positions=positions.transpose(1, 0, 2),
            people_velocities=velocities.transpose(1, 0, 2),
            people_radius=self.config.person_radius,
            people_actions=actions.T,
            people_agent_class=np.array(rec.agent_class),
            collisions=tuple(self._collisions),
            success=success,
            timeout=timeout,
            forecasts=forecasts,
            people_min_distances=np.array(self._log_min_distances),
        )

    def episode_metrics(self, *, success: bool, timeout: bool) -> dict[str, Any]:
        """The per-episode report (see :func:`thor_sim.metrics.compute_episode_metrics`)."""
        return compute_episode_metrics(self.episode_log(success=success, timeout=timeout))

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        from thor_sim.world.render import render_frame

        assert self._world is not None
        fc = self._last_forecast_world
        forecasts = list(fc) if fc is not None else None
        return render_frame(
            self.layout,
            self._world.people_state(),
            robot=(self.robot.position, self.robot.heading, self.config.robot_radius),
            goal=self.goal,
            forecasts=forecasts,
            time=self.steps * self.config.dt,
        )


@dataclass(frozen=True, eq=False)
class _RecordingTables:
    """Per-recording lookup tables for fast observations (built once per recording).

    Attributes:
        positions: (T, P, 2) [m] logged positions, time-major.
        velocities: (T, P, 2) [m/s] backward differences, 0 where the previous sample is
            missing.
        visible: per grid step, the rows (M,) of the people tracked then.
        run: (T, P) consecutive tracked steps ending at each grid step, capped at 8.
        class_onehot: (P, 7) float32 one-hot agent class.
        action_onehot: (15, 14) float32 one-hot rows indexed by action; NO_ACTION (-1)
            selects the last row, all zeros.
    """

    positions: np.ndarray
    velocities: np.ndarray
    visible: tuple[np.ndarray, ...]
    run: np.ndarray
    class_onehot: np.ndarray
    action_onehot: np.ndarray

    @staticmethod
    def build(rec: Recording) -> _RecordingTables:
        positions = np.ascontiguousarray(rec.positions.transpose(1, 0, 2))
        velocities = np.zeros_like(positions)
        both = (rec.valid[:, 1:] & rec.valid[:, :-1]).T  # (T-1, P)
        diff = np.diff(positions, axis=0) / rec.dt
        velocities[1:][both] = diff[both]
        class_onehot = np.eye(N_CLASSES, dtype=np.float32)[rec.agent_class]
        # Index N_ACTIONS (reached by NO_ACTION = -1) is an all-zero row.
        action_onehot = np.vstack(
            [np.eye(N_ACTIONS, dtype=np.float32), np.zeros((1, N_ACTIONS), np.float32)]
        )
        visible = tuple(np.flatnonzero(rec.valid[:, g]) for g in range(rec.n_steps))
        run = np.zeros((rec.n_steps, rec.n_agents), dtype=np.int64)
        count = np.zeros(rec.n_agents, dtype=np.int64)
        for g in range(rec.n_steps):
            count = np.where(rec.valid[:, g], np.minimum(count + 1, OBSERVATION_LENGTH), 0)
            run[g] = count
        return _RecordingTables(positions, velocities, visible, run, class_onehot, action_onehot)


_TABLES: weakref.WeakKeyDictionary[Recording, _RecordingTables] = weakref.WeakKeyDictionary()
"""Observation lookup tables per recording (by identity), shared by every env in a process."""
