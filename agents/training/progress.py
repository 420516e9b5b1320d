"""Progress of a training run: rollouts, updates, evaluations and an ETA that counts all three.

:class:`TrainingProgress` (an SB3 callback :func:`agents.training.train.train_policy` always adds)
reports four phases to the sink of :func:`thor_sim.progress.reporting`:

``training``    env steps done of the run, the ETA, and the rolling mean ``return``,
                ``success`` and ``collision`` rate of the last ``window`` finished
                training episodes
``rollouts``    rollouts collected (``n_steps`` per env each)
``updates``     gradient updates done (one after each rollout)
``evaluation``  evaluations on the fixed episode set (with the episode being played and
                the last mean return), when ``eval_freq`` asks for any

The ETA (:class:`TrainingEta`) is measured, not assumed::

    ETA = remaining env steps × seconds per env step of the rollouts (evaluations excluded)
        + remaining updates × mean seconds per update
        + remaining evaluations × mean seconds per evaluation

(for the update or evaluation under way: its mean minus its elapsed time, at least 0).
While some kind of work still to come has not been timed once, the ETA is a lower bound
(``eta_floor``, shown as ``>0:01:23``). Nothing here touches a random generator or the
order of the work: a run's weights do not depend on whether progress is shown.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, EvalCallback

from thor_sim.progress import Phase, phase


@dataclass(frozen=True)
class TrainingPlan:
    """The work of a run as SB3 will do it (its ``learn`` always collects whole rollouts).

    Attributes:
        steps_per_rollout: ``n_steps · n_envs`` env steps.
        n_rollouts: rollouts (= updates), ``ceil(timesteps / steps_per_rollout)``.
        n_evaluations: evaluations (every ``max(1, eval_freq // n_envs)`` vector steps).
    """

    steps_per_rollout: int
    n_rollouts: int
    n_evaluations: int

    @property
    def total_steps(self) -> int:
        """Env steps of the run (``timesteps`` rounded up to whole rollouts)."""
        return self.steps_per_rollout * self.n_rollouts


def training_plan(timesteps: int, n_envs: int, n_steps: int, eval_freq: int) -> TrainingPlan:
    """The :class:`TrainingPlan` of a run (``eval_freq`` in env steps, 0 = none)."""
    per_rollout = n_steps * n_envs
    n_rollouts = -(-timesteps // per_rollout)
    every = max(1, eval_freq // n_envs) if eval_freq else 0
    n_evaluations = n_rollouts * n_steps // every if every else 0
    return TrainingPlan(per_rollout, n_rollouts, n_evaluations)


class _Timer:
    """Total seconds of finished intervals of one kind, and the open one's start."""

    def __init__(self) -> None:
        self.total = 0.0
        self.count = 0
        self.since: float | None = None

    def open(self, now: float) -> None:
        if self.since is None:
            self.since = now

    def close(self, now: float) -> bool:
        """Close the open interval (counted); False when none was open."""
        if self.since is None:
            return False
        self.total += now - self.since
        self.count += 1
        self.since = None
        return True

    def mean(self) -> float | None:
        return self.total / self.count if self.count else None

    def remaining(self, n_left: int, now: float) -> float | None:
        """Seconds of ``n_left`` more intervals (the open one among them); None when
        none has been timed yet."""
        mean = self.mean()
        if n_left <= 0:
            return 0.0
        if mean is None:
            return None
        if self.since is None:
            return n_left * mean
        return max(mean - (now - self.since), 0.0) + (n_left - 1) * mean


class TrainingEta:
    """The ETA of a :class:`TrainingPlan` from event times (seconds of any clock)."""

    def __init__(self, plan: TrainingPlan) -> None:
        self.plan = plan
        self.steps = 0
        self._collect = _Timer()  # collection without evaluations (its count is unused)
        self._update = _Timer()
        self._eval = _Timer()

    def rollout_start(self, now: float) -> bool:
        """A rollout begins (ending the update before it: True when there was one)."""
        ended = self._update.close(now)
        self._collect.open(now)
        return ended

    def set_steps(self, steps: int) -> None:
        """Env steps done so far."""
        self.steps = steps

    def evaluation_start(self, now: float) -> None:
        """An evaluation begins (its time is not collection time)."""
        self._collect.close(now)
        self._eval.open(now)

    def evaluation_end(self, now: float) -> None:
        """The evaluation ended; collection resumes."""
        self._eval.close(now)
        self._collect.open(now)

    def rollout_end(self, now: float) -> None:
        """The rollout is collected; its update begins."""
        self._collect.close(now)
        self._update.open(now)

    def training_end(self, now: float) -> bool:
        """The run ended (ending the last update: True when there was one)."""
        self._collect.close(now)
        return self._update.close(now)

    @property
    def n_updates(self) -> int:
        """Updates finished."""
        return self._update.count

    @property
    def n_evaluations(self) -> int:
        """Evaluations finished."""
        return self._eval.count

    def eta(self, now: float) -> tuple[float | None, bool]:
        """(seconds left, whether that is only a lower bound); (None, True) before the
        first env step is timed."""
        collected = self._collect.total
        if self._collect.since is not None:
            collected += now - self._collect.since
        if self.steps <= 0 or collected <= 0:
            return None, True
        plan = self.plan
        seconds = (plan.total_steps - self.steps) * collected / self.steps
        floor = False
        left = (
            (self._update, plan.n_rollouts - self._update.count),
            (self._eval, plan.n_evaluations - self._eval.count),
        )
        for timer, n_left in left:
            part = timer.remaining(n_left, now)
            if part is None:
                floor = True
            else:
                seconds += part
        return max(seconds, 0.0), floor


def rolling_means(rows: list[tuple[int, float, float, float]], window: int) -> dict[str, Any]:
    """Mean return, success and collision rate of the last ``window`` episode rows of
    :class:`agents.training.curves.EpisodeCurves` (None each when there are none)."""
    if not rows:
        return {"return": None, "success": None, "collision": None}
    last = np.asarray(rows[-window:], dtype=float)
    means = last[:, 1:].mean(axis=0)
    return {"return": float(means[0]), "success": float(means[1]), "collision": float(means[2])}


class TrainingProgress(BaseCallback):
    """Reports the phases of the module (see there) while SB3 learns.

    ``curves`` is the run's :class:`agents.training.curves.EpisodeCurves` (its rows give the
    rolling fields); ``clock`` returns seconds; the training bar is redrawn at most every
    ``refresh`` seconds (and at every rollout boundary and the end).
    """

    def __init__(
        self,
        plan: TrainingPlan,
        curves: Any,
        *,
        window: int = 100,
        clock: Callable[[], float] = time.perf_counter,
        refresh: float = 0.2,
    ) -> None:
        super().__init__()
        self.plan, self.curves, self.window = plan, curves, window
        self.clock, self.refresh = clock, refresh
        self.eta = TrainingEta(plan)
        self._phases: dict[str, Phase] = {}
        self._shown_at = -float("inf")
        self._n_rows = -1
        self._means: dict[str, Any] = rolling_means([], window)

    def _on_training_start(self) -> None:
        self._phases = {
            "training": phase(
                "training", total=self.plan.total_steps, eta=None, eta_floor=True, **self._means
            ),
            "rollouts": phase("rollouts", total=self.plan.n_rollouts),
            "updates": phase("updates", total=self.plan.n_rollouts),
        }
        if self.plan.n_evaluations:
            self._phases["evaluation"] = phase(
                "evaluation", total=self.plan.n_evaluations, episode=None, last_return=None
            )

    def _show(self, force: bool = False) -> None:
        now = self.clock()
        if not force and now - self._shown_at < self.refresh:
            return
        self._shown_at = now
        if len(self.curves.rows) != self._n_rows:
            self._n_rows = len(self.curves.rows)
            self._means = rolling_means(self.curves.rows, self.window)
        eta, floor = self.eta.eta(now)
        self._phases["training"].update(
            completed=self.eta.steps, eta=eta, eta_floor=floor, **self._means
        )

    def _on_rollout_start(self) -> None:
        if self.eta.rollout_start(self.clock()):
            self._phases["updates"].update(completed=self.eta.n_updates)
        self._show(force=True)

    def _on_step(self) -> bool:
        self.eta.set_steps(int(self.num_timesteps))
        self._show()
        return True

    def _on_rollout_end(self) -> None:
        self.eta.rollout_end(self.clock())
        self._phases["rollouts"].advance()
        self._show(force=True)

    def evaluation_start(self, num_timesteps: int, n_episodes: int) -> None:
        """An evaluation of ``n_episodes`` begins at ``num_timesteps`` env steps."""
        self.eta.set_steps(num_timesteps)
        self.eta.evaluation_start(self.clock())
        if "evaluation" in self._phases:
            self._phases["evaluation"].update(episode=f"0/{n_episodes}")

    def evaluation_episode(self, done: int, n_episodes: int) -> None:
        """``done`` of the evaluation's episodes finished."""
        if "evaluation" in self._phases:
            self._phases["evaluation"].update(episode=f"{done}/{n_episodes}")

    def evaluation_end(self, mean_return: float) -> None:
        """The evaluation ended with this mean return."""
        self.eta.evaluation_end(self.clock())
        if "evaluation" in self._phases:
            self._phases["evaluation"].update(
                completed=self.eta.n_evaluations, episode=None, last_return=float(mean_return)
            )
        self._show(force=True)

    def _on_training_end(self) -> None:
        self.eta.training_end(self.clock())
        self._phases["updates"].update(completed=self.eta.n_updates)
        self._show(force=True)
        for p in self._phases.values():
            p.done()


class ProgressEvalCallback(EvalCallback):
    """SB3's :class:`EvalCallback`, unchanged, telling ``progress`` (when set) when each
    evaluation starts and ends and how many of its episodes are done."""

    progress: TrainingProgress | None = None

    def _on_step(self) -> bool:
        due = (
            self.progress is not None and self.eval_freq > 0 and self.n_calls % self.eval_freq == 0
        )
        if not due:
            return super()._on_step()
        assert self.progress is not None
        self._episodes_done = 0
        self.progress.evaluation_start(int(self.num_timesteps), self.n_eval_episodes)
        try:
            return super()._on_step()
        finally:
            self.progress.evaluation_end(self.last_mean_reward)

    def _log_success_callback(self, locals_: dict[str, Any], globals_: dict[str, Any]) -> None:
        super()._log_success_callback(locals_, globals_)
        if self.progress is not None and locals_["done"]:
            self._episodes_done = min(self._episodes_done + 1, self.n_eval_episodes)
            self.progress.evaluation_episode(self._episodes_done, self.n_eval_episodes)
