"""The robot's observation: its schema (names, logical shapes, bounds), space and builder.

The single source of truth for the observation layout: the env builds its Dict space and
its observations from :class:`ObservationSchema`, and policies restore logical shapes
with :func:`structured_observation` / :data:`PER_PERSON_SHAPES`. Every entry is a 1-D
float32 Box holding a C-order flattened array of the logical shape (SB3 treats 3-D boxes
as images and warns on 2-D ones). Robot frame: x forward, y left.

- ``robot`` (5,): goal (x, y) [m], robot velocity (x, y) [m/s], turn rate [rad/s].
- ``people_position`` (K, 2) [m], ``people_velocity`` (K, 2) [m/s] of the K nearest
  visible people, nearest first; ``people_class`` (K, 7) and ``people_action`` (K, 14)
  one-hot (all zeros when unlabelled); ``people_mask`` (K,) 1 where a person is present;
  ``people_interpolated`` (K,) 1 where that person's position is filled in a short tracking
  gap (``gap_fill``: interpolated, not recorded; no action label there).
- ``forecast`` (K, 12, 2) [m] forecast positions; ``forecast_mask`` (K,) 1 where a
  trajectory forecast exists; ``forecast_action_probs`` (K, 12, 14) over the 14 actions,
  zeros when the predictor forecasts no actions (an action-only predictor fills them,
  with ``forecast`` and ``forecast_mask`` 0).
- ``ranges`` (R,) [m]: distances to static obstacles, angle ``2πi/R`` from the heading.
- ``pose`` (3,): the robot's *world-frame* pose: x [m], y [m], heading [rad] wrapped to
  [-π, π) (the only world-frame entry: a robot knows where it is on its map, so planners
  given the layout can use it). The box is ±``POSE_BOUND`` for all three.

Entries added after policies were trained on the schema (:data:`ADDITIVE_ENTRIES`) may be
missing from a loaded policy's observation: the policy reads its own entries.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from operator import itemgetter
from typing import Final, NamedTuple

import numpy as np
from gymnasium import spaces

from envs.observation_kernels import fill, observe_step
from predictors import Forecast
from thor_sim.data.model import PREDICTION_LENGTH
from thor_sim.data.vocab import ACTIONS, AGENT_CLASSES
from thor_sim.world.geometry import RayCaster
from thor_sim.world.index import GridTables, people_array

POSITION_BOUND: Final[float] = 50.0  # [m] observation bound on relative positions
VELOCITY_BOUND: Final[float] = 10.0  # [m/s] observation bound on velocities
POSE_BOUND: Final[float] = 1000.0  # [m] observation bound on the world-frame robot pose
N_ACTIONS: Final[int] = len(ACTIONS)
N_CLASSES: Final[int] = len(AGENT_CLASSES)
_PI, _TAU, _cos, _sin = math.pi, 2 * math.pi, math.cos, math.sin

PER_PERSON_SHAPES: Final[dict[str, tuple[int, ...]]] = {
    "people_position": (2,),
    "people_velocity": (2,),
    "people_class": (N_CLASSES,),
    "people_action": (N_ACTIONS,),
    "people_mask": (),
    "forecast": (PREDICTION_LENGTH, 2),
    "forecast_mask": (),
    "forecast_action_probs": (PREDICTION_LENGTH, N_ACTIONS),
    "people_interpolated": (),
}
"""Trailing shape per person of every per-person entry (logical shape (K, *shape))."""

ADDITIVE_ENTRIES: Final[tuple[str, ...]] = ("people_interpolated",)
"""Entries added to the schema after policies were trained without them: a policy file
whose observation lacks them still loads (it is given its own entries only)."""


@dataclass(frozen=True)
class ObservationSchema:
    """Names, logical shapes and bounds of the observation of ``n_people`` people and
    ``n_rays`` range readings up to ``ray_range`` [m]."""

    n_people: int
    n_rays: int
    ray_range: float

    def entries(self) -> dict[str, tuple[float, float, tuple[int, ...]]]:
        """Name → (low, high, logical shape) of every entry, in buffer order."""
        k, pb, vb = self.n_people, POSITION_BOUND, VELOCITY_BOUND
        bounds = {
            "people_position": (-pb, pb),
            "people_velocity": (-vb, vb),
            "people_class": (0.0, 1.0),
            "people_action": (0.0, 1.0),
            "people_mask": (0.0, 1.0),
            "forecast": (-pb, pb),
            "forecast_mask": (0.0, 1.0),
            "forecast_action_probs": (0.0, 1.0),
        }
        tail = {"people_interpolated": (0.0, 1.0)}  # after pose: the older offsets stay
        out: dict[str, tuple[float, float, tuple[int, ...]]] = {"robot": (-pb, pb, (5,))}
        for name, (low, high) in bounds.items():
            out[name] = (low, high, (k, *PER_PERSON_SHAPES[name]))
        out["ranges"] = (0.0, self.ray_range, (self.n_rays,))
        out["pose"] = (-POSE_BOUND, POSE_BOUND, (3,))
        for name, (low, high) in tail.items():
            out[name] = (low, high, (k, *PER_PERSON_SHAPES[name]))
        return out

    def space(self) -> spaces.Dict:
        """The gymnasium ``Dict`` of flat float32 boxes."""
        return spaces.Dict(
            {
                name: spaces.Box(low, high, shape=(math.prod(shape),), dtype=np.float32)
                for name, (low, high, shape) in self.entries().items()
            }
        )

    def structure(self, obs: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Reshape flat entries to their logical shapes; one observation or a batch
        (leading axes kept): ``forecast`` (..., K, 12, 2) etc."""
        out = {}
        for name, (_, _, shape) in self.entries().items():
            v = np.asarray(obs[name])
            out[name] = v.reshape(*v.shape[:-1], *shape)
        return out


def structured_observation(
    obs: Mapping[str, np.ndarray], n_people: int, n_rays: int
) -> dict[str, np.ndarray]:
    """:meth:`ObservationSchema.structure` of ``n_people`` and ``n_rays`` entries."""
    return ObservationSchema(n_people, n_rays, 1.0).structure(obs)


class Observed(NamedTuple):
    """What building one observation found out, for the reward and the episode log (an
    immutable record).

    Attributes:
        people_d2: (M,) squared centre distances [m²] robot–every visible person.
        finite: (F,) bool per forecast row, True where the forecast is all finite (None
            without a forecast).
        forecast_world: (F', 2) world-frame finite forecasts (F', 12, 2) [m], or None.
        discomfort, predicted_collision: the reward's terms of these distances and
            forecasts (:func:`envs.reward.discomfort`, :func:`envs.reward.predicted_collision`)
            when :meth:`RobotObservation.observe_step` worked them out, else None.
    """

    people_d2: np.ndarray
    finite: np.ndarray | None
    forecast_world: np.ndarray | None
    discomfort: float | None = None
    predicted_collision: float | None = None


def _check_kernel_inputs(
    positions: np.ndarray,
    probs: np.ndarray | None,
    rows: np.ndarray,
    people: np.ndarray,
    ranges: np.ndarray | None,
    n_rays: int,
) -> None:
    """Refuse inputs :func:`~envs.observation_kernels.fill` would read or write out of bounds with (it strides the
    forecast slots by the horizon of ``positions``): forecast positions (F, 12, 2)
    float64, action probabilities None or (F, 12, 14) float64, rows (F,), people (M, 7),
    ranges (R,) (None: cast by the kernel). Raises ValueError naming the array."""
    f = len(rows)
    problems = []
    if positions.shape != (f, PREDICTION_LENGTH, 2) or positions.dtype != np.float64:
        problems.append(f"forecast positions {positions.dtype} {positions.shape}")
    if probs is not None and (
        probs.shape != (f, PREDICTION_LENGTH, N_ACTIONS) or probs.dtype != np.float64
    ):
        problems.append(f"forecast action_probs {probs.dtype} {probs.shape}")
    if rows.ndim != 1:
        problems.append(f"forecast rows {rows.shape}")
    if people.ndim != 2 or people.shape[1] != 7:
        problems.append(f"people {people.shape}")
    if ranges is not None and ranges.shape != (n_rays,):
        problems.append(f"ranges {ranges.shape}")
    if problems:
        raise ValueError(
            "observation builder: expected forecast positions float64 "
            f"({f}, {PREDICTION_LENGTH}, 2), action_probs float64 ({f}, {PREDICTION_LENGTH}, "
            f"{N_ACTIONS}) or none, people (M, 7), ranges ({n_rays},); got " + ", ".join(problems)
        )


class RobotObservation:
    """Owns the observation space and builds each observation into a fresh float32 buffer
    (one compiled pass, :func:`~envs.observation_kernels.fill`)."""

    def __init__(self, schema: ObservationSchema) -> None:
        self.schema = schema
        entries = schema.entries()
        self._slices: dict[str, tuple[int, int]] = {}
        offset = 0
        for name, (_, _, shape) in entries.items():
            size = math.prod(shape)
            self._slices[name] = (offset, offset + size)
            offset += size
        self._size = offset
        self._low = np.concatenate(
            [np.full(math.prod(s), lo, np.float32) for lo, _, s in entries.values()]
        )
        self._high = np.concatenate(
            [np.full(math.prod(s), hi, np.float32) for _, hi, s in entries.values()]
        )
        self._entry_slices = tuple((name, a, b) for name, (a, b) in self._slices.items())
        self.ray_angles = 2 * np.pi * np.arange(schema.n_rays) / schema.n_rays
        # The compiled builder (fill) writes the entries at these offsets, in this order.
        order = (
            "robot",
            "people_position",
            "people_velocity",
            "people_class",
            "people_action",
            "people_mask",
            "forecast",
            "forecast_mask",
            "forecast_action_probs",
            "ranges",
            "pose",
            "people_interpolated",
        )
        assert tuple(entries) == order
        self._offsets = np.array([self._slices[n][0] for n in order], dtype=np.int64)
        self._no_positions = np.zeros((0, PREDICTION_LENGTH, 2))
        self._no_probs = np.zeros((0, PREDICTION_LENGTH, N_ACTIONS))
        self._no_rows = np.zeros(0, dtype=np.int64)
        self._no_flags = np.zeros(0, dtype=np.bool_)
        self._names = tuple(name for name, _, _ in self._entry_slices)
        self._cuts = tuple(slice(a, b) for _, a, b in self._entry_slices)
        self._cut = itemgetter(*self._cuts)  # buffer → its entries (views), in order
        self._bounds = np.stack([self._low, self._high])  # (2, N) for observe_step

    def space(self) -> spaces.Dict:
        """See :meth:`ObservationSchema.space`."""
        return self.schema.space()

    def observe(
        self,
        tables: GridTables | None,
        actions: np.ndarray,
        g: int,
        robot: tuple[np.ndarray, float, np.ndarray, float],
        goal: np.ndarray,
        forecast: Forecast | None,
        forecast_rows: np.ndarray,
        ranges: np.ndarray,
        people: np.ndarray
        | Sequence[tuple[int, float, float, float, float, int, int]]
        | None = None,
    ) -> tuple[dict[str, np.ndarray], Observed]:
        """The observation at grid step ``g`` and what it found.

        Arguments:
            tables: the recording's grid tables (their ``interpolated`` flags; None with
                ``people`` given: nobody interpolated); ``actions`` its (P, T) action indices.
            robot: position (2,) [m], heading [rad], velocity (2,) [m/s], turn rate [rad/s].
            goal: (2,) [m] world frame.
            forecast, forecast_rows: the predictor's output for recording rows (F,).
            ranges: (R,) [m] range readings.
            people: the visible people ``(row, x, y, vx, vy, class, action)`` at ``g``, as
                an (M, 7) array or tuples; None = ``tables.visible_arrays[g]`` (the log;
                the env passes its people source's, ``PeopleSource.visible(g)``).

        Returns fresh arrays (entries clipped into their boxes; world positions far
        outside the lab are clipped).
        """
        if people is None:
            assert tables is not None
            people = tables.visible_arrays[g]
        elif not isinstance(people, np.ndarray):
            people = people_array(people)
        has_forecast, positions, probs, rows = self._forecast_inputs(forecast, forecast_rows)
        _check_kernel_inputs(positions, probs, rows, people, ranges, self.schema.n_rays)
        # Per recording row (the builder reads the people's rows); none without tables.
        flags = self._no_flags if tables is None else tables.interpolated[g]
        state = self._robot_state(robot, goal, probs is not None)
        fresh = np.zeros(self._size, dtype=np.float32)
        d2, finite = fill(
            fresh,
            self._offsets,
            self.schema.n_people,
            people,
            state,
            rows,
            positions,
            self._no_probs if probs is None else probs,
            ranges,
            flags,
            self._low,
            self._high,
        )
        return self._views(fresh), self._observed(forecast, has_forecast, d2, finite)

    def observe_step(
        self,
        people: np.ndarray,
        flags: np.ndarray,
        robot: tuple[np.ndarray, float, np.ndarray, float],
        goal: np.ndarray,
        forecast: Forecast | None,
        forecast_rows: np.ndarray,
        rays: RayCaster,
        reach: float,
        horizon_times: np.ndarray,
        *,
        checked: bool = False,
    ) -> tuple[dict[str, np.ndarray], Observed]:
        """:meth:`observe` of the visible ``people`` (M, 7) with the ``flags`` (P,) of
        their grid step, the range readings ``rays.cast(position, heading)`` and the
        reward's discomfort and predicted collision (:func:`envs.reward.reward_terms` of
        the robot-person ``reach`` [m] and the forecast's ``horizon_times`` (12,) [s]),
        all in one compiled call (:func:`~envs.observation_kernels.observe_step`): the
        values of those calls, the terms in the returned :class:`Observed`.

        ``checked``: the caller guarantees the shapes the kernel reads (the env: a
        forecast that passed its contract check for ``forecast_rows``, its people
        source's rows, its own ray caster), so they are not checked again."""
        has_forecast, positions, probs, rows = self._forecast_inputs(forecast, forecast_rows)
        if not checked:
            if rays.angles.shape != (self.schema.n_rays,):
                raise ValueError(
                    f"observation builder: expected {self.schema.n_rays} ray angles, got "
                    f"{rays.angles.shape}"
                )
            _check_kernel_inputs(positions, probs, rows, people, None, self.schema.n_rays)
        state = self._robot_state(robot, goal, probs is not None)
        fresh = np.empty(self._size, dtype=np.float32)  # zeroed by the kernel
        d2, finite, discomfort, collision, n_finite = observe_step(
            fresh,
            self._offsets,
            self.schema.n_people,
            people,
            state,
            rows,
            positions,
            self._no_probs if probs is None else probs,
            flags,
            self._bounds,
            rays.angles,
            rays.walls,
            rays.max_range,
            horizon_times,
            reach,
        )
        observed = self._observed(
            forecast, has_forecast, d2, finite, discomfort, collision, n_finite
        )
        return self._views(fresh), observed

    def _forecast_inputs(
        self, forecast: Forecast | None, forecast_rows: np.ndarray
    ) -> tuple[bool, np.ndarray, np.ndarray | None, np.ndarray]:
        """Whether a forecast is observed, and its positions, action probabilities and
        rows as the kernels take them (empty ones without a forecast)."""
        if forecast is not None and len(forecast_rows) > 0:
            rows = forecast_rows
            if type(rows) is not np.ndarray or rows.dtype != np.int64:
                rows = np.asarray(forecast_rows, dtype=np.int64)
            return True, forecast.positions, forecast.action_probs, rows
        return False, self._no_positions, None, self._no_rows

    @staticmethod
    def _robot_state(
        robot: tuple[np.ndarray, float, np.ndarray, float], goal: np.ndarray, probs: bool
    ) -> np.ndarray:
        """The kernels' robot row (12,): x, y, cos, sin of the heading, goal x, y,
        velocity x, y, turn rate, wrapped heading, 1.0 with action probabilities, heading."""
        pos, heading, velocity, turn_rate = robot
        px, py = pos.tolist()
        (gx, gy), (vx, vy) = goal.tolist(), velocity.tolist()
        return np.array(
            (
                px,
                py,
                _cos(heading),
                _sin(heading),
                gx,
                gy,
                vx,
                vy,
                turn_rate,
                (heading + _PI) % _TAU - _PI,  # wrapped to [-pi, pi)
                1.0 if probs else 0.0,
                heading,
            )
        )

    def _views(self, fresh: np.ndarray) -> dict[str, np.ndarray]:
        """The entries of the buffer ``fresh`` by name (views)."""
        return dict(zip(self._names, self._cut(fresh), strict=True))

    @staticmethod
    def _observed(
        forecast: Forecast | None,
        has_forecast: bool,
        d2: np.ndarray,
        finite: np.ndarray,
        discomfort: float | None = None,
        collision: float | None = None,
        n_finite: int | None = None,
    ) -> Observed:
        """What was found (``n_finite``: the True ``finite`` flags, when counted)."""
        if not has_forecast:
            return Observed(d2, None, None, discomfort, collision)
        assert forecast is not None
        if n_finite is None:
            n_finite = np.count_nonzero(finite)
        forecast_world = None
        if n_finite == len(finite):
            forecast_world = forecast.positions  # (read only: no copy needed)
        elif n_finite:
            forecast_world = forecast.positions[finite]
        return Observed(d2, finite, forecast_world, discomfort, collision)
