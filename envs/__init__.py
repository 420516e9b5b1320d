"""Gymnasium environments of thor-sim. Importing this package registers
``ThorSim/WarehouseNav-v1`` (idempotent).

v0 is no longer registered: v1 changed episode outcomes (see the Version History of
:class:`envs.warehouse_nav.WarehouseNavEnv`), so ``gymnasium.make`` of v0 fails with
gymnasium's "deprecated, use v1" error instead of silently giving v1 behaviour.
"""

from __future__ import annotations

import gymnasium as gym

ENV_ID = "ThorSim/WarehouseNav-v1"


def register_envs() -> None:
    """Register the thor-sim environments with gymnasium (safe to call repeatedly)."""
    if ENV_ID not in gym.registry:
        from envs.episode_end import WRAPPER_SPEC

        # the metrics wrapper sits outside gymnasium's TimeLimit (``max_episode_steps``)
        gym.register(
            id=ENV_ID,
            entry_point="envs.warehouse_nav:WarehouseNavEnv",
            additional_wrappers=(WRAPPER_SPEC,),
        )


register_envs()

__all__ = ["ENV_ID", "register_envs"]
