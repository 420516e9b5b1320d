"""compare-forecasts' report: which cells are compared with which, on hand-built records."""

from __future__ import annotations

from pathlib import Path

import pytest

from agents.experiments.forecast_compare import CompareConfig
from agents.experiments.forecast_compare_report import seed_markdown, seed_report
from agents.training.train import TrainConfig


def _records(collisions: list[bool]) -> dict[int, dict]:
    return {
        i: {
            "status": "ok",
            "metrics": {"collision": c, "success": not c, "min_distance_to_human": 1.0},
        }
        for i, c in enumerate(collisions)
    }


def test_later_forecasts_are_also_compared_with_the_second(tmp_path):
    """none (reference), cvm, oracle with the MPC prior: every cell against ppo[none],
    each policy against its planner, and oracle against cvm for both the policy and
    the planner; the differences and McNemar p of hand-counted discordant pairs."""
    forecasts = ("none", "cvm", "oracle")
    config = CompareConfig(
        out=tmp_path,
        forecasts=forecasts,
        train=TrainConfig(out=Path("."), action_prior="predictive-mpc"),
        eval_episodes=4,
        baselines=(),
    )
    collided = {
        "ppo[none]": [True, True, True, False],
        "ppo[cvm]": [True, True, False, False],
        "ppo[oracle]": [False, False, False, False],
        "predictive-mpc[none]": [True, True, False, False],
        "predictive-mpc[cvm]": [True, False, False, False],
        "predictive-mpc[oracle]": [True, False, False, False],
    }
    report = seed_report(config, {k: _records(v) for k, v in collided.items()})
    rows = {(r["cell"], r["reference"]): r for r in report["paired"] if r["metric"] == "collision"}
    assert list(rows) == [
        ("ppo[cvm]", "ppo[none]"),
        ("ppo[oracle]", "ppo[none]"),
        ("predictive-mpc[none]", "ppo[none]"),
        ("predictive-mpc[cvm]", "ppo[none]"),
        ("predictive-mpc[oracle]", "ppo[none]"),
        ("ppo[none]", "predictive-mpc[none]"),
        ("ppo[cvm]", "predictive-mpc[cvm]"),
        ("ppo[oracle]", "predictive-mpc[oracle]"),
        ("ppo[oracle]", "ppo[cvm]"),
        ("predictive-mpc[oracle]", "predictive-mpc[cvm]"),
    ]
    oracle_vs_cvm = rows[("ppo[oracle]", "ppo[cvm]")]
    assert oracle_vs_cvm["mean_difference"] == pytest.approx(-0.5)
    assert (oracle_vs_cvm["n01"], oracle_vs_cvm["n10"]) == (0, 2)
    assert oracle_vs_cvm["p_value"] == pytest.approx(0.5)  # exact: 2 * 0.5**2
    planner = rows[("predictive-mpc[oracle]", "predictive-mpc[cvm]")]
    assert planner["mean_difference"] == 0.0 and planner["p_value"] == 1.0
    # Holm over the 20 McNemar tests (collision and success of 10 pairs): the smallest
    # p (0.25, ppo[oracle] - ppo[none]: 3 discordant pairs) times 20 is above 1
    tested = [r for r in report["paired"] if r["p_value"] is not None]
    assert len(tested) == 20
    assert all(r["p_holm"] == 1.0 for r in tested)
    assert "| Holm |" in "\n".join(seed_markdown(report))


def _none_vs_cvm(tmp_path, none: list[bool], cvm: list[bool]) -> dict:
    """The report of ppo[none] and ppo[cvm] with these collisions (no prior, no baselines)."""
    config = CompareConfig(
        out=tmp_path,
        forecasts=("none", "cvm"),
        train=TrainConfig(out=Path("."), action_prior="none"),
        eval_episodes=len(none),
        baselines=(),
    )
    return seed_report(config, {"ppo[none]": _records(none), "ppo[cvm]": _records(cvm)})


def test_two_forecasts_have_no_second_reference(tmp_path):
    report = _none_vs_cvm(tmp_path, [True, False], [True, False])
    assert {(r["cell"], r["reference"]) for r in report["paired"]} == {("ppo[cvm]", "ppo[none]")}


def test_holm_adjusts_over_the_reports_tests(tmp_path):
    """12 discordant pairs out of 12: McNemar p = 2 · 0.5^12 for collision and for
    success; Holm over the two tests doubles the smaller (equal) one: 2^-10."""
    report = _none_vs_cvm(tmp_path, [True] * 12, [False] * 12)
    tested = {r["metric"]: r for r in report["paired"] if r["p_value"] is not None}
    assert set(tested) == {"collision", "success"}
    for row in tested.values():
        assert row["p_value"] == pytest.approx(2.0**-11)
        assert row["p_holm"] == pytest.approx(2.0**-10)
    assert "| 0.000488 | 0.000977 |" in "\n".join(seed_markdown(report))
