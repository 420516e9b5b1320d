"""The robot's observation: its schema (names, logical shapes, bounds), space and builder.

The single source of truth for the observation layout: the env builds its Dict space and
its observations from :class:`ObservationSchema`, and policies restore logical shapes
with :func:`structured_observation` / :data:`PER_PERSON_SHAPES`. Every entry is a 1-D
float32 Box holding a C-order flattened array of the logical shape (SB3 treats 3-D boxes
as images and warns on 2-D ones). Robot frame: x forward, y left.

- ``robot`` (5,): goal (x, y) [m], robot velocity (x, y) [m/s], turn rate [rad/s].
- ``people_position`` (K, 2) [m], ``people_velocity`` (K, 2) [m/s] of the K nearest
  visible people, nearest first; ``people_class`` (K, 7) and ``people_action`` (K, 14)
  one-hot (all zeros when unlabelled); ``people_mask`` (K,) 1 where a person is present.
- ``forecast`` (K, 12, 2) [m] forecast positions; ``forecast_mask`` (K,) 1 where a
  forecast exists; ``forecast_action_probs`` (K, 12, 14) over the 14 actions, zeros when
  the predictor forecasts no actions.
- ``ranges`` (R,) [m]: distances to static obstacles, angle ``2πi/R`` from the heading.
- ``pose`` (3,): the robot's *world-frame* pose: x [m], y [m], heading [rad] wrapped to
  [-π, π) (the only world-frame entry: a robot knows where it is on its map, so planners
  given the layout can use it). The box is ±``POSE_BOUND`` for all three.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Final

import numpy as np
from gymnasium import spaces

from predictors import Forecast
from thor_sim.data.model import PREDICTION_LENGTH
from thor_sim.data.vocab import ACTIONS, AGENT_CLASSES
from thor_sim.world.index import GridTables

POSITION_BOUND: Final[float] = 50.0  # [m] observation bound on relative positions
VELOCITY_BOUND: Final[float] = 10.0  # [m/s] observation bound on velocities
POSE_BOUND: Final[float] = 1000.0  # [m] observation bound on the world-frame robot pose
N_ACTIONS: Final[int] = len(ACTIONS)
N_CLASSES: Final[int] = len(AGENT_CLASSES)

PER_PERSON_SHAPES: Final[dict[str, tuple[int, ...]]] = {
    "people_position": (2,),
    "people_velocity": (2,),
    "people_class": (N_CLASSES,),
    "people_action": (N_ACTIONS,),
    "people_mask": (),
    "forecast": (PREDICTION_LENGTH, 2),
    "forecast_mask": (),
    "forecast_action_probs": (PREDICTION_LENGTH, N_ACTIONS),
}
"""Trailing shape per person of every per-person entry (logical shape (K, *shape))."""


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
        out: dict[str, tuple[float, float, tuple[int, ...]]] = {"robot": (-pb, pb, (5,))}
        for name, (low, high) in bounds.items():
            out[name] = (low, high, (k, *PER_PERSON_SHAPES[name]))
        out["ranges"] = (0.0, self.ray_range, (self.n_rays,))
        out["pose"] = (-POSE_BOUND, POSE_BOUND, (3,))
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


@dataclass(frozen=True, eq=False)
class Observed:
    """What building one observation found out, for the reward and the episode log.

    Attributes:
        people_d2: squared centre distances [m²] robot–every visible person (M floats).
        finite: (F,) bool per forecast row, True where the forecast is all finite (None
            without a forecast).
        forecast_world: (F', 2) world-frame finite forecasts (F', 12, 2) [m], or None.
    """

    people_d2: list[float]
    finite: np.ndarray | None
    forecast_world: np.ndarray | None


class RobotObservation:
    """Owns the observation space and builds observations into one float32 buffer."""

    def __init__(self, schema: ObservationSchema) -> None:
        self.schema = schema
        entries = schema.entries()
        self._slices: dict[str, tuple[int, int]] = {}
        offset = 0
        for name, (_, _, shape) in entries.items():
            size = math.prod(shape)
            self._slices[name] = (offset, offset + size)
            offset += size
        self._buffer = np.zeros(offset, dtype=np.float32)
        self._low = np.concatenate(
            [np.full(math.prod(s), lo, np.float32) for lo, _, s in entries.values()]
        )
        self._high = np.concatenate(
            [np.full(math.prod(s), hi, np.float32) for _, hi, s in entries.values()]
        )
        self._entry_slices = tuple((name, a, b) for name, (a, b) in self._slices.items())
        self._views = {
            name: self._buffer[a:b].reshape(entries[name][2])
            for name, (a, b) in self._slices.items()
        }
        self.ray_angles = 2 * np.pi * np.arange(schema.n_rays) / schema.n_rays
        # The robot and people entries come first, in this order (built in Python).
        head = ("robot", "people_position", "people_velocity", "people_class", "people_action")
        assert list(entries)[:6] == [*head, "people_mask"]
        self._head_offsets = tuple(self._slices[n][0] for n in (*head[1:], "people_mask"))
        # robot, people_position and people_velocity: one run of numbers; the class,
        # action and mask entries after them are zeros and ones (set by index).
        self._numbers_template = [0.0] * self._slices["people_class"][0]

    def space(self) -> spaces.Dict:
        """See :meth:`ObservationSchema.space`."""
        return self.schema.space()

    def observe(
        self,
        tables: GridTables,
        actions: np.ndarray,
        g: int,
        robot: tuple[np.ndarray, float, np.ndarray, float],
        goal: np.ndarray,
        forecast: Forecast | None,
        forecast_rows: np.ndarray,
        ranges: np.ndarray,
        people: list[tuple[int, float, float, float, float, int, int]] | None = None,
    ) -> tuple[dict[str, np.ndarray], Observed]:
        """The observation at grid step ``g`` and what it found.

        Arguments:
            tables: the recording's grid tables; ``actions`` its (P, T) action indices.
            robot: position (2,) [m], heading [rad], velocity (2,) [m/s], turn rate [rad/s].
            goal: (2,) [m] world frame.
            forecast, forecast_rows: the predictor's output for recording rows (F,).
            ranges: (R,) [m] range readings.
            people: the visible people ``(row, x, y, vx, vy, class, action)`` at ``g``;
                None = ``tables.visible_py[g]`` (the log; the env passes the simulated
                people under ``human_model: reactive``).

        Returns fresh arrays (entries clipped into their boxes; world positions far
        outside the lab are clipped).
        """
        pos, heading, velocity, turn_rate = robot
        k = self.schema.n_people
        c, s = math.cos(heading), math.sin(heading)
        px, py = pos.tolist()
        # The head of the buffer (robot and people entries) is built in Python: a handful
        # of people, where plain Python beats per-entry numpy calls. The numbers go into
        # one list, the one-hot and mask entries are indices of ones. World → robot
        # frame: (x, y) -> (x c + y s, -x s + y c).
        head = self._numbers_template.copy()
        ones: list[int] = []
        gx, gy = goal.tolist()
        gx, gy = gx - px, gy - py
        vx, vy = velocity.tolist()
        head[0:4] = [gx * c + gy * s, gx * -s + gy * c, vx * c + vy * s, vx * -s + vy * c]
        head[4] = turn_rate
        if people is None:
            people = tables.visible_py[g]
        d2 = [(x - px) * (x - px) + (y - py) * (y - py) for _, x, y, _, _, _, _ in people]
        order = sorted(range(len(people)), key=d2.__getitem__)[:k]
        o_pos, o_vel, o_cls, o_act, o_mask = self._head_offsets
        rows = []
        for i, j in enumerate(order):
            row, x, y, pvx, pvy, cls, act = people[j]
            rows.append(row)
            dx, dy = x - px, y - py
            head[o_pos + 2 * i] = dx * c + dy * s
            head[o_pos + 2 * i + 1] = dx * -s + dy * c
            head[o_vel + 2 * i] = pvx * c + pvy * s
            head[o_vel + 2 * i + 1] = pvx * -s + pvy * c
            ones.append(o_cls + N_CLASSES * i + cls)
            if act >= 0:  # NO_ACTION: all zeros
                ones.append(o_act + N_ACTIONS * i + act)
            ones.append(o_mask + i)
        buf, out = self._buffer, self._views
        buf.fill(0.0)
        buf[: len(head)] = head
        if ones:
            buf[ones] = 1.0
        finite = forecast_world = None
        if forecast is not None and len(forecast_rows):
            # A NaN/inf anywhere in a forecast makes its sum non-finite (one reduction).
            finite = np.isfinite(forecast.positions.sum(axis=(1, 2)))
            finite_list = finite.tolist()
            if all(finite_list):
                forecast_world = forecast.positions  # (read only: no copy needed)
            elif any(finite_list):
                forecast_world = forecast.positions[finite]
            # Forecast row → slot among the K observed people (a handful: plain Python).
            slot_of = {row: i for i, row in enumerate(rows)}
            use, slots = [], []
            for j, row in enumerate(forecast_rows.tolist()):
                slot = slot_of.get(row)
                if slot is not None and finite_list[j]:
                    use.append(j)
                    slots.append(slot)
            if use:
                rot = np.array([[c, -s], [s, c]])  # world → robot frame (row vectors)
                out["forecast"][slots] = (forecast.positions[use] - pos) @ rot
                out["forecast_mask"][slots] = 1.0
                if forecast.action_probs is not None:
                    out["forecast_action_probs"][slots] = forecast.action_probs[use]
        out["ranges"][:] = ranges
        out["pose"][:] = (px, py, (heading + math.pi) % (2 * math.pi) - math.pi)
        # np.clip's value, without its Python-level dispatch: max then min (NaN stays NaN)
        fresh = np.maximum(buf, self._low)
        np.minimum(fresh, self._high, out=fresh)
        obs = {name: fresh[a:b] for name, a, b in self._entry_slices}
        return obs, Observed(d2, finite, forecast_world)
