"""The same real-env sweep on the local backend (1 and 2 workers) and on a local 2-CPU Ray:
identical summaries and identical episode records."""

from __future__ import annotations

import json

import pytest

from agents.experiments.report import write_report
from agents.experiments.sweep import parse_sweep, read_records, run_sweep

SWEEP = {
    "predictors": ["none", "cvm"],
    "policies": ["goal-seeker", "predictive-sampler"],
    "n_episodes": 2,
    "seed": 3,
    "env": {"time_limit": 8.0, "n_people": 4, "terminate_on_collision": False},
    "gif": False,
}


def run_sweep_csv(*args, **kwargs):
    """run_sweep, then summary.csv (the report step without plots)."""
    result = run_sweep(*args, **kwargs)
    write_report(result, full=False)
    return result


def _records(out):
    return {
        k: json.dumps(v, sort_keys=True) for k, v in read_records(out / "episodes.jsonl").items()
    }


@pytest.fixture(scope="module")
def local_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("local")
    result = run_sweep_csv(parse_sweep(SWEEP), out, progress=False)
    return out, result


def test_local_sweep_on_real_env(local_run):
    out, result = local_run
    assert (result.n_tasks, result.n_errors) == (8, 0)
    row = result.summary[1]
    assert (row["predictor"], row["policy"], row["n_episodes"]) == ("none", "predictive-sampler", 2)
    assert row["metrics"]["ade"]["mean"] is None  # no forecasts with `none`
    # episodes run their full 8 s (20 steps), so forecasts made early are scored
    assert result.summary[3]["metrics"]["ade"]["mean"] is not None
    assert set(row["metrics"]) >= {
        "collision",
        "success",
        "min_distance_to_human",
        "episode_return",
    }


def test_process_pool_gives_identical_results(local_run, tmp_path):
    out, _ = local_run
    run_sweep_csv(parse_sweep(SWEEP), tmp_path, workers=2, progress=False)
    assert _records(tmp_path) == _records(out)
    assert (tmp_path / "summary.csv").read_bytes() == (out / "summary.csv").read_bytes()


def test_ray_backend_gives_identical_results(local_run, tmp_path):
    import ray  # a dev dependency: this test must run, not skip

    out, _ = local_run
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        result = run_sweep_csv(
            parse_sweep(SWEEP), tmp_path, backend="ray", workers=2, progress=False
        )
    finally:
        ray.shutdown()
    assert result.n_run == 8
    assert _records(tmp_path) == _records(out)
    assert (tmp_path / "summary.csv").read_bytes() == (out / "summary.csv").read_bytes()
