"""Training jobs run here one after another, or as Ray tasks.

A job is one :class:`agents.training.train.TrainConfig` (one forecast source and one
training seed of ``policy compare-forecasts``, one seed of ``policy train --seeds``). The
``local`` backend trains the jobs in this process in order; ``ray`` submits every job as
one Ray task declaring ``num_cpus = config.n_workers`` (shard 0 of the training envs steps
in the task's process, the others in its own worker subprocesses) and yields each result
as it finishes. A job is a pure function of its config: the weights are bit-identical on
both backends (torch's threads are pinned to the config's inside every task,
:func:`agents.training.torch_threads.pin_torch_threads`). Ray workers get the parent's
plugin directories and metric modules as the sweep's Ray workers do
(:func:`agents.experiments.sweep.backends.worker_context`), and a Ray started here (no
``--ray-address`` nor ``RAY_ADDRESS``) is local and shut down at the end.
"""

from __future__ import annotations

import importlib.util
import logging
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Final

from agents.experiments.sweep.backends import prepare_worker, ray_session, worker_context
from agents.training.config import TrainConfig
from thor_sim.errors import UserError, is_user_error

logger = logging.getLogger(__name__)

TRAIN_BACKENDS: Final[tuple[str, ...]] = ("local", "ray")
SEED_DIR: Final[str] = "seed-{seed}"
"""A seed's run directory under ``policy train --seeds``' OUT (and each forecast's
directory of ``compare-forecasts``)."""


@dataclass(frozen=True)
class JobResult:
    """What one training job produced (plain values: it crosses process boundaries).

    Attributes:
        index: the job's position in the submitted list.
        out: its run directory (``model.zip`` loads by path).
        timesteps: env steps trained.
        wall_time: seconds of ``learn()`` [s]; steps_per_s: timesteps / wall_time.
    """

    index: int
    out: Path
    timesteps: int
    wall_time: float
    steps_per_s: float


def train_job(context: tuple[tuple[str, ...], tuple[str, ...]], config: TrainConfig) -> dict:
    """One job in a worker: plugins, pinned torch threads, then ``train_policy``."""
    from agents.training.torch_threads import pin_torch_threads
    from agents.training.train import train_policy

    prepare_worker(context)
    pin_torch_threads(config.torch_threads)
    result = train_policy(config)
    return {
        "out": str(result.out),
        "timesteps": result.timesteps,
        "wall_time": result.wall_time,
        "steps_per_s": result.steps_per_s,
    }


def train_task(context: tuple[tuple[str, ...], tuple[str, ...]], config: TrainConfig) -> dict:
    """:func:`train_job` as a Ray task: an error that is the user's by the rule of
    :mod:`thor_sim.errors` (judged here, where its traceback is) leaves the task as a
    :class:`~thor_sim.errors.UserError` with the same message; any other leaves as it is
    (a bug: the driver shows it with its remote traceback)."""
    try:
        return train_job(context, config)
    except Exception as exc:
        if is_user_error(exc):
            raise UserError(str(exc)) from None
        raise


def task_error(exc: BaseException, config: TrainConfig) -> BaseException:
    """What the driver raises for ``exc``, the error of ``config``'s Ray task: a one-line
    :class:`~thor_sim.errors.UserError` naming the job's seed and run directory when the
    task judged the error the user's (:func:`train_task`); ``exc`` itself otherwise."""
    cause = getattr(exc, "cause", None)
    if isinstance(cause, UserError):
        return UserError(f"training seed {config.seed} ({config.out}): {cause}")
    return exc


def _result(index: int, raw: dict[str, Any]) -> JobResult:
    return JobResult(
        index, Path(raw["out"]), int(raw["timesteps"]), raw["wall_time"], raw["steps_per_s"]
    )


def check_backend(backend: str, ray_address: str | None) -> None:
    """A ValueError naming the option: an unknown backend, an address without Ray, Ray
    not installed."""
    if backend not in TRAIN_BACKENDS:
        raise ValueError(f"--backend must be one of {list(TRAIN_BACKENDS)}, got {backend!r}")
    if ray_address is not None and backend != "ray":
        raise ValueError("--ray-address needs --backend ray")
    if backend == "ray" and importlib.util.find_spec("ray") is None:
        raise ValueError("--backend ray needs Ray installed (pip install 'thor-sim[ray]')")


def run_jobs(
    configs: Sequence[TrainConfig],
    *,
    backend: str = "local",
    ray_address: str | None = None,
    ray_cpus: int | None = None,
) -> Iterator[JobResult]:
    """Train every config; results in completion order (``index`` says which).

    Args:
        backend: ``local`` (in this process, in order) or ``ray``.
        ray_address: a running Ray cluster (else ``RAY_ADDRESS``, else a local Ray).
        ray_cpus: CPUs of a local Ray started here (default: this machine's).
    """
    check_backend(backend, ray_address)
    context = worker_context()
    if backend == "local":
        for i, config in enumerate(configs):
            yield _result(i, train_job(context, config))
        return
    yield from _run_ray(configs, context, ray_address, ray_cpus)


def _run_ray(
    configs: Sequence[TrainConfig],
    context: tuple[tuple[str, ...], tuple[str, ...]],
    address: str | None,
    cpus: int | None,
) -> Iterator[JobResult]:
    with ray_session(address, cpus) as ray:
        pending: dict[Any, int] = {}
        try:
            for i, config in enumerate(configs):
                remote = ray.remote(num_cpus=config.n_workers, max_retries=0)(train_task)
                pending[remote.remote(context, config)] = i
            while pending:
                done, _ = ray.wait(list(pending), num_returns=1)
                for ref in done:
                    i = pending.pop(ref)
                    try:
                        raw = ray.get(ref)
                    except ray.exceptions.RayTaskError as exc:
                        raise task_error(exc, configs[i]) from None
                    yield _result(i, raw)
        finally:
            for ref in pending:  # interrupted or failed: the other jobs stop too
                ray.cancel(ref, force=True)


def seed_configs(config: TrainConfig, seeds: Sequence[int]) -> list[TrainConfig]:
    """One config per seed, each writing into ``config.out / seed-<s>``."""
    return [replace(config, seed=s, out=config.out / SEED_DIR.format(seed=s)) for s in seeds]


def parse_seeds(text: str) -> tuple[int, ...]:
    """``"1000,1001"`` → (1000, 1001): distinct integers >= 0 (a ValueError naming
    ``--seeds`` otherwise)."""
    items = [s.strip() for s in text.split(",") if s.strip()]
    try:
        seeds = tuple(int(s) for s in items)
    except ValueError:
        raise ValueError(f"--seeds expects comma-separated integers, got {text!r}") from None
    if not seeds or min(seeds) < 0 or len(set(seeds)) != len(seeds):
        raise ValueError(f"--seeds expects distinct integers >= 0, got {text!r}")
    return seeds


def training_seeds(
    seed: int, n: int | None, listed: str | None, *, default: int
) -> tuple[int, ...]:
    """The seeds of ``--seed S --train-seeds N`` (S, S+1, …, S+N-1; N = ``default``
    when not given) or ``--seeds a,b`` (which then must not come with --train-seeds)."""
    if listed is not None:
        if n is not None:
            raise ValueError("give either --seeds or --train-seeds, not both")
        return parse_seeds(listed)
    count = default if n is None else n
    if count < 1:
        raise ValueError(f"--train-seeds must be >= 1, got {count}")
    return tuple(seed + i for i in range(count))
