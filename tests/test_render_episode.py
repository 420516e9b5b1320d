"""Episode rendering: render_fps = 1 / dt, GIF timing, human mode, forecast colours,
trail, planned path and contact flags (hand-built scenes from conftest)."""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from conftest import build_env, room_layout, two_people_recording
from PIL import Image

import agents.episodes as evaluation
import envs
import thor_sim.world.render as render_module
from thor_sim.data.vocab import ACTION_INDEX
from thor_sim.world.render import Renderer, write_animation
from thor_sim.world.render_style import (
    CONTACT_COLOR,
    PLAN_COLOR,
    person_color,
)
from thor_sim.world.replay import PeopleState

SIZE = (480, 528)
DRAW, WALKBOX = ACTION_INDEX["DrawCard"], ACTION_INDEX["WalkBox"]


def rgb(color: str) -> np.ndarray:
    return np.array([int(color[i : i + 2], 16) for i in (1, 3, 5)], dtype=np.uint8)


def count(frame: np.ndarray, color: str) -> int:
    return int(np.all(frame == rgb(color), axis=-1).sum())


def gif_durations(path: Path) -> list[int]:
    with Image.open(path) as im:
        out = []
        for i in range(im.n_frames):
            im.seek(i)
            out.append(int(im.info["duration"]))
    return out


def fast_recording(dt: float):
    """The two-people recording on a ``dt`` [s] grid (same samples, times scaled)."""
    rec = two_people_recording()
    return dataclasses.replace(rec, times=np.round(rec.times * (dt / 0.4), 6))


# ------------------------------------------------------------------ render_fps, GIF timing


@pytest.mark.parametrize(("dt", "fps", "ms"), [(0.4, 2.5, 400), (0.2, 5.0, 200)])
def test_render_fps_is_one_over_dt_and_gif_frames_last_dt(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, dt: float, fps: float, ms: int
) -> None:
    rec = fast_recording(dt)
    env = build_env(rec, dt=dt, render_mode="rgb_array")
    assert env.metadata["render_fps"] == fps
    assert type(env).metadata["render_fps"] == 2.5  # the class default is not changed
    env.close()
    wrapped = gym.make(
        envs.ENV_ID, scene_layout=room_layout(), scene_recordings=[rec], dt=dt, predictor="cvm"
    )
    assert wrapped.metadata["render_fps"] == fps  # seen through gym.make's wrappers
    wrapped.close()

    def make(config: Any, render_mode: str | None = None):
        return build_env(rec, dt=dt, time_limit=2.0, render_mode=render_mode)

    monkeypatch.setattr(evaluation, "make_env", make)
    gif = tmp_path / "episode.gif"
    metrics = evaluation.render_episode({}, "goal-seeker", seed=0, path=gif)
    durations = gif_durations(gif)
    assert len(durations) == metrics["episode_steps"] + 1  # the reset frame and one per step
    assert set(durations) == {ms}


def test_write_animation_needs_the_frame_rate(tmp_path: Path) -> None:
    frame = np.zeros((64, 64, 3), np.uint8)
    with pytest.raises(ValueError, match="an animation needs a positive fps"):
        write_animation([frame], tmp_path / "a.mp4")
    write_animation([frame, frame + 255], tmp_path / "a.gif", fps=2.5)
    assert gif_durations(tmp_path / "a.gif") == [400, 400]
    # Pillow merges equal consecutive frames, keeping the total time right.
    write_animation([frame, frame, frame + 255], tmp_path / "b.gif", fps=2.5)
    assert gif_durations(tmp_path / "b.gif") == [800, 400]


# ------------------------------------------------------------------ rgb_array and human


def test_rgb_array_frames_shape_and_dtype() -> None:
    env = build_env(render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert isinstance(frame, np.ndarray) and frame.dtype == np.uint8
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.shape[:2] == (1008, 960)
    env.step(np.zeros(2, np.float32))
    assert env.render().shape == frame.shape
    assert build_env().render() is None  # no render mode: nothing drawn


def test_human_mode_opens_a_window_and_steps(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    pygame = pytest.importorskip("pygame")
    env = build_env(render_mode="human", dt=0.4)
    assert env.metadata["render_modes"] == ["human", "rgb_array"]
    env.reset(seed=0)
    window = env._window
    assert window is not None and pygame.display.get_surface().get_size() == (960, 1008)
    for _ in range(3):
        env.step(np.array([0.5, 0.0], np.float32))
    assert env.render() is None
    shown = pygame.surfarray.array3d(pygame.display.get_surface()).swapaxes(0, 1)
    env.render_mode = "rgb_array"
    np.testing.assert_array_equal(shown, env.render())  # the window shows the frame
    env.close()
    assert env._window is None and not pygame.display.get_init()


def test_human_mode_without_pygame_names_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "pygame", None)  # import pygame raises ImportError
    with pytest.raises(ImportError, match=r"pip install thor-sim\[viz\]"):
        build_env(render_mode="human")
    with pytest.raises(ValueError, match="render_mode must be one of"):
        build_env(render_mode="video")


# ------------------------------------------------------------------ what a frame shows


def two_people(order: tuple[int, int] = (0, 1)) -> PeopleState:
    """Person row 0 (DrawCard) at (-3, 3), row 1 (WalkBox) at (-3, -3)."""
    return PeopleState(
        index=np.array([0, 1]),
        ag_ids=("Helmet_1", "Helmet_2"),
        positions=np.array([[-3.0, 3.0], [-3.0, -3.0]]),
        velocities=np.zeros((2, 2)),
        actions=np.array([DRAW, WALKBOX]),
        agent_class=np.array([0, 1]),
    )


def to_px(renderer: Renderer, xy: tuple[float, float]) -> tuple[int, int]:
    """(row, column) of world point ``xy`` in a frame of ``renderer``."""
    x, y = renderer._ax.transData.transform(xy)
    return int(round(renderer.size[1] - y)), int(round(x))


def line_colors(
    frame: np.ndarray, renderer: Renderer, y: float, x0: float = -1.5, x1: float = 1.5
) -> set[tuple[int, ...]]:
    """Exact colours on the horizontal line y [m] between x0 and x1 [m]."""
    r0, c0 = to_px(renderer, (x0, y))
    _, c1 = to_px(renderer, (x1, y))
    band = frame[r0 - 1 : r0 + 2, c0:c1].reshape(-1, 3)
    return {tuple(int(v) for v in px) for px in band}


def test_each_forecast_starts_at_its_person_in_its_colour() -> None:
    """Forecasts come nearest-first (row 1, then row 0); each must take its own person's
    colour (the colour of the person's disc, left of the action marker at its centre), not
    the colour of the person at the same list position."""
    renderer = Renderer(room_layout(), SIZE, legend_actions=[])
    xs = np.linspace(-2.6, 2.0, 12)
    forecasts = np.stack([np.column_stack([xs, np.full(12, y)]) for y in (-3.0, 3.0)])
    frame = renderer.render(two_people(), forecasts=forecasts, forecast_rows=[1, 0])
    for row, y in ((0, 3.0), (1, -3.0)):
        centre = frame[to_px(renderer, (-3.18, y))]
        np.testing.assert_array_equal(centre, rgb(person_color(row)))
        colors = line_colors(frame, renderer, y)
        assert tuple(int(v) for v in centre) in colors
        other = rgb(person_color(1 - row))
        assert tuple(int(v) for v in other) not in colors
    # A forecast of a person who is not visible is grey and starts nowhere in particular.
    alone = renderer.render(two_people(), forecasts=forecasts[:1], forecast_rows=[7])
    assert tuple(rgb("#444444")) in line_colors(alone, renderer, -3.0)


def test_logged_future_is_dashed_beside_the_forecast() -> None:
    renderer = Renderer(room_layout(), SIZE, legend_actions=[])
    xs = np.linspace(-2.6, 2.0, 12)
    forecast = np.column_stack([xs, np.full(12, 3.0)])[None]
    logged = np.column_stack([xs, np.full(12, 2.0)])[None]
    frame = renderer.render(
        two_people(), forecasts=forecast, forecast_rows=[0], logged_futures=logged
    )
    darker = "#" + "".join(
        f"{int(int(person_color(0)[i : i + 2], 16) * 0.55):02x}" for i in (1, 3, 5)
    )
    r, c0 = to_px(renderer, (-1.5, 2.0))
    _, c1 = to_px(renderer, (1.5, 2.0))
    band = frame[r - 1 : r + 2, c0:c1].astype(int)
    on = (np.abs(band - rgb(darker).astype(int)).max(axis=-1) <= 45).any(axis=0)  # antialiased
    assert 0.2 < on.mean() < 0.9  # dashes: drawn on part of the line only
    with pytest.raises(ValueError, match="1 logged futures for 2 forecasts"):
        renderer.render(two_people(), forecasts=np.repeat(forecast, 2, 0), logged_futures=logged)


def test_env_frames_pair_forecasts_with_their_people() -> None:
    """In the env the forecasts are logged in the predictor's row order; with the robot
    next to the walker (row 1) the nearest-first observation order would swap them."""
    env = build_env(render_mode="rgb_array")
    env.reset(
        seed=0, options={"start_time": 4.0, "robot_start": [-3.0, -2.0, 0.0], "goal": [4.0, -4.0]}
    )
    for _ in range(2):
        env.step(np.zeros(2, np.float32))
    frame = env.render()
    people = env._world.people_state()
    (renderer,) = [r for lay, r in render_module._RENDERERS.values() if lay is env.layout]
    walker = people.positions[list(people.index).index(1)]
    colors = line_colors(frame, renderer, walker[1], walker[0] + 0.4, walker[0] + 1.0)
    assert tuple(rgb(person_color(1))) in colors
    assert tuple(rgb(person_color(0))) not in colors


def test_trail_plan_and_contacts_are_drawn() -> None:
    env = build_env(render_mode="rgb_array")
    env.reset(
        seed=0, options={"start_time": 0.0, "robot_start": [0.0, 1.5, 1.5708], "goal": [0.0, 4.5]}
    )
    base = env.render()
    plan0, contact0 = count(base, PLAN_COLOR), count(base, CONTACT_COLOR)  # the legend's
    env.set_planned_path(np.array([[0.0, 1.5], [1.0, 2.0], [2.0, 1.0]]))
    assert count(env.render(), PLAN_COLOR) > plan0 + 20
    with pytest.raises(ValueError, match=r"planned_path must be a \(T, 2\) array"):
        env.set_planned_path(np.zeros(3))
    for _ in range(10):  # into the person standing at (0, 3)
        env.step(np.array([1.0, 0.0], np.float32))
        if env.n_contacts:
            break
    assert env.n_contacts > 0
    frame = env.render()
    assert count(frame, CONTACT_COLOR) > contact0 + 100  # the flag, the robot's rim, the label
    trail = np.array(env.recorder.positions)
    assert len(trail) == env.steps + 1
    env.reset(seed=0)
    assert env.planned_path is None  # a new episode forgets the plan


def test_render_episode_passes_the_policy_plan(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    frames: list[np.ndarray] = []

    class Planner:
        planned_path: np.ndarray | None = None

        def predict(
            self,
            obs: Any,
            state: Any = None,
            episode_start: Any = None,
            deterministic: bool = False,
        ):
            self.planned_path = np.array([[-4.0, -4.0], [4.0, 4.0]])
            return np.zeros(2, np.float32), None

    monkeypatch.setattr(
        evaluation,
        "make_env",
        lambda config, render_mode=None: build_env(time_limit=1.2, render_mode=render_mode),
    )
    monkeypatch.setattr(
        render_module, "write_animation", lambda fr, path, *, fps=None: frames.extend(fr)
    )
    evaluation.render_episode({}, Planner(), seed=0, path=tmp_path / "x.gif")
    legend = count(frames[0], PLAN_COLOR)  # before the first predict: the legend only
    assert len(frames) == 4 and all(count(f, PLAN_COLOR) > legend + 20 for f in frames[1:])


def test_episode_run_render_plays_in_real_time(tmp_path: Path) -> None:
    """`thor-sim episode run --render` writes the GIF at 1 / dt (400 ms frames), not 5 fps."""
    from typer.testing import CliRunner

    from thor_sim.cli.main import app

    spec = Path(__file__).resolve().parents[1] / "examples" / "episodes" / "scripted_actions.yaml"
    out = tmp_path / "episode.gif"
    result = CliRunner().invoke(app, ["episode", "run", str(spec), "--render", str(out), "--json"])
    assert result.exit_code == 0, result.output
    durations = gif_durations(out)
    assert set(durations) == {400}
    assert len(durations) > 5
