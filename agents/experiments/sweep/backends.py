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

With ``slots`` > 1 (or ``THOR_SIM_EPISODE_SLOTS``) a worker runs up to that many
consecutive episodes of one cell together (:func:`run_tasks`, the batched core of
:mod:`agents.experiments.sweep.batched`: one predictor call per step for all of them);
every record is the one the episode gives alone, a failing episode fails alone.
"""

from __future__ import annotations

import contextlib
import logging
import os
import signal
import sys
import traceback
from collections.abc import Iterable, Iterator, Sequence
from typing import Any, Final

from agents.experiments.sweep.config import EpisodeTask
from thor_sim.errors import UserError, describe_exit
from thor_sim.interrupt import Interrupted, raise_if_interrupted
from thor_sim.plugins import add_search_roots, import_modules, metric_modules, search_roots

logger = logging.getLogger(__name__)

BACKENDS: Final[tuple[str, ...]] = ("local", "ray")
SLOTS_VARIABLE: Final[str] = "THOR_SIM_EPISODE_SLOTS"
"""Environment variable: episodes of one cell a worker runs together (default 1)."""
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


def _cell(task: EpisodeTask) -> tuple[Any, ...]:
    """What the episodes run together share (everything but the episode and seed)."""
    return (
        task.predictor,
        task.policy,
        task.policy_spec,
        task.policy_params,
        task.env,
        task.variant,
    )


def run_tasks(tasks: Sequence[EpisodeTask]) -> list[dict[str, Any]]:
    """Records of ``tasks`` (episodes of one cell), in task order, the episodes stepped
    together by the batched core; each record is :func:`run_task`'s for that task.

    Raises:
        Interrupted: as :func:`run_task`.
    """
    if len(tasks) == 1:
        return [run_task(tasks[0])]
    from agents.experiments.sweep.batched import run_batched

    first = tasks[0]
    if any(_cell(t) != _cell(first) for t in tasks):
        raise ValueError("run_tasks needs tasks of one cell")
    records = [_task_record(task) for task in tasks]
    try:
        results = run_batched(
            first.env,
            first.policy_spec,
            [t.seed for t in tasks],
            policy_params=dict(first.policy_params),
            slots=len(tasks),
        )
    except BaseException as exc:  # noqa: BLE001 - recorded like a crashing episode
        raise_if_interrupted()
        return [_error_record(record, exc) for record in records]
    out = []
    for record, result in zip(records, results, strict=True):
        if isinstance(result, BaseException):
            out.append(_error_record(record, result))
        else:
            out.append({**record, "status": "ok", "metrics": result})
    return out


def chunks(tasks: Iterable[EpisodeTask], slots: int) -> Iterator[list[EpisodeTask]]:
    """Consecutive tasks of one cell, at most ``slots`` per chunk (lazily)."""
    chunk: list[EpisodeTask] = []
    for task in tasks:
        if chunk and (len(chunk) == slots or _cell(task) != _cell(chunk[0])):
            yield chunk
            chunk = []
        chunk.append(task)
    if chunk:
        yield chunk


def episode_slots(slots: int | None = None) -> int:
    """``slots``, else ``THOR_SIM_EPISODE_SLOTS``, else 1.

    Raises:
        UserError: not a positive integer (naming the variable or the argument).
    """
    source = "slots"
    if slots is None:
        raw = os.environ.get(SLOTS_VARIABLE, "").strip()
        if not raw:
            return 1
        source = SLOTS_VARIABLE
        try:
            slots = int(raw)
        except ValueError:
            raise UserError(f"{SLOTS_VARIABLE} must be a positive integer, got {raw!r}") from None
    if not isinstance(slots, int) or isinstance(slots, bool) or slots < 1:
        raise UserError(f"{source} must be a positive integer, got {slots!r}")
    return slots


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
    """Put the parent's plugin directories on ``sys.path`` and import its metric modules;
    its envs do not warn about in-sample recordings (the sweep's preflight did)."""
    from envs.in_sample import silence_env_warnings

    silence_env_warnings()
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


def run_tasks_in(
    context: tuple[tuple[str, ...], tuple[str, ...]], tasks: Sequence[EpisodeTask]
) -> list[dict[str, Any]]:
    """:func:`run_tasks` after :func:`prepare_worker` (as :func:`run_task_in`)."""
    try:
        prepare_worker(context)
    except BaseException as exc:  # noqa: BLE001 - recorded like a failing episode
        raise_if_interrupted()
        return [_error_record(_task_record(task), exc) for task in tasks]
    return run_tasks(tasks)


def run_serial(tasks: Iterable[EpisodeTask], slots: int = 1) -> Iterator[dict[str, Any]]:
    """Run the tasks in this process: one by one, or ``slots`` episodes of a cell at once."""
    if slots == 1:
        for task in tasks:
            yield run_task(task)
        return
    for chunk in chunks(tasks, slots):
        yield from run_tasks(chunk)


def run_pool(
    tasks: Iterable[EpisodeTask], workers: int, slots: int = 1
) -> Iterator[dict[str, Any]]:
    """Run the tasks in a spawn process pool of ``workers``; records in completion order
    (``slots`` > 1: chunks of that many episodes of a cell per submission).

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
    pending: set[Future[Any]] = set()
    source: Iterator[Any] = iter(tasks) if slots == 1 else chunks(tasks, slots)
    run = run_task_in if slots == 1 else run_tasks_in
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
                pending.add(pool.submit(run, context, task))
            if not pending:
                break
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:
                if slots == 1:
                    yield future.result()
                else:
                    yield from future.result()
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


@contextlib.contextmanager
def ray_session(address: str | None, cpus: int | None) -> Iterator[Any]:
    """The ``ray`` module, connected: to ``address`` (else ``RAY_ADDRESS``), to the Ray
    this process already joined, or to a local Ray of ``cpus`` CPUs (default: this
    machine's) started here and shut down on exit."""
    import ray

    address = address or os.environ.get("RAY_ADDRESS") or None
    started = False
    if not ray.is_initialized():
        if address:
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(num_cpus=cpus or os.cpu_count(), include_dashboard=False, log_to_driver=False)
        started = True
    try:
        yield ray
    finally:
        if started:
            ray.shutdown()


def run_ray(
    tasks: Iterable[EpisodeTask], workers: int, address: str | None, slots: int = 1
) -> Iterator[dict[str, Any]]:
    """Run the tasks as Ray tasks (``address``, else ``RAY_ADDRESS``, else a local Ray
    with ``workers`` CPUs); at most ``workers * 2`` in flight. A Ray started here is shut
    down on exit; an interrupted run cancels its pending tasks."""
    with ray_session(address, workers) as ray:
        pending: list[Any] = []
        try:
            remote = ray.remote(num_cpus=1)(run_task_in if slots == 1 else run_tasks_in)
            context = worker_context()
            source: Iterator[Any] = iter(tasks) if slots == 1 else chunks(tasks, slots)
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
                    if slots == 1:
                        yield ray.get(ref)
                    else:
                        yield from ray.get(ref)
        finally:
            for ref in pending:
                ray.cancel(ref, force=True)


def stream(
    tasks: Iterable[EpisodeTask],
    backend: str,
    workers: int,
    ray_address: str | None,
    slots: int | None = None,
) -> Iterator[dict[str, Any]]:
    """Records of ``tasks`` from the chosen backend; ``slots`` (:func:`episode_slots`)
    episodes of a cell run together in a worker (the records are the same)."""
    n = episode_slots(slots)
    if backend == "ray":
        return run_ray(tasks, workers, ray_address, n)
    if workers == 1:
        return run_serial(tasks, n)
    return run_pool(tasks, workers, n)
