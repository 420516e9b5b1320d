"""Several episodes of one sweep cell in one worker (the batched core): every record is the
one the episode gives alone, and a failing episode fails alone."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

import agents.experiments.sweep.batched as batched
from agents.episodes import run_episode
from agents.experiments.sweep import backends
from agents.experiments.sweep.batched import run_batched
from agents.experiments.sweep.cells import EpisodeTask
from agents.registry import get_policy
from envs.config import EnvConfig
from envs.vector import BatchedCore
from envs.warehouse_nav import WarehouseNavEnv
from thor_sim.errors import UserError

CONFIG = EnvConfig(predictor="cvm", time_limit=6.0)
SEEDS = [3, 4, 5, 6, 7]


class _Widest(BatchedCore):
    """BatchedCore remembering the most episodes stepped in one call."""

    widest = 0

    def step_slots(self, actions: Any, *, isolate: bool) -> Any:
        _Widest.widest = max(_Widest.widest, len(actions))
        return super().step_slots(actions, isolate=isolate)


def _task(episode: int, seed: int, policy: str = "goal-seeker") -> EpisodeTask:
    return EpisodeTask(
        predictor="cvm",
        policy=policy,
        policy_spec=policy,
        policy_params=(),
        episode=episode,
        seed=seed,
        env=CONFIG,
    )


def test_batched_records_equal_the_per_env_records(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(batched, "BatchedCore", _Widest)
    tasks = [_task(i, s) for i, s in enumerate(SEEDS)]
    alone = [backends.run_task(t) for t in tasks]
    together = backends.run_tasks(tasks)
    assert _Widest.widest == len(SEEDS)  # really stepped together
    assert together == alone
    assert all(r["status"] == "ok" for r in together)
    # fewer slots than episodes: the next seed starts in a freed slot
    assert list(backends.run_serial(tasks, 2)) == alone


class _RaisesOn:
    """goal-seeker, except that ``predict`` raises on the episode starting at ``pose``."""

    def __init__(self, pose: np.ndarray) -> None:
        self._inner = get_policy("goal-seeker", env_config=CONFIG)
        self._pose = pose

    def predict(self, observation: Any, **kwargs: Any) -> Any:
        start = kwargs.get("episode_start")
        if start is not None and start[0] and np.array_equal(observation["pose"], self._pose):
            raise RuntimeError("this episode's policy fails")
        return self._inner.predict(observation, **kwargs)


def test_a_failing_slot_fails_only_its_episode() -> None:
    pose, _ = WarehouseNavEnv(CONFIG).reset(seed=SEEDS[2])
    policy = _RaisesOn(pose["pose"])
    results = run_batched(CONFIG, policy, SEEDS, slots=3)
    assert isinstance(results[2], RuntimeError)
    assert str(results[2]) == "this episode's policy fails"
    for i, seed in enumerate(SEEDS):
        if i != 2:
            assert results[i] == run_episode(CONFIG, policy, seed)
    with pytest.raises(RuntimeError, match="this episode's policy fails"):
        run_episode(CONFIG, policy, SEEDS[2])  # the per-env path fails it too


def test_a_failing_episode_gives_the_per_env_error_record() -> None:
    bad = [_task(0, 3, "no-such-policy"), _task(1, 4, "no-such-policy")]
    together = backends.run_tasks(bad)
    alone = [backends.run_task(t) for t in bad]
    strip = [{k: v for k, v in r.items() if k != "traceback"} for r in together]
    assert strip == [{k: v for k, v in r.items() if k != "traceback"} for r in alone]
    assert {r["status"] for r in together} == {"error"}


def test_chunks_hold_consecutive_episodes_of_one_cell() -> None:
    tasks = [_task(0, 3), _task(1, 4), _task(2, 5), _task(0, 3, "reactive-stop")]
    sizes = [[t.episode for t in c] for c in backends.chunks(tasks, 2)]
    assert sizes == [[0, 1], [2], [0]]
    with pytest.raises(ValueError, match="tasks of one cell"):
        backends.run_tasks([tasks[0], tasks[3]])


def test_episode_slots_come_from_the_argument_or_the_variable(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.delenv(backends.SLOTS_VARIABLE, raising=False)
    assert backends.episode_slots() == 1
    assert backends.episode_slots(4) == 4
    monkeypatch.setenv(backends.SLOTS_VARIABLE, "8")
    assert backends.episode_slots() == 8
    monkeypatch.setenv(backends.SLOTS_VARIABLE, "eight")
    with pytest.raises(UserError, match="THOR_SIM_EPISODE_SLOTS must be a positive integer"):
        backends.episode_slots()
    monkeypatch.setenv(backends.SLOTS_VARIABLE, "0")
    with pytest.raises(UserError, match="got 0"):
        backends.episode_slots()
    with pytest.raises(UserError, match="slots must be a positive integer"):
        backends.episode_slots(0)


def _records(out: Any) -> list[dict[str, Any]]:
    from agents.experiments.sweep import read_records

    drop = ("fingerprint", "traceback")
    records = read_records(out / "episodes.jsonl").values()
    rows = [{k: v for k, v in r.items() if k not in drop and "time" not in k} for r in records]
    return sorted(rows, key=lambda r: (r["predictor"], r["policy"], r["episode"]))


@pytest.mark.parametrize("workers", [1, 2])
def test_a_sweep_with_slots_writes_the_records_of_one_at_a_time(
    tmp_path: Any, monkeypatch: pytest.MonkeyPatch, workers: int
) -> None:
    from agents.experiments.sweep import parse_sweep, run_sweep

    raw = {
        "predictors": ["cvm", "tf-agent-action"],
        "policies": ["goal-seeker"],
        "n_episodes": 3,
        "seed": 4,
        "env": {"time_limit": 6.0},
        "gif": False,
    }
    monkeypatch.delenv(backends.SLOTS_VARIABLE, raising=False)
    run_sweep(parse_sweep(raw), tmp_path / "one", progress=False)
    monkeypatch.setenv(backends.SLOTS_VARIABLE, "2")
    run_sweep(parse_sweep(raw), tmp_path / "two", progress=False, workers=workers)
    one, two = _records(tmp_path / "one"), _records(tmp_path / "two")
    assert len(one) == 6 and {r["status"] for r in one} == {"ok"}
    assert two == one
