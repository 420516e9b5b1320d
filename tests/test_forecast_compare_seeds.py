"""compare-forecasts over training seeds: the aggregate on hand-built per-seed records, the
run directories (resume per source and seed, a single-seed directory extended, another
configuration refused)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from scipy import stats

from agents.experiments.forecast_compare import CompareConfig, plan_runs
from agents.experiments.forecast_compare_report import build_report, comparison_markdown
from agents.training.train import TrainConfig


def _records(collided: int, n: int = 4) -> dict[int, dict]:
    """n episodes, the first ``collided`` of them with a collision (no success)."""
    return {
        i: {
            "status": "ok",
            "metrics": {"collision": i < collided, "success": i >= collided},
        }
        for i in range(n)
    }


def _config(tmp_path: Path, seeds: tuple[int, ...]) -> CompareConfig:
    return CompareConfig(
        out=tmp_path,
        forecasts=("none", "cvm"),
        train=TrainConfig(out=Path("."), action_prior="predictive-mpc"),
        seeds=seeds,
        eval_episodes=4,
        baselines=(),
    )


def _report(tmp_path, none: list[int], cvm: list[int], mpc: tuple[int, int] = (2, 1)) -> dict:
    """Collisions (of 4 episodes) per seed of ppo[none] and ppo[cvm]; the planner's are
    the same on every seed."""
    seeds = tuple(range(100, 100 + len(none)))
    config = _config(tmp_path, seeds)
    per_seed = {
        s: {
            "ppo[none]": _records(a),
            "ppo[cvm]": _records(b),
            "predictive-mpc[none]": _records(mpc[0]),
            "predictive-mpc[cvm]": _records(mpc[1]),
        }
        for s, a, b in zip(seeds, none, cvm, strict=True)
    }
    return build_report(config, per_seed, {})


def _t_half(values: list[float]) -> float:
    n = len(values)
    sd = stats.tstd(values)
    return float(stats.t.ppf(0.975, n - 1)) * sd / math.sqrt(n)


def test_three_seeds_t_interval_over_seed_rates(tmp_path):
    """ppo[none] collides in 1, 2, 2 of 4 episodes: rates 0.25, 0.5, 0.5 (mean 5/12);
    ppo[cvm] in 0, 1, 1; the planner mpc[cvm] in 1 (0.25) on every seed."""
    report = _report(tmp_path, [1, 2, 2], [0, 1, 1])
    assert report["seeds"] == [100, 101, 102]
    none = report["aggregate"]["policies"]["ppo[none]"]["collision"]
    assert none["values"] == [0.25, 0.5, 0.5]
    assert none["mean"] == pytest.approx(5 / 12)
    half = _t_half([0.25, 0.5, 0.5])  # 4.303 * 0.1443 / sqrt(3) = 0.3586
    assert none["t_high"] == pytest.approx(5 / 12 + half)
    assert none["t_low"] == pytest.approx(max(0.0, 5 / 12 - half))
    assert none["iqm"] is None  # below 5 seeds
    planner = report["aggregate"]["policies"]["predictive-mpc[cvm]"]
    assert not planner["trained"] and planner["collision"]["values"] == [0.25]
    diffs = {
        (d["cell"], d["reference"], d["metric"]): d for d in report["aggregate"]["differences"]
    }
    # Welch over seeds: cvm − none = 1/6 − 5/12 = −0.25, equal spreads, df = 4
    welch = diffs["ppo[cvm]", "ppo[none]", "collision"]
    se = math.sqrt(2 * stats.tvar([0.25, 0.5, 0.5]) / 3)
    assert welch["mean_difference"] == pytest.approx(-0.25)
    assert welch["ci_low"] == pytest.approx(-0.25 - stats.t.ppf(0.975, 4) * se)
    assert "p_improvement" not in welch
    # seeds for 80 % power at this spread (tests/test_seed_power.py): 7, from 4 to 45
    needed = welch["seeds_needed"]
    assert (needed["seeds"], needed["seeds_low"], needed["seeds_high"]) == (7, 4, 45)
    # learned vs its planner: seeds' rates 0, 0.25, 0.25 minus the planner's 0.25
    prior = diffs["ppo[cvm]", "predictive-mpc[cvm]", "collision"]
    assert prior["mean_difference"] == pytest.approx(1 / 6 - 0.25)
    assert prior["ci_high"] == pytest.approx(1 / 6 - 0.25 + _t_half([-0.25, 0.0, 0.0]))
    needed = prior["seeds_needed"]  # one-sample on −0.25, 0, 0: 26 seeds, 9 to 932
    assert (needed["seeds"], needed["seeds_low"], needed["seeds_high"], needed["df"]) == (
        26,
        9,
        932,
        2,
    )
    # planners do not vary with the seed: no over-seeds difference of theirs
    assert all(d["cell"].startswith("ppo[") for d in report["aggregate"]["differences"])
    text = comparison_markdown(report)
    assert "3 training seeds: the t intervals over seeds are wide" in text
    assert "| ppo[none] | 0.250, 0.500, 0.500 | 0.417 [0.058, 0.775] |" in text
    assert text.count("### Training seed") == 3
    assert "| ppo[cvm] − ppo[none] | collision | -0.250 |" in text
    assert "| Welch t | 7 [4, 45] |" in text
    assert "Seeds for 80% power:" in text


def test_five_seeds_add_iqm_and_probability_of_improvement(tmp_path):
    """cvm collisions 1, 1, 2, 0, 1 vs none 2, 2, 3, 1, 2 (of 4): P(cvm collides less)
    over the 25 seed pairs = (5 + 3 × 4.5 + 2.5) / 25 = 0.84; IQM of cvm's rates
    (0, .25, .25, .25, .5): one cut each side → 0.25."""
    report = _report(tmp_path, [2, 2, 3, 1, 2], [1, 1, 2, 0, 1])
    cvm = report["aggregate"]["policies"]["ppo[cvm]"]["collision"]
    assert cvm["iqm"] == pytest.approx(0.25)
    assert cvm["iqm_low"] <= 0.25 <= cvm["iqm_high"]
    diffs = {
        (d["cell"], d["reference"], d["metric"]): d for d in report["aggregate"]["differences"]
    }
    row = diffs["ppo[cvm]", "ppo[none]", "collision"]
    assert row["p_improvement"] == pytest.approx(0.84)
    assert row["p_improvement_low"] <= 0.84 <= row["p_improvement_high"]
    # success is the complement: the same probability of improvement
    assert diffs["ppo[cvm]", "ppo[none]", "success"]["p_improvement"] == pytest.approx(0.84)
    assert "P(improvement) [95% bootstrap]" in comparison_markdown(report)


def test_one_seed_says_so(tmp_path):
    report = _report(tmp_path, [1], [0])
    assert report["aggregate"]["policies"]["ppo[none]"]["collision"]["t_low"] is None
    assert "One training seed: no interval over seeds" in comparison_markdown(report)


def _finished_run(run: Path, config: TrainConfig) -> None:
    """A fake finished run: model.zip and the policy.json train_config of ``config``."""
    from dataclasses import asdict

    run.mkdir(parents=True)
    (run / "model.zip").write_bytes(b"")
    recorded = {k: (str(v) if isinstance(v, Path) else v) for k, v in asdict(config).items()}
    (run / "policy.json").write_text(json.dumps({"train_config": recorded}))


def test_runs_resume_per_source_and_seed_and_extend_a_single_seed_directory(tmp_path):
    config = _config(tmp_path, (7, 8))
    # the earlier layout: OUT/none/model.zip of seed 7 (recorded out differs: ignored)
    legacy = config.run_config("none", 7)
    _finished_run(tmp_path / "none", legacy)
    _finished_run(tmp_path / "cvm" / "seed-8", config.run_config("cvm", 8))
    runs, todo = plan_runs(config)
    assert runs == {
        ("none", 7): tmp_path / "none",
        ("none", 8): tmp_path / "none" / "seed-8",
        ("cvm", 7): tmp_path / "cvm" / "seed-7",
        ("cvm", 8): tmp_path / "cvm" / "seed-8",
    }
    assert [(c.predictor, c.seed, c.out) for c in todo] == [
        ("none", 8, tmp_path / "none" / "seed-8"),
        ("cvm", 7, tmp_path / "cvm" / "seed-7"),
    ]


def test_a_run_of_another_configuration_refuses(tmp_path):
    from dataclasses import replace

    config = _config(tmp_path, (7, 8))
    other = replace(config.run_config("cvm", 8), timesteps=123)
    _finished_run(tmp_path / "cvm" / "seed-8", other)
    with pytest.raises(
        ValueError,
        match=r"seed-8 holds a training run of another configuration \(differs in timesteps\)",
    ):
        plan_runs(config)


def test_a_single_seed_directory_of_another_seed_refuses(tmp_path):
    config = _config(tmp_path, (7, 8))
    _finished_run(tmp_path / "none", config.run_config("none", 3))
    with pytest.raises(ValueError, match="holds the run of training seed 3.*pass --seed 3"):
        plan_runs(config)
