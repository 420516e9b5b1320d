"""`thor-sim data stats` through typer's CliRunner."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from thor_sim.cli.main import app

FIXTURES = Path(__file__).parent / "fixtures"
runner = CliRunner()


def test_stats_json_format_a() -> None:
    result = runner.invoke(app, ["data", "stats", str(FIXTURES / "act_tiny.csv"), "--json"])
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout)
    assert summary["format"] == "act" and summary["n_rows"] == 40
    assert summary["path"] == str(FIXTURES / "act_tiny.csv")
    assert summary["n_tracklets"] == 2 and summary["n_recordings"] == 1
    assert summary["agent_classes"] == {"Carrier-Box": 1, "Visitors-Group": 1}
    assert summary["distance_mean"] == pytest.approx(4.8)
    assert summary["actions"]["Walk"]["n_tracklets"] == 2
    for key in ("speed_mean", "speed_std", "acceleration_mean", "acceleration_std", "distance_std"):
        assert isinstance(summary[key], float)


def test_stats_json_format_c_reports_extraction() -> None:
    result = runner.invoke(
        app, ["data", "stats", str(FIXTURES / "runs"), "--format", "runs", "--json"]
    )
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout)
    assert summary["format"] == "runs" and summary["n_rows"] == 12
    assert summary["n_tracklets"] == 0 and summary["speed_mean"] is None
    assert summary["extraction"]["n_tracks"] == 2


def test_stats_table() -> None:
    # A wide terminal: the table's title holds the file path, which rich wraps at the
    # default 80 columns when the checkout lives at a long path.
    result = runner.invoke(
        app, ["data", "stats", str(FIXTURES / "act_tiny.csv")], env={"COLUMNS": "250"}
    )
    assert result.exit_code == 0, result.output
    assert "2 tracklets" in result.stdout and "Visitors-Group" in result.stdout
    assert "WalkBox" in result.stdout


def test_stats_errors_exit_2(tmp_path: Path) -> None:
    result = runner.invoke(app, ["data", "stats", str(tmp_path / "missing.csv"), "--json"])
    assert result.exit_code == 2 and "error:" in result.stderr
    bad = tmp_path / "bad.csv"
    bad.write_text("Time,x\n")
    result = runner.invoke(app, ["data", "stats", str(bad)])
    assert result.exit_code == 2 and "cannot tell the format" in result.stderr
    result = runner.invoke(app, ["data", "stats", str(bad), "--format", "nope"])
    assert result.exit_code == 2
