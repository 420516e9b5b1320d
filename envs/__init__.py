"""Gymnasium environments of thor-sim. Importing this package registers
``ThorSim/WarehouseNav-v0`` (idempotent)."""

from __future__ import annotations

import gymnasium as gym

ENV_ID = "ThorSim/WarehouseNav-v0"


def register_envs() -> None:
    """Register the thor-sim environments with gymnasium (safe to call repeatedly)."""
    if ENV_ID not in gym.registry:
        gym.register(id=ENV_ID, entry_point="envs.warehouse_nav:WarehouseNavEnv")


register_envs()

__all__ = ["ENV_ID", "register_envs"]
