"""Configuration of the warehouse navigation environment (frozen, validated)."""

from __future__ import annotations

import math
import numbers
import os
from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any, Final

import numpy as np

from envs.selection import strict_recording
from thor_sim.data.builtin import builtin_split
from thor_sim.limits import MAX_N_PEOPLE, MAX_N_RAYS
from thor_sim.world.people import HUMAN_MODELS

REWARD_TERMS: Final[tuple[str, ...]] = (
    "progress",
    "goal",
    "collision",
    "discomfort",
    "predicted_collision",
)
"""Named reward terms; each is weighted by the config weight of the same name."""

ROBOT_MODELS: Final[tuple[str, ...]] = ("unicycle", "holonomic")
"""How the robot's action is read: (forward speed, turn rate) or (forward, left) velocity."""


def _describe(value: Any) -> str:
    """``value`` as shown in error messages: its repr and its type name."""
    return f"{value!r} ({type(value).__name__})"


def is_number(value: Any) -> bool:
    """True for an int or float (numpy scalars included), False for bools and everything else."""
    return isinstance(value, numbers.Real) and not isinstance(value, bool | np.bool_)


def strict_float(value: Any, key: str) -> float:
    """``value`` as a float; only real numbers (not bools, not strings) are accepted."""
    if not is_number(value):
        raise ValueError(f"{key}: expected a number, got {_describe(value)}")
    return float(value)


def strict_int(value: Any, key: str) -> int:
    """``value`` as an int; only integers (not bools, not floats like 8.0) are accepted."""
    if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Integral):
        raise ValueError(f"{key}: expected an integer, got {_describe(value)}")
    return int(value)


def strict_bool(value: Any, key: str) -> bool:
    """``value`` as a bool; only true/false (not "false", not 0/1) are accepted."""
    if not isinstance(value, bool | np.bool_):
        raise ValueError(f"{key}: expected true or false, got {_describe(value)}")
    return bool(value)


def strict_str(value: Any, key: str) -> str:
    """``value`` as a str (paths are accepted and converted); numbers and bools are refused."""
    if isinstance(value, os.PathLike):
        return os.fspath(value)  # type: ignore[return-value]
    if not isinstance(value, str):
        raise ValueError(f"{key}: expected a string, got {_describe(value)}")
    return value


def strict_numbers(value: Any, n: int, key: str, what: str) -> tuple[float, ...]:
    """``value`` as a tuple of ``n`` finite floats: a list/tuple/array of numbers of that
    length (a string such as "12" is refused, not split into characters)."""
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if not isinstance(value, list | tuple):
        raise ValueError(f"{key}: expected a list of {n} numbers {what}, got {_describe(value)}")
    if len(value) != n:
        raise ValueError(
            f"{key}: expected a list of {n} numbers {what}, got {len(value)} values {list(value)!r}"
        )
    out = []
    for i, v in enumerate(value):
        if not is_number(v):
            raise ValueError(
                f"{key}[{i}]: expected a number (in a list of {n} {what}), got {_describe(v)}"
            )
        if not math.isfinite(float(v)):
            raise ValueError(f"{key}[{i}]: expected a finite number, got {float(v)}")
        out.append(float(v))
    return tuple(out)


@dataclass(frozen=True)
class RewardWeights:
    """Weights of the named reward terms (``reward = sum(weight[name] * term[name])``).

    Terms (see :func:`envs.reward.reward_terms`):
        progress: reduction of the distance to the goal this step [m].
        goal: 1 on the step the goal is reached.
        collision: number of new contacts this step (human or static).
        discomfort: sum over people of how far the robot is inside their personal space,
            ``max(0, 1.2 m - surface distance)`` [m].
        predicted_collision: 1 when the robot's constant-velocity rollout over the horizon
            comes within its radius + person radius of any forecast position at the matching
            time step.
    """

    progress: float = 1.0
    goal: float = 10.0
    collision: float = -10.0
    discomfort: float = -0.2
    predicted_collision: float = -0.1

    def __post_init__(self) -> None:
        for f in fields(self):
            v = strict_float(getattr(self, f.name), f"reward.{f.name}")
            if not math.isfinite(v):
                raise ValueError(f"reward.{f.name}: expected a finite number, got {v}")
            object.__setattr__(self, f.name, v)

    @classmethod
    def from_mapping(cls, mapping: dict[str, float] | RewardWeights | None) -> RewardWeights:
        """Build from a dict with keys among :data:`REWARD_TERMS`; unknown keys are an error."""
        if mapping is None:
            return cls()
        if isinstance(mapping, RewardWeights):
            return mapping
        if not isinstance(mapping, dict):
            raise ValueError(
                f"reward: expected a mapping of weights {list(REWARD_TERMS)}, got "
                f"{_describe(mapping)}"
            )
        unknown = set(mapping) - set(REWARD_TERMS)
        if unknown:
            raise ValueError(
                f"unknown reward weight(s) {sorted(unknown)}; expected keys among {list(REWARD_TERMS)}"
            )
        return cls(**mapping)


MAX_SUBSTEPS: Final[int] = 1000
"""Most physics substeps per policy step a config may need (a guard against absurd speeds)."""

_OPTIONAL_STR: Final[tuple[str, ...]] = ("layout", "data")
_FLOATS: Final[tuple[str, ...]] = (
    "min_route_length",
    "safe_start_time",
    "dt",
    "time_limit",
    "robot_radius",
    "max_speed",
    "max_reverse_speed",
    "max_turn_rate",
    "max_acceleration",
    "max_angular_acceleration",
    "goal_radius",
    "ray_range",
    "person_radius",
    "gap_fill",
)
_INTS: Final[tuple[str, ...]] = (
    "sampling_tries",
    "physics_substeps",
    "n_people",
    "min_history",
    "n_rays",
)


@dataclass(frozen=True)
class EnvConfig:
    """Configuration of ``ThorSim/WarehouseNav-v1``.

    Types are strict: numbers are numbers (not strings), booleans are true/false, integers
    are integers (not bools or 8.0), ``robot_start``/``goal`` are lists of 3/2 numbers.
    Errors name the key, the value and the expected type.

    Data and episode sampling:
        layout: layout or map file, a shipped layout's name (``thor_magni``) or ``auto``;
            None = the shipped THÖR-MAGNI lab layout for the built-in data, the manifest's
            layout for a data set directory, ``auto`` for other data.
        data: recordings path (any format :func:`thor_sim.data.loaders.load_recordings`
            reads; a data set directory or ``.npz`` recordings replay their continuous
            recordings), or a split of the built-in warehouse: ``builtin:eval`` (its
            evaluation runs, also None) or ``builtin:train``.
        recording: which recordings episodes are drawn from: None = every recording;
            a name (``"Scenario_5#4"``) = that recording only; a glob pattern
            (``"Scenario_5#*"``, ``"sc23-*"``; ``*``, ``?``, ``[...]``) or a list of names
            and patterns = the recordings matching any entry, one drawn per episode from
            the seeded generator (in the data's order). Each name must exist and each
            pattern match (checked when the env loads its data).
        start_time: episode start on the recording clock [s]; None = sampled.
        robot_start: (x [m], y [m], heading [rad]); None = sampled on free space.
        goal: (x [m], y [m]); None = sampled on free space so the route crosses people.
        min_route_length: minimum start→goal distance when sampling [m].
        sampling_tries: candidate start/goal pairs drawn per episode; the one whose
            straight route passes closest to most people's logged paths wins.
        safe_start_time: a sampled start stays at least 1 m (surface to surface) from
            every logged person for this long after the episode start [s] (replayed people
            do not react, so a start in someone's path would be an unavoidable collision).
    Timing:
        dt: policy step [s]; must equal the recordings' step (0.4 s for the processed
            data): the env refuses other values (it does not resample).
        physics_substeps: minimum pymunk substeps per policy step; raised automatically so
            the robot moves less than its radius per substep at ``max_speed`` (see
            :attr:`substeps`).
        time_limit: episode duration before truncation [s].
    Robot:
        robot_model: ``unicycle`` (action = speed, turn rate) or ``holonomic`` (action =
            velocity in the robot frame).
        robot_radius [m], max_speed [m/s], max_reverse_speed [m/s], max_turn_rate
        [rad/s], max_acceleration [m/s²], max_angular_acceleration [rad/s²],
        goal_radius [m].
    Perception:
        predictor: registry name, checkpoint path or a predictor instance; "none" allowed.
        n_people: K nearest visible people in the observation.
        min_history: consecutive tracked steps (0.4 s each, up to now) a person needs to
            be forecast; shorter histories are padded to the 8 observed steps.
        n_rays: range readings to static obstacles, evenly spread over 360°.
        ray_range: maximum range reading [m].
        person_radius [m].
    People:
        human_model: ``replay`` (default: people follow the log exactly and do not react)
            or ``reactive`` (a person follows the log until the robot is close or on a
            collision course, then steps around it by a social-force model and rejoins
            the log; see ``docs/reactive.md``). Under ``reactive`` the observation, the
            forecast history and the episode metrics use the simulated positions; the
            oracle still sees the logged future.
        gap_fill: tracking gaps of at most this span [s] (missing steps x dt) are filled by
            linear interpolation and flagged; 0 = none (``docs/environment.md``).
    Episode end and reward:
        terminate_on_collision: end the episode at the first contact.
        reward: weights of the named reward terms.
    """

    layout: str | None = None
    data: str | None = None
    recording: str | tuple[str, ...] | None = None
    start_time: float | None = None
    robot_start: tuple[float, float, float] | None = None
    goal: tuple[float, float] | None = None
    min_route_length: float = 6.0  # [m]
    sampling_tries: int = 16
    safe_start_time: float = 3.0  # [s]

    dt: float = 0.4  # [s]
    physics_substeps: int = 4
    time_limit: float = 40.0  # [s]

    robot_model: str = "unicycle"
    robot_radius: float = 0.3  # [m]
    max_speed: float = 1.2  # [m/s]
    max_reverse_speed: float = 0.3  # [m/s]
    max_turn_rate: float = 1.5  # [rad/s]
    max_acceleration: float = 1.5  # [m/s²]
    max_angular_acceleration: float = 4.0  # [rad/s²]
    goal_radius: float = 0.4  # [m]

    predictor: Any = "cvm"
    n_people: int = 8
    min_history: int = 2
    n_rays: int = 16
    ray_range: float = 5.0  # [m]
    person_radius: float = 0.27  # [m]
    human_model: str = "replay"
    gap_fill: float = 2.0  # [s]

    terminate_on_collision: bool = True
    reward: RewardWeights = field(default_factory=RewardWeights)

    def __post_init__(self) -> None:
        # Types first (strict: no string/bool coercion), then ranges.
        for name in _OPTIONAL_STR:
            v = getattr(self, name)
            if v is not None:
                object.__setattr__(self, name, strict_str(v, name))
        builtin_split(self.data, default="eval", key="data")  # refuses builtin:<other>
        object.__setattr__(self, "recording", strict_recording(self.recording))
        for name in _FLOATS:
            object.__setattr__(self, name, strict_float(getattr(self, name), name))
        for name in _INTS:
            object.__setattr__(self, name, strict_int(getattr(self, name), name))
        object.__setattr__(
            self,
            "terminate_on_collision",
            strict_bool(self.terminate_on_collision, "terminate_on_collision"),
        )
        object.__setattr__(self, "robot_model", strict_str(self.robot_model, "robot_model"))
        object.__setattr__(self, "human_model", strict_str(self.human_model, "human_model"))
        if self.start_time is not None:
            object.__setattr__(self, "start_time", strict_float(self.start_time, "start_time"))
        if self.robot_start is not None:
            object.__setattr__(
                self,
                "robot_start",
                strict_numbers(self.robot_start, 3, "robot_start", "[x (m), y (m), heading (rad)]"),
            )
        if self.goal is not None:
            object.__setattr__(self, "goal", strict_numbers(self.goal, 2, "goal", "[x (m), y (m)]"))
        if isinstance(self.predictor, bool | numbers.Number | list | tuple | dict) or (
            self.predictor is None
        ):
            raise ValueError(
                f"predictor: expected a predictor name, checkpoint path or instance, got "
                f"{_describe(self.predictor)}"
            )
        if isinstance(self.predictor, os.PathLike):
            object.__setattr__(self, "predictor", os.fspath(self.predictor))
        object.__setattr__(self, "reward", RewardWeights.from_mapping(self.reward))

        if self.robot_model not in ROBOT_MODELS:
            raise ValueError(
                f"robot_model must be one of {list(ROBOT_MODELS)}, got {self.robot_model!r}"
            )
        if self.human_model not in HUMAN_MODELS:
            raise ValueError(
                f"human_model must be one of {list(HUMAN_MODELS)}, got {self.human_model!r}"
            )
        positive = (
            "dt",
            "time_limit",
            "robot_radius",
            "max_speed",
            "max_turn_rate",
            "max_acceleration",
            "max_angular_acceleration",
            "goal_radius",
            "ray_range",
            "person_radius",
        )
        for name in positive:
            v = getattr(self, name)
            if not math.isfinite(v) or v <= 0:
                raise ValueError(f"{name} must be a positive finite number, got {v!r}")
        for name in ("max_reverse_speed", "safe_start_time", "min_route_length", "gap_fill"):
            v = getattr(self, name)
            if not math.isfinite(v) or v < 0:
                raise ValueError(f"{name} must be a finite number >= 0, got {v!r}")
        if not 1 <= self.min_history <= 8:
            raise ValueError(f"min_history must be an integer in 1..8, got {self.min_history!r}")
        for name in ("physics_substeps", "n_people", "n_rays", "sampling_tries"):
            v = getattr(self, name)
            if v < 1:
                raise ValueError(f"{name} must be a positive integer, got {v!r}")
        for name, most, limit in (
            ("n_people", MAX_N_PEOPLE, "MAX_N_PEOPLE"),
            ("n_rays", MAX_N_RAYS, "MAX_N_RAYS"),
        ):
            if getattr(self, name) > most:
                raise ValueError(
                    f"{name} must be at most {most} (thor_sim.limits.{limit}), "
                    f"got {getattr(self, name)}"
                )
        if self.start_time is not None and not math.isfinite(self.start_time):
            raise ValueError(f"start_time must be finite, got {self.start_time}")
        if self.substeps > MAX_SUBSTEPS:
            raise ValueError(
                f"max_speed = {self.max_speed} m/s with dt = {self.dt} s and robot_radius = "
                f"{self.robot_radius} m needs {self.substeps} physics substeps (the robot may "
                f"move less than its radius per substep); at most {MAX_SUBSTEPS} are allowed"
            )

    @property
    def substeps(self) -> int:
        """Physics substeps per policy step: ``physics_substeps``, raised when needed so the
        robot moves less than its radius per substep at ``max_speed`` (so it cannot tunnel
        through a wall or obstacle): ``max(physics_substeps, floor(max_speed·dt/radius) + 1)``."""
        needed = int(math.floor(self.max_speed * self.dt / self.robot_radius)) + 1
        return max(self.physics_substeps, needed)

    @property
    def max_steps(self) -> int:
        """Policy steps before truncation."""
        return int(math.ceil(self.time_limit / self.dt - 1e-9))

    def to_dict(self) -> dict[str, Any]:
        """JSON-able view (the predictor as its name when it is an instance)."""
        d = asdict(self)
        if not isinstance(self.predictor, str):
            d["predictor"] = getattr(self.predictor, "name", type(self.predictor).__name__)
        return d

    @classmethod
    def check_override(cls, key: str, value: Any) -> Any:
        """Validate one config override on its own (key known, type and range as in the
        config); returns the normalised value. Raises ValueError naming key and value."""
        valid = {f.name for f in fields(cls)}
        if key not in valid:
            raise ValueError(f"unknown env config key {key!r}; valid: {sorted(valid)}")
        config = cls(**{key: value})
        return getattr(config, key) if key != "reward" else value

    @classmethod
    def from_kwargs(cls, **kwargs: Any) -> EnvConfig:
        """Build from keyword config; unknown keys are an error naming the valid ones."""
        _check_keys(kwargs)
        return cls(**kwargs)

    def with_overrides(self, **overrides: Any) -> EnvConfig:
        """This config with ``overrides`` (``dataclasses.replace``: checked as in the
        constructor); unknown keys are an error naming the valid ones."""
        _check_keys(overrides)
        return replace(self, **overrides)


def _check_keys(kwargs: dict[str, Any]) -> None:
    """Refuse keys that are not :class:`EnvConfig` fields, naming the valid ones."""
    valid = {f.name for f in fields(EnvConfig)}
    unknown = set(kwargs) - valid
    if unknown:
        raise ValueError(f"unknown env config key(s) {sorted(unknown)}; valid: {sorted(valid)}")
