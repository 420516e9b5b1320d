"""Shared test scenes as fixtures: hand-built layouts, recordings and envs on them.

Each fixture returns a builder (so a test can vary the scene): ``room_layout()``,
``two_people_recording()``, ``make_env(recording=None, **config)`` (the 10 m room with the
box and the two people), ``box_room(obstacles=None, extras=False)`` (a 0..10 m room with a
box at x 6..7, y 4..6) and ``standing_person(at, n=11, name="still")``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from envs.warehouse_nav import WarehouseNavEnv
from thor_sim.data.model import Recording
from thor_sim.data.vocab import ACTION_INDEX, AGENT_CLASS_INDEX
from thor_sim.world.layout import Area, Layout, Obstacle, Station

N_STEPS = 120  # 48 s at 0.4 s
BOX = np.array([[6.0, 4.0], [7.0, 4.0], [7.0, 6.0], [6.0, 6.0]])


@pytest.fixture(scope="session", autouse=True)
def _sb3_logs_in_the_session_tmp(tmp_path_factory: pytest.TempPathFactory) -> Any:
    """stable-baselines3 makes a ``/tmp/SB3-<time>`` folder at every ``learn()`` of a
    model without a logger of its own: make it in the session's tmp folder instead."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("SB3_LOGDIR", str(tmp_path_factory.mktemp("sb3-logs")))
        yield


def room_layout() -> Layout:
    """A 10 m x 10 m room with one 1 m x 2 m box at x 2..3, y -1..1."""
    box = np.array([[2.0, -1.0], [3.0, -1.0], [3.0, 1.0], [2.0, 1.0]])
    return Layout(
        name="room",
        bounds=(-5.0, -5.0, 5.0, 5.0),
        obstacles=(Obstacle(name="box", kind="shelf", polygon=box),),
        stations=(Station(name="goal_1", kind="goal", position=np.array([4.0, 4.0])),),
    )


def two_people_recording() -> Recording:
    """Person 0 stands at (0, 3) (Visitors-Alone, DrawCard); person 1 walks +x along
    y = -3 at 0.5 m/s from x = -4 (Carrier-Box, WalkBox), tracked from step 2 on."""
    times = np.round(np.arange(N_STEPS) * 0.4, 6)
    positions = np.zeros((2, N_STEPS, 2))
    positions[0] = [0.0, 3.0]
    positions[1, :, 0] = -4.0 + 0.5 * times
    positions[1, :, 1] = -3.0
    valid = np.ones((2, N_STEPS), dtype=bool)
    valid[1, :2] = False
    positions[1, :2] = np.nan
    actions = np.empty((2, N_STEPS), dtype=np.int64)
    actions[0] = ACTION_INDEX["DrawCard"]
    actions[1] = ACTION_INDEX["WalkBox"]
    return Recording(
        name="room_run",
        scenario="Scenario_test",
        source="<test>",
        times=times,
        ag_ids=("Helmet_1", "Helmet_2"),
        agent_class=np.array(
            [AGENT_CLASS_INDEX["Visitors-Alone"], AGENT_CLASS_INDEX["Carrier-Box"]]
        ),
        positions=positions,
        valid=valid,
        actions=actions,
    )


def build_box_room(obstacles: tuple[Obstacle, ...] | None = None, extras: bool = False) -> Layout:
    """A 0..10 m room with a 1 m x 2 m box at x 6..7, y 4..6 (or ``obstacles``) and a
    goal at (9, 9); ``extras`` adds a box source/target and a robot parking area."""
    if obstacles is None:
        obstacles = (Obstacle("box", "shelf", BOX),)
    stations = [Station("goal_1", "goal", np.array([9.0, 9.0]))]
    areas: tuple[Area, ...] = ()
    if extras:
        stations += [
            Station("box_source_1", "box_source", np.array([1.0, 9.0])),
            Station("box_target_1", "box_target", np.array([9.0, 1.0])),
        ]
        areas = (Area("park", "robot_park", (0.5, 0.5, 2.0, 1.5)),)
    return Layout(
        name="room",
        bounds=(0.0, 0.0, 10.0, 10.0),
        obstacles=obstacles,
        stations=tuple(stations),
        areas=areas,
    )


def build_standing_person(at: tuple[float, float], n: int = 11, name: str = "still") -> Recording:
    """One Carrier-Box person (class 0, action 0) standing at ``at`` for ``n`` 0.4 s samples."""
    return Recording(
        name=name,
        scenario="s",
        source="<test>",
        times=np.round(0.4 * np.arange(n), 10),
        ag_ids=("Helmet_1",),
        agent_class=np.array([0]),
        positions=np.broadcast_to(np.array(at, dtype=float), (1, n, 2)).copy(),
        valid=np.ones((1, n), dtype=bool),
        actions=np.zeros((1, n), dtype=np.int64),
    )


def build_env(recording: Recording | None = None, **config: Any) -> WarehouseNavEnv:
    """WarehouseNav-v1 on :func:`room_layout` with ``recording`` (default the two people);
    predictor ``cvm`` and ``time_limit`` 20 s unless given."""
    rec = recording if recording is not None else two_people_recording()
    return WarehouseNavEnv(
        scene_layout=room_layout(),
        scene_recordings=[rec],
        **{"predictor": "cvm", "time_limit": 20.0, **config},
    )


@pytest.fixture(name="room_layout")
def room_layout_fixture() -> Callable[[], Layout]:
    return room_layout


def with_extra_person(
    rec: Recording, steps: list[int] | range, position: tuple[float, float]
) -> Recording:
    """``rec`` (the two-people scene) plus a third person (row 2, ``Helmet_3``, no action
    labels) logged at ``position`` at grid ``steps`` and untracked at every other step."""
    t = rec.n_steps
    positions = np.concatenate([rec.positions, np.full((1, t, 2), np.nan)])
    valid = np.concatenate([rec.valid, np.zeros((1, t), dtype=bool)])
    for g in steps:
        positions[2, g] = position
        valid[2, g] = True
    return dataclasses.replace(
        rec,
        ag_ids=(*rec.ag_ids, "Helmet_3"),
        agent_class=np.append(rec.agent_class, 0),
        positions=positions,
        valid=valid,
        actions=np.concatenate([rec.actions, np.full((1, t), -1)]),
    )


@pytest.fixture(name="two_people_recording")
def two_people_recording_fixture() -> Callable[[], Recording]:
    return two_people_recording


@pytest.fixture
def box_room() -> Callable[..., Layout]:
    return build_box_room


@pytest.fixture
def standing_person() -> Callable[..., Recording]:
    return build_standing_person


@pytest.fixture(name="make_env")
def make_env_fixture() -> Callable[..., WarehouseNavEnv]:
    return build_env
