"""Episodes of a finished sweep re-simulated from its run directory: identical metrics, the
trace's content, the compact encoding, refusals when the configuration changed, the CLI."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

import agents.experiments.sweep.preflight as preflight_mod
from agents.experiments.episode_trace import encode_trace, metric_differences, trace_task, unpack
from agents.experiments.sweep import SweepError, parse_sweep, run_sweep
from agents.experiments.sweep.rundir import check_unchanged, find_cell, load_run, task_of
from thor_sim.cli.main import app

LAYOUT = Path(__file__).parents[1] / "thor_sim" / "assets" / "layouts" / "thor_magni.yaml"


def tiny_sweep(tmp: Path) -> dict:
    """2 cells x 2 episodes, 4 s episodes; the layout is a copy in ``tmp`` (to edit)."""
    layout = tmp / "layout.yaml"
    shutil.copy(LAYOUT, layout)
    return {
        "predictors": ["none", "cvm"],
        "policies": ["predictive-mpc"],
        "n_episodes": 2,
        "seed": 5,
        "env": {"time_limit": 4.0, "layout": str(layout)},
        "gif": False,
    }


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("replay")
    sweep = parse_sweep(tiny_sweep(tmp), source=str(tmp / "sweep.yaml"))
    run_sweep(sweep, tmp / "out", progress=False)
    return tmp / "out"


def test_every_episode_re_runs_with_identical_metrics(run_dir: Path) -> None:
    run = load_run(run_dir)
    assert len(run.records) == 4
    check_unchanged(run, run.records)
    for record in run.records:
        trace = trace_task(task_of(run, record))
        assert metric_differences(trace.metrics, record) == []
        assert trace.n_states == record["metrics"]["episode_steps"] + 1


def test_the_trace_holds_poses_commands_people_forecasts_and_plans(run_dir: Path) -> None:
    run = load_run(run_dir)
    cvm = trace_task(task_of(run, run.record(("cvm", "predictive-mpc", ""), 0)))
    none = trace_task(task_of(run, run.record(("none", "predictive-mpc", ""), 0)))
    t = cvm.n_states
    assert cvm.robot.shape == (t, 3) and cvm.commands.shape == (t - 1, 2)
    assert np.all(np.abs(cvm.commands) <= 1.0)
    # Same seed: the same start, goal and people; the robot starts at the same pose.
    np.testing.assert_array_equal(cvm.robot[0], none.robot[0])
    np.testing.assert_array_equal(cvm.goal, none.goal)
    assert cvm.recording == none.recording and cvm.start_time == none.start_time
    # Every person listed is visible at some state; positions are NaN elsewhere.
    assert np.isfinite(cvm.people_positions[..., 0]).any(axis=0).all()
    # cvm forecasts every person with history; the none predictor forecasts nobody.
    assert len(cvm.forecast_step) > 0 and len(none.forecast_step) == 0
    assert cvm.forecast_positions.shape[1:] == (12, 2)
    assert cvm.forecast_person.max() < len(cvm.people)
    # The MPC plans on every state it acts on.
    sizes = np.diff(cvm.plan_offsets)
    assert len(sizes) == t - 1 and np.all(sizes > 0)
    # The robot moves from state 0 by the commands: its pose at state 1 is not state 0's.
    assert not np.array_equal(cvm.robot[0], cvm.robot[1])


def test_the_compact_encoding_round_trips_to_the_centimetre(run_dir: Path) -> None:
    run = load_run(run_dir)
    trace = trace_task(task_of(run, run.record(("cvm", "predictive-mpc", ""), 1)))
    enc = encode_trace(trace, "L0")
    people = unpack(enc["people_xy"], 100.0)
    assert enc["people_xy"]["t"] == "i2"
    np.testing.assert_array_equal(np.isnan(people), np.isnan(trace.people_positions))
    finite = np.isfinite(trace.people_positions)
    assert np.abs(people[finite] - trace.people_positions[finite]).max() <= 0.005 + 1e-12
    robot = unpack(enc["robot_xy"], 100.0)
    assert np.abs(robot - trace.robot[:, :2]).max() <= 0.005 + 1e-12
    heading = unpack(enc["robot_h"], 1000.0)
    assert np.abs(heading - trace.robot[:, 2]).max() <= 0.0005 + 1e-12


def test_a_changed_layout_file_is_refused_naming_the_layout(tmp_path: Path) -> None:
    raw = tiny_sweep(tmp_path) | {"n_episodes": 1, "predictors": ["none"]}
    sweep = parse_sweep(raw, source="s.yaml")
    run_sweep(sweep, tmp_path / "out", progress=False)
    run = load_run(tmp_path / "out")
    check_unchanged(run, run.records)
    with (tmp_path / "layout.yaml").open("a") as fh:
        fh.write("# edited after the sweep\n")
    with pytest.raises(SweepError, match=r"configuration changed since the sweep ran: layout \("):
        check_unchanged(run, run.records)


def test_changed_code_is_refused_naming_the_code(run_dir: Path, monkeypatch) -> None:
    monkeypatch.setattr(preflight_mod, "source_sha256", lambda: "0" * 64)
    run = load_run(run_dir)
    with pytest.raises(SweepError, match=r"changed since the sweep ran: code \(sha256: "):
        check_unchanged(run, run.records[:1])


def test_cells_are_found_by_label_or_parts(run_dir: Path) -> None:
    run = load_run(run_dir)
    assert find_cell(run, "cvm/predictive-mpc") == ("cvm", "predictive-mpc", "")
    assert find_cell(run, predictor="none") == ("none", "predictive-mpc", "")
    with pytest.raises(SweepError, match="'mpc' matches no cell; its cells are: none/pre"):
        find_cell(run, "mpc")
    with pytest.raises(SweepError, match="is ambiguous"):
        find_cell(run, policy="predictive-mpc")
    with pytest.raises(SweepError, match="no record of episode 7 of cvm/predictive-mpc"):
        run.record(("cvm", "predictive-mpc", ""), 7)


def test_cli_replay_writes_the_trace_and_reports_identical_metrics(
    run_dir: Path, tmp_path: Path
) -> None:
    out = tmp_path / "trace.json"
    args = ["episode", "replay", str(run_dir), "--cell", "cvm/predictive-mpc", "--episode", "1"]
    result = CliRunner().invoke(app, [*args, "--out", str(out), "--json"])
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout)
    assert summary["metrics_identical"] is True and summary["differences"] == []
    assert summary["seed"] == 6
    trace = json.loads(out.read_text())
    record = load_run(run_dir).record(("cvm", "predictive-mpc", ""), 1)
    assert trace["metrics"] == record["metrics"]
    assert len(trace["states"]) == record["metrics"]["episode_steps"] + 1
    assert trace["states"][-1]["command"] is None and trace["states"][0]["plan"]


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--cell", "cvm/x", "--episode", "0"], "cell 'cvm/x' matches no cell"),
        (["--predictor", "cvm", "--episode", "9"], "no record of episode 9"),
        (["--cell", "cvm/predictive-mpc", "--episode", "0", "--out", "a.txt"], "expected a file"),
    ],
)
def test_cli_replay_bad_input_is_one_line_exit_2(run_dir: Path, extra, message) -> None:
    result = CliRunner().invoke(app, ["episode", "replay", str(run_dir), *extra])
    assert result.exit_code == 2
    assert message in result.output and "Traceback" not in result.output


def test_cli_replay_of_a_directory_without_a_sweep(tmp_path: Path) -> None:
    result = CliRunner().invoke(app, ["episode", "replay", str(tmp_path), "--episode", "0"])
    assert result.exit_code == 2
    assert f"{tmp_path}: no episodes.jsonl; expected the --out directory of a sweep" in (
        result.output.replace("\n", "")
    )


def test_cli_replay_renders_a_gif_whose_run_has_the_same_metrics(
    run_dir: Path, tmp_path: Path
) -> None:
    out = tmp_path / "episode.gif"
    args = ["episode", "replay", str(run_dir), "--predictor", "none", "--episode", "0"]
    result = CliRunner().invoke(app, [*args, "--out", str(out), "--json"])
    assert result.exit_code == 0, result.output
    assert json.loads(result.stdout)["metrics_identical"] is True
    assert out.read_bytes()[:6] == b"GIF89a"


def _tamper(run_dir: Path, copy: Path, episode: int) -> float:
    """A copy of the run whose none/predictive-mpc record of ``episode`` claims another
    minimum distance; returns the true one."""
    shutil.copytree(run_dir, copy)
    lines = (copy / "episodes.jsonl").read_text().splitlines()
    records = [json.loads(line) for line in lines]
    for rec in records:
        if rec["predictor"] == "none" and rec["episode"] == episode:
            true = rec["metrics"]["min_distance_to_human"]
            rec["metrics"]["min_distance_to_human"] = 99.0
    (copy / "episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in records))
    return true


def test_cli_replay_lists_metrics_that_differ_from_the_record(run_dir: Path, tmp_path) -> None:
    true = _tamper(run_dir, tmp_path / "run", 1)
    args = ["episode", "replay", str(tmp_path / "run"), "--predictor", "none", "--episode", "1"]
    result = CliRunner().invoke(app, [*args, "--json"])
    assert result.exit_code == 1
    assert json.loads(result.stdout)["differences"] == [f"min_distance_to_human: 99.0 → {true!r}"]
