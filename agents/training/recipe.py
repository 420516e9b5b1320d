"""The default training recipe of a :class:`agents.training.train.TrainConfig`: the SB3 policy
class and ``policy_kwargs`` of its action prior and extractor, the VecEnv it trains on
(with the ``reference`` entry of a planner prior) and the untrained model.

Re-exported by :mod:`agents.training.train`; usable from plain SB3 code (see docs/training.md).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Final

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from agents.models.planner_entry import REFERENCE_ENTRY
from agents.training.config import LR_SCHEDULES  # noqa: F401 - re-exported
from agents.training.rollout_buffer import RecipeRolloutBuffer
from agents.training.vec import make_vec_env

TrainConfig = Any
"""An :class:`agents.training.train.TrainConfig` (not imported: agents.training.train imports this module)."""

PPO_OPTIMIZER_KWARGS: Final[dict[str, Any]] = {"eps": 1e-5, "fused": True}
"""PPO's Adam: SB3's own setting (``eps`` 1e-5, which SB3 applies only when no
``optimizer_kwargs`` are given) as torch's fused kernel, the same update computed in one
pass over the parameters (several times faster per minibatch on CPU than the default
per-parameter loop; results agree to float32 rounding)."""


ALGO_KWARGS: Final[dict[str, Any]] = {"rollout_buffer_class": RecipeRolloutBuffer}
"""Keyword arguments of the recipe's SB3 PPO / A2C beyond its hyper-parameters: the rollout
buffer with SB3's samples and fewer copies (:mod:`agents.training.rollout_buffer`)."""


def entry_sizes(config: TrainConfig) -> dict[str, int]:
    """Entry name → flat size of the observation the policy of ``config`` sees, in the
    flattening order (:meth:`agents.training.train.TrainConfig.observation_space`)."""
    space = config.observation_space()
    return {k: int(np.prod(box.shape)) for k, box in space.spaces.items()}


def policy_kwargs_for(config: TrainConfig, keys: list[str]) -> dict[str, Any]:
    """SB3 ``policy_kwargs`` of ``config`` for flat observations in ``keys`` order."""
    kwargs: dict[str, Any] = {"net_arch": list(config.net_arch)}
    if config.algo == "ppo":
        kwargs["optimizer_kwargs"] = dict(PPO_OPTIMIZER_KWARGS)
    if config.extractor == "set":
        from agents.models.extractor import PeopleSetExtractor, extractor_kwargs

        env = config.env_config
        extra = None if config.reference is None else {REFERENCE_ENTRY: 2}
        kwargs["features_extractor_class"] = PeopleSetExtractor
        kwargs["features_extractor_kwargs"] = extractor_kwargs(
            env.n_people, env.n_rays, keys=keys, extra_entries=extra
        )
    if config.action_prior == "goal":
        from agents.models.prior_policy import goal_prior_kwargs

        kwargs["prior_kwargs"] = goal_prior_kwargs(config.env_config, keys)
    elif config.reference is not None:
        from agents.models.prior_policy import reference_prior_kwargs

        kwargs["prior_kwargs"] = reference_prior_kwargs(keys, entry_sizes(config))
    if config.log_std_init != 0.0:
        kwargs["log_std_init"] = config.log_std_init
    return kwargs


def policy_class_for(config: TrainConfig) -> Any:
    """The SB3 policy (class or name) of ``config.action_prior``."""
    if config.action_prior == "goal":
        from agents.models.prior_policy import GoalPriorPolicy

        return GoalPriorPolicy
    if config.reference is not None:
        from agents.models.prior_policy import ReferencePriorPolicy

        return ReferencePriorPolicy
    return "MlpPolicy"


def training_vec_env(config: TrainConfig, n_envs: int | None = None, **kwargs: Any) -> Any:
    """The VecEnv ``config`` trains on (:func:`agents.training.vec.make_vec_env` of its env config,
    with the ``reference`` entry of its action prior); ``n_envs`` default
    ``config.n_envs``; ``kwargs`` go to ``make_vec_env`` (``seed``, ``n_workers``, ...)."""
    n = config.n_envs if n_envs is None else n_envs
    return make_vec_env(config.env_config, n, reference=config.reference, **kwargs)


def build_model(config: TrainConfig, venv: Any, keys: list[str] | None = None) -> Any:
    """An untrained SB3 model of ``config.algo`` on ``venv`` (seeded); ``keys`` is the flat
    observation's entry order (default: the sorted entry names, as the VecEnv flattens)."""
    import torch
    from stable_baselines3 import A2C, PPO

    torch.set_num_threads(config.torch_threads)
    sizes = entry_sizes(config)
    width = sum(sizes.values())
    if venv.observation_space.shape != (width,):
        raise ValueError(
            f"the VecEnv's observations {venv.observation_space.shape} are not the "
            f"{width} flat values this config's policy observes (action_prior "
            f"{config.action_prior!r}): build it with agents.training.train.training_vec_env(config)"
        )
    if keys is None:
        keys = list(sizes)
    policy_kwargs = policy_kwargs_for(config, keys)
    common = {
        **ALGO_KWARGS,
        "learning_rate": learning_rate_for(config),
        "gamma": config.gamma,
        "n_steps": config.n_steps,
        "seed": config.seed,
        "device": "cpu",
        "policy_kwargs": policy_kwargs,
        "verbose": 0,
    }
    if config.algo == "ppo":
        batch = min(config.batch_size, config.n_steps * config.n_envs)
        return PPO(
            policy_class_for(config), venv, batch_size=batch, n_epochs=config.n_epochs, **common
        )
    return A2C(policy_class_for(config), venv, **common)


@dataclass(frozen=True)
class LinearSchedule:
    """SB3 learning-rate schedule ``start · progress_remaining`` (1 → 0 over ``learn``)."""

    start: float

    def __call__(self, progress_remaining: float) -> float:
        return self.start * progress_remaining


def learning_rate_for(config: TrainConfig) -> Any:
    """``config.learning_rate`` under ``config.lr_schedule`` (a float or a schedule)."""
    if config.lr_schedule == "linear":
        return LinearSchedule(float(config.learning_rate))
    return config.learning_rate


class UpdateThreads(BaseCallback):
    """torch runs ``update`` intra-op threads in the update after each rollout and
    ``collect`` while collecting (SB3 calls ``on_rollout_end`` right before the update and
    ``on_rollout_start`` before the next collection).

    During the update the env workers wait, so their cores are free; the per-step
    forward of a collection is fastest on one thread beside the workers.
    """

    def __init__(self, collect: int, update: int) -> None:
        super().__init__()
        for name, v in (("collect", collect), ("update", update)):
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"UpdateThreads.{name} must be a positive integer, got {v!r}")
        self.collect, self.update = collect, update

    def _on_rollout_start(self) -> None:
        import torch

        torch.set_num_threads(self.collect)

    def _on_rollout_end(self) -> None:
        import torch

        torch.set_num_threads(self.update)

    def _on_training_end(self) -> None:
        import torch

        torch.set_num_threads(self.collect)

    def _on_step(self) -> bool:
        return True
