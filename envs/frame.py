"""One rendered frame of a :class:`~envs.warehouse_nav.WarehouseNavEnv` (its ``render``;
typed ``Any`` so this module does not import the env back)."""

from __future__ import annotations

from typing import Any

import numpy as np

from thor_sim.data.model import PREDICTION_LENGTH
from thor_sim.world.render import render_frame


def env_frame(env: Any) -> np.ndarray:
    """(H, W, 3) uint8: people coloured by action, each forecast from its person in that
    colour with the logged future dashed beside it, the robot with its trail, goal and
    planned path, and the contacts so far (flagged where they began)."""
    world = env._world  # noqa: SLF001 - the env's own renderer
    assert world is not None
    recorder, rec = env.recorder, env.recording
    logged = recorder.forecast_at(env.steps)
    rows = forecasts = futures = None
    if logged is not None:
        rows, forecasts = logged
        g = env.grid_index
        futures = rec.positions[rows, g + 1 : g + 1 + PREDICTION_LENGTH]
    # A contact is flagged midway between the robot and the person (at the robot for
    # a wall or obstacle) where it began.
    contacts = [
        (np.add(ev.robot_position, ev.person_position or ev.robot_position)) / 2.0
        for ev in recorder.collisions
        if ev.robot_position is not None
    ]
    return render_frame(
        env.layout,
        world.people_state(),
        robot=(env.robot.position, env.robot.heading, env.config.robot_radius),
        goal=env.goal,
        forecasts=forecasts,
        forecast_rows=rows,
        logged_futures=futures,
        trail=np.array(recorder.positions),
        planned_path=env.planned_path,
        contacts=np.array(contacts) if contacts else None,
        in_contact=any(ev.step == env.steps for ev in recorder.collisions),
        time=env.steps * env.config.dt,
    )
