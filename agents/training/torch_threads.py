"""torch's intra-op threads for SB3 training on the env.

An SB3 policy on this env runs a small network forward once per env step beside the
env's own (compiled, single-threaded) step. torch's default of one intra-op thread per
core makes every such forward wake and synchronise all cores, which on a small machine
costs more than the forward itself: plain ``PPO("MultiInputPolicy", env)`` on 2 cores
collects several times slower with torch's default than with one thread
(``benchmarks/bench_plain_sb3.py`` measures it). The project's training recipe sets the
threads itself (:class:`agents.training.recipe.UpdateThreads`); code of your own calls
:func:`use_recommended_torch_threads` once before training, and the VecEnv of
:func:`agents.training.vec.make_vec_env` logs one warning (:func:`warn_if_slow_torch_threads`)
when it is stepped with more threads than recommended.
"""

from __future__ import annotations

import logging
import multiprocessing
import sys
from typing import Final

logger = logging.getLogger(__name__)

RECOMMENDED_TORCH_THREADS: Final[int] = 1
"""Intra-op threads for the per-step forward of a small policy network (the recipe's
``TrainConfig.torch_threads``)."""

_warned = False


def recommended_torch_threads() -> int:
    """torch intra-op threads to train an SB3 policy on the env with: 1 (see the module
    docstring; the update between rollouts may use more, as the recipe does)."""
    return RECOMMENDED_TORCH_THREADS


def use_recommended_torch_threads() -> int:
    """``torch.set_num_threads(recommended_torch_threads())``; returns the previous
    number of threads (to restore it with ``torch.set_num_threads``)."""
    import torch

    previous = int(torch.get_num_threads())
    torch.set_num_threads(recommended_torch_threads())
    return previous


def warn_if_slow_torch_threads() -> bool:
    """Log one warning per process (the main process only) when torch is imported and
    runs more intra-op threads than :func:`recommended_torch_threads`; returns whether it
    warned now. Does not import torch and changes nothing."""
    global _warned
    if _warned or multiprocessing.parent_process() is not None:
        return False
    torch = sys.modules.get("torch")
    if torch is None or not hasattr(torch, "get_num_threads"):
        return False
    n = int(torch.get_num_threads())
    if n <= RECOMMENDED_TORCH_THREADS:
        return False
    _warned = True
    logger.warning(
        "torch runs %d intra-op threads: an SB3 policy stepping this env collects several "
        "times faster with %d (call agents.training.torch_threads.use_recommended_torch_threads() "
        "or torch.set_num_threads(%d) before training; docs: training, 'torch threads')",
        n,
        RECOMMENDED_TORCH_THREADS,
        RECOMMENDED_TORCH_THREADS,
    )
    return True


def pin_torch_threads(threads: int) -> int:
    """``torch.set_num_threads(threads)`` whatever the process's environment says (a Ray
    task's ``OMP_NUM_THREADS`` is its declared CPUs, a local run's is the user's); returns
    the previous number. Training jobs call it first, so a job's threads never depend on
    where it runs."""
    import torch

    if not isinstance(threads, int) or isinstance(threads, bool) or threads < 1:
        raise ValueError(f"threads must be a positive integer, got {threads!r}")
    previous = int(torch.get_num_threads())
    torch.set_num_threads(threads)
    return previous
