"""Perfect cells through the whole report path (issue 27, finding 4): a cell that collides
in every episode and one that never does give Wilson bounds of exactly 0 and 1, and
summary.csv, paired.csv, by_action.csv, report.md, the three plots and the console table
are all written (a lower bound of 3.5e-18 made a negative error bar, matplotlib refused it
and no report.md was written).

Episodes are faked (``agents.experiments.sweep.backends.run_episode``); the preflight is real.
"""

from __future__ import annotations

import csv
import json

import pytest
import yaml
from typer.testing import CliRunner

import agents.experiments.sweep.backends as backends_mod
from thor_sim.cli.main import app
from thor_sim.metrics.aggregate import aggregate, wilson_interval

N = 100


def fake_episode(env_config, policy_spec, seed, episode_options=None, *, policy_params=None):
    """``none``: a collision in every episode, never a success; ``cvm``: the opposite."""
    hit = env_config.predictor == "none"
    return {
        "collision": hit,
        "avoidable_collision": hit,
        "success": not hit,
        "time_to_goal": None if hit else 10.0,
        "min_distance_to_human": 0.0 if hit else 1.0,
        "intrusion_ratio_personal": 1.0 if hit else 0.0,
        "ade": None if hit else 0.5,
        "prediction_by_action": {} if hit else {"Walk": {"ade": 0.5, "fde": 1.0, "n": 3}},
        "collisions_by_action": {"Walk": 1} if hit else {},
    }


@pytest.fixture
def sweep(tmp_path, monkeypatch):
    monkeypatch.setattr(backends_mod, "run_episode", fake_episode)
    path = tmp_path / "sweep.yaml"
    path.write_text(
        yaml.safe_dump(
            {
                "predictors": ["none", "cvm"],
                "policies": ["goal-seeker"],
                "n_episodes": N,
                "env": {"time_limit": 8.0},
                "gif": False,
            }
        )
    )
    return path


def test_wilson_bounds_are_exact_at_zero_and_n():
    assert wilson_interval(0, 100) == (0.0, pytest.approx(0.036993498, abs=1e-9))
    assert wilson_interval(100, 100)[1] == 1.0
    assert wilson_interval(100, 100)[0] == pytest.approx(1 - 0.036993498, abs=1e-9)
    for n in (1, 2, 7, 100, 1000, 12345):
        assert wilson_interval(0, n)[0] == 0.0 and wilson_interval(n, n)[1] == 1.0
        for k in range(0, n + 1, max(1, n // 7)):
            low, high = wilson_interval(k, n)
            assert 0.0 <= low <= k / n <= high <= 1.0
    agg = aggregate([{"collision": False}] * N + [{"collision": None}])["collision"]
    assert (agg["mean"], agg["ci_low"], agg["n"]) == (0.0, 0.0, N)
    with pytest.raises(ValueError, match=r"successes must lie in \[0, n=3\]"):
        wilson_interval(4, 3)


def test_all_zero_and_all_one_cells_through_every_report_path(tmp_path, sweep):
    out = tmp_path / "out"
    result = CliRunner().invoke(app, ["evaluate", str(sweep), "--out", str(out), "--json"])
    assert result.exit_code == 0, result.output
    summary = {r["predictor"]: r["metrics"] for r in json.loads(result.stdout)["summary"]}
    for pred, rate in (("none", 1.0), ("cvm", 0.0)):
        col, suc = summary[pred]["collision"], summary[pred]["success"]
        assert col["mean"] == rate and suc["mean"] == 1.0 - rate
        assert (col["ci_low"] == 0.0) if rate == 0.0 else (col["ci_high"] == 1.0)
        assert (suc["ci_low"] == 0.0) if rate == 1.0 else (suc["ci_high"] == 1.0)
    for name in ("report.md", "safety.png", "forecast_error_vs_collision.png"):
        assert (out / name).stat().st_size > 0, name
    assert (out / "paired_forest.png").stat().st_size > 0

    with (out / "summary.csv").open() as fh:
        rows = {r["predictor"]: r for r in csv.DictReader(fh)}
    assert float(rows["cvm"]["collision_ci_low"]) == 0.0
    assert float(rows["none"]["collision_ci_high"]) == 1.0
    assert float(rows["none"]["success_ci_low"]) == 0.0
    assert float(rows["cvm"]["success_ci_high"]) == 1.0
    with (out / "paired.csv").open() as fh:
        paired = {r["metric"]: r for r in csv.DictReader(fh)}
    col = paired["collision"]
    assert (col["predictor"], col["reference_predictor"]) == ("cvm", "none")
    assert (col["n01"], col["n10"], col["n_pairs"]) == ("0", str(N), str(N))
    assert float(col["mean_difference"]) == -1.0
    assert float(col["ci_low"]) == -1.0 and float(col["ci_high"]) == -1.0
    assert float(col["p_value"]) == pytest.approx(2 * 0.5**N, rel=1e-12)
    with (out / "by_action.csv").open() as fh:
        walk = {r["predictor"]: r for r in csv.DictReader(fh) if r["label"] == "Walk"}
    assert walk["cvm"]["n_forecasts"] == str(3 * N)
    report = (out / "report.md").read_text()
    assert "| cvm | goal-seeker |" in report and "0.00 [0.00, 0.04]" in report
    assert "1.00 [0.96, 1.00]" in report

    # The console table (a rerun resumes every episode and writes the report again).
    # a wide terminal, whatever runs the tests (the table's layout follows COLUMNS)
    again = CliRunner().invoke(
        app, ["evaluate", str(sweep), "--out", str(out)], env={"COLUMNS": "250"}
    )
    assert again.exit_code == 0, again.output
    assert f"0 run, {2 * N} resumed, 0 failed" in again.stdout
    table = [line for line in again.stdout.splitlines() if line.startswith("│ ")]
    assert len(table) == 2
    assert any("0.00 [0.00, 0.04]" in line for line in table)
    assert any("1.00 [0.96, 1.00]" in line for line in table)
    assert "-0.00" not in again.stdout
