"""Top-down RGB frames of a layout with replayed people, a robot and forecasts.

Frames are ``np.uint8`` arrays (H, W, 3) drawn with matplotlib's Agg canvas (no pyplot
state). A :class:`Renderer` draws the static layout once and updates only the moving
artists per frame; :func:`render_frame` keeps one renderer per (layout, size).
:func:`write_animation` writes ``.gif`` / ``.mp4`` / ``.png`` files with imageio at the
frame rate it is given (the env's ``metadata["render_fps"]`` = 1 / dt for episodes).
Colours and frame geometry are in :mod:`thor_sim.world.render_style`.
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
from matplotlib.patches import Circle, Patch

from thor_sim.data.model import Recording
from thor_sim.data.vocab import ACTIONS
from thor_sim.world.layout import Layout
from thor_sim.world.render_layout import draw_layout
from thor_sim.world.render_style import (
    ACTION_COLORS,
    CONTACT_COLOR,
    FORECAST_COLOR,
    GOAL_COLOR,
    LEFT_PX,
    NO_ACTION_COLOR,
    PLAN_COLOR,
    RIGHT_PX,
    ROBOT_COLOR,
    TICKS_PX,
    TOP_PX,
    action_color,
    frame_size_for,
    legend_entries,
    legend_shape,
    station_style,
)
from thor_sim.world.replay import PeopleState, ReplayWorld

__all__ = [
    "ACTION_COLORS", "DEFAULT_ROBOT_RADIUS", "NO_ACTION_COLOR", "SUFFIXES", "Renderer",
    "RobotDrawing", "action_color", "frame_size_for", "render_frame", "replay_frames",
    "write_animation",
]  # fmt: skip

logger = logging.getLogger(__name__)

RobotDrawing = (
    tuple[np.ndarray | Sequence[float], float] | tuple[np.ndarray | Sequence[float], float, float]
)
"""(position (2,) [m], heading [rad]) or (position, heading, radius [m])."""
DEFAULT_ROBOT_RADIUS: Final[float] = 0.3
"""Drawn robot radius [m] when the robot tuple gives none."""

SUFFIXES: Final[tuple[str, ...]] = (".gif", ".mp4", ".png")
"""File types :func:`write_animation` writes."""

_FORECAST_WIDTH: Final[float] = 2.0  # [pt] solid forecast lines
_LOGGED_WIDTH: Final[float] = 1.2  # [pt] dashed logged futures


def _darker(color: str) -> str:
    """``color`` at 55 % brightness: the logged future stays visible on its forecast."""
    return "#" + "".join(f"{int(int(color[i : i + 2], 16) * 0.55):02x}" for i in (1, 3, 5))


def _polylines(lines: Sequence[np.ndarray] | np.ndarray | None) -> list[np.ndarray]:
    """Each (K, 2) polyline [m] as float arrays (NaN points dropped)."""
    out = []
    for line in lines if lines is not None else ():
        arr = np.asarray(line, dtype=float).reshape(-1, 2)
        out.append(arr[np.all(np.isfinite(arr), axis=1)])
    return out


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
        n_columns, legend_px = legend_shape(legend_entries(layout, actions), width)
        map_px = height - TOP_PX - TICKS_PX - legend_px
        if map_px < 32:
            raise ValueError(f"frame height {height} px leaves no room for the map and legend")
        ax = self._figure.add_axes(
            (
                LEFT_PX / width,
                (legend_px + TICKS_PX) / height,
                (width - LEFT_PX - RIGHT_PX) / width,
                map_px / height,
            )
        )
        self._ax = ax
        draw_layout(ax, layout)
        self._draw_legend(actions, n_columns)
        self._people: PatchCollection | None = None
        (self._trail,) = ax.plot([], [], color=ROBOT_COLOR, linewidth=1.0, alpha=0.6, zorder=3)
        (self._plan,) = ax.plot([], [], color=PLAN_COLOR, linewidth=1.6, linestyle=":", zorder=4)
        self._logged = LineCollection(
            [], linewidths=_LOGGED_WIDTH, linestyles=[(0, (3, 2))], zorder=4.5
        )
        ax.add_collection(self._logged)
        self._forecasts = LineCollection([], linewidths=_FORECAST_WIDTH, zorder=4)
        ax.add_collection(self._forecasts)
        self._robot = Circle((0.0, 0.0), 0.3, facecolor=ROBOT_COLOR, edgecolor="black", zorder=6)
        self._robot.set_visible(False)
        ax.add_patch(self._robot)
        (self._heading,) = ax.plot([], [], color="white", linewidth=2.0, zorder=7)
        (self._goal,) = ax.plot(
            [], [], marker="o", markersize=11, markerfacecolor="none", markeredgecolor=GOAL_COLOR,
            markeredgewidth=2.0, linestyle="none", zorder=6,
        )  # fmt: skip
        (self._goal_cross,) = ax.plot(
            [], [], marker="x", markersize=7, color=GOAL_COLOR, markeredgewidth=2.0,
            linestyle="none", zorder=6,
        )  # fmt: skip
        (self._contacts,) = ax.plot(
            [], [], marker="X", markersize=10, color=CONTACT_COLOR, markeredgecolor="black",
            markeredgewidth=0.6, linestyle="none", zorder=8,
        )  # fmt: skip
        self._time_text = self._figure.text(
            LEFT_PX / width, 1.0 - 3.0 / height, "", ha="left", va="top", fontsize=9
        )
        self._contact_text = self._figure.text(
            1.0 - RIGHT_PX / width, 1.0 - 3.0 / height, "", ha="right", va="top", fontsize=9,
            color=CONTACT_COLOR, fontweight="bold",
        )  # fmt: skip

    def _draw_legend(self, actions: Iterable[int], n_columns: int) -> None:
        handles: list[Patch | Line2D] = [
            Patch(facecolor=action_color(a), edgecolor="black", label=ACTIONS[a]) for a in actions
        ]
        handles.append(Patch(facecolor=NO_ACTION_COLOR, edgecolor="black", label="(no label)"))
        for kind in sorted({s.kind for s in self.layout.stations}):
            marker, color = station_style(kind)
            handles.append(
                Line2D(
                    [], [], marker=marker, color=color, markeredgecolor="black", linestyle="none",
                    markersize=7, label=kind,
                )
            )  # fmt: skip
        handles += [
            Line2D([], [], marker="o", color=ROBOT_COLOR, linestyle="none", markersize=8,
                   label="robot"),
            Line2D([], [], marker="o", markerfacecolor="none", markeredgecolor=GOAL_COLOR,
                   markeredgewidth=2.0, linestyle="none", markersize=8, label="robot goal"),
            Line2D([], [], color=ROBOT_COLOR, linewidth=1.0, alpha=0.6, label="robot trail"),
            Line2D([], [], color=PLAN_COLOR, linewidth=1.6, linestyle=":", label="planned path"),
            Line2D([], [], color="#555555", linewidth=_LOGGED_WIDTH, linestyle=(0, (3, 2)),
                   label="forecast / logged"),
            Line2D([], [], marker="X", color=CONTACT_COLOR, markeredgecolor="black",
                   linestyle="none", markersize=8, label="contact"),
        ]  # fmt: skip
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
        forecast_rows: Sequence[int] | np.ndarray | None = None,
        logged_futures: Sequence[np.ndarray] | np.ndarray | None = None,
        trail: np.ndarray | None = None,
        planned_path: np.ndarray | None = None,
        contacts: np.ndarray | None = None,
        in_contact: bool = False,
    ) -> np.ndarray:
        """One frame (H, W, 3) uint8.

        Arguments:
            people: visible people (circles coloured by current action).
            robot: (position (2,) [m], heading [rad]) or (position, heading, radius [m])
                of the robot, drawn as a circle with a heading line (default radius 0.3 m).
            forecasts: one (K, 2) polyline [m] per forecast person, drawn solid.
            time: shown as text above the map [s].
            goal: the robot's navigation goal (2,) [m], drawn as a ring with a cross.
            forecast_rows: (F,) the person of each forecast, as rows of ``people.index``
                (recording rows): each forecast then starts at its person and takes that
                person's colour; a row not visible is drawn grey. Without it, forecasts
                pair with ``people`` by order when there is one per person.
            logged_futures: (F, K, 2) [m] the logged future of each forecast person,
                drawn dashed in the same colour as its forecast (NaN points skipped).
            trail: (T, 2) [m] the robot's past positions.
            planned_path: (T, 2) [m] world-frame path the policy plans, dotted.
            contacts: (C, 2) [m] where contacts began, flagged with a cross.
            in_contact: a contact began this step: the robot's rim and a "contact" label
                above the map are drawn in the contact colour.
        """
        ax = self._ax
        if self._people is not None:
            self._people.remove()
            self._people = None
        n_people = 0 if people is None else len(people)
        person_colors: list[str] = []
        if n_people:
            assert people is not None
            person_colors = [action_color(int(a)) for a in people.actions]
            patches = [
                Circle((float(x), float(y)), self.person_radius) for x, y in people.positions
            ]
            self._people = PatchCollection(
                patches, facecolors=person_colors, edgecolors="black", linewidths=0.6, zorder=5
            )
            ax.add_collection(self._people)
        lines, futures = _polylines(forecasts), _polylines(logged_futures)
        if logged_futures is not None and len(futures) != len(lines):
            raise ValueError(f"{len(futures)} logged futures for {len(lines)} forecasts")
        owners = self._forecast_owners(people, len(lines), forecast_rows)
        colors = [FORECAST_COLOR if i < 0 else person_colors[i] for i in owners]
        if people is not None:
            starts = [None if i < 0 else people.positions[i] for i in owners]
            lines = [
                ln if p is None else np.vstack([p, ln]) for p, ln in zip(starts, lines, strict=True)
            ]
            futures = [
                f if p is None else np.vstack([p, f]) for p, f in zip(starts, futures, strict=False)
            ]
        self._forecasts.set_segments(lines)
        self._forecasts.set_colors(colors or [FORECAST_COLOR])
        self._logged.set_segments(futures)
        self._logged.set_colors([_darker(c) for c in colors] or [FORECAST_COLOR])
        self._set_line(self._trail, trail)
        self._set_line(self._plan, planned_path)
        self._set_line(self._contacts, contacts)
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
            self._robot.set_edgecolor(CONTACT_COLOR if in_contact else "black")
            self._robot.set_linewidth(3.0 if in_contact else 1.0)
            tip = (x + robot_radius * np.cos(heading), y + robot_radius * np.sin(heading))
            self._heading.set_data([x, tip[0]], [y, tip[1]])
        self._contact_text.set_text("contact" if in_contact else "")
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
        return np.asarray(self._canvas.buffer_rgba())[..., :3].copy()

    @staticmethod
    def _forecast_owners(
        people: PeopleState | None, n: int, rows: Sequence[int] | np.ndarray | None
    ) -> list[int]:
        """Per forecast, the position in ``people`` of its person, or -1 (unmatched)."""
        if rows is None:
            paired = people is not None and n == len(people)
            return list(range(n)) if paired else [-1] * n
        rows = [int(r) for r in np.asarray(rows).reshape(-1)]
        if len(rows) != n:
            raise ValueError(f"{len(rows)} forecast rows for {n} forecasts")
        where = {} if people is None else {int(r): i for i, r in enumerate(people.index)}
        return [where.get(r, -1) for r in rows]

    @staticmethod
    def _set_line(artist: Line2D, points: np.ndarray | None) -> None:
        if points is None or len(points) == 0:
            artist.set_data([], [])
            return
        arr = np.asarray(points, dtype=float).reshape(-1, 2)
        artist.set_data(arr[:, 0], arr[:, 1])


_RENDERERS: dict[tuple[int, tuple[int, int]], tuple[Layout, Renderer]] = {}


def render_frame(
    layout: Layout,
    people_state: PeopleState | None,
    robot: RobotDrawing | None = None,
    forecasts: Sequence[np.ndarray] | np.ndarray | None = None,
    time: float | None = None,
    size: tuple[int, int] | None = None,
    **overlays: object,
) -> np.ndarray:
    """One top-down frame (H, W, 3) uint8; see :meth:`Renderer.render` (``overlays`` are
    its keyword arguments: goal, forecast_rows, logged_futures, trail, planned_path, …).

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
    return cached[1].render(people_state, robot, forecasts, time, **overlays)  # type: ignore[arg-type]


def write_animation(
    frames: Iterable[np.ndarray], path: str | Path, *, fps: float | None = None
) -> Path:
    """Write frames (each (H, W, 3) uint8) to ``path``: ``.gif`` or ``.mp4`` animation
    playing ``fps`` frames per second of real time (for episodes the env's
    ``metadata["render_fps"]``), or ``.png`` (the first frame). GIF frame durations are
    whole centiseconds (``1000 / fps`` ms rounded to 10 ms). Returns the path; raises
    ValueError for another suffix, no frames, or an animation without ``fps > 0``."""
    import imageio.v2 as imageio_v2
    import imageio.v3 as iio

    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in SUFFIXES:
        raise ValueError(f"cannot write {path}: the file type must be one of {list(SUFFIXES)}")
    if suffix != ".png" and (fps is None or not fps > 0):
        raise ValueError(f"an animation needs a positive fps (frames per second), got {fps}")
    iterator = iter(frames)
    first = next(iterator, None)
    if first is None:
        raise ValueError(f"no frames to write to {path}")
    path.parent.mkdir(parents=True, exist_ok=True)
    if suffix == ".png":
        iio.imwrite(path, first)
    elif suffix == ".gif":
        iio.imwrite(path, np.stack([first, *iterator]), duration=10 * round(100.0 / fps), loop=0)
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
