"""Where sweep episodes run: in process, a local process pool, or Ray.

Every backend takes a lazy iterator of tasks and keeps at most a few tasks per worker in
flight (bounded submission), so the task list is never materialised. Pool workers die
with their parent: they ignore SIGINT (the parent handles it), and on Linux ask the kernel
for SIGTERM when the parent dies (``prctl(PR_SET_PDEATHSIG)``), so even a SIGKILLed
sweep leaves no workers behind. :func:`run_task` is a pure function of its task.

In process (``--workers 1``) the episode runs in the main thread, where the sweep's
SIGINT/SIGTERM handler raises :class:`thor_sim.interrupt.Interrupted`: a
``BaseException`` that :func:`run_task` lets through (and raises itself when plugin code
caught it: the handler's flag decides, not the exception type), so an interrupted episode
is never recorded as failed and the sweep stops as a pool sweep does. ``SystemExit`` and
``KeyboardInterrupt`` raised by plugin code without a signal fail their episode.

Plugins (``module:Class`` predictors and policies, :mod:`thor_sim.plugins`) import in the
workers too: every worker first puts the directories the parent found plugin modules in
(and the parent's current directory) on its ``sys.path`` and imports the modules of the
parent's registered metrics (:func:`thor_sim.plugins.metric_modules`), so every record
has the same metrics whatever the backend.
"""

from __future__ import annotations

import logging
import os
import signal
import sys
import traceback
from collections.abc import Iterable, Iterator
from typing import Any, Final

from agents.experiments.sweep.config import EpisodeTask
from thor_sim.errors import describe_exit
from thor_sim.interrupt import Interrupted, raise_if_interrupted
from thor_sim.plugins import add_search_roots, import_modules, metric_modules, search_roots

logger = logging.getLogger(__name__)

BACKENDS: Final[tuple[str, ...]] = ("local", "ray")
IN_FLIGHT_PER_WORKER: Final[int] = 2
"""Tasks submitted ahead per worker."""
_PR_SET_PDEATHSIG: Final[int] = 1


def run_episode(*args: Any, **kwargs: Any) -> dict[str, Any]:
    """:func:`agents.episodes.run_episode` (imported on first use, so pool workers
    start fast; tests replace this name to fake episodes)."""
    from agents.episodes import run_episode as run

    return run(*args, **kwargs)


def _error_record(record: dict[str, Any], exc: BaseException) -> dict[str, Any]:
    """``record`` as a failed episode: the error in one line and the traceback."""
    if isinstance(exc, SystemExit | KeyboardInterrupt | Interrupted):
        # Plugin code exited or raised KeyboardInterrupt itself (a real Ctrl-C is
        # Interrupted): the episode fails, the sweep goes on.
        error = (
            f"{describe_exit(exc)}: a predictor or policy must not exit or interrupt the "
            "process; raise an exception instead"
        )
    else:
        error = f"{type(exc).__name__}: {exc}"
    logger.warning("episode %s/%s/%s failed: %s", *(record[k] for k in KEY_FIELDS), error)
    tb = "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))
    return {**record, "status": "error", "error": error, "traceback": tb}


KEY_FIELDS: Final[tuple[str, ...]] = ("predictor", "policy", "episode")


def _task_record(task: EpisodeTask) -> dict[str, Any]:
    record: dict[str, Any] = {
        "predictor": task.predictor,
        "policy": task.policy,
        "episode": task.episode,
        "seed": task.seed,
    }
    if task.variant:
        record["variant"] = task.variant
    return record


def run_task(task: EpisodeTask) -> dict[str, Any]:
    """Run one task; failures give ``status="error"`` with the traceback, whatever the
    episode raised (``SystemExit`` and ``KeyboardInterrupt`` from plugin code included).

    Raises:
        Interrupted: this process received SIGINT/SIGTERM (:mod:`thor_sim.interrupt`)
            during the episode, whatever the episode's code made of it: the episode is not
            recorded (a rerun runs it).
    """
    record = _task_record(task)
    try:
        metrics = run_episode(
            task.env, task.policy_spec, task.seed, policy_params=dict(task.policy_params)
        )
    except BaseException as exc:  # noqa: BLE001 - a crashing episode is recorded, the sweep goes on
        # The handler's flag, not the exception's type, says whether a signal arrived
        # (plugin code may have caught or replaced the interruption).
        raise_if_interrupted()
        return _error_record(record, exc)
    raise_if_interrupted()  # plugin code swallowed the interruption: not a finished episode
    record.update(status="ok", metrics=metrics)
    return record


def die_with_parent(parent_pid: int) -> None:
    """Pool-worker initializer: ignore SIGINT and, on Linux, receive SIGTERM when the
    parent process dies (exits at once if it is already gone)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if sys.platform.startswith("linux"):
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        if libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0) != 0:
            logger.warning("prctl(PR_SET_PDEATHSIG) failed: errno %d", ctypes.get_errno())
    if os.getppid() != parent_pid:
        os._exit(1)


def worker_context() -> tuple[tuple[str, ...], tuple[str, ...]]:
    """(plugin directories, metric modules) of this process, for its workers."""
    return search_roots(), metric_modules()


def prepare_worker(context: tuple[tuple[str, ...], tuple[str, ...]]) -> None:
    """Put the parent's plugin directories on ``sys.path`` and import its metric modules."""
    roots, modules = context
    add_search_roots(roots)
    import_modules(modules)


def run_task_in(
    context: tuple[tuple[str, ...], tuple[str, ...]], task: EpisodeTask
) -> dict[str, Any]:
    """:func:`run_task` after :func:`prepare_worker` (pool and Ray workers; the imports
    happen once per worker). A plugin or metric module that fails to import gives an
    error record, like a crashing episode."""
    try:
        prepare_worker(context)
    except BaseException as exc:  # noqa: BLE001 - recorded like a failing episode
        raise_if_interrupted()
        return _error_record(_task_record(task), exc)
    return run_task(task)


def run_serial(tasks: Iterable[EpisodeTask]) -> Iterator[dict[str, Any]]:
    """Run the tasks one by one in this process."""
    for task in tasks:
        yield run_task(task)


def run_pool(tasks: Iterable[EpisodeTask], workers: int) -> Iterator[dict[str, Any]]:
    """Run the tasks in a spawn process pool of ``workers``; records in completion order.

    On any exit (an exception, a signal turned into one, the consumer closing the
    generator) the workers are terminated before this returns.
    """
    import multiprocessing
    from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait

    ctx = multiprocessing.get_context("spawn")
    pool = ProcessPoolExecutor(
        max_workers=workers,
        mp_context=ctx,
        initializer=die_with_parent,
        initargs=(os.getpid(),),
    )
    pending: set[Future[dict[str, Any]]] = set()
    source = iter(tasks)
    limit = workers * IN_FLIGHT_PER_WORKER
    context = worker_context()
    finished = False
    try:
        exhausted = False
        while True:
            while not exhausted and len(pending) < limit:
                task = next(source, None)
                if task is None:
                    exhausted = True
                    break
                pending.add(pool.submit(run_task_in, context, task))
            if not pending:
                break
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:
                yield future.result()
        finished = True
    finally:
        if finished:
            pool.shutdown(wait=True)
        else:
            terminate_pool(pool)


def terminate_pool(pool: Any) -> None:
    """Terminate a ProcessPoolExecutor's workers now and wait for them to exit."""
    processes = list(getattr(pool, "_processes", {}).values())
    for proc in processes:
        if proc.is_alive():
            proc.terminate()
    pool.shutdown(wait=False, cancel_futures=True)
    for proc in processes:
        proc.join(timeout=5)
        if proc.is_alive():
            proc.kill()
            proc.join(timeout=5)


def run_ray(
    tasks: Iterable[EpisodeTask], workers: int, address: str | None
) -> Iterator[dict[str, Any]]:
    """Run the tasks as Ray tasks (``address``, else ``RAY_ADDRESS``, else a local Ray
    with ``workers`` CPUs); at most ``workers * 2`` in flight. A Ray started here is shut
    down on exit; an interrupted run cancels its pending tasks."""
    import ray

    address = address or os.environ.get("RAY_ADDRESS") or None
    started = False
    if not ray.is_initialized():
        if address:
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
        started = True
    pending: list[Any] = []
    try:
        remote = ray.remote(num_cpus=1)(run_task_in)
        context = worker_context()
        source = iter(tasks)
        limit = workers * IN_FLIGHT_PER_WORKER
        exhausted = False
        while True:
            while not exhausted and len(pending) < limit:
                task = next(source, None)
                if task is None:
                    exhausted = True
                    break
                pending.append(remote.remote(context, task))
            if not pending:
                break
            done, pending = ray.wait(pending, num_returns=1)
            for ref in done:
                yield ray.get(ref)
    finally:
        for ref in pending:
            ray.cancel(ref, force=True)
        if started:
            ray.shutdown()


def stream(
    tasks: Iterable[EpisodeTask], backend: str, workers: int, ray_address: str | None
) -> Iterator[dict[str, Any]]:
    """Records of ``tasks`` from the chosen backend."""
    if backend == "ray":
        return run_ray(tasks, workers, ray_address)
    if workers == 1:
        return run_serial(tasks)
    return run_pool(tasks, workers)
