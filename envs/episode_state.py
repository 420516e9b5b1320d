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
from typing import Any

import numpy as np

from envs.episode_log import EpisodeRecorder
from envs.observation import Observed
from envs.robot import RobotState
from thor_sim.data.model import Recording
from thor_sim.world.index import GridTables, RecordingIndex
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
    tables: GridTables = field(init=False)
    """The index's grid tables (read every step)."""
    last_grid: int = field(init=False)
    """The recording's last grid step."""

    def __post_init__(self) -> None:
        self.tables = self.index.grid
        self.last_grid = self.recording.n_steps - 1

    @property
    def grid_index(self) -> int:
        """Index of the current time on the recording's grid."""
        return self.start_index + self.steps


def _view(name: str, doc: str) -> Any:
    """A read-only env attribute: field ``name`` of the env's current episode state."""

    def get(env: EpisodeViews) -> Any:
        return getattr(env._state(), name)

    return property(get, doc=doc)


class EpisodeViews:
    """Read-only views of the env's current :class:`EpisodeState` (``state``; None before
    the first reset, when reading a view raises AttributeError)."""

    state: EpisodeState | None

    def _state(self) -> EpisodeState:
        state = self.state
        if state is None:
            raise AttributeError("no episode yet: call reset() first")
        return state

    robot = _view(
        "robot", "The robot's state (:class:`envs.robot.RobotState`) after the last step."
    )
    goal = _view("goal", "(2,) [m] the episode's goal.")
    steps = _view("steps", "Policy steps taken in the episode.")
    n_contacts = _view("n_contacts", "Contacts so far in the episode.")
    recording = _view("recording", "The episode's recording.")
    index = _view("index", "The episode's recording index.")
    start_index = _view("start_index", "Grid step of the episode's start.")
    grid_index = _view("grid_index", "Index of the current time on the recording's grid.")
    recorder = _view(
        "recorder", "The episode's log so far (:class:`envs.episode_log.EpisodeRecorder`)."
    )
    _t0 = _view("t0", "The episode's start on the recording clock [s].")
    _observed = _view("observed", "What the last observation found.")

    @property
    def _world(self) -> ReplayWorld | None:
        """The episode's replay world (None before the first reset)."""
        return None if self.state is None else self.state.world

    @property
    def _done(self) -> bool:
        """True when no episode is running (none yet, or the last one ended)."""
        return self.state is None or self.state.done
