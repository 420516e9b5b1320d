"""Robot policies behind stable-baselines3's ``predict`` protocol.

Every policy answers ``predict(observation, state=None, episode_start=None,
deterministic=False) -> (actions, state)`` for one observation dict of
``ThorSim/WarehouseNav-v1`` (actions (2,)) or a batch with a leading env axis (actions
(N, 2)), so scripted and trained policies share one evaluation loop.

Scripted policies (registry names):

- ``goal-seeker``: turn towards the goal and drive; ignores people.
- ``reactive-stop``: goal-seeker that slows down, then stops, when a visible person is
  ahead within a distance.
- ``predictive-sampler``: samples (speed, turn) commands, rolls the robot forward over the
  12 × 0.4 s forecast horizon and scores each on goal progress, clearance to static
  obstacles (points reconstructed from the range readings) and clearance to the people's
  *forecast* positions at matching time steps.

Trained stable-baselines3 policies load by path (``DIR`` or ``DIR/model.zip``) wherever a
name is accepted: :func:`get_policy`. Loading runs no code from the files
(:mod:`agents.trained`; its names ``TrainedPolicy``, ``load_trained_policy``,
``PolicyFileError``, ``MODEL_FILE``, ``METADATA_FILE`` are re-exported here).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Final, Protocol, runtime_checkable

import numpy as np

from envs.config import ROBOT_MODELS, EnvConfig
from envs.observation import PER_PERSON_SHAPES
from envs.robot import holonomic_rollout, unicycle_rollout

logger = logging.getLogger(__name__)

Observation = Mapping[str, np.ndarray]


@runtime_checkable
class Policy(Protocol):
    """stable-baselines3's prediction protocol."""

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, Any]: ...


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


def _clip_speed(speed: np.ndarray, limits: RobotLimits) -> np.ndarray:
    """Forward speed [m/s] → normalised action in [-1, 1]."""
    fwd = speed / limits.max_speed
    rev = speed / limits.max_reverse_speed if limits.max_reverse_speed > 0 else 0.0 * speed
    return np.clip(np.where(speed >= 0, fwd, rev), -1.0, 1.0)


class _ScriptedPolicy:
    """Batches :meth:`act` (one observation → action (2,)) under ``predict``."""

    limits: RobotLimits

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


# --------------------------------------------------------------------------- goal-seeker
@dataclass(frozen=True)
class GoalSeeker(_ScriptedPolicy):
    """``goal-seeker``: turn towards the goal and drive at full speed; ignores people.

    Attributes:
        limits: the robot.
        turn_gain: turn rate per radian of bearing to the goal [1/s].
        slowdown_distance: speed ramps down linearly inside this goal distance [m].
    """

    limits: RobotLimits = field(default_factory=RobotLimits)
    turn_gain: float = 2.0
    slowdown_distance: float = 0.8

    def __post_init__(self) -> None:
        _positive(self, ("turn_gain",))
        _non_negative(self, ("slowdown_distance",))

    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        return goal_command(obs["robot"][:2], self.limits, self.turn_gain, self.slowdown_distance)


# --------------------------------------------------------------------------- reactive-stop
@dataclass(frozen=True)
class ReactiveStop(_ScriptedPolicy):
    """``reactive-stop``: goal-seeker that slows down for, then stops at, people ahead.

    A visible person (``people_mask``) is *ahead* when their position projected on the
    commanded direction of motion is positive and their lateral offset is below
    ``robot_radius + person_radius + lateral_margin``. With ``d`` the centre distance to
    the nearest person ahead, the speed is scaled by
    ``clip((d - stop_distance) / (slow_distance - stop_distance), 0, 1)``: zero at or
    inside ``stop_distance``, full beyond ``slow_distance``. Turning is not limited, so the
    robot can still turn away.

    Attributes:
        limits: the robot.
        turn_gain, slowdown_distance: as :class:`GoalSeeker`.
        stop_distance: centre distance [m] at or below which the robot stops.
        slow_distance: centre distance [m] below which the robot slows down.
        lateral_margin: extra half-width of the corridor ahead [m].
    """

    limits: RobotLimits = field(default_factory=RobotLimits)
    turn_gain: float = 2.0
    slowdown_distance: float = 0.8
    stop_distance: float = 1.2
    slow_distance: float = 2.5
    lateral_margin: float = 0.3

    def __post_init__(self) -> None:
        _positive(self, ("turn_gain",))
        _non_negative(self, ("slowdown_distance", "stop_distance", "lateral_margin"))
        if self.slow_distance <= self.stop_distance:
            raise ValueError(
                f"slow_distance ({self.slow_distance} m) must exceed stop_distance "
                f"({self.stop_distance} m)"
            )

    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        lim = self.limits
        action = goal_command(obs["robot"][:2], lim, self.turn_gain, self.slowdown_distance)
        if lim.robot_model == "holonomic":
            norm = float(np.hypot(*action))
            direction = action / norm if norm > 0 else np.array([1.0, 0.0])
        else:
            direction = np.array([1.0 if action[0] >= 0 else -1.0, 0.0])
        people = obs["people_position"][obs["people_mask"] > 0.5]  # (M, 2)
        along = people @ direction
        lateral = np.abs(people[:, 0] * direction[1] - people[:, 1] * direction[0])
        half_width = lim.robot_radius + lim.person_radius + self.lateral_margin
        ahead = (along > 0) & (lateral < half_width)
        if ahead.any():
            d = float(np.min(np.hypot(people[ahead, 0], people[ahead, 1])))
            factor = np.clip(
                (d - self.stop_distance) / (self.slow_distance - self.stop_distance), 0.0, 1.0
            )
            if lim.robot_model == "holonomic":
                action = action * factor
            else:
                action = np.array([action[0] * factor, action[1]])
        return action


# --------------------------------------------------------------------------- predictive-sampler
def obstacle_points(
    ranges: np.ndarray, ray_range: float, subdivisions: int = 3, max_gap: float = 1.5
) -> np.ndarray:
    """Static obstacle points (P, 2) [m] in the robot frame from range readings (R,).

    Ray ``i`` points at angle ``2πi/R`` from the heading; readings below ``ray_range``
    are hits. Neighbouring hits closer than ``max_gap`` [m] are joined by
    ``subdivisions`` interpolated points (walls between sparse rays).
    """
    r = len(ranges)
    angles = 2 * np.pi * np.arange(r) / r
    hits = np.stack([ranges * np.cos(angles), ranges * np.sin(angles)], axis=-1)  # (R, 2)
    hit = ranges < ray_range - 1e-6
    nxt = np.roll(np.arange(r), -1)
    pair = hit & hit[nxt] & (np.hypot(*(hits[nxt] - hits).T) < max_gap)
    a, b = hits[pair], hits[nxt][pair]  # (Q, 2)
    t = (np.arange(1, subdivisions + 1) / (subdivisions + 1))[None, :, None]  # (1, S, 1)
    between = (a[:, None] + t * (b - a)[:, None]).reshape(-1, 2)
    return np.concatenate([hits[hit], between])


@dataclass(frozen=True)
class PredictiveSampler(_ScriptedPolicy):
    """``predictive-sampler``: sampling-based local planner over the people's forecasts.

    Candidates: the grid ``speed_levels × turn_levels`` (normalised actions; unicycle) or
    ``speed_levels × headings`` (holonomic: forward speed fraction × 16 directions), plus
    ``n_random`` uniform samples from a ``seed``-ed generator. Each candidate command is
    held for the 12-step, 0.4 s horizon and rolled out under the acceleration limits
    (:func:`unicycle_rollout`). Score (higher is better)::

        progress_weight  · (d_goal now − min_t d_goal(t)) / (max_speed · horizon)
      − static_weight    · max(0, static_margin − min_t clearance_static(t)) / static_margin
      − people_weight    · max_t max_j γ^t · max(0, people_margin − clearance_j(t)) / people_margin
      − collision_penalty · ([static clearance < 0] + κ^t₀ · [people clearance < 0 at t₀])

    where ``clearance_static(t)`` is the distance from the robot's edge to the nearest
    obstacle point (:func:`obstacle_points`) and ``clearance_j(t)`` the surface distance
    to person j's *forecast* position at the matching step t (``forecast[j, t-1]``,
    people with ``forecast_mask``). People without a forecast (predictor ``none``, or no
    full history yet) are held at their current position for the whole horizon — so a
    better predictor gives the planner better clearances, and ``oracle`` shows the upper
    bound. ``γ = discount`` down-weights far-future proximity (forecasts grow uncertain);
    a forecast contact with a person is penalised by ``κ = collision_discount`` raised to
    its first step t₀ (0-based), so imminent contacts weigh most; static contacts are
    penalised at any step. Ties go to the first candidate in grid order.
    The scoring is vectorised over candidates × steps × people.

    Attributes:
        limits: the robot.
        speed_levels: normalised forward speeds of the grid.
        turn_levels: normalised turn rates of the grid (unicycle).
        n_random: extra uniformly random candidates per decision.
        seed: seed of the random candidates.
        progress_weight, static_weight, people_weight, collision_penalty: score weights.
        static_margin: desired clearance to obstacles [m].
        people_margin: desired surface clearance to people [m].
        discount: per-step weight of people proximity (0 < γ ≤ 1).
        collision_discount: per-step weight κ of a forecast contact with a person (0 < κ ≤ 1).
    """

    limits: RobotLimits = field(default_factory=RobotLimits)
    speed_levels: tuple[float, ...] = (-0.5, 0.0, 0.25, 0.5, 0.75, 1.0)
    turn_levels: tuple[float, ...] = (-1.0, -0.6, -0.3, -0.1, 0.0, 0.1, 0.3, 0.6, 1.0)
    n_random: int = 0
    seed: int = 0
    progress_weight: float = 1.0
    static_weight: float = 0.5
    people_weight: float = 1.0
    collision_penalty: float = 10.0
    static_margin: float = 0.3
    people_margin: float = 0.6
    discount: float = 0.9
    collision_discount: float = 0.8
    ray_range: float = field(default=5.0, repr=False)
    _rng: np.random.Generator = field(init=False, repr=False, compare=False)
    _grid: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "speed_levels", tuple(float(v) for v in self.speed_levels))
        object.__setattr__(self, "turn_levels", tuple(float(v) for v in self.turn_levels))
        for name in ("speed_levels", "turn_levels"):
            levels = np.asarray(getattr(self, name))
            if len(levels) == 0 or not np.all(np.isfinite(levels)) or np.any(np.abs(levels) > 1):
                raise ValueError(
                    f"{name} must be non-empty values in [-1, 1], got {levels.tolist()}"
                )
        if not isinstance(self.n_random, int) or self.n_random < 0:
            raise ValueError(f"n_random must be an integer >= 0, got {self.n_random!r}")
        _non_negative(
            self,
            ("progress_weight", "static_weight", "people_weight", "collision_penalty"),
        )
        _positive(self, ("static_margin", "people_margin", "ray_range"))
        if not 0 < self.discount <= 1:
            raise ValueError(f"discount must be in (0, 1], got {self.discount}")
        if not 0 < self.collision_discount <= 1:
            raise ValueError(f"collision_discount must be in (0, 1], got {self.collision_discount}")
        object.__setattr__(self, "_rng", np.random.default_rng(self.seed))
        speeds = np.asarray(self.speed_levels)
        if self.limits.robot_model == "holonomic":
            angles = 2 * np.pi * np.arange(16) / 16
            second = np.stack([np.cos(angles), np.sin(angles)], axis=-1)  # unit directions
            grid = (speeds[:, None, None] * second[None]).reshape(-1, 2)
            grid = np.unique(np.round(grid, 12), axis=0)
        else:
            s, w = np.meshgrid(speeds, np.asarray(self.turn_levels), indexing="ij")
            grid = np.stack([s.ravel(), w.ravel()], axis=-1)
        object.__setattr__(self, "_grid", grid)

    @property
    def grid(self) -> np.ndarray:
        """(C, 2) the deterministic candidate actions, in tie-breaking order."""
        return self._grid.copy()

    def candidates(self) -> np.ndarray:
        """(C + n_random, 2) candidate actions for one decision."""
        if self.n_random == 0:
            return self._grid
        extra = self._rng.uniform(-1.0, 1.0, size=(self.n_random, 2))
        if self.limits.robot_model == "holonomic":
            norm = np.maximum(1.0, np.hypot(extra[:, 0], extra[:, 1]))[:, None]
            extra = extra / norm
        return np.concatenate([self._grid, extra])

    def rollout(self, actions: np.ndarray, obs: dict[str, np.ndarray]) -> np.ndarray:
        """Robot-frame positions (C, 12, 2) [m] of candidate actions (C, 2)."""
        lim = self.limits
        robot = obs["robot"]
        if lim.robot_model == "holonomic":
            return holonomic_rollout(actions * lim.max_speed, robot[2:4], lim)
        speed = np.where(
            actions[:, 0] >= 0, actions[:, 0] * lim.max_speed, actions[:, 0] * lim.max_reverse_speed
        )
        return unicycle_rollout(speed, actions[:, 1] * lim.max_turn_rate, robot[2], robot[4], lim)

    def scores(self, actions: np.ndarray, obs: dict[str, np.ndarray]) -> np.ndarray:
        """(C,) score of each candidate action (C, 2); see the class docstring."""
        lim = self.limits
        paths = self.rollout(actions, obs)  # (C, T, 2)
        t_steps = paths.shape[1]
        goal = obs["robot"][:2]
        d0 = float(np.hypot(goal[0], goal[1]))
        d_goal = np.hypot(paths[..., 0] - goal[0], paths[..., 1] - goal[1])  # (C, T)
        scale = lim.max_speed * lim.dt * t_steps
        progress = (d0 - np.maximum(d_goal.min(axis=1), 0.0)) / scale
        # static obstacles
        points = obstacle_points(obs["ranges"], self.ray_range)
        static_cost = np.zeros(len(actions))
        collide = np.zeros(len(actions), dtype=bool)
        if len(points):
            flat = paths.reshape(-1, 2)  # (C·T, 2)
            sq = (
                (flat * flat).sum(axis=1)[:, None]
                + (points * points).sum(axis=1)[None]
                - 2.0 * (flat @ points.T)
            )  # (C·T, P) squared distances
            nearest = sq.reshape(len(actions), -1).min(axis=1)
            clear = np.sqrt(np.maximum(nearest, 0.0)) - lim.robot_radius
            static_cost = np.maximum(0.0, self.static_margin - clear) / self.static_margin
            collide |= clear < 0
        # people at the forecast (or held current) positions
        mask = obs["people_mask"] > 0.5
        people_cost = np.zeros(len(actions))
        if mask.any():
            held = np.repeat(obs["people_position"][:, None], t_steps, axis=1)  # (K, T, 2)
            has_fc = (obs["forecast_mask"] > 0.5)[:, None, None]
            future = np.where(has_fc, obs["forecast"][:, :t_steps], held)[mask]  # (M, T, 2)
            diff = paths[:, :, None, :] - future.transpose(1, 0, 2)[None]  # (C, T, M, 2)
            clear = np.sqrt(np.einsum("ctmk,ctmk->ctm", diff, diff)) - (
                lim.robot_radius + lim.person_radius
            )
            gamma = self.discount ** np.arange(t_steps)[None, :, None]
            proximity = gamma * np.maximum(0.0, self.people_margin - clear) / self.people_margin
            people_cost = proximity.max(axis=(1, 2))
            hit = (clear < 0).any(axis=2)  # (C, T)
            # Collisions with people weigh by how soon they come: gamma^(first step).
            first = np.where(hit.any(axis=1), hit.argmax(axis=1), t_steps)
            people_hit = np.where(first < t_steps, self.collision_discount**first, 0.0)
        else:
            people_hit = np.zeros(len(actions))
        return (
            self.progress_weight * progress
            - self.static_weight * static_cost
            - self.people_weight * people_cost
            - self.collision_penalty * (collide.astype(float) + people_hit)
        )

    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        actions = self.candidates()
        return actions[int(np.argmax(self.scores(actions, obs)))].copy()


# --------------------------------------------------------------------------- trained (SB3)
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


# --------------------------------------------------------------------------- registry
_POLICIES: Final[dict[str, type]] = {
    "goal-seeker": GoalSeeker,
    "reactive-stop": ReactiveStop,
    "predictive-sampler": PredictiveSampler,
}


def available_policies() -> list[str]:
    """Registry names of the scripted policies (trained ones load by path)."""
    return list(_POLICIES)


def is_policy_path(spec: str | Path) -> bool:
    """True when ``spec`` names a trained policy on disk rather than a registry name."""
    return isinstance(spec, Path) or str(spec) not in _POLICIES


def get_policy(
    spec: str | Path,
    *,
    env_config: EnvConfig | None = None,
    trust_pickle: bool | None = None,
    **params: Any,
) -> Policy:
    """A policy by registry name or trained-policy path.

    Args:
        spec: one of :func:`available_policies`, or a directory holding ``model.zip`` (or
            the ``.zip`` itself) written by :func:`agents.train.train_policy`.
        env_config: the environment the policy drives; scripted policies take their
            :class:`RobotLimits` (and ray range) from it (default: ``EnvConfig()``); a
            trained policy's spaces are checked against it (default: its training env).
        trust_pickle: trained policies only: load with SB3's unpickling ``load`` (runs code
            from the file). None reads ``THOR_SIM_TRUST_PICKLE`` (off unless set to 1).
        **params: scripted-policy parameters (the dataclass fields); unknown ones are an
            error. Trained policies take none.
    """
    if not is_policy_path(spec):
        cls = _POLICIES[str(spec)]
        config = env_config if env_config is not None else EnvConfig()
        valid = {f.name for f in fields(cls) if f.init and f.name not in ("limits", "ray_range")}
        unknown = set(params) - valid
        if unknown:
            raise ValueError(
                f"unknown parameter(s) {sorted(unknown)} for policy {spec!r}; valid: {sorted(valid)}"
            )
        extra: dict[str, Any] = {"ray_range": config.ray_range} if cls is PredictiveSampler else {}
        return cls(limits=RobotLimits.from_env_config(config), **extra, **params)
    if params:
        raise ValueError(f"trained policy {spec} takes no parameters, got {sorted(params)}")
    path = Path(spec)
    if not path.exists():
        raise ValueError(
            f"unknown policy {str(spec)!r}: expected one of {available_policies()} or the path "
            "of a trained policy (DIR or DIR/model.zip)"
        )
    from agents.trained import load_trained_policy

    return load_trained_policy(path, env_config=env_config, trust_pickle=trust_pickle)


_TRAINED_NAMES: Final[tuple[str, ...]] = (
    "MODEL_FILE",
    "METADATA_FILE",
    "PolicyFileError",
    "TrainedPolicy",
    "load_trained_policy",
)


def __getattr__(name: str) -> Any:
    """Re-export the trained-policy names of :mod:`agents.trained` (imported lazily: torch)."""
    if name in _TRAINED_NAMES:
        from agents import trained

        return getattr(trained, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _positive(obj: Any, names: tuple[str, ...]) -> None:
    for name in names:
        v = getattr(obj, name)
        if not isinstance(v, int | float) or not math.isfinite(v) or v <= 0:
            raise ValueError(f"{type(obj).__name__}.{name} must be a positive number, got {v!r}")


def _non_negative(obj: Any, names: tuple[str, ...]) -> None:
    for name in names:
        v = getattr(obj, name)
        if not isinstance(v, int | float) or not math.isfinite(v) or v < 0:
            raise ValueError(f"{type(obj).__name__}.{name} must be a number >= 0, got {v!r}")
