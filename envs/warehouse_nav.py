"""``ThorSim/WarehouseNav-v1``: a mobile robot among replayed people, with a predictor in the loop.

A thin env with a fixed template: ``reset`` samples an episode (:mod:`envs.sampling`),
places the robot in the recording's :class:`~thor_sim.world.replay.ReplayWorld` and
creates the episode's :class:`~envs.episode_state.EpisodeState`; ``step`` updates it:
is ``advance`` (robot command, :mod:`envs.robot`, and physics substeps) →
``forecast_inputs`` (:mod:`envs.forecast_inputs`) → predictor → ``finish_step``
(observation, :mod:`envs.observation`; reward, :mod:`envs.reward`; episode end; episode
log, :mod:`envs.episode_log`). See ``docs/architecture.md``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from envs.config import EnvConfig
from envs.env_render import RenderMixin
from envs.episode_checks import ResetNeeded, check_reachable, check_reset_arguments, check_window
from envs.episode_log import EpisodeRecorder
from envs.episode_state import EpisodeState, EpisodeViews
from envs.forecast_inputs import Forecast, ForecastGuard, ObservedBatch, get_predictor
from envs.in_sample import warn_if_in_sample
from envs.observation import ObservationSchema, RobotObservation
from envs.reward import Weigh, reward_terms, step_terms
from envs.robot import RobotState, make_robot_model
from envs.sampling import AheadDraw, Episode, EpisodeSampler
from envs.sources import check_action_labels, resolve_scene
from thor_sim.data.model import PREDICTION_LENGTH, Recording
from thor_sim.metrics import EpisodeLog, compute_episode_metrics
from thor_sim.world.geometry import RayCaster
from thor_sim.world.layout import Layout
from thor_sim.world.replay import ReplayWorld
from thor_sim.world.static_map import static_map

RESET_OPTIONS = frozenset({"recording", "start_time", "robot_start", "goal"})


class WarehouseNavEnv(EpisodeViews, RenderMixin, gym.Env):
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
    ``Dict`` of 1-D float32 ``Box`` entries (robot frame: x forward, y left), each a
    C-order flattened array of a logical shape: ``robot`` (5,), ``people_*`` (K, ...),
    ``forecast`` (K, 12, 2), ``forecast_mask`` (K,), ``forecast_action_probs``
    (K, 12, 14), ``ranges`` (R,), and the world-frame ``pose`` (3,) = x [m], y [m],
    heading [rad] (for planners that know the layout). The schema is :mod:`envs.observation` (the one policies
    read too); :func:`envs.observation.structured_observation` restores the shapes.

    ## Rewards
    ``sum(weight[name] * term[name])`` over the terms progress, goal, collision, discomfort,
    predicted_collision (:func:`envs.reward.reward_terms`, weights
    :class:`envs.config.RewardWeights`); each step's terms and weighted values are in
    ``info["rewards"]``.

    ## Episode End
    Terminated when the robot reaches the goal (centre within ``goal_radius``) or, with
    ``terminate_on_collision``, at the first contact. Truncated at ``time_limit`` or when
    the recording runs out. At episode end ``info["episode_metrics"]`` holds the
    per-episode report of :func:`thor_sim.metrics.compute_episode_metrics` and the
    episode's ``recording`` name (only the outcome when :attr:`full_episode_report` is
    False, as in training), also when
    ``gymnasium.make(..., max_episode_steps=N)`` truncates first (:mod:`envs.episode_end`).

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

    metadata: dict[str, Any] = {"render_modes": ["human", "rgb_array"], "render_fps": 2.5}
    """Class defaults for the default ``dt`` = 0.4 s; each instance sets ``render_fps`` to
    its own 1 / dt, so recorded videos play in real time."""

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
        self.metadata = {**type(self).metadata, "render_fps": 1.0 / config.dt}
        self.planned_path: np.ndarray | None = None
        self.render_labels: dict[str, str] = {}
        """Named in the frames' title beside the predictor (``policy``, ``seed``); render
        loops set them."""
        self._window: Any = None
        if render_mode == "human":
            from thor_sim.world.render_window import import_pygame

            import_pygame()  # fail now, naming the extra, not at the first frame
        self.recordings, self.layout = resolve_scene(config, scene_layout, scene_recordings)
        self.predictor = get_predictor(config.predictor)
        self.forecast_guard = ForecastGuard(self.predictor, self.layout.bounds, config.dt)
        check_action_labels(
            self.predictor.name, self.predictor.needs_actions, self.recordings, config.data
        )
        self.robot_model = make_robot_model(config)
        self.sampler = EpisodeSampler(config, self.layout, self.recordings)
        warn_if_in_sample(self.predictor, self.sampler.candidates)
        self.observation = RobotObservation(
            ObservationSchema(config.n_people, config.n_rays, config.ray_range)
        )
        self.observation_space = self.observation.space()
        walls = static_map(self.layout)  # the replay worlds' static map (one per layout)
        self._rays = RayCaster(
            walls.edge_starts, walls.ray_terms, self.observation.ray_angles, config.ray_range
        )
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self._horizon_times = np.arange(1, PREDICTION_LENGTH + 1) * config.dt  # (12,) [s]
        self._reach = config.robot_radius + config.person_radius  # [m]
        self._weigh = Weigh(config.reward)
        self._plain_step = False
        """True: the observation, range readings and reward distance terms by their separate
        calls (the reference of the one compiled call, for tests)."""
        self.full_episode_report = True
        """False: ``info["episode_metrics"]`` at episode end holds only the report's
        ``success``, ``timeout`` and ``collision`` (the training envs, which read nothing
        else, skip the ~1 ms report per episode)."""
        self.state: EpisodeState | None = None
        """The running episode (:class:`envs.episode_state.EpisodeState`; None before the
        first reset); ``env.robot``, ``env.goal``, ``env.steps``, ... read it."""
        if config.robot_start is not None and config.goal is not None:
            check_reachable(self.layout, config.robot_start, config.goal, config.robot_radius)
        self._worlds: dict[int, ReplayWorld] = {}
        self._prepared: AheadDraw | None = None  # drawn ahead by prepare_reset
        # Per recording index: grid step → the logged forecast inputs (immutable).
        self._batches: dict[int, dict[int, Any]] = {}

    def _world_for(self, rec: Recording) -> ReplayWorld:
        """The replay world of ``rec`` (one per recording and env; its tables come from
        the process-wide recording index; ``ReplayWorld.reset`` gives a fresh space)."""
        world = self._worlds.get(id(rec))
        if world is None:
            world = self._worlds[id(rec)] = ReplayWorld(
                self.layout,
                rec,
                physics_dt=self.config.dt / self.config.substeps,
                person_radius=self.config.person_radius,
                human_model=self.config.human_model,
                gap_fill=self.config.gap_fill,
            )
        return world

    def prepare_reset(self) -> bool:
        """Draw now the episode of the next ``reset()`` without seed and options
        (:class:`envs.sampling.AheadDraw`; only ``reset`` draws from ``np_random``, so it
        is the draw that reset would make) and build its fresh space
        (:meth:`ReplayWorld.prepare_space`): a vectorised env calls this while it waits
        for actions. True when it drew; False before the first reset or when a draw is
        already waiting."""
        if self._prepared is not None or self._np_random is None:
            return False
        self._prepared = AheadDraw.draw(self.sampler, self._np_random)
        if isinstance(self._prepared.outcome, Episode):
            self._world_for(self._prepared.outcome.recording).prepare_space()
        return True

    @property
    def prepared_goal(self) -> np.ndarray | None:
        """(2,) [m] the goal of the episode :meth:`prepare_reset` drew ahead (what the next
        unseeded ``reset()`` starts), or None when no episode is waiting."""
        if self._prepared is None or not isinstance(self._prepared.outcome, Episode):
            return None
        return self._prepared.outcome.goal

    # ------------------------------------------------------------------ gym API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        prepared, self._prepared = self._prepared, None
        check_reset_arguments(seed, options, RESET_OPTIONS)
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = set(options) - RESET_OPTIONS
        if unknown:
            self._prepared = prepared if seed is None else None  # nothing was drawn
            raise ValueError(f"unknown reset option(s) {sorted(unknown)}")
        if prepared is not None and seed is None:
            episode = prepared.episode(self.sampler, self.np_random, options)
        else:  # a seed re-seeds the generator: a draw made ahead is void
            episode = self.sampler.sample(self.np_random, options)
        rec, position, heading = episode.recording, episode.position, episode.heading
        c = self.config
        if options.get("start_time", c.start_time) is not None:
            check_window(rec, episode.start_index, c, refuse=False)
        world = self._world_for(rec)
        t0 = float(rec.times[episode.start_index])
        world.reset(t0)
        world.add_robot(c.robot_radius, position, heading)
        people = world.people
        state = self.state = EpisodeState(
            world=world,
            people=people,
            index=world.index,
            recording=rec,
            start_index=episode.start_index,
            t0=t0,
            goal=episode.goal,
            robot=RobotState(position=position.copy(), heading=heading, velocity=np.zeros(2)),
            recorder=EpisodeRecorder(people, episode.start_index, t0, position),
            prev_goal_distance=float(np.hypot(*(episode.goal - position))),
        )
        state.recorder.record_contacts(world.pop_contacts(), world.pop_min_distances(), step=0)
        batch, rows = self.forecast_inputs()
        forecast = self.forecast_guard.predict(self.predictor, batch)
        obs = self._observe(forecast, rows)
        self.planned_path = None
        if self.render_mode == "human":
            self.render()
        return obs, {
            "recording": rec.name,
            "start_time": t0,
            "robot_pose": (float(position[0]), float(position[1]), float(heading)),
        }

    def step(
        self, action: np.ndarray
    ) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        """apply action → physics substeps (people replayed) → forecast → observe → reward →
        terminated/truncated → info."""
        self.advance(action)
        batch, rows = self.forecast_inputs()
        forecast = self.forecast_guard.predict(self.predictor, batch)
        return self.finish_step(forecast, rows)

    # The three phases of step(), public so that a vectorised env can batch the forecasts
    # of many envs into one predictor call (see agents.training.vec).
    def advance(self, action: np.ndarray) -> None:
        """Phase 1: apply the action and run the physics substeps (people from the
        episode's people source)."""
        state = self.state
        if state is None:
            raise ResetNeeded("step() called before reset(): call reset() first")
        if state.done:
            raise ResetNeeded("step() called after the episode ended; call reset()")
        world = state.world
        vx, vy, turn, speed = self.robot_model.command_values(action, state.robot)
        world.set_robot_velocity((vx, vy), turn)
        world.advance(self.config.dt)
        state.steps += 1
        x, y, heading, vx, vy = world.robot_kinematics()
        position, velocity = np.array((x, y)), np.array((vx, vy))
        state.robot = RobotState(position, heading, velocity, speed, turn)
        state.recorder.record_values(x, y, vx, vy)
        state.new_contacts = world.pop_contacts()
        state.recorder.record_contacts(state.new_contacts, world.pop_min_distances(), state.steps)

    def forecast_inputs(self) -> tuple[ObservedBatch | None, np.ndarray]:
        """Phase 2 input: see :func:`envs.forecast_inputs.forecast_inputs`."""
        state = self.state
        assert state is not None
        return self.forecast_guard.inputs(
            state.people,
            state.start_index + state.steps,
            self.config.min_history,
            self.predictor.needs_future,
            cache=self._batches.setdefault(id(state.index), {}),
        )

    def finish_step(
        self, forecast: Forecast | None, index: np.ndarray
    ) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        """Phase 3: observe, reward, terminated/truncated, info."""
        c, state = self.config, self.state
        assert state is not None
        obs = self._observe(forecast, index)
        observed, robot = state.observed, state.robot
        assert observed is not None
        (gx, gy), (x, y) = state.goal.tolist(), robot.position.tolist()
        goal_distance = math.hypot(gx - x, gy - y)
        reached = goal_distance <= c.goal_radius
        n_new = len(state.new_contacts)
        state.n_contacts += n_new
        progress = state.prev_goal_distance - goal_distance
        if observed.discomfort is None or observed.predicted_collision is None:
            terms = reward_terms(
                progress=progress,
                reached=reached,
                n_new_contacts=n_new,
                people_d2=observed.people_d2,
                forecast_world=observed.forecast_world,
                position=robot.position,
                velocity=robot.velocity,
                horizon_times=self._horizon_times,
                reach=self._reach,
            )
        else:  # worked out with the observation
            terms = step_terms(
                progress, reached, n_new, observed.discomfort, observed.predicted_collision
            )
        state.prev_goal_distance = goal_distance
        reward, weighted = self._weigh(terms)
        collided = n_new > 0 and c.terminate_on_collision
        terminated = reached or collided
        out_of_log = state.start_index + state.steps >= state.last_grid
        truncated = not terminated and (state.steps >= c.max_steps or out_of_log)
        info: dict[str, Any] = {
            "rewards": {"terms": terms, "weighted": weighted},
            "goal_distance": goal_distance,
            "n_collisions": state.n_contacts,
            "robot_pose": (x, y, float(robot.heading)),
        }
        if terminated or truncated:
            state.done = True
            info["episode_metrics"] = (
                self.episode_metrics(success=reached, timeout=truncated)
                if self.full_episode_report
                else {"success": reached, "timeout": truncated, "collision": state.n_contacts > 0}
            )
        if self.render_mode == "human":
            self.render()
        return obs, reward, terminated, truncated, info

    def _observe(self, forecast: Forecast | None, rows: np.ndarray) -> dict[str, np.ndarray]:
        """The observation now (the people as the episode's people source has them);
        logs the finite forecasts."""
        state = self.state
        assert state is not None
        robot, index = state.robot, state.index
        g = min(state.start_index + state.steps, state.last_grid)  # the grid step now
        forecast = self.forecast_guard.check(forecast, rows, state.recorder)
        kinematics = (robot.position, robot.heading, robot.velocity, robot.turn_rate)
        people = state.people.visible(g)
        if self._plain_step:
            # = world.ray_distances(position, ray_angles + heading, ray_range)
            ranges = self._rays.cast(np.asarray(robot.position, dtype=np.float64), robot.heading)
            obs, observed = self.observation.observe(
                index.grid, index.actions, g, kinematics, state.goal, forecast, rows, ranges, people
            )
        else:  # the same in one compiled call, with the reward's distance terms
            obs, observed = self.observation.observe_step(
                people,
                state.tables.interpolated[g],
                kinematics,
                state.goal,
                forecast,
                rows,
                self._rays,
                self._reach,
                self._horizon_times,
                checked=True,  # the contract's forecast, the source's rows, our rays
            )
        if forecast is not None and observed.finite is not None:
            world = observed.forecast_world  # the finite forecasts (None: none)
            n_finite = 0 if world is None else len(world)
            state.recorder.record_forecast(state.steps, forecast, rows, observed.finite, n_finite)
        state.observed = observed
        return obs

    # ------------------------------------------------------------------ metrics, render
    def episode_log(self, *, success: bool, timeout: bool) -> EpisodeLog:
        """Everything recorded in the episode so far, for :mod:`thor_sim.metrics`."""
        c = self.config
        return self.recorder.build(
            dt=c.dt,
            robot_radius=c.robot_radius,
            person_radius=c.person_radius,
            goal=self.goal,
            goal_radius=c.goal_radius,
            success=success,
            timeout=timeout,
        )

    def episode_metrics(self, *, success: bool, timeout: bool) -> dict[str, Any]:
        """The per-episode report (see :func:`thor_sim.metrics.compute_episode_metrics`)
        and ``recording``: the name of the episode's recording (an episode label, not a
        metric: :data:`thor_sim.metrics.registry.EPISODE_LABELS`)."""
        metrics = compute_episode_metrics(self.episode_log(success=success, timeout=timeout))
        metrics["recording"] = self.recording.name
        return metrics

    def end_episode(self, *, timeout: bool = True) -> dict[str, Any]:
        """End the episode from outside (a wrapper's truncation, e.g. gymnasium's
        ``TimeLimit``) and return its report; later ``step`` calls need a ``reset``.

        Raises:
            RuntimeError: the env already ended the episode (its last ``info`` holds the
                report) or was never reset.
        """
        if self.state is None or self.state.done:
            raise RuntimeError("end_episode() needs a running episode; call reset()")
        self.state.done = True
        return self.episode_metrics(success=False, timeout=timeout)

    def close(self) -> None:
        if self._window is not None:
            self._window.close()
            self._window = None
        super().close()
