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
from typing import Final

import numpy as np

from envs.config import REWARD_TERMS, RewardWeights

PERSONAL_DISTANCE: Final[float] = 1.2  # [m] discomfort starts inside this surface distance


def discomfort(people_d2: Sequence[float], reach: float) -> float:
    """Sum over people of ``max(0, 1.2 m - surface distance)`` [m], from the squared
    centre distances (M floats) [m²] and ``reach`` = robot radius + person radius [m]."""
    total = 0.0
    for d2 in people_d2:  # a handful of people: plain Python beats numpy here
        total += max(0.0, PERSONAL_DISTANCE - (math.sqrt(d2) - reach))
    return total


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
    diff = forecast_world - (position + horizon_times[:, None] * velocity)  # (M, H, 2)
    # The smallest squared distance decides (one reduction instead of compare + any).
    return 1.0 if np.einsum("mtk,mtk->mt", diff, diff).min() < reach * reach else 0.0


def reward_terms(
    *,
    progress: float,
    reached: bool,
    n_new_contacts: int,
    people_d2: Sequence[float],
    forecast_world: np.ndarray | None,
    position: np.ndarray,
    velocity: np.ndarray,
    horizon_times: np.ndarray,
    reach: float,
) -> dict[str, float]:
    """The value of every term of :data:`REWARD_TERMS` for one step (see
    :class:`envs.config.RewardWeights` for their meaning)."""
    return {
        "progress": progress,
        "goal": 1.0 if reached else 0.0,
        "collision": float(n_new_contacts),
        "discomfort": discomfort(people_d2, reach),
        "predicted_collision": predicted_collision(
            forecast_world, position, velocity, horizon_times, reach
        ),
    }


def weigh(terms: dict[str, float], weights: RewardWeights) -> tuple[float, dict[str, float]]:
    """``(reward, weighted terms)`` of ``terms`` under ``weights``."""
    weighted = {name: getattr(weights, name) * terms[name] for name in REWARD_TERMS}
    return float(sum(weighted.values())), weighted
