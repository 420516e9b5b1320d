"""The stable-baselines3 VecEnv of training: a thin adapter over the batched core.

:class:`BatchedForecastVecEnv` steps its envs with :class:`envs.vector.BatchedCore` (one
predictor call for all envs per step, its output checked against the predictor's
contract) and adds SB3's conventions: same-step auto-reset, ``terminal_observation``,
``TimeLimit.truncated``, seeds ``s + i``. Observation wrappers (e.g. ``FlattenObservation``,
the ``reference`` entry) are applied on top of the inner env's observation, outermost last.
"""

from __future__ import annotations

import dataclasses
import functools
import logging
from collections.abc import Callable, Sequence
from typing import Any, Final

import gymnasium as gym
import numpy as np
from gymnasium.wrappers import FlattenObservation
from stable_baselines3.common.vec_env import DummyVecEnv
from stable_baselines3.common.vec_env.base_vec_env import VecEnvStepReturn

from agents.models.planner_entry import (
    ReferenceActionWrapper,
    check_reference_planner,
    with_reference_batch,
)
from agents.protocol import flatten_observation
from agents.training.torch_threads import warn_if_slow_torch_threads
from envs.config import EnvConfig
from envs.in_sample import checked_by_caller
from envs.vector import BatchedCore, concat_batches, observation_wrappers, split_forecast
from envs.warehouse_nav import WarehouseNavEnv
from predictors import get_predictor

__all__ = ["BatchedForecastVecEnv", "concat_batches", "make_vec_env", "split_forecast"]

AUTO_RESET_TRIES: Final[int] = 5
"""Unseeded auto-resets retried this many times when the env cannot sample an episode."""

logger = logging.getLogger(__name__)


def unseeded_reset(env: Any, who: str) -> tuple[Any, dict[str, Any]]:
    """``env.reset()`` continuing the env's random stream; a rare failure to sample a
    route (ValueError) is retried with the next draws, up to :data:`AUTO_RESET_TRIES`
    times, each failure logged as a warning naming ``who``."""
    for attempt in range(AUTO_RESET_TRIES):
        try:
            return env.reset()
        except ValueError as exc:
            if attempt == AUTO_RESET_TRIES - 1:
                raise
            logger.warning("%s: reset failed (%s); drawing again", who, exc)
    raise AssertionError("unreachable")


def _observation_wrappers(env: gym.Env) -> list[gym.ObservationWrapper]:
    """Observation wrappers between ``env`` and its WarehouseNavEnv, outermost first."""
    return observation_wrappers(env, "BatchedForecastVecEnv")


class BatchedForecastVecEnv(DummyVecEnv):
    """In-process vectorised ``WarehouseNavEnv`` with one batched predictor call per step.

    Behaves as :class:`stable_baselines3.common.vec_env.DummyVecEnv` (auto-reset,
    ``terminal_observation``, ``TimeLimit.truncated`` in the infos, ``seed(s)`` → env i
    resets with ``s + i``). The predictor of env 0 forecasts for all envs, so the envs
    should share one predictor instance (:func:`make_vec_env` does).
    """

    def __init__(
        self, env_fns: list[Callable[[], gym.Env]], episode_seeds: Sequence[int] | None = None
    ) -> None:
        super().__init__(env_fns)
        self._wrappers = [_observation_wrappers(env) for env in self.envs]
        self._bases: list[WarehouseNavEnv] = [env.unwrapped for env in self.envs]  # type: ignore[misc]
        self._core = BatchedCore(self._bases)
        self.predictor = self._core.predictor
        # FlattenObservation's layout, per wrapper of a Dict of Boxes: the keys it flattens
        # in order (other spaces, e.g. Discrete one-hots, go through gymnasium's flatten)
        self._flat_keys = {
            id(w): tuple(w.env.observation_space.spaces)  # type: ignore[attr-defined]
            for chain in self._wrappers
            for w in chain
            if type(w) is FlattenObservation
            and isinstance(w.env.observation_space, gym.spaces.Dict)
            and all(isinstance(b, gym.spaces.Box) for b in w.env.observation_space.spaces.values())
        }
        if episode_seeds is not None and (self.num_envs != 1 or len(episode_seeds) == 0):
            raise ValueError("episode_seeds needs exactly one env and at least one seed")
        self._schedule = None if episode_seeds is None else [int(s) for s in episode_seeds]
        self._next_episode = 0

    @property
    def n_predictor_calls(self) -> int:
        """Batched predictor calls made by :meth:`step_wait` (one per step with people)."""
        return self._core.n_predictor_calls

    def reset(self) -> Any:
        """Reset every env; with ``episode_seeds`` the schedule restarts at its first seed."""
        if self._schedule is not None:
            self._seeds = [self._schedule[0]]
            self._next_episode = 1
        return super().reset()

    def _auto_reset(self, idx: int) -> Any:
        if self._schedule is None:
            # A rare failure to sample a route is retried rather than ending training.
            obs, self.reset_infos[idx] = unseeded_reset(self.envs[idx], f"env {idx} auto-reset")
        else:
            seed = self._schedule[self._next_episode % len(self._schedule)]
            self._next_episode += 1
            obs, self.reset_infos[idx] = self.envs[idx].reset(seed=seed)
        return obs

    def prepare_resets(self, stop: Callable[[], bool]) -> int:
        """Draw ahead the next episode of each env (:meth:`WarehouseNavEnv.prepare_reset`)
        and let its reference planner build what it needs for it
        (:meth:`ReferenceActionWrapper.prepare`: the MPC's fields to the new goal) until
        ``stop()`` is true (e.g. the next command has arrived); the number drawn. Without
        effect on any result; a fixed episode schedule (seeded resets) draws none."""
        if self._schedule is not None:
            return 0
        drawn = 0
        for base, chain in zip(self._bases, self._wrappers, strict=True):
            if stop():
                break
            drawn += base.prepare_reset()
            for wrapper in chain:
                if type(wrapper) is ReferenceActionWrapper:
                    if stop():
                        return drawn
                    wrapper.prepare(base.prepared_goal)
        return drawn

    def _wrapped(self, observations: list[Any]) -> list[Any]:
        """Each env's wrappers applied to its inner observation, innermost first, one
        layer across all envs at a time: a layer of :class:`ReferenceActionWrapper` wrappers
        with equal planners decides for every env in one batched planner call (the
        planner decides each observation on its own: the same entries as one by one)."""
        depth = {len(chain) for chain in self._wrappers}
        if len(depth) != 1:  # mixed chains: one env at a time
            return [self._wrap_one(i, obs) for i, obs in enumerate(observations)]
        out = list(observations)
        for layer in range(depth.pop() - 1, -1, -1):
            wrappers = [chain[layer] for chain in self._wrappers]
            first = wrappers[0]
            if (
                len(out) > 1
                and all(type(w) is ReferenceActionWrapper for w in wrappers)
                and all(w.planner == first.planner for w in wrappers)
            ):
                out = with_reference_batch(out, first.planner)
                continue
            out = [self._apply(w, obs) for w, obs in zip(wrappers, out, strict=True)]
        return out

    def _wrap_one(self, idx: int, obs: Any) -> Any:
        for wrapper in reversed(self._wrappers[idx]):
            obs = self._apply(wrapper, obs)
        return obs

    def _apply(self, wrapper: gym.ObservationWrapper, obs: Any) -> Any:
        if id(wrapper) in self._flat_keys:
            return flatten_observation(obs, self._flat_keys[id(wrapper)])  # faster
        return wrapper.observation(obs)

    def step_wait(self) -> VecEnvStepReturn:
        warn_if_slow_torch_threads()  # once per process: a plain SB3 user's torch threads
        steps = self._core.step(self.actions)
        observations = self._wrapped([step[0] for step in steps])
        for idx, (obs, (_, reward, terminated, truncated, info)) in enumerate(
            zip(observations, steps, strict=True)
        ):
            self.buf_rews[idx] = reward
            self.buf_dones[idx] = terminated or truncated
            info["TimeLimit.truncated"] = truncated and not terminated
            if self.buf_dones[idx]:
                info["terminal_observation"] = obs
                obs = self._auto_reset(idx)
            self.buf_infos[idx] = info
            self._save_obs(idx, obs)
        return (
            self._obs_from_buf(),
            np.copy(self.buf_rews),
            np.copy(self.buf_dones),
            list(self.buf_infos),  # finish_step builds fresh info dicts: no deepcopy needed
        )


def make_vec_env(
    env_config: EnvConfig | dict[str, Any],
    n_envs: int,
    *,
    seed: int | None = None,
    flatten: bool = True,
    episode_seeds: Sequence[int] | None = None,
    n_workers: int = 1,
    episode_report: bool = True,
    reference: str | None = None,
    in_process: bool = True,
) -> Any:
    """``n_envs`` WarehouseNavEnvs sharing one predictor instance, optionally flattened.

    With ``n_workers > 1`` the envs are split into that many shards stepped in parallel
    (:class:`agents.training.vec_shards.ShardedVecEnv`, shard 0 in this process), else one
    :class:`BatchedForecastVecEnv`.

    Args:
        env_config: an :class:`EnvConfig` or its keyword overrides.
        n_envs: number of in-process envs (>= 1).
        seed: when given, the first reset of env i uses ``seed + i``.
        flatten: wrap each env in ``gymnasium.wrappers.FlattenObservation`` (MLP policies).
        episode_seeds: (one env only) every reset — explicit or automatic — takes the next
            seed of this list, and an explicit ``reset()`` restarts it: a fixed episode set
            for evaluation callbacks.
        n_workers: parallel shards (1..n_envs; 1 = in-process; not with episode_seeds).
        episode_report: False = each env's ``info["episode_metrics"]`` holds only the
            outcome (:attr:`WarehouseNavEnv.full_episode_report`; training reads no more).
        reference: add the ``reference`` entry, the action of this scripted planner
            (:class:`agents.models.planner_entry.ReferenceActionWrapper`; one per env), before
            flattening.
        in_process: (``n_workers > 1``) shard 0 steps in this process; False: every
            shard in a worker process (``ShardedVecEnv(in_process=False)``; same results).
    """
    if not isinstance(n_envs, int) or n_envs < 1:
        raise ValueError(f"n_envs must be a positive integer, got {n_envs!r}")
    config = (
        env_config if isinstance(env_config, EnvConfig) else EnvConfig.from_kwargs(**env_config)
    )
    if not isinstance(n_workers, int) or isinstance(n_workers, bool) or n_workers < 1:
        raise ValueError(f"n_workers must be a positive integer, got {n_workers!r}")
    if not isinstance(episode_report, bool):
        raise ValueError(f"episode_report must be true or false, got {episode_report!r}")
    if n_workers > 1:
        if episode_seeds is not None:
            raise ValueError("episode_seeds needs one in-process env (n_workers=1)")
        from agents.training.vec_shards import ShardedVecEnv

        build = functools.partial(make_vec_env, episode_report=episode_report, reference=reference)
        sharded = ShardedVecEnv(
            config, n_envs, n_workers, build=build, flatten=flatten, in_process=in_process
        )
        if seed is not None:
            sharded.seed(seed)
        return sharded
    predictor = get_predictor(config.predictor)
    shared = dataclasses.replace(config, predictor=predictor)

    if reference is not None:
        check_reference_planner(reference)

    def make() -> gym.Env:
        with checked_by_caller():  # training envs replay training data: not an evaluation
            base = WarehouseNavEnv(shared)
        base.full_episode_report = episode_report
        env: gym.Env = base if reference is None else ReferenceActionWrapper(base, reference)
        return FlattenObservation(env) if flatten else env

    venv = BatchedForecastVecEnv([make for _ in range(n_envs)], episode_seeds=episode_seeds)
    if seed is not None:
        venv.seed(seed)
    return venv
