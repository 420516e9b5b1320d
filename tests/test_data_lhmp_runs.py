"""Format B files concatenating several recording runs under one map_name: split into
``<map_name>#<k>`` recordings that load in `data stats` and replay in the environment."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from typer.testing import CliRunner

import envs
from envs.sources import get_recordings
from thor_sim.cli.main import app
from thor_sim.data import DataError
from thor_sim.data.errors import fmt_num
from thor_sim.data.formats.lhmp import split_runs
from thor_sim.data.loaders import load, load_recordings

RUNS_FILE = Path(__file__).parent / "fixtures" / "lhmp_runs.csv"
"""3 runs under map ``magni_1205``, time restarting at 0.01 s, Helmet_3/4/5 reappearing."""


def test_fixture_splits_into_three_runs() -> None:
    recordings = load_recordings(RUNS_FILE)
    assert [r.name for r in recordings] == ["magni_1205#1", "magni_1205#2", "magni_1205#3"]
    assert [r.ag_ids for r in recordings] == [
        ("Helmet_3", "Helmet_4"),
        ("Helmet_3", "Helmet_5"),
        ("Helmet_3", "Helmet_4", "Helmet_5"),
    ]
    for rec in recordings:
        np.testing.assert_array_equal(rec.times, np.round(0.01 + 0.4 * np.arange(40), 6))
        assert rec.scenario == "lhmp_runs" and rec.source == str(RUNS_FILE)
    first, second, third = recordings
    np.testing.assert_array_equal(first.valid.sum(axis=1), [40, 40])
    np.testing.assert_array_equal(second.valid[1], (np.arange(40) >= 5) & (np.arange(40) < 25))
    np.testing.assert_array_equal(third.valid[0], (np.arange(40) >= 3) & (np.arange(40) < 23))
    np.testing.assert_array_equal(third.positions[0, 3], [0.0, -3.5])
    np.testing.assert_array_equal(second.positions[0, 0], [7.0, 2.5])


def test_tracklets_carry_the_run_names() -> None:
    result = load(RUNS_FILE)
    t = result.tracklets
    assert (result.format, result.n_rows, len(t)) == ("lhmp", 220, 11)
    assert list(t.recording) == ["magni_1205#1"] * 4 + ["magni_1205#2"] * 3 + ["magni_1205#3"] * 4
    np.testing.assert_array_equal(t.tracklet_id, np.arange(1, 12))


def test_stats_counts_three_recordings() -> None:
    result = CliRunner().invoke(app, ["data", "stats", str(RUNS_FILE), "--json"])
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout)
    assert (summary["n_tracklets"], summary["n_recordings"]) == (11, 3)
    assert summary["agent_classes"] == {
        "Carrier-Large Object": 5,
        "Visitors-Group": 4,
        "Visitors-Alone": 2,
    }


@pytest.mark.parametrize("how", ["data", "scene_recordings"])
def test_every_run_replays_in_the_env(how: str) -> None:
    kwargs = (
        {"data": str(RUNS_FILE)}
        if how == "data"
        else {"scene_recordings": load_recordings(RUNS_FILE)}
    )
    env = gym.make(envs.ENV_ID, predictor="cvm", **kwargs)
    for k, name in enumerate(("magni_1205#1", "magni_1205#2", "magni_1205#3")):
        _, info = env.reset(seed=k, options={"recording": name})
        steps, done = 0, False
        while not done:
            _, reward, terminated, truncated, info = env.step(np.array([0.5, 0.0], np.float32))
            assert np.isfinite(reward)
            done, steps = terminated or truncated, steps + 1
        assert 1 <= steps <= 40 - 8
        assert "episode_metrics" in info
    env.close()


def test_env_data_path_gives_the_same_recordings() -> None:
    assert [r.name for r in get_recordings(str(RUNS_FILE))] == [
        "magni_1205#1",
        "magni_1205#2",
        "magni_1205#3",
    ]


def _split(times: list[float], agents: list[str]) -> list[str]:
    n = len(times)
    return list(
        split_runs(
            np.array(times),
            np.array(agents, dtype=object),
            np.full(n, "m", dtype=object),
            file="f.csv",
            lines=np.arange(2, n + 2),
        )
    )


def test_split_rule() -> None:
    # A new run starts where an agent's time is before its previous time in the run;
    # an agent seen only in an earlier run does not start one.
    assert _split([0, 1, 0, 1, 0, 1, 0], ["a", "a", "b", "b", "a", "a", "b"]) == [
        "m#1",
        "m#1",
        "m#1",
        "m#1",
        "m#2",
        "m#2",
        "m#2",
    ]
    assert _split([5, 6, 1, 2], ["a", "a", "a", "a"]) == ["m#1", "m#1", "m#2", "m#2"]
    # Two maps are split independently.
    names = split_runs(
        np.array([0.0, 1.0, 0.0, 0.0]),
        np.array(["a", "a", "a", "a"], dtype=object),
        np.array(["p", "p", "q", "p"], dtype=object),
        file="f.csv",
        lines=np.arange(2, 6),
    )
    assert list(names) == ["p#1", "p#1", "q#1", "p#2"]


def test_same_agent_same_time_in_one_run_is_an_error() -> None:
    with pytest.raises(DataError) as info:
        _split([0, 0.4, 0.4], ["a", "a", "a"])
    assert str(info.value) == (
        "f.csv, line 4, column 'Time': duplicate row: agent 'a' already has a sample at "
        "time 0.4 s (line 3) in run 1 of map 'm'"
    )


def test_fmt_num_is_plain() -> None:
    assert [fmt_num(v) for v in (np.float64(1.5), 100.4, np.int64(3), 8.0, -np.inf)] == [
        "1.5",
        "100.4",
        "3",
        "8",
        "-inf",
    ]
    assert fmt_num(np.float64(np.nan)) == "nan"


def test_generator_does_not_import_builtin() -> None:
    """thor_sim.data.builtin imports the generator; the reverse would be a cycle."""
    code = "import sys, thor_sim.synthetic.generator; print('thor_sim.data.builtin' in sys.modules)"
    root = Path(__file__).resolve().parents[1]
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=root, timeout=120
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False"
