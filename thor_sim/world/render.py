"""Top-down RGB frames of a layout with replayed people, a robot and forecasts.

Frames are ``np.uint8`` arrays (H, W, 3) drawn with matplotlib's Agg canvas (no pyplot
state). A :class:`Renderer` draws the static layout once and updates only the moving
artists per frame; :func:`render_frame` keeps one renderer per (layout, size).
:func:`write_animation` writes ``.gif`` / ``.mp4`` / ``.png`` files with imageio.
"""

from __future__ import annotations

import logging
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import Final

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection, PatchCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Patch, Polygon, Rectangle

from thor_sim.data.model import Recording
from thor_sim.data.vocab import ACTIONS
from thor_sim.world.layout import Layout
from thor_sim.world.replay import PeopleState, ReplayWorld

logger = logging.getLogger(__name__)

_TAB20: Final[tuple[str, ...]] = (
    "#1f77b4", "#aec7e8", "#ff7f0e", "#ffbb78", "#2ca02c", "#98df8a", "#d62728",
    "#ff9896", "#9467bd", "#c5b0d5", "#8c564b", "#c49c94", "#e377c2", "#f7b6d2",
)  # fmt: skip
ACTION_COLORS: Final[tuple[str, ...]] = _TAB20[: len(ACTIONS)]
"""Face colour of a person per action index (``ACTIONS`` order)."""
NO_ACTION_COLOR: Final[str] = "#9e9e9e"
"""Face colour of a person without an action label."""

_STATION_MARKERS: Final[dict[str, str]] = {
    "source": "^",
    "target": "v",
    "goal": "*",
    "card": "D",
    "hri": "h",
    "start": "P",
    "park": "X",
}
_STATION_COLORS: Final[dict[str, str]] = {
    "box": "#a6611a",
    "bucket": "#2166ac",
    "bin": "#01665e",
    "lo": "#762a83",
    "goal": "#f1c232",
    "card": "#ffffff",
    "hri": "#d9d9d9",
}
_ROBOT_COLOR: Final[str] = "#222222"
_GOAL_COLOR: Final[str] = "#e31a1c"
DEFAULT_ROBOT_RADIUS: Final[float] = 0.3
"""Drawn robot radius [m] when the robot tuple gives none."""

RobotDrawing = (
    tuple[np.ndarray | Sequence[float], float] | tuple[np.ndarray | Sequence[float], float, float]
)
"""(position (2,) [m], heading [rad]) or (position, heading, radius [m])."""
_FORECAST_COLOR: Final[str] = "#444444"

_TOP_PX: Final[int] = 20  # time text above the map
_TICKS_PX: Final[int] = 22  # tick labels below the map
_LEFT_PX: Final[int] = 34
_RIGHT_PX: Final[int] = 8
_LEGEND_COLUMN_PX: Final[int] = 130
_LEGEND_ROW_PX: Final[int] = 14

SUFFIXES: Final[tuple[str, ...]] = (".gif", ".mp4", ".png")
"""File types :func:`write_animation` writes."""


def _station_style(kind: str) -> tuple[str, str]:
    """(marker, colour) of a station kind: marker by role (``*_source`` ^, ``*_target`` v,
    goal *, card ◆, …), colour by carried object (box, bucket, bin, lo)."""
    family, _, role = kind.rpartition("_")
    marker = _STATION_MARKERS.get(role or kind, _STATION_MARKERS.get(kind, "o"))
    color = _STATION_COLORS.get(family or kind, _STATION_COLORS.get(kind, "#555555"))
    return marker, color


def action_color(action: int) -> str:
    """Colour of a global action index (``NO_ACTION`` and unknown indices give grey)."""
    return ACTION_COLORS[action] if 0 <= action < len(ACTION_COLORS) else NO_ACTION_COLOR


class Renderer:
    """Draws frames of one layout at a fixed size.

    Arguments:
        layout: the static scene (walls, obstacles, stations, areas).
        size: (W, H) of the frames [px].
        person_radius: drawn radius of a person [m].
        legend_actions: action indices listed in the legend (default: all of ``ACTIONS``).
    """

    def __init__(
        self,
        layout: Layout,
        size: tuple[int, int] = (960, 480),
        *,
        person_radius: float = 0.27,
        legend_actions: Sequence[int] | None = None,
    ) -> None:
        width, height = int(size[0]), int(size[1])
        if width < 64 or height < 64:
            raise ValueError(f"frame size must be at least 64 × 64 px, got {width} × {height}")
        self.layout = layout
        self.size = (width, height)
        self.person_radius = float(person_radius)
        dpi = 100
        self._figure = Figure(figsize=(width / dpi, height / dpi), dpi=dpi, facecolor="white")
        self._canvas = FigureCanvasAgg(self._figure)
        actions = list(range(len(ACTIONS))) if legend_actions is None else list(legend_actions)
        n_columns, legend_px = _legend_shape(_legend_entries(layout, actions), width)
        map_px = height - _TOP_PX - _TICKS_PX - legend_px
        if map_px < 32:
            raise ValueError(f"frame height {height} px leaves no room for the map and legend")
        ax = self._figure.add_axes(
            (
                _LEFT_PX / width,
                (legend_px + _TICKS_PX) / height,
                (width - _LEFT_PX - _RIGHT_PX) / width,
                map_px / height,
            )
        )
        self._ax = ax
        self._draw_static(layout)
        self._draw_legend(actions, n_columns)
        self._people: PatchCollection | None = None
        self._forecasts = LineCollection([], linewidths=1.2, alpha=0.85, zorder=4)
        ax.add_collection(self._forecasts)
        self._robot = Circle((0.0, 0.0), 0.3, facecolor=_ROBOT_COLOR, edgecolor="black", zorder=6)
        self._robot.set_visible(False)
        ax.add_patch(self._robot)
        (self._heading,) = ax.plot([], [], color="white", linewidth=2.0, zorder=7)
        (self._goal,) = ax.plot(
            [], [], marker="o", markersize=11, markerfacecolor="none", markeredgecolor=_GOAL_COLOR,
            markeredgewidth=2.0, linestyle="none", zorder=6,
        )  # fmt: skip
        (self._goal_cross,) = ax.plot(
            [], [], marker="x", markersize=7, color=_GOAL_COLOR, markeredgewidth=2.0,
            linestyle="none", zorder=6,
        )  # fmt: skip
        self._time_text = ax.text(
            0.0, 1.01, "", transform=ax.transAxes, ha="left", va="bottom", fontsize=9
        )

    def _draw_static(self, layout: Layout) -> None:
        ax = self._ax
        xmin, ymin, xmax, ymax = layout.bounds
        margin = 0.3
        ax.set_xlim(xmin - margin, xmax + margin)
        ax.set_ylim(ymin - margin, ymax + margin)
        ax.set_aspect("equal", adjustable="box")
        ax.tick_params(labelsize=7)
        ax.set_facecolor("#f7f7f2")
        ax.add_patch(
            Rectangle(
                (xmin, ymin), xmax - xmin, ymax - ymin, fill=False, edgecolor="black", linewidth=2.5
            )
        )
        for area in layout.areas:
            x0, y0, x1, y1 = area.bounds
            ax.add_patch(
                Rectangle(
                    (x0, y0), x1 - x0, y1 - y0, fill=False, edgecolor="#777777", linestyle="--",
                    linewidth=1.0,
                )
            )  # fmt: skip
            ax.text(x0, y1, area.name, fontsize=6, color="#555555", ha="left", va="bottom")
        for obstacle in layout.obstacles:
            ax.add_patch(
                Polygon(
                    np.asarray(obstacle.polygon), closed=True, facecolor="#8d8d8d",
                    edgecolor="#3a3a3a", linewidth=1.0, zorder=2,
                )
            )  # fmt: skip
        for station in layout.stations:
            marker, color = _station_style(station.kind)
            x, y = np.asarray(station.position, dtype=float)
            ax.plot(
                [x], [y], marker=marker, color=color, markersize=9, markeredgecolor="black",
                markeredgewidth=0.5, linestyle="none", zorder=3,
            )  # fmt: skip

    def _draw_legend(self, actions: Iterable[int], n_columns: int) -> None:
        handles = [
            Patch(facecolor=action_color(a), edgecolor="black", label=ACTIONS[a]) for a in actions
        ]
        handles.append(Patch(facecolor=NO_ACTION_COLOR, edgecolor="black", label="(no label)"))
        kinds = sorted({s.kind for s in self.layout.stations})
        for kind in kinds:
            marker, color = _station_style(kind)
            handles.append(
                Line2D(
                    [], [], marker=marker, color=color, markeredgecolor="black", linestyle="none",
                    markersize=7, label=kind,
                )
            )  # fmt: skip
        handles.append(
            Line2D([], [], marker="o", color=_ROBOT_COLOR, linestyle="none", markersize=8,
                   label="robot")
        )  # fmt: skip
        handles.append(
            Line2D([], [], marker="o", markerfacecolor="none", markeredgecolor=_GOAL_COLOR,
                   markeredgewidth=2.0, linestyle="none", markersize=8, label="robot goal")
        )  # fmt: skip
        self._figure.legend(
            handles=handles, loc="lower center", bbox_to_anchor=(0.5, 0.0), ncol=n_columns,
            fontsize=7, frameon=False, handlelength=1.2, borderaxespad=0.3, columnspacing=0.8,
        )  # fmt: skip

    def render(
        self,
        people: PeopleState | None = None,
        robot: RobotDrawing | None = None,
        forecasts: Sequence[np.ndarray] | np.ndarray | None = None,
        time: float | None = None,
        *,
        goal: np.ndarray | Sequence[float] | None = None,
    ) -> np.ndarray:
        """One frame (H, W, 3) uint8.

        Arguments:
            people: visible people (circles coloured by current action).
            robot: (position (2,) [m], heading [rad]) or (position, heading, radius [m])
                of the robot, drawn as a circle with a heading line (default radius 0.3 m).
            forecasts: one (K, 2) polyline [m] per person; when there is one per person in
                ``people`` each starts at that person and takes its colour.
            time: shown as text above the map [s].
            goal: the robot's navigation goal (2,) [m], drawn as a ring with a cross.
        """
        ax = self._ax
        if self._people is not None:
            self._people.remove()
            self._people = None
        n_people = 0 if people is None else len(people)
        if n_people:
            assert people is not None
            colors = [action_color(int(a)) for a in people.actions]
            patches = [
                Circle((float(x), float(y)), self.person_radius) for x, y in people.positions
            ]
            self._people = PatchCollection(
                patches, facecolors=colors, edgecolors="black", linewidths=0.6, zorder=5
            )
            ax.add_collection(self._people)
        segments: list[np.ndarray] = []
        seg_colors: list[str] = []
        if forecasts is not None:
            paired = people is not None and len(forecasts) == n_people
            for i, forecast in enumerate(forecasts):
                line = np.asarray(forecast, dtype=float).reshape(-1, 2)
                if paired:
                    assert people is not None
                    line = np.vstack([people.positions[i], line])
                    seg_colors.append(action_color(int(people.actions[i])))
                else:
                    seg_colors.append(_FORECAST_COLOR)
                segments.append(line[np.all(np.isfinite(line), axis=1)])
        self._forecasts.set_segments(segments)
        self._forecasts.set_colors(seg_colors or [_FORECAST_COLOR])
        if robot is None:
            self._robot.set_visible(False)
            self._heading.set_data([], [])
        else:
            position, heading = robot[0], float(robot[1])
            robot_radius = float(robot[2]) if len(robot) > 2 else DEFAULT_ROBOT_RADIUS
            x, y = float(position[0]), float(position[1])
            self._robot.set_center((x, y))
            self._robot.set_radius(float(robot_radius))
            self._robot.set_visible(True)
            tip = (x + robot_radius * np.cos(heading), y + robot_radius * np.sin(heading))
            self._heading.set_data([x, tip[0]], [y, tip[1]])
        if goal is None:
            self._goal.set_data([], [])
            self._goal_cross.set_data([], [])
        else:
            gx, gy = [float(goal[0])], [float(goal[1])]
            self._goal.set_data(gx, gy)
            self._goal_cross.set_data(gx, gy)
        self._time_text.set_text("" if time is None else f"t = {time:7.1f} s")
        self._time_text.set_visible(time is not None)
        self._canvas.draw()
        frame = np.asarray(self._canvas.buffer_rgba())[..., :3].copy()
        return frame


_RENDERERS: dict[tuple[int, tuple[int, int]], tuple[Layout, Renderer]] = {}


def _legend_entries(layout: Layout, actions: Sequence[int]) -> int:
    """Legend rows: the actions, "(no label)", each station kind, robot and robot goal."""
    return len(actions) + 1 + len({s.kind for s in layout.stations}) + 2


def _legend_shape(n_entries: int, width: int) -> tuple[int, int]:
    """(columns, height [px]) of a legend of ``n_entries`` below a map ``width`` px wide."""
    n_columns = max(1, (width - 16) // _LEGEND_COLUMN_PX)
    rows = -(-n_entries // n_columns)
    return n_columns, rows * _LEGEND_ROW_PX + 8


def frame_size_for(
    layout: Layout, width: int = 960, legend_actions: Sequence[int] | None = None
) -> tuple[int, int]:
    """A (W, H) [px] frame size, both multiples of 16, that fits ``layout``'s aspect ratio
    and the legend (all actions unless ``legend_actions`` is given) below the map."""
    width = 16 * max(4, round(width / 16))
    xmin, ymin, xmax, ymax = layout.bounds
    aspect = (xmax - xmin + 0.6) / (ymax - ymin + 0.6)
    actions = range(len(ACTIONS)) if legend_actions is None else legend_actions
    _, legend_px = _legend_shape(_legend_entries(layout, list(actions)), width)
    height = (width - _LEFT_PX - _RIGHT_PX) / aspect + _TOP_PX + _TICKS_PX + legend_px
    return width, 16 * max(4, -(-int(np.ceil(height)) // 16))


def render_frame(
    layout: Layout,
    people_state: PeopleState | None,
    robot: RobotDrawing | None = None,
    forecasts: Sequence[np.ndarray] | np.ndarray | None = None,
    time: float | None = None,
    size: tuple[int, int] | None = None,
    *,
    goal: np.ndarray | Sequence[float] | None = None,
) -> np.ndarray:
    """One top-down frame (H, W, 3) uint8; see :meth:`Renderer.render`.

    ``size`` (W, H) [px] defaults to :func:`frame_size_for` the layout. Reuses one
    :class:`Renderer` per (layout, size) for speed.
    """
    size = frame_size_for(layout) if size is None else size
    key = (id(layout), (int(size[0]), int(size[1])))
    cached = _RENDERERS.get(key)
    if cached is None or cached[0] is not layout:
        if len(_RENDERERS) >= 8:
            _RENDERERS.clear()
        cached = (layout, Renderer(layout, size))
        _RENDERERS[key] = cached
    return cached[1].render(people_state, robot, forecasts, time, goal=goal)


def write_animation(frames: Iterable[np.ndarray], path: str | Path, fps: float = 5.0) -> Path:
    """Write frames (each (H, W, 3) uint8) to ``path``: ``.gif`` or ``.mp4`` animation, or
    ``.png`` (the first frame). Returns the path. Raises ValueError for another suffix or
    no frames."""
    import imageio.v2 as imageio_v2
    import imageio.v3 as iio

    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in SUFFIXES:
        raise ValueError(f"cannot write {path}: the file type must be one of {list(SUFFIXES)}")
    if not fps > 0:
        raise ValueError(f"fps must be positive, got {fps}")
    iterator = iter(frames)
    first = next(iterator, None)
    if first is None:
        raise ValueError(f"no frames to write to {path}")
    path.parent.mkdir(parents=True, exist_ok=True)
    if suffix == ".png":
        iio.imwrite(path, first)
    elif suffix == ".gif":
        iio.imwrite(path, np.stack([first, *iterator]), duration=1000.0 / fps, loop=0)
    else:
        writer = imageio_v2.get_writer(path, fps=fps, codec="libx264", macro_block_size=16)
        try:
            writer.append_data(first)
            for frame in iterator:
                writer.append_data(frame)
        finally:
            writer.close()
    logger.info("wrote %s", path)
    return path


def replay_frames(
    layout: Layout,
    recording: Recording,
    *,
    start: float = 0.0,
    duration: float = 20.0,
    fps: float = 5.0,
    width: int = 960,
    physics_dt: float = 0.1,
) -> Iterator[np.ndarray]:
    """Frames (H, W, 3) uint8 of a recording replayed in a :class:`ReplayWorld`.

    Frames are ``1 / fps`` [s] of recording time apart (real-time playback at ``fps``),
    from ``start`` [s after the first sample] for ``duration`` [s], stopping at the end of
    the recording; ``duration == 0`` gives one frame. The legend lists the actions that
    occur in the recording; the frame height follows from ``width`` [px] by
    :func:`frame_size_for`.
    """
    if not fps > 0:
        raise ValueError(f"fps must be positive, got {fps}")
    if duration < 0:
        raise ValueError(f"duration must be non-negative, got {duration} s")
    if not 0.0 <= start <= recording.duration:
        raise ValueError(
            f"start {start} s is outside recording {recording.name!r} (0 … {recording.duration:.1f} s)"
        )
    t_first = float(recording.times[0]) + start
    duration = min(duration, recording.duration - start)
    n_frames = int(np.floor(duration * fps + 1e-9)) + 1
    present = np.unique(recording.actions[recording.valid])
    legend = [int(a) for a in present if 0 <= a < len(ACTIONS)]
    size = frame_size_for(layout, width, legend_actions=legend)
    renderer = Renderer(layout, size, legend_actions=legend)
    world = ReplayWorld(layout, recording, physics_dt=physics_dt)
    world.reset(t_first)
    for i in range(n_frames):
        if i:
            world.advance(1.0 / fps)
        yield renderer.render(world.people_state(), time=world.time - float(recording.times[0]))
