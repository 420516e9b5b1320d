"""The policy protocol (stable-baselines3's ``predict``), robot limits and the helpers every
scripted policy shares: batching, observation reshaping, flattening, parameter checks."""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any, ClassVar, Final

import numpy as np

from envs.config import ROBOT_MODELS, EnvConfig
from envs.observation import PER_PERSON_SHAPES
from envs.rollout import PredictingPolicy

logger = logging.getLogger(__name__)

Observation = Mapping[str, np.ndarray]


Policy = PredictingPolicy
"""stable-baselines3's prediction protocol (:class:`envs.rollout.PredictingPolicy`: the
one definition, shared with the episode loop)."""


_ENV_DEFAULTS: Final[EnvConfig] = EnvConfig()


@dataclass(frozen=True)
class RobotLimits:
    """What a scripted policy knows about the robot (copied from :class:`EnvConfig`).

    Attributes:
        robot_model: ``unicycle`` or ``holonomic``.
        max_speed [m/s], max_reverse_speed [m/s], max_turn_rate [rad/s],
        max_acceleration [m/s²], max_angular_acceleration [rad/s²], dt [s],
        robot_radius [m], person_radius [m], goal_radius [m].
    """

    # Defaults are the environment's defaults (one source of truth: EnvConfig).
    robot_model: str = _ENV_DEFAULTS.robot_model
    max_speed: float = _ENV_DEFAULTS.max_speed
    max_reverse_speed: float = _ENV_DEFAULTS.max_reverse_speed
    max_turn_rate: float = _ENV_DEFAULTS.max_turn_rate
    max_acceleration: float = _ENV_DEFAULTS.max_acceleration
    max_angular_acceleration: float = _ENV_DEFAULTS.max_angular_acceleration
    dt: float = _ENV_DEFAULTS.dt
    robot_radius: float = _ENV_DEFAULTS.robot_radius
    person_radius: float = _ENV_DEFAULTS.person_radius
    goal_radius: float = _ENV_DEFAULTS.goal_radius

    def __post_init__(self) -> None:
        if self.robot_model not in ROBOT_MODELS:
            raise ValueError(
                f"robot_model must be one of {list(ROBOT_MODELS)}, got {self.robot_model!r}"
            )
        for f in fields(self):
            if f.name == "robot_model":
                continue
            v = getattr(self, f.name)
            if not isinstance(v, int | float) or not math.isfinite(v) or v < 0:
                raise ValueError(f"RobotLimits.{f.name} must be a finite number >= 0, got {v!r}")

    @classmethod
    def from_env_config(cls, config: EnvConfig) -> RobotLimits:
        """The limits of the robot configured in ``config``."""
        return cls(**{f.name: getattr(config, f.name) for f in fields(cls)})


# --------------------------------------------------------------------------- helpers
def is_batched(observation: Observation) -> bool:
    """True when ``observation["robot"]`` has a leading env axis ((N, 5))."""
    robot = np.asarray(observation["robot"])
    if robot.ndim not in (1, 2) or robot.shape[-1] != 5:
        raise ValueError(f"observation['robot'] must be (5,) or (N, 5), got {robot.shape}")
    return robot.ndim == 2


_PER_PERSON = PER_PERSON_SHAPES  # the env's observation schema (envs.observation)


def structure_observation(observation: Observation) -> tuple[dict[str, np.ndarray], bool]:
    """Observation entries as float64 arrays of logical shape with a leading batch axis.

    Accepts the env's flat entries (``people_position`` (2K,), ``forecast`` (24K,), ...)
    or already structured ones ((K, 2), (K, 12, 2), ...), single or batched. Returns
    ``({name: (N, ...)}, batched)``: ``people_position`` (N, K, 2), ``forecast``
    (N, K, 12, 2), ``people_mask`` (N, K), ``ranges`` (N, R), ``robot`` (N, 5).
    """
    batched = is_batched(observation)
    robot = np.asarray(observation["robot"], dtype=np.float64)
    n = len(robot) if batched else 1
    mask = np.asarray(observation["people_mask"], dtype=np.float64).reshape(n, -1)
    k = mask.shape[1]
    obs = {"robot": robot.reshape(n, 5), "people_mask": mask}
    for name, value in observation.items():
        if name in obs:
            continue
        arr = np.asarray(value, dtype=np.float64)
        if name in _PER_PERSON:
            try:
                arr = arr.reshape(n, k, *_PER_PERSON[name])
            except ValueError:
                raise ValueError(
                    f"observation[{name!r}] has shape {arr.shape}; expected {k} people "
                    f"(from people_mask) × {_PER_PERSON[name]}"
                ) from None
        else:
            arr = arr.reshape(n, -1)
        obs[name] = arr
    return obs, batched


def clip_speed(speed: np.ndarray, limits: RobotLimits) -> np.ndarray:
    """Forward speed [m/s] → normalised action in [-1, 1]."""
    fwd = speed / limits.max_speed
    rev = speed / limits.max_reverse_speed if limits.max_reverse_speed > 0 else 0.0 * speed
    return np.clip(np.where(speed >= 0, fwd, rev), -1.0, 1.0)


class ScriptedPolicy:
    """Batches :meth:`act` (one observation → action (2,)) under ``predict``; builds
    itself from the env config (:meth:`from_env`)."""

    ENV_FIELDS: ClassVar[frozenset[str]] = frozenset({"limits"})
    """Fields :meth:`from_env` takes from the env config (not policy parameters)."""
    limits: RobotLimits

    @classmethod
    def from_env(cls, config: EnvConfig, **params: Any) -> Any:
        """The policy for the env ``config`` (its :class:`RobotLimits`) with ``params``."""
        return cls(limits=RobotLimits.from_env_config(config), **params)  # type: ignore[call-arg]

    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        """Action (2,) in [-1, 1] for one un-batched observation."""
        raise NotImplementedError

    def predict(
        self,
        observation: Observation,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, Any]:
        """Actions (2,) for one observation, (N, 2) for a batch; ``state`` passes through."""
        obs, batched = structure_observation(observation)
        n = len(obs["robot"])
        actions = np.stack([self.act({k: v[i] for k, v in obs.items()}) for i in range(n)])
        actions = actions.astype(np.float32)
        return (actions if batched else actions[0]), state


def goal_command(
    goal: np.ndarray, limits: RobotLimits, turn_gain: float, slowdown_distance: float
) -> np.ndarray:
    """Goal-seeking action (2,) for a goal (x, y) [m] in the robot frame.

    Unicycle: turn rate ``turn_gain · bearing`` (saturated), forward speed
    ``max_speed · max(0, cos bearing) · min(1, distance / slowdown_distance)``.
    Holonomic: velocity towards the goal, scaled down inside ``slowdown_distance``.
    """
    distance = float(np.hypot(goal[0], goal[1]))
    if distance <= 1e-9:
        return np.zeros(2)
    scale = min(1.0, distance / slowdown_distance) if slowdown_distance > 0 else 1.0
    if limits.robot_model == "holonomic":
        return np.array([goal[0], goal[1]]) / distance * scale
    bearing = math.atan2(goal[1], goal[0])
    turn = np.clip(turn_gain * bearing / limits.max_turn_rate, -1.0, 1.0)
    speed = max(0.0, math.cos(bearing)) * scale
    return np.array([speed, turn])


def flatten_observation(observation: Observation, keys: tuple[str, ...]) -> np.ndarray:
    """Dict observation → (D,) or batched (N, D) float32, concatenating ``keys`` in order
    (the layout of ``gymnasium.wrappers.FlattenObservation`` for Box sub-spaces)."""
    batched = is_batched(observation)
    missing = [k for k in keys if k not in observation]
    if missing:
        raise ValueError(f"observation lacks key(s) {missing}; the policy expects {list(keys)}")
    if batched:
        n = len(observation["robot"])
        parts = [np.asarray(observation[k], dtype=np.float32).reshape(n, -1) for k in keys]
        return np.concatenate(parts, axis=1)
    return np.concatenate([np.asarray(observation[k], dtype=np.float32).ravel() for k in keys])


def check_positive(obj: Any, names: tuple[str, ...]) -> None:
    for name in names:
        v = getattr(obj, name)
        if not isinstance(v, int | float) or not math.isfinite(v) or v <= 0:
            raise ValueError(f"{type(obj).__name__}.{name} must be a positive number, got {v!r}")


def check_non_negative(obj: Any, names: tuple[str, ...]) -> None:
    for name in names:
        v = getattr(obj, name)
        if not isinstance(v, int | float) or not math.isfinite(v) or v < 0:
            raise ValueError(f"{type(obj).__name__}.{name} must be a number >= 0, got {v!r}")
