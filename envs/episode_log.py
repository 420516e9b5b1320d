"""Episode recording: the robot's states, contacts and forecasts of one episode, turned
into the :class:`thor_sim.metrics.EpisodeLog` the metrics read (t = 0 at reset).

The people's states come from the episode's people source
(:meth:`thor_sim.world.people.PeopleSource.record`): under ``human_model: reactive`` the
positions and velocities in the log are the simulated ones (what happened: the prediction
metrics score forecasts against them) and the logged positions are kept alongside for the
human-deviation metrics."""

from __future__ import annotations

import numpy as np

from envs.forecast_inputs import Forecast
from thor_sim.data.vocab import NO_ACTION
from thor_sim.metrics import CollisionEvent, EpisodeLog, ForecastLog
from thor_sim.world.people import PeopleSource
from thor_sim.world.replay import ContactEvent


class EpisodeRecorder:
    """Collects one episode of ``people`` (the world's people source, just reset), started
    at grid step ``start_index`` of their recording (recording time ``t0`` [s]) with the
    robot at ``position`` (2,) [m]."""

    def __init__(
        self, people: PeopleSource, start_index: int, t0: float, position: np.ndarray
    ) -> None:
        self.index = people.index
        self._people = people.record()  # this episode's people (valid after a later reset)
        self.start_index = start_index
        self.t0 = t0
        x, y = position.tolist()
        self._xy = [x, y]  # robot positions x, y [m] of every state, flat
        self._vxy = [0.0, 0.0]  # robot velocities [m/s], flat
        self.min_distances: list[np.ndarray] = []
        self.collisions: list[CollisionEvent] = []
        self._forecast_steps: list[int] = []  # policy step of each logged batch
        self._forecast_counts: list[int] = []  # forecasts in it
        self._forecast_people: list[np.ndarray] = []
        self._forecast_positions: list[np.ndarray] = []
        self._forecast_probs: list[np.ndarray] = []
        self.n_forecasts_expected = 0  # forecasts asked of the predictor (ForecastGuard)
        self.n_forecasts_implausible = 0  # of them, implausible ones (ForecastGuard)

    def record_state(self, position: np.ndarray, velocity: np.ndarray) -> None:
        """The robot state after a step: position (2,) [m], velocity (2,) [m/s] (their
        values)."""
        self._xy.extend(position.tolist())
        self._vxy.extend(velocity.tolist())

    def record_values(self, x: float, y: float, vx: float, vy: float) -> None:
        """:meth:`record_state` of position (x, y) [m] and velocity (vx, vy) [m/s]."""
        self._xy.extend((x, y))
        self._vxy.extend((vx, vy))

    @property
    def positions(self) -> np.ndarray:
        """(T, 2) [m] the robot positions recorded so far (a fresh array)."""
        return np.array(self._xy).reshape(-1, 2)

    @property
    def velocities(self) -> np.ndarray:
        """(T, 2) [m/s] the robot velocities recorded so far (a fresh array)."""
        return np.array(self._vxy).reshape(-1, 2)

    def record_contacts(
        self, contacts: list[ContactEvent], min_distances: np.ndarray, step: int
    ) -> None:
        """World contacts as :class:`CollisionEvent` of policy ``step`` (episode time of the
        substep in which each began) and the per-person minimum distances (P,) [m]."""
        self.min_distances.append(min_distances)
        for ev in contacts:
            self.collisions.append(
                CollisionEvent(
                    step=step,
                    time=ev.time - self.t0,
                    kind=ev.kind,
                    person=ev.other,
                    robot_speed=ev.robot_speed,
                    robot_velocity=ev.robot_velocity,
                    robot_position=ev.robot_position,
                    person_position=ev.other_position,
                    person_appeared=ev.person_appeared,
                )
            )

    def record_forecast(
        self,
        step: int,
        forecast: Forecast,
        rows: np.ndarray,
        finite: np.ndarray,
        n_finite: int | None = None,
    ) -> None:
        """This step's finite forecasts of recording ``rows`` (F,), for the closed-loop
        prediction metrics (``n_finite``: how many ``finite`` (F,) flags are True, when
        the caller counted them)."""
        n = int(np.count_nonzero(finite)) if n_finite is None else n_finite
        if n == 0:
            return
        # Copies, so a predictor that reuses its output buffers cannot rewrite the log.
        probs = forecast.action_probs
        self._forecast_steps.append(step)
        self._forecast_counts.append(n)
        if n == len(finite):
            self._forecast_people.append(rows.copy())
            self._forecast_positions.append(forecast.positions.copy())
            if probs is not None:
                self._forecast_probs.append(probs.copy())
            return
        self._forecast_people.append(rows[finite])  # (boolean indexing copies)
        self._forecast_positions.append(forecast.positions[finite])
        if probs is not None:
            self._forecast_probs.append(probs[finite])

    def forecast_at(self, step: int) -> tuple[np.ndarray, np.ndarray] | None:
        """The finite forecasts logged at policy ``step`` as (recording rows (F,),
        positions (F, 12, 2) [m]), or None when that step logged none (for rendering)."""
        if not self._forecast_steps or self._forecast_steps[-1] != step:
            return None
        return self._forecast_people[-1], self._forecast_positions[-1]

    def build(
        self,
        *,
        dt: float,
        robot_radius: float,
        person_radius: float,
        goal: np.ndarray,
        goal_radius: float,
        success: bool,
        timeout: bool,
    ) -> EpisodeLog:
        """Everything recorded so far as an :class:`EpisodeLog`."""
        rec = self.index.recording
        robot_positions, robot_velocities = self.positions, self.velocities
        n = len(robot_positions)
        g0 = self.start_index
        m = min(n, rec.n_steps - g0)
        # Positions, backward-difference velocities (from before the episode at its first
        # step) and, for simulated people, the logged positions alongside.
        positions, velocities, logged = self._people.states(g0, n)
        filled = None  # samples filled in a tracking gap: no ground truth there
        if self.index.interpolated.any():
            filled = np.zeros((n, rec.n_agents), dtype=bool)
            filled[:m] = self.index.interpolated[:, g0 : g0 + m].T
        actions = np.full((n, rec.n_agents), NO_ACTION, dtype=np.int64)
        actions[:m] = rec.actions[:, g0 : g0 + m].T
        forecasts = None
        if self._forecast_steps:
            forecasts = ForecastLog(
                step=np.repeat(
                    np.array(self._forecast_steps, dtype=np.int64), self._forecast_counts
                ),
                person=np.concatenate(self._forecast_people),
                positions=np.concatenate(self._forecast_positions),
                action_probs=np.concatenate(self._forecast_probs) if self._forecast_probs else None,
            )
        return EpisodeLog(
            dt=dt,
            times=np.arange(n) * dt,
            robot_positions=robot_positions,
            robot_velocities=robot_velocities,
            robot_radius=robot_radius,
            goal=goal.copy(),
            goal_radius=goal_radius,
            people_positions=positions,
            people_velocities=velocities,
            people_radius=person_radius,
            people_actions=actions,
            people_agent_class=np.array(rec.agent_class),
            collisions=tuple(self.collisions),
            success=success,
            timeout=timeout,
            forecasts=forecasts,
            people_min_distances=np.array(self.min_distances),
            people_logged_positions=logged,
            n_forecasts_expected=self.n_forecasts_expected,
            n_forecasts_implausible=self.n_forecasts_implausible,
            people_interpolated=filled,
        )
