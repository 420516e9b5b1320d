"""Reward terms of the warehouse navigation env (weights in :class:`envs.config.RewardWeights`).

``reward = sum(weight[name] * term[name])`` over :data:`envs.config.REWARD_TERMS`.

=======================  ==========================================================  ======
term                     value per step                                              weight
=======================  ==========================================================  ======
``progress``             reduction of the goal distance this step [m]                 1.0
``goal``                 1 on the step the goal is reached (the episode ends)         10.0
``collision``            new contacts this step, human or static                      -10.0
``discomfort``           sum over visible people of max(0, 1.2 m - surface dist) [m]  -0.2
``predicted_collision``  1 when the robot's constant-velocity rollout over the        -0.1
                         forecast horizon meets a forecast position at that step
=======================  ==========================================================  ======

With ``terminate_on_collision`` (default) a contact also ends the episode, so a 6 m
route is worth at least 6 + 10 and a collision costs 10 plus the progress left undone.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numba import njit

from envs.config import REWARD_TERMS, RewardWeights
from thor_sim.metrics.episode import PERSONAL_DISTANCE  # [m] discomfort starts inside it


@njit(cache=True)
def _discomfort(people_d2: np.ndarray, reach: float) -> float:
    total = 0.0
    for j in range(people_d2.shape[0]):
        total += max(0.0, PERSONAL_DISTANCE - (math.sqrt(people_d2[j]) - reach))
    return total


def discomfort(people_d2: np.ndarray | Sequence[float], reach: float) -> float:
    """Sum over people of ``max(0, 1.2 m - surface distance)`` [m], from the squared
    centre distances (M,) [m²] and ``reach`` = robot radius + person radius [m]."""
    return float(_discomfort(np.asarray(people_d2, dtype=np.float64), float(reach)))


@njit(cache=True)
def _predicted_collision(
    forecast_world: np.ndarray,
    x: float,
    y: float,
    vx: float,
    vy: float,
    horizon_times: np.ndarray,
    reach2: float,
) -> float:
    for t in range(horizon_times.shape[0]):
        rx, ry = x + horizon_times[t] * vx, y + horizon_times[t] * vy
        for m in range(forecast_world.shape[0]):
            dx, dy = forecast_world[m, t, 0] - rx, forecast_world[m, t, 1] - ry
            if dx * dx + dy * dy < reach2:
                return 1.0
    return 0.0


def predicted_collision(
    forecast_world: np.ndarray | None,
    position: np.ndarray,
    velocity: np.ndarray,
    horizon_times: np.ndarray,
    reach: float,
) -> float:
    """1.0 when the robot's constant-velocity rollout from ``position`` (2,) [m] at
    ``velocity`` (2,) [m/s] over ``horizon_times`` (H,) [s] comes within ``reach`` [m] of
    a forecast position (M, H, 2) [m] at the matching step; 0.0 without forecasts."""
    if forecast_world is None or not len(forecast_world):
        return 0.0
    (x, y), (vx, vy) = position.tolist(), velocity.tolist()
    return float(
        _predicted_collision(
            forecast_world, x, y, vx, vy, horizon_times, float(reach) * float(reach)
        )
    )


def reward_terms(
    *,
    progress: float,
    reached: bool,
    n_new_contacts: int,
    people_d2: np.ndarray | Sequence[float],
    forecast_world: np.ndarray | None,
    position: np.ndarray,
    velocity: np.ndarray,
    horizon_times: np.ndarray,
    reach: float,
) -> dict[str, float]:
    """The value of every term of :data:`REWARD_TERMS` for one step (see
    :class:`envs.config.RewardWeights` for their meaning)."""
    return step_terms(
        progress,
        reached,
        n_new_contacts,
        discomfort(people_d2, reach),
        predicted_collision(forecast_world, position, velocity, horizon_times, reach),
    )


def step_terms(
    progress: float,
    reached: bool,
    n_new_contacts: int,
    discomfort: float,
    predicted_collision: float,
) -> dict[str, float]:
    """:func:`reward_terms` of the ``discomfort`` and ``predicted_collision`` worked out
    already (e.g. by the observation kernel, :meth:`envs.observation.RobotObservation.observe_step`)."""
    return {
        "progress": progress,
        "goal": 1.0 if reached else 0.0,
        "collision": float(n_new_contacts),
        "discomfort": discomfort,
        "predicted_collision": predicted_collision,
    }


def weigh(terms: dict[str, float], weights: RewardWeights) -> tuple[float, dict[str, float]]:
    """``(reward, weighted terms)`` of ``terms`` under ``weights``."""
    return Weigh(weights)(terms)


class Weigh:
    """:func:`weigh` under fixed ``weights`` (read once)."""

    def __init__(self, weights: RewardWeights) -> None:
        self._weights = tuple((name, getattr(weights, name)) for name in REWARD_TERMS)

    def __call__(self, terms: dict[str, float]) -> tuple[float, dict[str, float]]:
        """``(reward, weighted terms)`` of ``terms``."""
        weighted = {name: weight * terms[name] for name, weight in self._weights}
        return float(sum(weighted.values())), weighted
