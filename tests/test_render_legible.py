"""Legible frames and plots: people told apart, forecast and logged future apart in the
legend, only what is present listed, axes in metres, a title, the plan ending at the
goal, long names wrapped, plain colour-bar numbers (artists inspected directly)."""

from __future__ import annotations

import matplotlib.colors as mcolors
import numpy as np
import pytest
from conftest import build_env, room_layout, two_people_recording
from matplotlib.figure import Figure

import thor_sim.world.render as render_module
from agents.experiments.report_plots import safety_figure
from agents.experiments.sweep import parse_sweep
from thor_sim.data.vocab import ACTION_INDEX
from thor_sim.world.heatmap import colorbar_ticks, occupancy, occupancy_figure
from thor_sim.world.render import Renderer, frame_size_for, replay_frames
from thor_sim.world.render_style import (
    PERSON_COLORS,
    legend_actions_of,
    path_to_goal,
    person_color,
    person_label,
    wrap_label,
)
from thor_sim.world.replay import PeopleState

WALK = ACTION_INDEX["Walk"]
SIZE = (480, 528)


def walkers(n: int) -> PeopleState:
    """``n`` people, all walking, rows 0 … n-1 at x = -4 … along y = 0."""
    return PeopleState(
        index=np.arange(n),
        ag_ids=tuple(f"Helmet_{i + 1}" for i in range(n)),
        positions=np.column_stack([-4.0 + 1.5 * np.arange(n), np.zeros(n)]),
        velocities=np.zeros((n, 2)),
        actions=np.full(n, WALK),
        agent_class=np.zeros(n, dtype=int),
    )


def texts(renderer: Renderer) -> list[str]:
    return [t.get_text() for t in renderer.legend.get_texts()]


def test_five_walkers_have_five_colours_ids_and_forecast_colours() -> None:
    renderer = Renderer(room_layout(), SIZE, legend_actions=[WALK])
    forecasts = np.stack([np.column_stack([np.full(3, x), [1.0, 2.0, 3.0]]) for x in range(5)])
    renderer.render(walkers(5), forecasts=forecasts, forecast_rows=[4, 3, 2, 1, 0])
    faces = [mcolors.to_hex(c) for c in renderer.people._discs.get_facecolor()]
    assert faces == list(PERSON_COLORS[:5]) and len(set(faces)) == 5
    assert [t.get_text() for t in renderer.people.labels] == ["H1", "H2", "H3", "H4", "H5"]
    lines = [mcolors.to_hex(c) for c in renderer._forecasts.get_colors()]
    assert lines == [PERSON_COLORS[r] for r in (4, 3, 2, 1, 0)]
    walk_marker = renderer.people.markers[WALK]
    assert len(walk_marker.get_xdata()) == 5  # the action: one marker on each of them


def test_forecast_and_logged_future_have_their_own_legend_entries() -> None:
    renderer = Renderer(room_layout(), SIZE, legend_actions=[])
    renderer.render(None)
    handles = dict(zip(texts(renderer), renderer.legend.legend_handles, strict=True))
    assert "forecast / logged" not in handles
    assert handles["forecast"].get_linestyle() == "-"
    assert handles["logged future"].get_linestyle() == "--"


def test_legend_lists_present_actions_and_the_layout_station_kinds_only() -> None:
    """room_layout has one station kind (goal): no other kind is listed, nor any action
    nobody in the frame does."""
    renderer = Renderer(room_layout(), SIZE, legend_actions=legend_actions_of([0, 8, -1]))
    assert renderer.legend_actions == (0, 8, -1)
    renderer.render(walkers(2))
    assert texts(renderer)[:2] == ["Walk", "goal"]
    assert len(texts(renderer)) == 2 + 7
    assert legend_actions_of([13, 0, 0, 5]) == [0, 5, 13]


def test_axes_are_in_metres() -> None:
    renderer = Renderer(room_layout(), SIZE)
    assert (renderer._ax.get_xlabel(), renderer._ax.get_ylabel()) == ("x [m]", "y [m]")
    rec = two_people_recording()
    fig = occupancy_figure(room_layout(), rec, occupancy(room_layout(), rec))
    assert (fig.axes[0].get_xlabel(), fig.axes[0].get_ylabel()) == ("x [m]", "y [m]")


def test_env_frame_title_names_predictor_policy_seed_time_and_outcome() -> None:
    env = build_env(render_mode="rgb_array")
    env.render_labels = {"policy": "goal-seeker", "seed": "7"}
    options = {"start_time": 0.0, "robot_start": [-1.0, 0.0, 0.0], "goal": [-0.5, 0.0]}
    env.reset(seed=0, options=options)
    env.render()
    renderer = next(r for lay, r in render_module._RENDERERS.values() if lay is env.layout)
    assert renderer.title.get_text() == "cvm · goal-seeker · seed 7 · t = 0.0 s · running"
    _, _, terminated, _, _ = env.step(np.array([1.0, 0.0], np.float32))
    assert terminated
    env.render()
    assert renderer.title.get_text() == "cvm · goal-seeker · seed 7 · t = 0.4 s · goal reached"


def test_planned_path_ends_at_the_goal() -> None:
    path = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [3.0, 0.0], [3.0, 1.0]])
    cut = path_to_goal(path, (2.0, 0.1), 0.25)
    np.testing.assert_array_equal(cut, [[0.0, 0.0], [1.0, 0.0], [2.0, 0.1]])
    np.testing.assert_array_equal(path_to_goal(path, (9.0, 9.0), 0.25), path)  # never near
    np.testing.assert_array_equal(path_to_goal(path, (0.1, 0.0), 0.25), [[0, 0], [0.1, 0]])
    renderer = Renderer(room_layout(), SIZE)
    renderer.render(goal=(2.0, 0.1), goal_radius=0.25, planned_path=path)
    np.testing.assert_array_equal(np.column_stack(renderer._plan.get_data()), cut)


def test_long_names_are_wrapped() -> None:
    assert wrap_label("cvm") == "cvm"
    assert wrap_label("my_lab_predictor_module:DampedVelocityPredictor", 24) == (
        "my_lab_predictor_module:\nDampedVelocityPredictor"
    )
    assert wrap_label("a" * 50, 20) == "a" * 20 + "\n" + "a" * 20 + "\n" + "a" * 10
    assert wrap_label("a" * 70, 20) == "a" * 20 + "\n" + "a" * 20 + "\n" + "a" * 19 + "…"
    long_name = "my_lab_plugin_module_with_long_name:CautiousSamplerPolicy"
    sweep = parse_sweep(
        {
            "predictors": ["cvm", "my_lab_predictor_module:DampedVelocityPredictor"],
            "policies": [{"name": "goal-seeker", "label": long_name}],
            "n_episodes": 3,
            "seed": 1,
            "gif": False,
        }
    )
    agg = {"mean": 0.2, "ci_low": 0.1, "ci_high": 0.3}
    summary = [
        {"predictor": p, "policy": long_name, "metrics": {"collision": agg}}
        for p in sweep.predictors
    ]
    fig: Figure = safety_figure(sweep, summary)
    ticks = [t.get_text() for t in fig.axes[0].get_xticklabels()]
    assert ticks == ["cvm", "my_lab_predictor_module:\nDampedVelocityPredictor"]
    (legend,) = fig.legends
    assert [t.get_text() for t in legend.get_texts()] == [wrap_label(long_name)]
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    for label in fig.axes[0].get_xticklabels():  # inside the figure, not cut at its edge
        box = label.get_window_extent(renderer)
        assert fig.bbox.x0 <= box.x0 and box.x1 <= fig.bbox.x1 and box.y0 >= fig.bbox.y0


def test_person_labels() -> None:
    assert person_label("Helmet_3") == "H3"
    assert person_label("helmet-12") == "H12"
    assert person_label("7") == "7"
    assert person_label("Carrier") == "Carr"
    assert person_color(10) == person_color(0) == PERSON_COLORS[0]


@pytest.mark.parametrize(
    ("vmin", "vmax", "ticks"),
    [
        (0.4, 27.2, [0.5, 1.0, 2.0, 5.0, 10.0, 20.0]),
        (0.4, 0.8, [0.4, 0.8]),
        (0.4, 6.0, [0.5, 1.0, 2.0, 5.0]),
    ],
)
def test_heatmap_colour_bar_reads_plain_numbers(
    vmin: float, vmax: float, ticks: list[float]
) -> None:
    assert colorbar_ticks(vmin, vmax) == ticks


def test_heatmap_colour_bar_labels_have_no_powers_of_ten() -> None:
    rec = two_people_recording()
    fig = occupancy_figure(room_layout(), rec, occupancy(room_layout(), rec, cell=0.5))
    fig.canvas.draw()
    bar = fig.axes[1]
    labels = [t.get_text() for t in bar.get_yticklabels(which="both") if t.get_text()]
    assert labels and all("×" not in s and "^" not in s and "$" not in s for s in labels)
    assert [float(s) for s in labels] == colorbar_ticks(*bar.get_ylim())


def test_replay_frames_title_the_recording_and_list_no_robot_entries() -> None:
    rec = two_people_recording()
    renderer = Renderer(room_layout(), SIZE, legend_actions=[ACTION_INDEX["DrawCard"]], scene=False)
    renderer.render(walkers(1))
    assert texts(renderer) == ["goal"]  # nobody draws a card; no robot, goal, plan entries
    frames = list(replay_frames(room_layout(), rec, start=4.0, duration=0.0, width=480))
    assert len(frames) == 1
    assert (
        frame_size_for(room_layout(), 480, legend_actions=[8, 2], scene=False)[1]
        < (frame_size_for(room_layout(), 480, legend_actions=[8, 2])[1])
    )


def test_replay_title_names_recording_and_time(monkeypatch: pytest.MonkeyPatch) -> None:
    titles: list[str | None] = []
    original = Renderer.render

    def spy(self: Renderer, *args: object, **kwargs: object) -> np.ndarray:
        titles.append(kwargs.get("title"))  # type: ignore[arg-type]
        return original(self, *args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(Renderer, "render", spy)
    list(replay_frames(room_layout(), two_people_recording(), start=4.0, duration=0.4, fps=2.5))
    assert titles == ["room_run · t = 4.0 s", "room_run · t = 4.4 s"]
