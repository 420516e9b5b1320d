"""Gymnasium environments of thor-sim. Importing this package registers
``ThorSim/WarehouseNav-v1`` (idempotent).

v0 is no longer registered: v1 changed episode outcomes (see the Version History of
:class:`envs.warehouse_nav.WarehouseNavEnv`), so ``gymnasium.make`` of v0 fails with
gymnasium's "deprecated, use v1" error instead of silently giving v1 behaviour.

The vector env (:class:`envs.vector_env.WarehouseNavVectorEnv`, one predictor call per step
for all envs) comes from ``gym.make_vec(VECTOR_SPEC, num_envs=N)``: :data:`VECTOR_SPEC` is
``ThorSim/WarehouseNav-v1`` with its ``vector_entry_point`` and without the registered
spec's additional wrapper, which Gymnasium refuses in ``vector_entry_point`` mode (the
vector env ends ``max_episode_steps`` episodes with their metrics itself).
"""

from __future__ import annotations

import gymnasium as gym
from gymnasium.envs.registration import EnvSpec

ENV_ID = "ThorSim/WarehouseNav-v1"
ENTRY_POINT = "envs.warehouse_nav:WarehouseNavEnv"
VECTOR_ENTRY_POINT = "envs.vector_env:make_vector_env"

VECTOR_SPEC = EnvSpec(id=ENV_ID, entry_point=ENTRY_POINT, vector_entry_point=VECTOR_ENTRY_POINT)
"""``gym.make_vec(VECTOR_SPEC, num_envs=N, **config)`` → the batched vector env."""


def register_envs() -> None:
    """Register the thor-sim environments with gymnasium (safe to call repeatedly)."""
    if ENV_ID not in gym.registry:
        from envs.episode_end import WRAPPER_SPEC

        # the metrics wrapper sits outside gymnasium's TimeLimit (``max_episode_steps``)
        gym.register(
            id=ENV_ID,
            entry_point=ENTRY_POINT,
            additional_wrappers=(WRAPPER_SPEC,),
        )


register_envs()

__all__ = ["ENV_ID", "VECTOR_SPEC", "register_envs"]
