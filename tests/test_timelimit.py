"""Episode end the Gymnasium way: ``max_episode_steps`` truncation carries the episode
metrics, and ``time_limit`` is the one name for episode length in episode specs."""

from __future__ import annotations

import logging
import re
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml
from conftest import build_env, room_layout, two_people_recording
from typer.testing import CliRunner

import envs
from envs.spec import SpecError, parse_spec
from thor_sim.cli.main import app

EXAMPLES = Path(__file__).resolve().parents[1] / "examples" / "episodes"
BASE = yaml.safe_load((EXAMPLES / "scripted_actions.yaml").read_text())
runner = CliRunner()


def _make(max_episode_steps: int | None, **config: object) -> gym.Env:
    return gym.make(
        envs.ENV_ID,
        max_episode_steps=max_episode_steps,
        scene_layout=room_layout(),
        scene_recordings=[two_people_recording()],
        **{"predictor": "cvm", "time_limit": 20.0, **config},
    )


PINNED = {
    "recording": "room_run",
    "start_time": 4.0,
    "robot_start": (-3.0, 0.0, 0.0),
    "goal": (4.0, 4.0),
}


def _run(env: gym.Env, seed: int = 4) -> tuple[int, bool, bool, dict]:
    env.reset(seed=seed, options=dict(PINNED))
    action = np.array([0.5, 0.1], dtype=np.float32)
    for step in range(1, 1000):
        _, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            return step, terminated, truncated, info
    raise AssertionError("the episode did not end")


def test_max_episode_steps_truncation_has_the_episode_metrics() -> None:
    env = _make(max_episode_steps=3)
    steps, terminated, truncated, info = _run(env)
    assert (steps, terminated, truncated) == (3, False, True)
    metrics = info["episode_metrics"]  # a KeyError before the wrapper
    # the same episode cut by the env's own time limit (3 steps of 0.4 s) reports the same
    own = build_env(time_limit=1.2)
    own_steps, _, own_truncated, own_info = _run(own)
    assert (own_steps, own_truncated) == (3, True)
    assert metrics == own_info["episode_metrics"]
    assert metrics["success"] is False
    with pytest.raises(RuntimeError, match="call reset"):
        env.step(np.zeros(2, dtype=np.float32))
    env.reset(seed=4)  # a new (sampled) episode runs again
    assert _run(env)[0] == 3


def test_env_time_limit_first_keeps_its_own_metrics() -> None:
    env = _make(max_episode_steps=50, time_limit=0.8)
    steps, _, truncated, info = _run(env)
    assert (steps, truncated) == (2, True)
    own = build_env(time_limit=0.8)
    assert info["episode_metrics"] == _run(own)[3]["episode_metrics"]


def test_without_max_episode_steps_the_env_is_unchanged() -> None:
    env = _make(max_episode_steps=None, time_limit=1.2)
    steps, _, truncated, info = _run(env)
    assert (steps, truncated) == (3, True)
    assert "episode_metrics" in info
    assert isinstance(env.unwrapped, envs.warehouse_nav.WarehouseNavEnv)


def test_end_episode_needs_a_running_episode() -> None:
    env = build_env(time_limit=0.4)
    with pytest.raises(RuntimeError, match="call reset"):
        env.end_episode()
    _run(env)
    with pytest.raises(RuntimeError, match="call reset"):
        env.end_episode()  # the env ended it already


# --------------------------------------------------------------------------- specs
def test_spec_time_limit_sets_the_env_time_limit() -> None:
    spec = parse_spec({**BASE, "time_limit": 2.0})
    assert spec.time_limit == 2.0
    assert spec.env_config().time_limit == 2.0


def test_spec_duration_is_an_alias(caplog: pytest.LogCaptureFixture) -> None:
    raw = {k: v for k, v in BASE.items() if k != "time_limit"}
    with caplog.at_level(logging.WARNING, logger="envs.spec"):
        spec = parse_spec({**raw, "duration": 3.2}, source="old.yaml")
    assert spec.env_config().time_limit == 3.2
    assert "old name of 'time_limit'" in caplog.text
    same = parse_spec({**BASE, "time_limit": 3.2, "duration": 3.2})
    assert same.time_limit == 3.2


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"duration": 5.0}, r"duration \(5.0 s\) and time_limit \(20.0 s\) disagree"),
        ({"env": {"time_limit": 5.0}}, r"env: keys \['time_limit'\] belong at the top level"),
        ({"env": {"duration": 5.0}}, r"env: keys \['duration'\] belong at the top level"),
        ({"time_limit": 0}, "time_limit must be a positive finite number, got 0.0"),
    ],
)
def test_conflicting_episode_lengths_are_refused(
    tmp_path: Path, change: dict, message: str
) -> None:
    spec = tmp_path / "bad.yaml"
    spec.write_text(yaml.safe_dump({**BASE, **change}))
    result = runner.invoke(app, ["episode", "run", str(spec), "--json"])
    assert result.exit_code == 2, result.output
    assert str(spec) in result.stderr
    assert re.search(message, result.stderr), result.stderr


def test_missing_time_limit_names_the_field() -> None:
    raw = {k: v for k, v in BASE.items() if k != "time_limit"}
    with pytest.raises(SpecError, match=r"missing required field\(s\) \['time_limit'\]"):
        parse_spec(raw)
