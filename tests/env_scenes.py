"""Tiny hand-built scenes for environment tests."""

from __future__ import annotations

import numpy as np

from thor_sim.data.model import Recording
from thor_sim.data.vocab import ACTION_INDEX, AGENT_CLASS_INDEX
from thor_sim.world.layout import Layout, Obstacle, Station

N_STEPS = 120  # 48 s at 0.4 s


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
