"""The one mutable per-episode thing of the env: :class:`EpisodeState`.

``WarehouseNavEnv.reset`` creates a fresh state (the sampled episode, the world reset to
its start with the robot added, the people source chosen by the config's ``human_model``,
the episode recorder) and every ``step`` updates it (robot, step count, contacts, the last
observation, the goal distance); the frozen :class:`envs.config.EnvConfig` stays separate.
The world and its people source are side by side in the state, as the log and the
simulation are in one state in Waymax: the people source is the log itself or the
simulated people, read alike by the physics, the observation, the forecast inputs and
the episode log.

:class:`EpisodeViews` gives the env read-only attributes of its current state
(``env.robot``, ``env.goal``, ``env.steps``, ...), as before the state had its own object.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from envs.episode_log import EpisodeRecorder
from envs.observation import Observed
from envs.robot import RobotState
from thor_sim.data.model import Recording
from thor_sim.world.index import RecordingIndex
from thor_sim.world.people import PeopleSource
from thor_sim.world.replay import ContactEvent, ReplayWorld


@dataclass(eq=False, slots=True)
class EpisodeState:
    """One episode of the env, from its ``reset`` to the next one.

    Attributes:
        world: the recording's replay world (reset to the episode's start).
        people: the world's people source (the log or simulated people).
        index: the recording's index; ``recording`` the recording.
        start_index: grid step of the episode's start; ``t0`` its recording time [s].
        goal: (2,) [m] world frame.
        robot: the robot's state after the last step.
        recorder: the episode's log so far.
        prev_goal_distance: goal distance [m] after the last step (the progress term).
        steps: policy steps taken.
        n_contacts: contacts so far; ``new_contacts`` those of the last step.
        observed: what the last observation found (None before the first).
        done: the episode ended (terminated, truncated or ended from outside).
    """

    world: ReplayWorld
    people: PeopleSource
    index: RecordingIndex
    recording: Recording
    start_index: int
    t0: float
    goal: np.ndarray
    robot: RobotState
    recorder: EpisodeRecorder
    prev_goal_distance: float
    steps: int = 0
    n_contacts: int = 0
    new_contacts: list[ContactEvent] = field(default_factory=list)
    observed: Observed | None = None
    done: bool = False

    @property
    def grid_index(self) -> int:
        """Index of the current time on the recording's grid."""
        return self.start_index + self.steps


class EpisodeViews:
    """Read-only views of the env's current :class:`EpisodeState` (``state``; None before
    the first reset, when reading a view raises AttributeError)."""

    state: EpisodeState | None

    def _state(self) -> EpisodeState:
        state = self.state
        if state is None:
            raise AttributeError("no episode yet: call reset() first")
        return state

    @property
    def robot(self) -> RobotState:
        """The robot's state after the last step."""
        return self._state().robot

    @property
    def goal(self) -> np.ndarray:
        """(2,) [m] the episode's goal."""
        return self._state().goal

    @property
    def steps(self) -> int:
        """Policy steps taken in the episode."""
        return self._state().steps

    @property
    def n_contacts(self) -> int:
        """Contacts so far in the episode."""
        return self._state().n_contacts

    @property
    def recording(self) -> Recording:
        """The episode's recording."""
        return self._state().recording

    @property
    def index(self) -> RecordingIndex:
        """The episode's recording index."""
        return self._state().index

    @property
    def start_index(self) -> int:
        """Grid step of the episode's start."""
        return self._state().start_index

    @property
    def grid_index(self) -> int:
        """Index of the current time on the recording's grid."""
        return self._state().grid_index

    @property
    def recorder(self) -> EpisodeRecorder:
        """The episode's log so far."""
        return self._state().recorder

    @property
    def _t0(self) -> float:
        """The episode's start on the recording clock [s]."""
        return self._state().t0

    @property
    def _world(self) -> ReplayWorld | None:
        """The episode's replay world (None before the first reset)."""
        return None if self.state is None else self.state.world

    @property
    def _observed(self) -> Observed | None:
        """What the last observation found."""
        return self._state().observed

    @property
    def _done(self) -> bool:
        """True when no episode is running (none yet, or the last one ended)."""
        return self.state is None or self.state.done
