"""Any loadable file replays: formats A, B and C as env data in gym.make, episode specs and
sweeps; unlabelled data (format B) refuses action-conditioned predictors and scores action
metrics as null; `thor-sim data recordings` lists what a file holds."""

from __future__ import annotations

import csv
import json
import logging
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

import envs
import envs.sources
from envs.sources import get_recordings
from envs.spec import parse_spec, run_spec
from thor_sim.cli.main import app
from thor_sim.data.errors import DataError
from thor_sim.world.occupancy import auto_layout

FIXTURES = Path(__file__).parent / "fixtures"
RUNS_FILE = FIXTURES / "lhmp_runs.csv"  # format B, three concatenated runs
runner = CliRunner()


def _format_c_dir(root: Path) -> Path:
    """A format-C run: 20 s at 100 Hz, two people walking in opposite directions 2 m apart,
    plus the action event file."""
    root.mkdir(parents=True, exist_ok=True)
    run = "THOR-Magni_120522_SC3A_R2.csv"
    lines = ["Time,frame_id,x,y,z,ag_id,data_label"]
    for k in range(2000):
        t = k / 100
        lines.append(f"{t:.2f},{k + 1},{-5 + 0.5 * t:.4f},1.0,1.7,Helmet_1,Carrier-Box")
        lines.append(f"{t:.2f},{k + 1},{5 - 0.5 * t:.4f},-1.0,1.6,Helmet_2,Visitors-Alone")
    (root / run).write_text("\n".join(lines) + "\n")
    (root / "QTM_frames_actions.csv").write_text(
        f"file_name,ag_id,qtm_frame_act,action\n{run},Helmet_1,1,WalkBox\n{run},Helmet_2,1,Walk\n"
    )
    return root


DATA = {"A": FIXTURES / "act_tiny.csv", "B": RUNS_FILE}


@pytest.fixture(scope="module")
def data_paths(tmp_path_factory) -> dict[str, Path]:
    return {**DATA, "C": _format_c_dir(tmp_path_factory.mktemp("format_c"))}


def _drive(env, seed: int, options: dict | None = None) -> dict:
    _, info = env.reset(seed=seed, options=options)
    done = False
    while not done:
        _, reward, terminated, truncated, info = env.step(np.array([0.6, 0.1], np.float32))
        assert np.isfinite(reward)
        done = terminated or truncated
    return info["episode_metrics"]


@pytest.mark.parametrize("fmt", ["A", "B", "C"])
def test_every_format_replays_in_gym_make(fmt: str, data_paths, caplog) -> None:
    """Files recorded elsewhere than the shipped layout replay in layout auto, with a
    warning saying so (before: refused as lying outside the THÖR-MAGNI lab)."""
    envs.sources._file_layout.cache_clear()  # the notice is logged when the layout is built
    with caplog.at_level(logging.WARNING):
        env = gym.make(envs.ENV_ID, data=str(data_paths[fmt]), predictor="cvm")
    assert env.unwrapped.layout.name == "auto"
    assert "no layout given for external data: using layout 'auto'" in caplog.text
    metrics = _drive(env, seed=1)
    assert metrics["ade"] is None or metrics["ade"] >= 0
    env.close()


@pytest.mark.parametrize("fmt", ["A", "B", "C"])
def test_every_format_replays_in_an_episode_spec(fmt: str, data_paths) -> None:
    recs = get_recordings(str(data_paths[fmt]))
    rec = recs[0]
    start = float(rec.times[8])
    x0, y0, _, _ = auto_layout(recs).bounds  # start near the box's lower-left corner
    spec = parse_spec(
        {
            "data": str(data_paths[fmt]),
            "layout": "auto",
            "recording": rec.name,
            "start_time": start,
            "duration": 4.0,
            "robot_start": [x0 + 1.0, y0 + 0.8, 0.0],
            "goal": [x0 + 4.0, y0 + 0.8],
            "actions": [[0.5, 0.0]] * 10,
            "predictor": "cvm",
        },
        source="spec.yaml",
    )
    result = run_spec(spec)
    assert 1 <= result.n_steps <= 10 and np.isfinite(result.total_reward)


def test_lhmp_runs_replay_in_a_sweep_with_no_failed_episode(tmp_path: Path) -> None:
    """Done-when: a format-B file with three concatenated runs, a real sweep (no fakes)."""
    sweep = {
        "predictors": ["cvm", "mtl-agent"],
        "policies": ["goal-seeker"],
        "n_episodes": 3,
        "seed": 3,
        "env": {"data": str(RUNS_FILE), "time_limit": 6.0},
        "gif": False,
    }
    path = tmp_path / "sweep.yaml"
    path.write_text(yaml.safe_dump(sweep))
    out = tmp_path / "out"
    result = runner.invoke(app, ["evaluate", str(path), "--out", str(out), "--no-report"])
    assert result.exit_code == 0, result.output
    records = [json.loads(line) for line in (out / "episodes.jsonl").read_text().splitlines()]
    assert len(records) == 6 and all(r["status"] == "ok" for r in records)
    recordings = {r["metrics"].get("recording") for r in records} - {None}
    assert recordings <= {"magni_1205#1", "magni_1205#2", "magni_1205#3"}
    # mtl-agent forecasts actions, but nothing is labelled: null, not zero.
    mtl = [r for r in records if r["predictor"] == "mtl-agent"]
    assert all(r["metrics"]["action_acc"] is None for r in mtl)
    assert all(r["metrics"]["action_f1"] is None for r in mtl)
    with (out / "summary.csv").open() as fh:
        rows = {row["predictor"]: row for row in csv.DictReader(fh)}
    assert rows["mtl-agent"]["n_errors"] == "0" and rows["mtl-agent"]["action_acc_mean"] == ""


def test_action_metrics_are_null_on_unlabelled_data_for_an_action_forecaster() -> None:
    """The oracle forecasts one-hot actions from the log; with no labels to score against
    the action metrics are None (they were never 0)."""
    env = gym.make(envs.ENV_ID, data=str(RUNS_FILE), predictor="oracle")
    metrics = _drive(env, seed=0, options={"recording": "magni_1205#3"})
    env.close()
    assert metrics["n_forecasts"] > 0
    assert metrics["action_acc"] is None and metrics["action_f1"] is None
    assert metrics["prediction_by_action"] == {}
    # On labelled data the same predictor scores them.
    env = gym.make(envs.ENV_ID, data=str(DATA["A"]), predictor="oracle")
    labelled = _drive(env, seed=0)
    env.close()
    assert labelled["action_acc"] is None or 0.0 <= labelled["action_acc"] <= 1.0


@pytest.mark.parametrize("predictor", ["tf-action", "act", "mtl-agent-action"])
def test_action_conditioned_predictor_refused_by_the_env(predictor: str) -> None:
    with pytest.raises(DataError) as info:
        gym.make(envs.ENV_ID, data=str(RUNS_FILE), predictor=predictor)
    message = str(info.value)
    assert f"predictor '{predictor}' observes action labels" in message
    assert f"data {RUNS_FILE} has no action labels" in message


@pytest.mark.parametrize("predictor", ["tf-action", "tf-agent-action", "act", "mtl-action"])
def test_action_conditioned_predictor_refused_at_preflight(tmp_path: Path, predictor: str) -> None:
    sweep = {
        "predictors": ["cvm", predictor],
        "policies": ["goal-seeker"],
        "n_episodes": 1,
        "env": {"data": str(RUNS_FILE)},
    }
    path = tmp_path / "sweep.yaml"
    path.write_text(yaml.safe_dump(sweep))
    out = tmp_path / "out"
    result = runner.invoke(app, ["evaluate", str(path), "--out", str(out), "--no-report"])
    assert result.exit_code == 2, result.output
    assert f"predictors[1] '{predictor}' observes action labels" in result.output
    assert "has no action labels" in result.output and "Traceback" not in result.output
    assert not (out / "episodes.jsonl").exists()


def test_action_conditioned_predictor_accepted_on_labelled_data() -> None:
    env = gym.make(envs.ENV_ID, predictor="tf-action")  # the built-in data is labelled
    env.close()


# --------------------------------------------------------------------------- data recordings
def test_recordings_command_lists_the_runs() -> None:
    result = runner.invoke(app, ["data", "recordings", str(RUNS_FILE), "--json"])
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout)
    assert summary["layout"] == {
        "name": "auto",
        "source": "auto",
        "path": None,
        "bounds": [-10.0, -5.5, 10.0, 5.34],
        "n_obstacles": 0,
    }
    rows = summary["recordings"]
    assert [r["name"] for r in rows] == ["magni_1205#1", "magni_1205#2", "magni_1205#3"]
    first = rows[0]
    assert (first["duration_s"], first["n_agents"], first["labelled"], first["actions"]) == (
        15.6,
        2,
        False,
        [],
    )
    assert [r["people_at_once_max"] for r in rows] == [2, 2, 3]
    assert [r["share_inside_obstacles"] for r in rows] == [0.0, 0.0, 0.0]


def test_recordings_command_with_the_lab_layout_counts_samples_in_obstacles() -> None:
    """act_tiny.csv walks through a shelf of the shipped layout: 3 of its 40 samples."""
    layout = Path(__file__).parents[1] / "thor_sim" / "assets" / "layouts" / "thor_magni.yaml"
    result = runner.invoke(
        app, ["data", "recordings", str(DATA["A"]), "--layout", str(layout), "--json"]
    )
    assert result.exit_code == 0, result.output
    (row,) = json.loads(result.stdout)["recordings"]
    assert (row["n_inside_obstacles"], row["n_samples"], row["share_inside_obstacles"]) == (
        3,
        40,
        0.075,
    )
    assert row["actions"] == ["Walk", "WalkBox", "DrawCard"]
    assert row["bounds"] == [0.0, 0.0, 7.6, 2.0]


def test_recordings_command_table_and_errors(tmp_path: Path) -> None:
    result = runner.invoke(app, ["data", "recordings", str(RUNS_FILE)])
    assert result.exit_code == 0, result.output
    assert "magni_1205#1" in result.output.replace("\n", "") or "magni_120" in result.output
    assert "no action labels" in result.output
    result = runner.invoke(app, ["data", "recordings", str(tmp_path / "missing.csv")])
    assert result.exit_code == 2 and "missing.csv" in result.output
