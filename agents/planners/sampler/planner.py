"""``predictive-sampler``: sampled (speed, turn) commands scored against forecast positions."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from agents.planners.sampler.kernels import (
    goal_progress,
    grid_decisions,
    obstacle_points_compiled,
    people_terms,
    static_terms,
)
from agents.protocol import (
    Observation,
    RobotLimits,
    ScriptedPolicy,
    check_non_negative,
    check_positive,
    is_batched,
)
from envs.config import EnvConfig
from envs.dynamics import unicycle_targets
from envs.observation import PER_PERSON_SHAPES
from envs.robot import PREDICTION_LENGTH, holonomic_rollout, unicycle_rollout
from thor_sim.limits import MAX_PLANNER_SAMPLES

# --------------------------------------------------------------------------- predictive-sampler
OBSTACLE_SUBDIVISIONS = 3  # interpolated points between neighbouring hits
OBSTACLE_MAX_GAP = 1.5  # [m] neighbouring hits farther apart are not joined


def obstacle_points(
    ranges: np.ndarray,
    ray_range: float,
    subdivisions: int = OBSTACLE_SUBDIVISIONS,
    max_gap: float = OBSTACLE_MAX_GAP,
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


DECISION_ENTRIES: tuple[str, ...] = (
    "robot",
    "ranges",
    "people_position",
    "forecast",
    "forecast_mask",
    "people_mask",
)
"""The observation entries :func:`agents.planners.sampler.kernels.grid_decisions` reads, in order
(and all that :meth:`PredictiveSampler.scores` reads)."""


@dataclass(frozen=True)
class PredictiveSampler(ScriptedPolicy):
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

    reads: ClassVar[tuple[str, ...]] = DECISION_ENTRIES
    """The observation entries it decides from (a batching caller stacks only these)."""
    ENV_FIELDS: ClassVar[frozenset[str]] = frozenset({"limits", "ray_range"})
    """Fields :meth:`from_env` takes from the env config (not policy parameters)."""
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
    _discount_pow: np.ndarray = field(init=False, repr=False, compare=False)  # γ^t (T,)
    _collision_pow: np.ndarray = field(init=False, repr=False, compare=False)  # κ^t (T,)
    # the grid's unicycle commands: speed (C,) [m/s], turn rate (C,) [rad/s]
    _grid_commands: tuple[np.ndarray, np.ndarray] = field(init=False, repr=False, compare=False)

    @classmethod
    def from_env(cls, config: EnvConfig, **params: Any) -> PredictiveSampler:
        """The sampler for the env ``config``: its robot limits and ray range."""
        limits = RobotLimits.from_env_config(config)
        return cls(limits=limits, ray_range=config.ray_range, **params)

    def __post_init__(self) -> None:
        object.__setattr__(self, "speed_levels", tuple(float(v) for v in self.speed_levels))
        object.__setattr__(self, "turn_levels", tuple(float(v) for v in self.turn_levels))
        for name in ("speed_levels", "turn_levels"):
            levels = np.asarray(getattr(self, name))
            if len(levels) == 0 or not np.all(np.isfinite(levels)) or np.any(np.abs(levels) > 1):
                raise ValueError(
                    f"{name} must be non-empty values in [-1, 1], got {levels.tolist()}"
                )
        if not isinstance(self.seed, int) or isinstance(self.seed, bool) or self.seed < 0:
            raise ValueError(f"seed must be an integer >= 0, got {self.seed!r}")
        if not isinstance(self.n_random, int) or self.n_random < 0:
            raise ValueError(f"n_random must be an integer >= 0, got {self.n_random!r}")
        per_speed = len(self.turn_levels) if self.limits.robot_model == "unicycle" else 16
        grid = len(self.speed_levels) * per_speed
        if grid + self.n_random > MAX_PLANNER_SAMPLES:
            raise ValueError(
                f"speed_levels, turn_levels and n_random give {grid + self.n_random} candidate "
                f"commands; at most {MAX_PLANNER_SAMPLES} are allowed "
                "(thor_sim.limits.MAX_PLANNER_SAMPLES)"
            )
        check_non_negative(
            self,
            ("progress_weight", "static_weight", "people_weight", "collision_penalty"),
        )
        check_positive(self, ("static_margin", "people_margin", "ray_range"))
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
        if self.limits.robot_model == "unicycle":
            commands = self.unicycle_commands(grid)
            object.__setattr__(self, "_grid_commands", commands)
        steps = np.arange(PREDICTION_LENGTH)
        object.__setattr__(self, "_discount_pow", self.discount**steps)
        object.__setattr__(self, "_collision_pow", self.collision_discount**steps)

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
        speed, turn = self.unicycle_commands(actions)
        return unicycle_rollout(speed, turn, robot[2], robot[4], lim)

    def unicycle_commands(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Normalised unicycle actions (C, 2) → forward speed (C,) [m/s] and turn rate
        (C,) [rad/s] (reverse speed scaled by ``max_reverse_speed``)."""
        lim = self.limits
        a = np.ascontiguousarray(actions, dtype=np.float64)
        return unicycle_targets(a, lim.max_speed, lim.max_reverse_speed, lim.max_turn_rate)

    def scores(self, actions: np.ndarray, obs: dict[str, np.ndarray]) -> np.ndarray:
        """(C,) score of each candidate action (C, 2); see the class docstring.

        The compiled kernels of :mod:`agents.planners.sampler.kernels`, bit-identical to
        :meth:`scores_numpy` (the direct formulation, kept for the equivalence tests).
        """
        lim = self.limits
        t_steps = PREDICTION_LENGTH
        paths = self.rollout(actions, obs)  # the env's step (envs.dynamics), compiled
        goal = obs["robot"][:2]
        d0 = float(np.hypot(goal[0], goal[1]))
        scale = lim.max_speed * lim.dt * t_steps
        progress = goal_progress(paths, float(goal[0]), float(goal[1]), d0, scale)
        ranges = np.ascontiguousarray(obs["ranges"], dtype=np.float64)
        points = obstacle_points_compiled(
            ranges, self.ray_range, OBSTACLE_SUBDIVISIONS, OBSTACLE_MAX_GAP
        )
        static_cost, collide = static_terms(paths, points, lim.robot_radius, self.static_margin)
        mask = obs["people_mask"] > 0.5
        if mask.any():
            held = np.repeat(obs["people_position"][:, None], t_steps, axis=1)  # (K, T, 2)
            has_fc = (obs["forecast_mask"] > 0.5)[:, None, None]
            future = np.where(has_fc, obs["forecast"][:, :t_steps], held)[mask]  # (M, T, 2)
            people_cost, people_hit = people_terms(
                paths,
                np.ascontiguousarray(future, dtype=np.float64),
                lim.robot_radius + lim.person_radius,
                self.people_margin,
                self._discount_pow,
                self._collision_pow,
            )
        else:
            people_cost = people_hit = np.zeros(len(actions))
        return (
            self.progress_weight * progress
            - self.static_weight * static_cost
            - self.people_weight * people_cost
            - self.collision_penalty * (collide.astype(float) + people_hit)
        )

    def scores_numpy(self, actions: np.ndarray, obs: dict[str, np.ndarray]) -> np.ndarray:
        """:meth:`scores` in direct numpy (the reference the compiled kernels match)."""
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
            # a·b written out (a BLAS matmul may fuse the multiply-adds: other rounding)
            dot = flat[:, :1] * points[:, 0][None] + flat[:, 1:] * points[:, 1][None]
            sq = (
                (flat * flat).sum(axis=1)[:, None] + (points * points).sum(axis=1)[None] - 2.0 * dot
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

    def predict(
        self,
        observation: Observation,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, Any]:
        """Actions (2,) for one observation, (N, 2) for a batch (as :meth:`act` on each).

        A unicycle sampler without random candidates decides every observation of the
        batch in one compiled call (:func:`agents.planners.sampler.kernels.grid_decisions`: the
        scores of :meth:`scores` and their first argmax, bit for bit).
        """
        if self.n_random or self.limits.robot_model != "unicycle":
            return super().predict(observation, state, episode_start, deterministic)
        inputs, batched = decision_inputs(observation)
        lim = self.limits
        geometry = np.array(
            [
                lim.dt,
                lim.max_acceleration,
                lim.max_angular_acceleration,
                lim.max_speed * lim.dt * PREDICTION_LENGTH,
                self.ray_range,
                OBSTACLE_MAX_GAP,
                lim.robot_radius,
                self.static_margin,
                lim.robot_radius + lim.person_radius,
                self.people_margin,
            ]
        )
        weights = np.array(
            [self.progress_weight, self.static_weight, self.people_weight, self.collision_penalty]
        )
        speed, turn = self._grid_commands
        best = grid_decisions(
            speed,
            turn,
            *inputs,
            geometry,
            weights,
            self._discount_pow,
            self._collision_pow,
            OBSTACLE_SUBDIVISIONS,
        )
        actions = self._grid[best].astype(np.float32)
        return (actions if batched else actions[0]), state


def decision_inputs(observation: Observation) -> tuple[list[np.ndarray], bool]:
    """The :data:`DECISION_ENTRIES` of one or a batch of observations as contiguous
    float64 arrays with a leading batch axis (shapes as :func:`structure_observation`),
    and whether the observation was batched."""
    missing = [name for name in DECISION_ENTRIES if name not in observation]
    if missing:
        raise ValueError(f"observation lacks the entries {missing} the sampler reads")
    batched = is_batched(observation)
    robot = np.asarray(observation["robot"], dtype=np.float64)
    n = len(robot) if batched else 1
    mask = np.ascontiguousarray(observation["people_mask"], dtype=np.float64).reshape(n, -1)
    k = mask.shape[1]
    out = [robot.reshape(n, 5)]
    for name in ("ranges", "people_position", "forecast", "forecast_mask"):
        arr = np.ascontiguousarray(observation[name], dtype=np.float64)
        shape = (n, k, *PER_PERSON_SHAPES[name]) if name in PER_PERSON_SHAPES else (n, -1)
        try:
            out.append(arr.reshape(shape))
        except ValueError:
            raise ValueError(
                f"observation[{name!r}] has shape {arr.shape}; expected {n} × {shape[1:]} "
                f"({k} people from people_mask)"
            ) from None
    out.append(mask)
    return out, batched
