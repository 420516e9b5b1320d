"""Renderer, animation writer and `thor-sim data render` on tiny hand-built scenes."""

from __future__ import annotations

import json
from pathlib import Path

import imageio.v2 as imageio_v2
import imageio.v3 as iio
import numpy as np
import pytest
from typer.testing import CliRunner

from thor_sim.cli.data_render import select_recording
from thor_sim.cli.main import app
from thor_sim.data.errors import DataError
from thor_sim.data.model import Recording
from thor_sim.data.vocab import ACTION_INDEX, NO_ACTION
from thor_sim.world.layout import Layout, layout_path
from thor_sim.world.render import (
    ACTION_COLORS,
    NO_ACTION_COLOR,
    Renderer,
    action_color,
    frame_size_for,
    render_frame,
    replay_frames,
    write_animation,
)
from thor_sim.world.render_style import ACTION_MARKERS, person_color
from thor_sim.world.replay import PeopleState

FIXTURE = Path(__file__).parent / "fixtures" / "act_tiny.csv"
WALK, DRAW = ACTION_INDEX["Walk"], ACTION_INDEX["DrawCard"]
SIZE = (320, 320)


def people(x: float, action: int = WALK) -> PeopleState:
    return PeopleState(
        index=np.array([0]),
        ag_ids=("Helmet_1",),
        positions=np.array([[x, 3.0]]),
        velocities=np.array([[0.5, 0.0]]),
        actions=np.array([action]),
        agent_class=np.array([0]),
    )


def walker(n: int = 11) -> Recording:
    times = np.round(0.4 * np.arange(n), 10)
    pos = np.zeros((1, n, 2))
    pos[0, :, 0] = 1.0 + 0.5 * times
    pos[0, :, 1] = 3.0
    return Recording(
        name="walker",
        scenario="s",
        source="<test>",
        times=times,
        ag_ids=("Helmet_1",),
        agent_class=np.array([0]),
        positions=pos,
        valid=np.ones((1, n), dtype=bool),
        actions=np.full((1, n), WALK),
    )


def rgb(color: str) -> np.ndarray:
    return np.array([int(color[i : i + 2], 16) for i in (1, 3, 5)], dtype=np.uint8)


def count_color(frame: np.ndarray, color: str) -> int:
    return int(np.all(frame == rgb(color), axis=-1).sum())


# ---------------------------------------------------------------------- frames


def test_render_frame_shape_dtype_and_motion(box_room) -> None:
    layout = box_room(extras=True)
    a = render_frame(layout, people(2.0), size=SIZE)
    assert a.shape == (SIZE[1], SIZE[0], 3)
    assert a.dtype == np.uint8
    b = render_frame(layout, people(4.0), size=SIZE)
    assert not np.array_equal(a, b)
    np.testing.assert_array_equal(render_frame(layout, people(2.0), size=SIZE), a)  # reused figure
    empty = render_frame(layout, None, size=SIZE)
    assert not np.array_equal(empty, a)


def test_people_are_coloured_by_person_and_marked_by_action(box_room) -> None:
    """A person's colour is their recording row's, whatever they do; their action is the
    marker drawn on them (none without a label)."""
    renderer = Renderer(box_room(extras=True), (480, 480), legend_actions=[])
    walking = renderer.render(people(3.0, WALK))
    walk_markers = [len(m.get_xdata()) for m in renderer.people.markers]
    drawing = renderer.render(people(3.0, DRAW))
    draw_markers = [len(m.get_xdata()) for m in renderer.people.markers]
    unlabelled = renderer.render(people(3.0, NO_ACTION))
    assert walk_markers == [int(a == WALK) for a in range(len(ACTION_MARKERS))]
    assert draw_markers == [int(a == DRAW) for a in range(len(ACTION_MARKERS))]
    assert [len(m.get_xdata()) for m in renderer.people.markers] == [0] * len(ACTION_MARKERS)
    for frame in (walking, drawing, unlabelled):
        assert count_color(frame, person_color(0)) > 100
        assert count_color(frame, ACTION_COLORS[DRAW]) == 0
    assert count_color(unlabelled, person_color(0)) > count_color(walking, person_color(0))


def test_legend_lists_the_actions_of_the_people_shown(box_room) -> None:
    renderer = Renderer(box_room(extras=True), (480, 480), legend_actions=[WALK, DRAW, -1])
    scene = ["box_source", "box_target", "goal", "robot", "robot goal", "robot trail"]
    scene += ["planned path", "forecast", "logged future", "contact"]
    renderer.render(None)
    assert [t.get_text() for t in renderer.legend.get_texts()] == scene
    renderer.render(people(3.0, DRAW))
    assert [t.get_text() for t in renderer.legend.get_texts()] == ["DrawCard", *scene]
    renderer.render(people(3.0, NO_ACTION))
    assert [t.get_text() for t in renderer.legend.get_texts()] == ["(no label)", *scene]
    renderer.render(people(3.0, ACTION_INDEX["HRI"]))  # not one the legend has room for
    assert [t.get_text() for t in renderer.legend.get_texts()] == scene


def test_robot_forecasts_and_time_change_the_frame(box_room) -> None:
    renderer = Renderer(box_room(extras=True), SIZE)
    base = renderer.render(people(2.0))
    with_robot = renderer.render(people(2.0), robot=(np.array([5.0, 5.0]), 0.3))
    turned = renderer.render(people(2.0), robot=(np.array([5.0, 5.0]), 2.0))
    forecast = [np.column_stack([2.0 + 0.2 * np.arange(1, 13), np.full(12, 3.0)])]
    with_forecast = renderer.render(people(2.0), forecasts=forecast)
    unpaired = renderer.render(None, forecasts=np.array(forecast * 2))
    timed = renderer.render(people(2.0), time=12.5)
    for frame in (with_robot, with_forecast, unpaired, timed):
        assert not np.array_equal(frame, base)
    assert not np.array_equal(with_robot, turned)
    np.testing.assert_array_equal(renderer.render(people(2.0)), base)  # all cleared again
    big = renderer.render(people(2.0), robot=(np.array([5.0, 5.0]), 0.3, 0.8))
    assert not np.array_equal(big, with_robot)
    with_goal = renderer.render(people(2.0), goal=np.array([8.0, 2.0]))
    assert not np.array_equal(with_goal, base)
    np.testing.assert_array_equal(renderer.render(people(2.0)), base)


def test_render_frame_default_size_and_goal(box_room) -> None:
    layout = box_room(extras=True)
    frame = render_frame(layout, people(2.0), robot=(np.array([5.0, 5.0]), 0.0, 0.4), goal=[8, 8])
    assert frame.shape == (1024, 960, 3)


def test_forecasts_with_nan_points_are_drawn(box_room) -> None:
    forecast = np.array([[[3.0, 3.0], [np.nan, np.nan], [4.0, 4.0]]])
    frame = Renderer(box_room(extras=True), SIZE).render(people(2.0), forecasts=forecast)
    assert frame.shape == (SIZE[1], SIZE[0], 3)


def test_renderer_rejects_tiny_sizes(box_room) -> None:
    with pytest.raises(ValueError, match="at least 64"):
        Renderer(box_room(extras=True), (32, 200))
    with pytest.raises(ValueError, match="frame height 192 px leaves no room"):
        Renderer(box_room(extras=True), (320, 192))


def test_action_color_and_frame_size(box_room) -> None:
    assert action_color(WALK) == ACTION_COLORS[WALK]
    assert action_color(NO_ACTION) == NO_ACTION_COLOR
    assert action_color(99) == NO_ACTION_COLOR
    # square map + a legend of 24 rows: 14 actions, "(no label)", 3 station kinds, 7 more
    assert frame_size_for(box_room(extras=True), 960) == (960, 1024)
    wide = Layout("hall", (-9.5, -4.0, 9.5, 4.0), (), ())
    assert frame_size_for(wide, 960) == (960, 528)
    assert frame_size_for(wide, 950, legend_actions=[]) == (944, 480)


# ---------------------------------------------------------------------- replay frames


def test_replay_frames_count_and_motion(box_room) -> None:
    frames = list(
        replay_frames(box_room(extras=True), walker(), start=0.4, duration=1.0, fps=5.0, width=320)
    )
    assert len(frames) == 6  # 0.4 … 1.4 s every 0.2 s
    assert all(f.shape == (368, 320, 3) for f in frames)
    assert not np.array_equal(frames[0], frames[-1])
    clipped = list(
        replay_frames(box_room(extras=True), walker(), start=3.0, duration=10.0, fps=2.5, width=320)
    )
    assert len(clipped) == 3  # stops at the end of the recording (4.0 s)
    still = list(replay_frames(box_room(extras=True), walker(), start=1.0, duration=0.0, width=320))
    assert len(still) == 1


def test_replay_frames_errors(box_room) -> None:
    with pytest.raises(ValueError, match="outside recording 'walker'"):
        list(replay_frames(box_room(extras=True), walker(), start=5.0))
    with pytest.raises(ValueError, match="fps"):
        list(replay_frames(box_room(extras=True), walker(), fps=0.0))
    with pytest.raises(ValueError, match="duration"):
        list(replay_frames(box_room(extras=True), walker(), duration=-1.0))


# ---------------------------------------------------------------------- files


def frames3(layout: Layout) -> list[np.ndarray]:
    return [render_frame(layout, people(x), size=SIZE) for x in (2.0, 3.0, 4.0)]


def test_write_gif_and_png(tmp_path: Path, box_room) -> None:
    frames = frames3(box_room(extras=True))
    gif = write_animation(frames, tmp_path / "a.gif", fps=4.0)
    back = iio.imread(gif)
    assert back.shape == (3, SIZE[1], SIZE[0], 3)
    assert iio.immeta(gif)["duration"] == 250
    png = write_animation(iter(frames), tmp_path / "sub" / "a.png")
    np.testing.assert_array_equal(iio.imread(png)[..., :3], frames[0])


def test_write_mp4(tmp_path: Path, box_room) -> None:
    path = write_animation(frames3(box_room(extras=True)), tmp_path / "a.mp4", fps=5.0)
    reader = imageio_v2.get_reader(path)
    try:
        assert reader.count_frames() == 3
        assert tuple(reader.get_meta_data()["size"]) == SIZE
    finally:
        reader.close()


def test_write_animation_errors(tmp_path: Path, box_room) -> None:
    with pytest.raises(ValueError, match="file type"):
        write_animation(frames3(box_room(extras=True)), tmp_path / "a.avi", fps=5.0)
    with pytest.raises(ValueError, match="no frames"):
        write_animation([], tmp_path / "a.gif", fps=5.0)
    with pytest.raises(ValueError, match="an animation needs a positive fps"):
        write_animation(frames3(box_room(extras=True)), tmp_path / "a.gif")
    with pytest.raises(ValueError, match="fps"):
        write_animation(frames3(box_room(extras=True)), tmp_path / "a.gif", fps=0.0)


# ---------------------------------------------------------------------- CLI


def test_select_recording() -> None:
    a, b = walker(), walker(5)
    object.__setattr__(b, "name", "second")
    assert select_recording([a, b], None) is a
    assert select_recording([a, b], "second") is b
    assert select_recording([a, b], "1") is b
    with pytest.raises(
        DataError, match=r"no recording 'x'; available \(index: name\): 0: walker, 1: second"
    ):
        select_recording([a, b], "x")
    with pytest.raises(DataError, match="no recording '2'"):
        select_recording([a, b], "2")
    with pytest.raises(DataError, match="no recordings"):
        select_recording([], None)


def test_cli_render_gif_json(tmp_path: Path) -> None:
    out = tmp_path / "replay.gif"
    result = CliRunner().invoke(
        app,
        [
            "data",
            "render",
            str(FIXTURE),
            "--out",
            str(out),
            "--recording",
            "0",
            "--duration",
            "1",
            "--fps",
            "2",
            "--width",
            "320",
            "--layout",
            str(layout_path()),
            "--json",
        ],
    )
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout)
    assert summary == {
        "end_s": 1.0,
        "fps": 2.0,
        "frames": 3,
        "out": str(out),
        "recording": "THOR-Magni_120522_SC3A_R1.csv",
        "size": [320, 288],
        "start_s": 0.0,
    }
    assert iio.imread(out).shape == (3, 288, 320, 3)


def test_cli_render_png_with_layout_file(tmp_path: Path) -> None:
    layout = tmp_path / "room.json"
    layout.write_text(
        json.dumps(
            {
                "name": "room",
                "walls": [-5, -5, 5, 5],
                "obstacles": [],
                "stations": [{"name": "goal_1", "kind": "goal", "position": [4, 4]}],
            }
        )
    )
    out = tmp_path / "still.png"
    result = CliRunner().invoke(
        app,
        [
            "data",
            "render",
            str(FIXTURE),
            "--out",
            str(out),
            "--layout",
            str(layout),
            "--start",
            "2",
            "--width",
            "320",
        ],
    )
    assert result.exit_code == 0, result.output
    assert "wrote" in result.stdout
    assert iio.imread(out).shape[:2] == (368, 320)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--recording", "nope"], "no recording 'nope'; available"),
        (["--start", "99"], "outside recording"),
        (["--layout", "missing.yaml"], "layout file not found"),
    ],
)
def test_cli_render_errors(tmp_path: Path, args: list[str], message: str) -> None:
    result = CliRunner().invoke(
        app, ["data", "render", str(FIXTURE), "--out", str(tmp_path / "a.gif"), *args]
    )
    assert result.exit_code == 2
    assert message in result.stderr
    assert "Traceback" not in result.output


def test_cli_render_bad_suffix(tmp_path: Path) -> None:
    result = CliRunner().invoke(
        app, ["data", "render", str(FIXTURE), "--out", str(tmp_path / "a.txt")]
    )
    assert result.exit_code == 2
    assert result.stderr == "error: --out must end in one of .gif, .mp4, .png, got 'a.txt'\n"
