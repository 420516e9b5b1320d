"""Configuration of the warehouse navigation environment (frozen, validated)."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields
from typing import Any, Final

REWARD_TERMS: Final[tuple[str, ...]] = (
    "progress",
    "goal",
    "collision",
    "discomfort",
    "predicted_collision",
)
"""Named reward terms; each is weighted by the config weight of the same name."""

ROBOT_MODELS: Final[tuple[str, ...]] = ("unicycle", "holonomic")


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
            v = getattr(self, f.name)
            if not isinstance(v, int | float) or not math.isfinite(v):
                raise ValueError(f"reward weight {f.name!r} must be a finite number, got {v!r}")

    @classmethod
    def from_mapping(cls, mapping: dict[str, float] | RewardWeights | None) -> RewardWeights:
        """Build from a dict with keys among :data:`REWARD_TERMS`; unknown keys are an error."""
        if mapping is None:
            return cls()
        if isinstance(mapping, RewardWeights):
            return mapping
        unknown = set(mapping) - set(REWARD_TERMS)
        if unknown:
            raise ValueError(
                f"unknown reward weight(s) {sorted(unknown)}; expected keys among {list(REWARD_TERMS)}"
            )
        return cls(**{k: float(v) for k, v in mapping.items()})


@dataclass(frozen=True)
class EnvConfig:
    """Configuration of ``ThorSim/WarehouseNav-v0``.

    Data and episode sampling:
        layout: layout file; None = the shipped THÖR-MAGNI lab layout.
        data: recordings path (any format :func:`thor_sim.data.loaders.load_recordings`
            reads); None = the built-in synthetic warehouse.
        recording: recording name to use; None = sampled per episode.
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
        dt: policy step [s] (the processed data rate, 0.4 s).
        physics_substeps: pymunk substeps per policy step.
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
    Episode end and reward:
        terminate_on_collision: end the episode at the first contact.
        reward: weights of the named reward terms.
    """

    layout: str | None = None
    data: str | None = None
    recording: str | None = None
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

    terminate_on_collision: bool = True
    reward: RewardWeights = field(default_factory=RewardWeights)

    def __post_init__(self) -> None:
        object.__setattr__(self, "reward", RewardWeights.from_mapping(self.reward))
        if self.robot_model not in ROBOT_MODELS:
            raise ValueError(
                f"robot_model must be one of {list(ROBOT_MODELS)}, got {self.robot_model!r}"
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
            if not isinstance(v, int | float) or not math.isfinite(v) or v <= 0:
                raise ValueError(f"{name} must be a positive finite number, got {v!r}")
        if self.max_reverse_speed < 0:
            raise ValueError(f"max_reverse_speed must be >= 0, got {self.max_reverse_speed}")
        if not isinstance(self.min_history, int) or not 1 <= self.min_history <= 8:
            raise ValueError(f"min_history must be an integer in 1..8, got {self.min_history!r}")
        for name in ("physics_substeps", "n_people", "n_rays", "sampling_tries"):
            v = getattr(self, name)
            if not isinstance(v, int) or v < 1:
                raise ValueError(f"{name} must be a positive integer, got {v!r}")
        if self.safe_start_time < 0:
            raise ValueError(f"safe_start_time must be >= 0, got {self.safe_start_time}")
        if self.min_route_length < 0:
            raise ValueError(f"min_route_length must be >= 0, got {self.min_route_length}")
        if self.robot_start is not None:
            if len(self.robot_start) != 3:
                raise ValueError(f"robot_start must be (x, y, heading), got {self.robot_start!r}")
            object.__setattr__(self, "robot_start", tuple(float(v) for v in self.robot_start))
        if self.goal is not None:
            if len(self.goal) != 2:
                raise ValueError(f"goal must be (x, y), got {self.goal!r}")
            object.__setattr__(self, "goal", tuple(float(v) for v in self.goal))
        if self.start_time is not None and not math.isfinite(self.start_time):
            raise ValueError(f"start_time must be finite, got {self.start_time}")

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
    def from_kwargs(cls, **kwargs: Any) -> EnvConfig:
        """Build from keyword config; unknown keys are an error naming the valid ones."""
        valid = {f.name for f in fields(cls)}
        unknown = set(kwargs) - valid
        if unknown:
            raise ValueError(f"unknown env config key(s) {sorted(unknown)}; valid: {sorted(valid)}")
        return cls(**kwargs)
