"""A user error inside a Ray training task reaches the command line as one line naming
the seed (it came back as ``RayTaskError`` with the remote traceback, exit 70); a bug
still comes back with its traceback."""

from __future__ import annotations

from pathlib import Path

import pytest
from ray.exceptions import RayTaskError

from agents.experiments import training_jobs
from agents.experiments.training_jobs import task_error, train_task
from agents.training.config import TrainConfig
from thor_sim.errors import UserError, is_user_error

CONFIG = TrainConfig(out=Path("runs/seed-1001"), seed=1001)


def _bad_learning_rate(context, config):
    raise ValueError("learning_rate must be > 0, got -1.0")


def _bug(context, config):
    return int("not a number")  # a ValueError Python raises: a bug, not the user's


def test_a_user_error_leaves_the_task_as_a_user_error_with_its_message(monkeypatch) -> None:
    monkeypatch.setattr(training_jobs, "train_job", _bad_learning_rate)
    with pytest.raises(UserError) as info:
        train_task(((), ()), CONFIG)
    assert str(info.value) == "learning_rate must be > 0, got -1.0"


def test_a_bug_leaves_the_task_as_it_is(monkeypatch) -> None:
    monkeypatch.setattr(training_jobs, "train_job", _bug)
    with pytest.raises(ValueError) as info:
        train_task(((), ()), CONFIG)
    assert not isinstance(info.value, UserError) and not is_user_error(info.value)


def test_the_driver_raises_one_line_for_a_user_error_and_the_task_error_for_a_bug() -> None:
    user = RayTaskError(
        "train_task", "Traceback (most recent call last): ...", UserError("disk full")
    ).as_instanceof_cause()
    raised = task_error(user, CONFIG)
    assert type(raised) is UserError
    assert str(raised) == f"training seed 1001 ({Path('runs/seed-1001')}): disk full"
    bug = RayTaskError("train_task", "Traceback ...", ValueError("invalid literal"))
    assert task_error(bug, CONFIG) is bug
    dual = bug.as_instanceof_cause()
    assert task_error(dual, CONFIG) is dual
