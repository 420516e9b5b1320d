"""Metric facts declared with ``register_metric`` (kind, unit, label, bounds, headline,
paired): the report's tables, the paired statistics, the console tables and the docs page
are read from them; a user's metric joins them by declaring itself."""

from __future__ import annotations

import csv
import math
import re
import sys
from pathlib import Path

import pytest
import yaml
from test_metrics_registry import random_log
from typer.testing import CliRunner

import thor_sim.plugins as plugins_mod
from agents.experiments.report_metrics import main_metrics, paired_shown
from agents.experiments.sweep.paired import Comparison
from agents.experiments.sweep.verdict import BESIDE
from thor_sim.cli.main import app
from thor_sim.metrics import (
    METRIC_INFO,
    METRICS,
    EpisodeLog,
    binary_metrics,
    compute_episode_metrics,
    headline_metrics,
    paired_metrics,
    register_metric,
    unregister_metric,
)
from thor_sim.metrics.aggregate import aggregate

DOCS = Path(__file__).resolve().parents[1] / "docs" / "metrics.md"
runner = CliRunner()


@pytest.fixture
def tiny_log() -> EpisodeLog:
    return random_log(0)


@pytest.fixture
def scratch():
    """Metrics registered by a test are unregistered afterwards."""
    before = set(METRICS)
    yield
    for name in set(METRICS) - before:
        unregister_metric(name)


def test_builtin_facts_give_the_report_tables_in_their_order() -> None:
    # the tables as they were written out before the facts moved into the registry
    assert main_metrics() == (
        ("collision", "collision rate"),
        ("avoidable_collision", "avoidable collision rate"),
        ("min_distance_to_human", "min distance [m]"),
        ("intrusion_ratio_intimate", "intimate intrusion"),
        ("intrusion_ratio_personal", "personal intrusion"),
        ("success", "success rate"),
        ("time_to_goal", "time to goal [s]"),
        ("ade", "ADE [m]"),
        ("fde", "FDE [m]"),
        ("action_f1", "action F1"),
    )
    assert paired_metrics() == (
        "collision",
        "avoidable_collision",
        "success",
        "min_distance_to_human",
        "intrusion_ratio_intimate",
        "intrusion_ratio_personal",
        "time_to_goal",
        "ade",
        "fde",
        "action_f1",
    )
    assert set(paired_metrics()) & binary_metrics() == {
        "collision",
        "avoidable_collision",
        "success",
    }
    assert binary_metrics() == {
        "collision",
        "avoidable_collision",
        "success",
        "timeout",
        "empty_episode",
    }
    assert paired_shown() == (
        ("collision", "collision"),
        ("avoidable_collision", "avoidable collision"),
        ("success", "success"),
        ("min_distance_to_human", "min distance [m]"),
        ("time_to_goal", "time to goal [s]"),
        ("ade", "ADE [m]"),
    )
    assert BESIDE == (("success", "success", ""), ("min_distance_to_human", "min distance", " m"))


FRACTIONS = {
    "intrusion_ratio_intimate",
    "intrusion_ratio_personal",
    "action_acc",
    "action_f1",
    "path_efficiency",
    "forecast_coverage",
}
NON_NEGATIVE = {
    "n_people_present",
    "ade",
    "fde",
    "path_length",
    "mean_speed",
    "jerk",
    "time_to_goal",
    "time_to_first_collision",
    "min_ttc",
    "n_forecasts",
    "n_forecasts_total",
    "n_forecasts_expected",
    "n_forecasts_implausible",
    "n_collisions_human",
    "n_collisions_static",
    "n_collisions_robot_stationary",
    "n_collisions_robot_into_person",
    "n_collisions_person_into_robot",
    "n_collisions_unattributed",
    "n_near_misses",
    "human_deviation",
    "max_human_deviation",
    "n_people_disturbed",
    "human_slowdown",
}


def test_bounds_of_the_numeric_metrics() -> None:
    numeric = {n: i.bounds for n, i in METRIC_INFO.items() if i.kind == "continuous"}
    assert {n for n, b in numeric.items() if b == (0.0, 1.0)} == FRACTIONS
    assert {n for n, b in numeric.items() if b == (0.0, math.inf)} == NON_NEGATIVE
    assert {n for n, b in numeric.items() if b == (-math.inf, math.inf)} == {
        "min_distance_to_human",
        "mean_min_distance",
    }
    # A count: its interval stops at 0 (it went below 0 on mostly empty cells).
    assert (
        aggregate([{"n_people_present": v} for v in (0, 0, 0, 3)])["n_people_present"]["ci_low"]
        == 0.0
    )
    # aggregate clips the Student-t interval to them: mean 0.1, t-interval below 0
    assert aggregate([{"ade": 0.0}, {"ade": 0.0}, {"ade": 0.3}])["ade"]["ci_low"] == 0.0


def test_metric_registered_the_old_way_keeps_working(scratch) -> None:
    register_metric("old_style")(lambda log: True)
    info = METRIC_INFO["old_style"]
    assert (info.kind, info.unit, info.label, info.headline, info.paired) == (
        None,
        "",
        "old_style",
        None,
        None,
    )
    assert info.bounds == (-math.inf, math.inf)
    assert "old_style" not in headline_metrics() and "old_style" not in paired_metrics()


def test_ranks_order_user_metrics_after_or_between_the_builtins(scratch) -> None:
    register_metric("late_b", headline=True, paired=True)(lambda log: 1.0)
    register_metric("late_a", headline=True)(lambda log: 1.0)
    register_metric("first", headline=0.5, paired=2.5)(lambda log: 1.0)
    assert headline_metrics()[:2] == ("first", "collision")
    assert headline_metrics()[-2:] == ("late_b", "late_a")  # True: registration order
    assert paired_metrics()[:4] == ("collision", "avoidable_collision", "first", "success")
    assert paired_metrics()[-1] == "late_b"


def test_declared_kind_is_checked_on_every_value(tiny_log, scratch) -> None:
    register_metric("says_binary", kind="binary")(lambda log: 0.5)
    with pytest.raises(ValueError, match="'says_binary' is declared binary and returned 0.5"):
        compute_episode_metrics(tiny_log, names=["says_binary"])
    register_metric("says_number", kind="continuous")(lambda log: True)
    with pytest.raises(ValueError, match="'says_number' is declared continuous"):
        compute_episode_metrics(tiny_log, names=["says_number"])
    register_metric("says_dict", kind="breakdown")(lambda log: 3)
    with pytest.raises(ValueError, match="'says_dict' is declared breakdown"):
        compute_episode_metrics(tiny_log, names=["says_dict"])
    register_metric("undefined_is_fine", kind="binary")(lambda log: None)
    assert compute_episode_metrics(tiny_log, names=["undefined_is_fine"]) == {
        "undefined_is_fine": None
    }


def test_every_builtin_value_fits_its_kind(tiny_log) -> None:
    values = compute_episode_metrics(tiny_log)  # raises on a value of the wrong kind
    assert set(values) == set(METRICS)


@pytest.mark.parametrize(
    ("facts", "message"),
    [
        ({"kind": "boolean"}, "kind must be one of"),
        ({"unit": 3}, "unit must be a string"),
        ({"label": ""}, "label must be a non-empty string"),
        ({"bounds": (1.0, 0.0)}, "low < high"),
        ({"bounds": "wide"}, "bounds must be"),
        ({"headline": math.nan}, "headline must be True, False or a finite rank"),
        ({"paired": "yes"}, "paired must be True, False or a finite rank"),
        ({"kind": "breakdown", "paired": True}, "cannot be headline or paired"),
    ],
)
def test_malformed_facts_are_refused(facts, message, scratch) -> None:
    with pytest.raises(ValueError, match=message) as err:
        register_metric("bad_facts", **facts)
    assert "'bad_facts'" in str(err.value) and "\n" not in str(err.value)
    assert "bad_facts" not in METRICS


def test_comparison_binary_follows_the_declared_kind(scratch) -> None:
    register_metric("my_rate", kind="binary", paired=True)(lambda log: True)
    base = dict(
        cell=("a", "p", ""),
        reference=("b", "p", ""),
        n_pairs=0,
        n_excluded=0,
        mean_cell=None,
        mean_reference=None,
        mean_difference=None,
        ci_low=None,
        ci_high=None,
    )
    assert Comparison(metric="my_rate", **base).binary
    assert not Comparison(metric="ade", **base).binary


def _rows(text: str) -> list[list[str]]:
    """The cells of the reference table's metric rows (those starting with a `name`)."""
    return [
        [cell.strip() for cell in line.strip().strip("|").split("|")]
        for line in text.splitlines()
        if re.match(r"^\| `\w+` \|", line)
    ]


def _range(text: str) -> tuple[float, float]:
    if text == "–":
        return (-math.inf, math.inf)
    low, high = text.strip("[]()").split(", ")
    return (float(low), math.inf if high == "∞" else float(high))


def test_docs_reference_lists_every_builtin_metric_with_its_facts() -> None:
    rows = _rows(DOCS.read_text())
    assert all(len(r) == 7 for r in rows), [r for r in rows if len(r) != 7]
    rows = [[r[0].strip("`"), *r[1:]] for r in rows]
    documented = {r[0]: r for r in rows}
    assert len(documented) == len(rows)  # no metric twice
    builtin = {n for n, fn in METRICS.items() if fn.__module__.startswith("thor_sim.")}
    assert set(documented) == builtin
    for name, kind, unit, bounds, head, pair, meaning in rows:
        info = METRIC_INFO[name]
        assert kind == info.kind, name
        assert unit == (info.unit or "–"), name
        if info.kind != "breakdown":
            assert _range(bounds) == info.bounds, name
        assert (float(head) if head else None) == info.headline, name
        assert (float(pair) if pair else None) == info.paired, name
        assert meaning, name


PLUGIN = '''
import math

import numpy as np

from agents.registry import get_policy
from thor_sim.metrics import register_metric


@register_metric("ended_left", kind="binary", label="ended left", headline=True, paired=True)
def ended_left(log):
    """The robot ended left of its start."""
    return bool(log.robot_positions[-1, 0] < log.robot_positions[0, 0])


@register_metric("goal_gap", kind="continuous", unit="m", label="goal gap",
                 bounds=(0.0, math.inf), paired=True)
def goal_gap(log):
    """Distance from the robot's last position to the goal [m]."""
    return float(np.hypot(*(log.robot_positions[-1] - log.goal)))


def make_seeker(env_config):
    return get_policy("goal-seeker", env_config=env_config)
'''


@pytest.fixture
def plugin_dir(tmp_path, monkeypatch):
    """A plugin module declaring two metrics, as the current directory; afterwards its
    metrics, module and sys.path entry are gone."""
    (tmp_path / "metric_plugin.py").write_text(PLUGIN)
    before, path_before = set(METRICS), list(sys.path)
    monkeypatch.setattr(plugins_mod, "_SEARCH_ROOTS", [])
    monkeypatch.chdir(tmp_path)
    yield tmp_path
    for name in set(METRICS) - before:
        unregister_metric(name)
    sys.modules.pop("metric_plugin", None)
    sys.path[:] = path_before


def test_a_plugin_metric_declared_paired_reaches_summary_paired_and_report(plugin_dir) -> None:
    sweep = {
        "predictors": ["none", "cvm"],
        "policies": [{"name": "metric_plugin:make_seeker", "label": "seeker"}],
        "n_episodes": 3,
        "seed": 0,
        "env": {"time_limit": 3.0, "n_people": 2, "terminate_on_collision": False},
        "gif": False,
    }
    (plugin_dir / "sweep.yaml").write_text(yaml.safe_dump(sweep))
    out = plugin_dir / "out"
    result = runner.invoke(app, ["evaluate", "sweep.yaml", "--out", str(out), "--workers", "1"])
    assert result.exit_code == 0, result.output + result.stderr

    rows = list(csv.DictReader((out / "summary.csv").open()))
    assert len(rows) == 2
    assert all(r["goal_gap_n"] == "3" and float(r["goal_gap_mean"]) > 0 for r in rows)
    assert all(r["ended_left_n"] == "3" for r in rows)

    paired = list(csv.DictReader((out / "paired.csv").open()))
    assert [r["metric"] for r in paired] == [*paired_metrics()]  # one cvm − none pair
    assert paired_metrics()[-2:] == ("ended_left", "goal_gap")
    by_metric = {r["metric"]: r for r in paired}
    gap = by_metric["goal_gap"]
    assert gap["n_pairs"] == "3" and gap["mean_difference"] != "" and gap["n01"] == ""
    left = by_metric["ended_left"]  # binary: McNemar, in the Holm family
    assert left["n01"] != "" and left["p_value"] != "" and left["p_holm"] != ""
    tested = [r["metric"] for r in paired if r["p_value"]]
    assert tested == ["collision", "avoidable_collision", "success", "ended_left"]

    report = (out / "report.md").read_text()
    header = next(line for line in report.splitlines() if line.startswith("| predictor | policy"))
    assert header.endswith("| action F1 | ended left rate |")  # headline: the main table
    assert "| cvm/seeker | none/seeker | goal gap [m] | 3 |" in report  # paired table
    assert "| cvm/seeker | none/seeker | ended left | 3 |" in report
    assert "## Registered metrics" in report  # goal_gap (not headline) is listed there
    registered = report.split("## Registered metrics", 1)[1].split("\n## ", 1)[0]
    assert "goal_gap" in registered and "ended_left" not in registered
