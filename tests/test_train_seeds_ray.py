"""Training seeds as jobs: a tiny comparison (2 sources × 2 seeds, 256 steps each) trained
here and as tasks of a local Ray gives identical reports and weights; ``policy train
--seeds`` writes one loadable model per seed."""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import pytest

from agents.experiments.forecast_compare import CompareConfig, compare_forecasts
from agents.training.train import TrainConfig

TINY = {
    "timesteps": 256,
    "n_envs": 2,
    "n_workers": 1,
    "n_steps": 64,
    "batch_size": 64,
    "n_epochs": 1,
    "checkpoint_freq": 0,
    "eval_freq": 0,
    "action_prior": "goal",
    "env": {"time_limit": 8.0, "n_people": 4},
}


def _compare(out: Path, backend: str) -> dict:
    config = CompareConfig(
        out=out,
        forecasts=("none", "cvm"),
        train=TrainConfig(out=out, seed=1000, **TINY),
        seeds=(1000, 1001),
        eval_episodes=2,
        eval_env={"time_limit": 8.0, "n_people": 4, "terminate_on_collision": True},
        baselines=(),
        workers=1,
        backend=backend,
        ray_cpus=2,
    )
    return compare_forecasts(config)


def _weights(run: Path) -> bytes:
    with zipfile.ZipFile(run / "model.zip") as z:
        return z.read("policy.pth")


@pytest.fixture(scope="module")
def local_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("local")
    return out, _compare(out, "local")


def test_local_comparison_over_two_seeds(local_run):
    out, report = local_run
    assert report["seeds"] == [1000, 1001]
    assert set(report["per_seed"]) == {"1000", "1001"}
    for f in ("none", "cvm"):
        for s in (1000, 1001):
            assert (out / f / f"seed-{s}" / "model.zip").is_file()
        assert set(report["training"][f]) == {"1000", "1001"}
    collision = report["aggregate"]["policies"]["ppo[cvm]"]["collision"]
    assert len(collision["values"]) == 2 and collision["t_low"] is not None
    assert (out / "curves.png").is_file()
    assert (
        "2 training seeds: the t intervals over seeds are wide"
        in (out / "comparison.md").read_text()
    )
    # seed 1000 and 1001 of one source are different training draws
    assert _weights(out / "cvm" / "seed-1000") != _weights(out / "cvm" / "seed-1001")


def test_a_rerun_reuses_every_run(local_run):
    out, report = local_run
    before = {p: p.stat().st_mtime_ns for p in out.glob("*/seed-*/model.zip")}
    rerun = _compare(out, "local")
    assert rerun["training"] == {}  # nothing trained again
    assert {p: p.stat().st_mtime_ns for p in out.glob("*/seed-*/model.zip")} == before
    assert rerun["aggregate"] == report["aggregate"]


def test_ray_backend_gives_identical_reports(local_run, tmp_path):
    import ray  # a dev dependency: this test must run, not skip

    out, report = local_run
    assert not ray.is_initialized()
    ray_report = _compare(tmp_path, "ray")
    assert not ray.is_initialized()  # the Ray started for the jobs is shut down
    assert set(ray_report["training"]["cvm"]) == {"1000", "1001"}
    strip = ("training", "train_config")
    assert {k: v for k, v in ray_report.items() if k not in strip} == {
        k: v for k, v in report.items() if k not in strip
    }
    assert (tmp_path / "comparison.md").read_bytes() == (out / "comparison.md").read_bytes()
    assert (tmp_path / "episodes.jsonl").read_bytes() == (out / "episodes.jsonl").read_bytes()
    for f in ("none", "cvm"):
        for s in (1000, 1001):
            assert _weights(tmp_path / f / f"seed-{s}") == _weights(out / f / f"seed-{s}")


def test_policy_train_seeds_writes_one_loadable_model_per_seed(tmp_path):
    from typer.testing import CliRunner

    from agents.registry import get_policy
    from thor_sim.cli.main import app

    args = ["policy", "train", "--out", str(tmp_path), "--train-seeds", "2", "--seed", "7"]
    args += ["--timesteps", "128", "--n-envs", "2", "--n-workers", "1", "--n-steps", "64"]
    args += ["--eval-freq", "0", "--checkpoint-freq", "0", "--action-prior", "goal", "--json"]
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 0, result.output
    figures = json.loads(result.stdout)
    assert list(figures["seeds"]) == ["7", "8"]
    for s in (7, 8):
        run = tmp_path / f"seed-{s}"
        assert figures["seeds"][str(s)]["model"] == str(run / "model.zip")
        policy = get_policy(str(run))
        assert policy.metadata["train_config"]["seed"] == s
    assert figures["curves"] == str(tmp_path / "curves.png")
    assert (tmp_path / "curves.png").is_file()
