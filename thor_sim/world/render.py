"""Top-down RGB frames of a layout with replayed people, a robot and forecasts.

Frames are ``np.uint8`` arrays (H, W, 3) drawn with matplotlib's Agg canvas (no pyplot
state). A :class:`Renderer` draws the static layout once and updates only the moving
artists per frame; :func:`render_frame` keeps one renderer per (layout, size, legend).
A person's colour says who it is (by recording row, with a short id beside them), the
marker on them what they do (their action); each forecast starts at its person in that
colour, the logged future dashed beside it. Axes are in metres; the title line names
what the caller gives (predictor, policy, seed, time, outcome).
:func:`write_animation` writes ``.gif`` / ``.mp4`` / ``.png`` files with imageio at the
frame rate it is given (the env's ``metadata["render_fps"]`` = 1 / dt for episodes).
Colours and frame geometry are in :mod:`thor_sim.world.render_style`.
"""

from __future__ import annotations

import logging
from collections.abc import Iterator, Sequence
from typing import Final

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle

from thor_sim.data.model import Recording
from thor_sim.data.vocab import ACTIONS
from thor_sim.world.layout import Layout
from thor_sim.world.render_animation import SUFFIXES, write_animation
from thor_sim.world.render_layout import draw_layout
from thor_sim.world.render_legend import (
    FORECAST_WIDTH,
    LOGGED_DASHES,
    LOGGED_WIDTH,
    draw_legend,
)
from thor_sim.world.render_people import PeopleArtists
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
    legend_actions_of,
    legend_entries,
    legend_shape,
    path_to_goal,
    person_color,
)
from thor_sim.world.replay import PeopleState, ReplayWorld

__all__ = [
    "ACTION_COLORS",
    "DEFAULT_ROBOT_RADIUS",
    "NO_ACTION_COLOR",
    "SUFFIXES",
    "Renderer",
    "RobotDrawing",
    "action_color",
    "frame_size_for",
    "person_color",
    "render_frame",
    "replay_frames",
    "write_animation",
]

logger = logging.getLogger(__name__)

RobotDrawing = (
    tuple[np.ndarray | Sequence[float], float] | tuple[np.ndarray | Sequence[float], float, float]
)
"""(position (2,) [m], heading [rad]) or (position, heading, radius [m])."""
DEFAULT_ROBOT_RADIUS: Final[float] = 0.3
"""Drawn robot radius [m] when the robot tuple gives none."""
_ALL_ACTIONS: Final[tuple[int, ...]] = (*range(len(ACTIONS)), -1)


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
        legend_actions: action indices the legend makes room for, -1 for "(no label)"
            (default: all of ``ACTIONS`` and -1; callers pass the actions that can occur,
            :func:`~thor_sim.world.render_style.legend_actions_of`). Each frame's legend
            lists those of them its people do, in this order.
        scene: list the robot's entries (robot, goal, trail, plan, forecast, logged
            future, contact); False for a replay without a robot.
    """

    def __init__(
        self,
        layout: Layout,
        size: tuple[int, int] = (960, 480),
        *,
        person_radius: float = 0.27,
        legend_actions: Sequence[int] | None = None,
        scene: bool = True,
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
        actions = list(_ALL_ACTIONS if legend_actions is None else legend_actions)
        self.legend_actions = tuple(int(a) for a in actions)
        self.scene = bool(scene)
        n_columns, legend_px = legend_shape(legend_entries(layout, actions, scene), width)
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
        ax.set_xlabel("x [m]", fontsize=7, labelpad=1)
        ax.set_ylabel("y [m]", fontsize=7, labelpad=1)
        self._n_columns = n_columns
        self.legend = draw_legend(self._figure, layout, [], n_columns, self.scene)
        self._legend_shown: tuple[int, ...] = ()
        self.people = PeopleArtists(ax, self.person_radius)
        (self._trail,) = ax.plot([], [], color=ROBOT_COLOR, linewidth=1.0, alpha=0.6, zorder=3)
        (self._plan,) = ax.plot([], [], color=PLAN_COLOR, linewidth=1.6, linestyle=":", zorder=4)
        self._logged = LineCollection(
            [], linewidths=LOGGED_WIDTH, linestyles=[LOGGED_DASHES], zorder=4.5
        )
        ax.add_collection(self._logged)
        self._forecasts = LineCollection([], linewidths=FORECAST_WIDTH, zorder=4)
        ax.add_collection(self._forecasts)
        self._robot = Circle((0.0, 0.0), 0.3, facecolor=ROBOT_COLOR, edgecolor="black", zorder=6)
        self._robot.set_visible(False)
        ax.add_patch(self._robot)
        (self._heading,) = ax.plot([], [], color="white", linewidth=2.0, zorder=7)
        (self._goal,) = ax.plot(
            [],
            [],
            marker="o",
            markersize=11,
            markerfacecolor="none",
            markeredgecolor=GOAL_COLOR,
            markeredgewidth=2.0,
            linestyle="none",
            zorder=6,
        )
        (self._goal_cross,) = ax.plot(
            [],
            [],
            marker="x",
            markersize=7,
            color=GOAL_COLOR,
            markeredgewidth=2.0,
            linestyle="none",
            zorder=6,
        )
        (self._contacts,) = ax.plot(
            [],
            [],
            marker="X",
            markersize=10,
            color=CONTACT_COLOR,
            markeredgecolor="black",
            markeredgewidth=0.6,
            linestyle="none",
            zorder=8,
        )
        self.title = self._figure.text(
            LEFT_PX / width, 1.0 - 3.0 / height, "", ha="left", va="top", fontsize=9
        )
        self._contact_text = self._figure.text(
            1.0 - RIGHT_PX / width,
            1.0 - 3.0 / height,
            "",
            ha="right",
            va="top",
            fontsize=9,
            color=CONTACT_COLOR,
            fontweight="bold",
        )

    def render(
        self,
        people: PeopleState | None = None,
        robot: RobotDrawing | None = None,
        forecasts: Sequence[np.ndarray] | np.ndarray | None = None,
        time: float | None = None,
        *,
        title: str | None = None,
        goal: np.ndarray | Sequence[float] | None = None,
        goal_radius: float | None = None,
        forecast_rows: Sequence[int] | np.ndarray | None = None,
        logged_futures: Sequence[np.ndarray] | np.ndarray | None = None,
        trail: np.ndarray | None = None,
        planned_path: np.ndarray | None = None,
        contacts: np.ndarray | None = None,
        in_contact: bool = False,
    ) -> np.ndarray:
        """One frame (H, W, 3) uint8.

        Arguments:
            people: visible people: a disc in the colour of their recording row
                (:func:`~thor_sim.world.render_style.person_color`) with their action's
                marker on it and their short id beside it.
            robot: (position (2,) [m], heading [rad]) or (position, heading, radius [m])
                of the robot, drawn as a circle with a heading line (default radius 0.3 m).
            forecasts: one (K, 2) polyline [m] per forecast person, drawn solid.
            time: [s]; shown as "t = … s" above the map when there is no ``title``.
            title: the line above the map (e.g. predictor, policy, seed, time, outcome).
            goal: the robot's navigation goal (2,) [m], drawn as a ring with a cross.
            goal_radius: [m] with ``goal``: the planned path is drawn up to where it first
                comes this close to the goal, then to the goal (see
                :func:`~thor_sim.world.render_style.path_to_goal`).
            forecast_rows: (F,) the person of each forecast, as rows of ``people.index``
                (recording rows): each forecast then starts at its person and takes that
                person's colour; a row not visible is drawn grey. Without it, forecasts
                pair with ``people`` by order when there is one per person.
            logged_futures: (F, K, 2) [m] the logged future of each forecast person,
                drawn dashed in a darker shade of its forecast's colour (NaN points skipped).
            trail: (T, 2) [m] the robot's past positions.
            planned_path: (T, 2) [m] world-frame path the policy plans, dotted.
            contacts: (C, 2) [m] where contacts began, flagged with a cross.
            in_contact: a contact began this step: the robot's rim and a "contact" label
                above the map are drawn in the contact colour.
        """
        person_colors = self.people.draw(people)
        self._update_legend(people)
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
        if planned_path is not None and goal is not None and goal_radius is not None:
            planned_path = path_to_goal(planned_path, goal, float(goal_radius))
        self._set_line(self._plan, planned_path)
        self._set_line(self._contacts, contacts)
        self._draw_robot(robot, in_contact)
        self._contact_text.set_text("contact" if in_contact else "")
        if goal is None:
            self._goal.set_data([], [])
            self._goal_cross.set_data([], [])
        else:
            gx, gy = [float(goal[0])], [float(goal[1])]
            self._goal.set_data(gx, gy)
            self._goal_cross.set_data(gx, gy)
        if title is None:
            title = "" if time is None else f"t = {time:7.1f} s"
        self.title.set_text(title)
        self.title.set_visible(bool(title))
        self._canvas.draw()
        return np.asarray(self._canvas.buffer_rgba())[..., :3].copy()

    def _update_legend(self, people: PeopleState | None) -> None:
        """The legend's actions: those of :attr:`legend_actions` that ``people`` do."""
        present = set() if people is None else {int(a) for a in people.actions}
        known = set(range(len(ACTIONS)))
        shown = tuple(a for a in self.legend_actions if a in present or (a < 0 and present - known))
        if shown != self._legend_shown:
            self.legend.remove()
            self.legend = draw_legend(self._figure, self.layout, shown, self._n_columns, self.scene)
            self._legend_shown = shown

    def _draw_robot(self, robot: RobotDrawing | None, in_contact: bool) -> None:
        if robot is None:
            self._robot.set_visible(False)
            self._heading.set_data([], [])
            return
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


_RENDERERS: dict[tuple[int, tuple[int, int], tuple[int, ...]], tuple[Layout, Renderer]] = {}


def render_frame(
    layout: Layout,
    people_state: PeopleState | None,
    robot: RobotDrawing | None = None,
    forecasts: Sequence[np.ndarray] | np.ndarray | None = None,
    time: float | None = None,
    size: tuple[int, int] | None = None,
    *,
    legend_actions: Sequence[int] | None = None,
    **overlays: object,
) -> np.ndarray:
    """One top-down frame (H, W, 3) uint8; see :meth:`Renderer.render` (``overlays`` are
    its keyword arguments: title, goal, forecast_rows, logged_futures, trail, …).

    ``size`` (W, H) [px] defaults to :func:`frame_size_for` the layout and legend;
    ``legend_actions`` as for :class:`Renderer`. Reuses one :class:`Renderer` per
    (layout, size, legend) for speed.
    """
    legend = tuple(int(a) for a in (_ALL_ACTIONS if legend_actions is None else legend_actions))
    size = frame_size_for(layout, legend_actions=legend) if size is None else size
    key = (id(layout), (int(size[0]), int(size[1])), legend)
    cached = _RENDERERS.get(key)
    if cached is None or cached[0] is not layout:
        if len(_RENDERERS) >= 8:
            _RENDERERS.clear()
        cached = (layout, Renderer(layout, size, legend_actions=legend))
        _RENDERERS[key] = cached
    return cached[1].render(people_state, robot, forecasts, time, **overlays)  # type: ignore[arg-type]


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
    the recording; ``duration == 0`` gives one frame. The legend has room for the actions
    that occur in the recording ("(no label)" if a sample has none) and lists those of
    each frame's people (no robot entries); the frame height follows from ``width`` [px] by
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
    legend = legend_actions_of(np.unique(recording.actions[recording.valid]))
    size = frame_size_for(layout, width, legend_actions=legend, scene=False)
    renderer = Renderer(layout, size, legend_actions=legend, scene=False)
    world = ReplayWorld(layout, recording, physics_dt=physics_dt)
    world.reset(t_first)
    for i in range(n_frames):
        if i:
            world.advance(1.0 / fps)
        t = world.time - float(recording.times[0])
        yield renderer.render(world.people_state(), title=f"{recording.name} · t = {t:.1f} s")
