"""Gymnasium environments of thor-sim. Importing this package registers
``ThorSim/WarehouseNav-v1`` (idempotent).

v0 is no longer registered: v1 changed episode outcomes (see the Version History of
:class:`envs.warehouse_nav.WarehouseNavEnv`), so ``gymnasium.make`` of v0 fails with
gymnasium's "deprecated, use v1" error instead of silently giving v1 behaviour.

The vector env (:class:`envs.vector_env.WarehouseNavVectorEnv`, one predictor call per step
for all envs) is the id's ``vector_entry_point``: ``gym.make_vec(ENV_ID, num_envs=N)``
returns it (``vectorization_mode="sync"`` / ``"async"`` still give Gymnasium's vector envs
of ``gym.make`` envs). :data:`VECTOR_SPEC` is the same without the additional wrapper.

The registered spec's additional wrapper (:class:`envs.episode_end.EpisodeMetricsAtEnd`, the
episode report when ``max_episode_steps`` truncates) must sit outside ``gym.make``'s
``TimeLimit``, and only ``additional_wrappers`` go there. ``gym.make_vec`` refuses
``vector_entry_point`` mode when ``len(spec.additional_wrappers) > 0`` because it cannot apply
single-env wrappers to a vector env; the vector env does this wrapper's work itself
(``max_episode_steps`` truncation with ``info["episode_metrics"]``), so the spec holds its
wrappers in :class:`_WrappersOutsideTheVectorEnv`, whose ``len`` counts the wrappers a
vector env still needs: none.
"""

from __future__ import annotations

import gymnasium as gym
from gymnasium.envs.registration import EnvSpec

import thor_sim.kernel_cache  # noqa: F401 - before any kernel: numba's cache keyed on every kernel file

ENV_ID = "ThorSim/WarehouseNav-v1"
ENTRY_POINT = "envs.warehouse_nav:WarehouseNavEnv"
VECTOR_ENTRY_POINT = "envs.vector_env:make_vector_env"

VECTOR_SPEC = EnvSpec(id=ENV_ID, entry_point=ENTRY_POINT, vector_entry_point=VECTOR_ENTRY_POINT)
"""``gym.make_vec(VECTOR_SPEC, num_envs=N, **config)`` → the batched vector env."""


class _WrappersOutsideTheVectorEnv(tuple):
    """The spec's ``additional_wrappers`` (iterated, sliced and compared as the tuple they are;
    ``gym.make`` applies them all), whose ``len`` is 0: the wrappers ``gym.make_vec``'s
    ``vector_entry_point`` check would have to apply to the vector env, which already does
    their work. ``bool`` stays true (the tuple is not empty)."""

    def __len__(self) -> int:
        return 0

    def __bool__(self) -> bool:
        return tuple.__len__(self) > 0


def register_envs() -> None:
    """Register the thor-sim environments with gymnasium (safe to call repeatedly)."""
    if ENV_ID not in gym.registry:
        from envs.episode_end import WRAPPER_SPEC

        # the metrics wrapper sits outside gymnasium's TimeLimit (``max_episode_steps``)
        gym.register(
            id=ENV_ID,
            entry_point=ENTRY_POINT,
            additional_wrappers=_WrappersOutsideTheVectorEnv((WRAPPER_SPEC,)),
            vector_entry_point=VECTOR_ENTRY_POINT,
        )


register_envs()

__all__ = ["ENV_ID", "VECTOR_SPEC", "register_envs"]
