"""A VecEnv that splits its envs into shards stepped in parallel worker processes.

:class:`ShardedVecEnv` holds ``n_envs`` envs in ``n_workers`` contiguous shards; each
shard is a :class:`agents.training.vec.BatchedForecastVecEnv` (one predictor call per step for
its envs). Shard 0 steps in this process while the others step in subprocesses, so on
two cores two shards step at once; with ``in_process=False`` every shard steps in a
subprocess and this process only runs the policy between steps (on two cores the
shards' steps then overlap each other rather than the policy's forward). Env ``i`` of
the whole VecEnv is env ``i - start`` of its shard and resets with ``seed + i`` after
``seed(seed)``, exactly as in one
``BatchedForecastVecEnv``: with a per-person predictor (``cvm``, ``oracle``, ``none``)
observations, rewards and infos are bit-identical to the in-process VecEnv for any
number of workers.
"""

from __future__ import annotations

import multiprocessing as mp
from collections.abc import Callable
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvStepReturn

from envs.config import EnvConfig


def shard_bounds(n_envs: int, n_workers: int) -> list[tuple[int, int]]:
    """(start, stop) env indices of each shard: contiguous, sizes differ by at most 1."""
    if not 1 <= n_workers <= n_envs:
        raise ValueError(f"n_workers must be in 1..n_envs={n_envs}, got {n_workers!r}")
    edges = np.linspace(0, n_envs, n_workers + 1).round().astype(int)
    return [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:], strict=True)]


ShardBuilder = Callable[..., Any]
"""``build(config, n_envs, flatten=...)`` → the in-process VecEnv of one shard; a
module-level function (it is sent to the worker processes by reference)."""


def _worker(
    remote: Any, parent: Any, build: ShardBuilder, config: EnvConfig, n_envs: int, flatten: bool
) -> None:
    """Serve one shard over ``remote`` until ``close``."""
    parent.close()
    venv = build(config, n_envs, flatten=flatten)
    try:
        while True:
            cmd, data = remote.recv()
            if cmd == "step":
                venv.step_async(data)
                try:
                    remote.send(venv.step_wait())
                except ValueError as exc:  # e.g. a forecast breaking the contract
                    remote.send(exc)  # the parent raises it: training stops with it
                    continue
                # idle until the next actions: draw the next episodes ahead
                venv.prepare_resets(stop=remote.poll)
            elif cmd == "reset":
                venv._seeds = list(data)  # noqa: SLF001 - the seeds of the next reset
                try:
                    obs = venv.reset()
                except ValueError as exc:
                    remote.send(exc)
                    continue
                remote.send((obs, list(venv.reset_infos)))
            elif cmd == "get_attr":
                remote.send(venv.get_attr(*data))
            elif cmd == "spaces":
                remote.send((venv.observation_space, venv.action_space))
            elif cmd == "close":
                break
            else:
                remote.send(ValueError(f"unknown shard command {cmd!r}"))
    except (EOFError, KeyboardInterrupt):
        pass
    finally:
        venv.close()
        remote.close()


def _received(message: Any) -> Any:
    """A shard's answer; an error the shard sent back (a user error in one of its envs)
    is raised here with its one-line message."""
    if isinstance(message, BaseException):
        raise message
    return message


class ShardedVecEnv(VecEnv):
    """``n_envs`` WarehouseNavEnvs in ``n_workers`` shards (shard 0 in-process).

    Args:
        config: the env config (its predictor must be a name or path: each worker builds
            its own predictor).
        n_envs: total envs; n_workers: shards (1..n_envs).
        build: builds one shard's in-process VecEnv (:func:`agents.training.vec.make_vec_env`;
            passed in, so this module does not import :mod:`agents.training.vec`).
        flatten: flat observations (as :func:`agents.training.vec.make_vec_env`).
        start_method: multiprocessing start method (default ``forkserver``).
        in_process: shard 0 steps in this process (default); False: every shard in a
            worker process, this one only waits for them (the same results).
    """

    def __init__(
        self,
        config: EnvConfig,
        n_envs: int,
        n_workers: int,
        *,
        build: ShardBuilder,
        flatten: bool = True,
        start_method: str = "forkserver",
        in_process: bool = True,
    ) -> None:
        if not isinstance(config.predictor, str):
            raise ValueError(
                "ShardedVecEnv needs the predictor as a registry name or checkpoint path "
                f"(each worker builds its own), got {type(config.predictor).__name__}"
            )
        if not isinstance(in_process, bool):
            raise ValueError(f"in_process must be true or false, got {in_process!r}")
        self.bounds = shard_bounds(n_envs, n_workers)
        self._first_remote = 1 if in_process else 0  # the shard of self.remotes[0]
        ctx = mp.get_context(start_method)
        self.remotes, self.processes = [], []
        for start, stop in self.bounds[self._first_remote :]:
            remote, work_remote = ctx.Pipe()
            proc = ctx.Process(
                target=_worker,
                args=(work_remote, remote, build, config, stop - start, flatten),
                daemon=True,
            )
            proc.start()
            work_remote.close()
            self.remotes.append(remote)
            self.processes.append(proc)
        start, stop = self.bounds[0]
        self.local = build(config, stop - start, flatten=flatten) if in_process else None
        self.closed = False
        self._actions: np.ndarray | None = None
        if self.local is not None:
            spaces = (self.local.observation_space, self.local.action_space)
        else:
            self.remotes[0].send(("spaces", None))
            spaces = _received(self.remotes[0].recv())
        super().__init__(n_envs, *spaces)

    def _slices(self) -> list[slice]:
        return [slice(a, b) for a, b in self.bounds]

    def _remote_slices(self) -> list[slice]:
        """The env slices of the worker processes' shards, in the order of ``remotes``."""
        return self._slices()[self._first_remote :]

    def reset(self) -> Any:
        """Reset every env (with the seeds of :meth:`seed`, used once)."""
        for remote, s in zip(self.remotes, self._remote_slices(), strict=True):
            remote.send(("reset", self._seeds[s]))
        parts, infos = [], []
        if self.local is not None:
            self.local._seeds = list(self._seeds[self._slices()[0]])  # noqa: SLF001
            parts.append(self.local.reset())
            infos.extend(self.local.reset_infos)
        for remote in self.remotes:
            obs, shard_infos = _received(remote.recv())
            parts.append(obs)
            infos.extend(shard_infos)
        self.reset_infos = infos
        self._reset_seeds()
        self._reset_options()
        return np.concatenate(parts)

    def step_async(self, actions: np.ndarray) -> None:
        actions = np.asarray(actions)
        for remote, s in zip(self.remotes, self._remote_slices(), strict=True):
            remote.send(("step", actions[s]))
        self._actions = actions[self._slices()[0]]

    def step_wait(self) -> VecEnvStepReturn:
        assert self._actions is not None, "step_async first"
        results = []
        if self.local is not None:
            self.local.step_async(self._actions)
            results.append(self.local.step_wait())
            # while the other shards finish: draw this shard's next episodes ahead
            self.local.prepare_resets(stop=lambda: all(r.poll() for r in self.remotes))
        results.extend(_received(remote.recv()) for remote in self.remotes)
        obs, rews, dones, infos = zip(*results, strict=True)
        return (
            np.concatenate(obs),
            np.concatenate(rews),
            np.concatenate(dones),
            [info for shard in infos for info in shard],
        )

    def close(self) -> None:
        if self.closed:
            return
        for remote in self.remotes:
            remote.send(("close", None))
        for proc in self.processes:
            proc.join(timeout=10)
        if self.local is not None:
            self.local.close()
        self.closed = True

    def _targets(self, indices: Any) -> list[int]:
        return list(self._get_indices(indices))

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        out = []
        for i in self._targets(indices):
            w = next(k for k, (a, b) in enumerate(self.bounds) if a <= i < b)
            local_i = i - self.bounds[w][0]
            if w == 0 and self.local is not None:
                out.extend(self.local.get_attr(attr_name, [local_i]))
            else:
                remote = self.remotes[w - self._first_remote]
                remote.send(("get_attr", (attr_name, [local_i])))
                out.extend(_received(remote.recv()))
        return out

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        raise NotImplementedError("ShardedVecEnv does not set env attributes")

    def env_method(
        self, method_name: str, *method_args: Any, indices: Any = None, **method_kwargs: Any
    ) -> list[Any]:
        raise NotImplementedError("ShardedVecEnv does not call env methods")

    def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
        return [False for _ in self._targets(indices)]
