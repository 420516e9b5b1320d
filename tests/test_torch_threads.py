"""Plain SB3 use: torch threads recommended, set on request, and one warning when the
project's VecEnv is stepped with more."""

from __future__ import annotations

import logging

import numpy as np
import pytest
import torch

import agents.training.torch_threads as torch_threads
from agents.training.vec import make_vec_env


@pytest.fixture(name="threads")
def threads_fixture(monkeypatch: pytest.MonkeyPatch):
    """Restores torch's thread count and the once-per-process flag after the test."""
    before = torch.get_num_threads()
    monkeypatch.setattr(torch_threads, "_warned", False)
    yield
    torch.set_num_threads(before)


def test_recommended_threads_are_set_on_request(threads) -> None:
    assert torch_threads.recommended_torch_threads() == 1
    torch.set_num_threads(2)
    assert torch_threads.use_recommended_torch_threads() == 2
    assert torch.get_num_threads() == 1


def test_one_warning_with_more_threads_none_with_one(threads, caplog) -> None:
    caplog.set_level(logging.WARNING, logger="agents.training.torch_threads")
    torch.set_num_threads(1)
    assert torch_threads.warn_if_slow_torch_threads() is False
    torch.set_num_threads(2)
    assert torch_threads.warn_if_slow_torch_threads() is True
    assert torch_threads.warn_if_slow_torch_threads() is False  # once per process
    (record,) = caplog.records
    assert record.getMessage().startswith("torch runs 2 intra-op threads")
    assert "use_recommended_torch_threads()" in record.getMessage()


def test_stepping_the_vec_env_warns_once(threads, caplog) -> None:
    caplog.set_level(logging.WARNING, logger="agents.training.torch_threads")
    torch.set_num_threads(2)
    venv = make_vec_env({"predictor": "none", "time_limit": 4.0}, 1, seed=0)
    try:
        venv.reset()
        for _ in range(3):
            venv.step(np.zeros((1, 2), np.float32))
    finally:
        venv.close()
    assert [r.name for r in caplog.records] == ["agents.training.torch_threads"]
