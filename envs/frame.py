"""One rendered frame of a :class:`~envs.warehouse_nav.WarehouseNavEnv` (its ``render``;
typed ``Any`` so this module does not import the env back)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from thor_sim.data.model import PREDICTION_LENGTH
from thor_sim.world.render import render_frame
from thor_sim.world.render_style import legend_actions_of


def episode_actions(env: Any) -> list[int]:
    """The actions the legend makes room for: those of the recording's valid samples in
    the window the episode can reach (its start to ``max_steps`` later), so one episode's
    frames share one size; each frame lists those of its people
    (:func:`~thor_sim.world.render_style.legend_actions_of`)."""
    rec, start = env.recording, env.start_index
    stop = min(rec.n_steps, start + env.config.max_steps + 1)
    window = rec.actions[:, start:stop][rec.valid[:, start:stop]]
    return legend_actions_of(np.unique(window))


def outcome(env: Any) -> str:
    """The episode so far: "running", "goal reached", "collision", "time limit" or "end of
    the recording", with the number of contacts when there are any."""
    c = env.config
    (gx, gy), (x, y) = env.goal.tolist(), env.robot.position.tolist()
    if not env._done:  # noqa: SLF001 - the env's own renderer
        text = "running"
    elif math.hypot(gx - x, gy - y) <= c.goal_radius:
        text = "goal reached"
    elif env.n_contacts and c.terminate_on_collision:
        text = "collision"
    elif env.steps >= c.max_steps:
        text = "time limit"
    else:
        text = "end of the recording"
    n = env.n_contacts
    return text if not n else f"{text}, {n} contact{'s' if n != 1 else ''}"


def frame_title(env: Any) -> str:
    """The frame's title: predictor · policy · seed (those of ``env.render_labels`` that
    are set) · time [s] · :func:`outcome`."""
    labels = getattr(env, "render_labels", {}) or {}
    parts = [str(env.predictor.name)]
    if labels.get("policy"):
        parts.append(str(labels["policy"]))
    if labels.get("seed") is not None:
        parts.append(f"seed {labels['seed']}")
    parts += [f"t = {env.steps * env.config.dt:.1f} s", outcome(env)]
    return " · ".join(parts)


def env_frame(env: Any) -> np.ndarray:
    """(H, W, 3) uint8: each person in their own colour with their action's marker, each
    forecast from its person in that colour with the logged future dashed beside it, the
    robot with its trail, goal and planned path (up to the goal), the contacts so far
    (flagged where they began) and the :func:`frame_title`."""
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
        goal_radius=env.config.goal_radius,
        forecasts=forecasts,
        forecast_rows=rows,
        logged_futures=futures,
        trail=np.array(recorder.positions),
        planned_path=env.planned_path,
        contacts=np.array(contacts) if contacts else None,
        in_contact=any(ev.step == env.steps for ev in recorder.collisions),
        time=env.steps * env.config.dt,
        title=frame_title(env),
        legend_actions=episode_actions(env),
    )
