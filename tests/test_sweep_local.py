"""Sweep machinery with a fake episode function: resume, crash records, summary, report,
fingerprints (the preflight runs on the real env)."""

from __future__ import annotations

import csv
import json

import pytest
import yaml

import agents.experiments.sweep.backends as backends_mod
from agents.experiments.report import write_report
from agents.experiments.sweep import SweepError, load_sweep, parse_sweep, read_records, run_sweep

SWEEP = {
    "predictors": ["none", "cvm"],
    "policies": [
        "goal-seeker",
        {"name": "predictive-sampler", "label": "ps", "params": {"discount": 0.8}},
    ],
    "n_episodes": 3,
    "seed": 10,
    "env": {"time_limit": 8.0},
    "gif": False,
}


def fake_episode(env_config, policy_spec, seed, episode_options=None, *, policy_params=None):
    """A pure function of its inputs; predictor cvm + seed 11 with the sampler crashes."""
    if env_config.predictor == "cvm" and seed == 11 and policy_spec == "predictive-sampler":
        raise RuntimeError("boom")
    collided = (seed + len(policy_spec)) % 2 == 0
    return {
        "collision": collided,
        "min_distance_to_human": float(seed) / 10,
        "ade": None if env_config.predictor == "none" else 0.5,
        "episode_return": 1.0,
        "min_distance_by_action": {"Walk": 1.0},
        "env_time_limit": env_config.time_limit,
        "discount": (policy_params or {}).get("discount"),
    }


@pytest.fixture
def fake(monkeypatch):
    calls = []

    def spy(*args, **kwargs):
        calls.append((args[0].predictor, args[1], args[2]))
        return fake_episode(*args, **kwargs)

    monkeypatch.setattr(backends_mod, "run_episode", spy)
    return calls


def run_and_summarise(cfg, out, **kwargs):
    """run_sweep then summary.csv (what the CLI does without the full report)."""
    result = run_sweep(cfg, out, progress=False, **kwargs)
    write_report(result, full=False)
    return result


def test_parse_sweep_entries():
    cfg = parse_sweep(SWEEP)
    assert cfg.predictors == ("none", "cvm")
    assert [p.label for p in cfg.policies] == ["goal-seeker", "ps"]
    assert cfg.policies[1].spec == "predictive-sampler"
    assert dict(cfg.policies[1].params) == {"discount": 0.8}
    tasks = cfg.tasks()
    assert len(tasks) == 12
    assert [t.seed for t in tasks[:3]] == [10, 11, 12]
    assert tasks[0].key == ("none", "goal-seeker", 0)
    assert cfg.gif is None


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"predictors": []}, "at least one predictor"),
        ({"policies": []}, "at least one policy"),
        ({"n_episodes": 0}, "n_episodes"),
        ({"seed": -1}, "seed"),
        ({"bogus": 1}, "unknown key"),
        ({"env": {"predictor": "cvm"}}, "must not set 'predictor'"),
        ({"policies": ["goal-seeker", "goal-seeker"]}, "duplicate policy label"),
        ({"predictors": ["cvm", "cvm"]}, "duplicate predictor"),
        ({"policies": [{"label": "x"}]}, "mapping with 'name'"),
        ({"policies": [{"name": "x", "parms": {}}]}, "unknown key"),
        ({"gif": {"predictor": "oracle"}}, "gif.predictor"),
        ({"gif": {"episode": 3}}, "gif.episode"),
        ({"gif": 3}, "'gif' must be"),
    ],
)
def test_parse_sweep_errors(change, message):
    data = {**SWEEP, **change}
    with pytest.raises(ValueError, match=message):
        parse_sweep(data, source="s.yaml")


def test_missing_key_and_file(tmp_path):
    with pytest.raises(SweepError, match="missing required key 'n_episodes'"):
        parse_sweep({"predictors": ["cvm"], "policies": ["goal-seeker"]})
    with pytest.raises(FileNotFoundError):
        load_sweep(tmp_path / "nope.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("predictors: [\n")
    with pytest.raises(ValueError, match="invalid YAML"):
        load_sweep(bad)


def test_sweep_writes_records_summary_and_resumes(tmp_path, fake):
    path = tmp_path / "sweep.yaml"
    path.write_text(yaml.safe_dump(SWEEP))
    cfg = load_sweep(path)
    out = tmp_path / "out"
    result = run_and_summarise(cfg, out)
    assert (result.n_tasks, result.n_run, result.n_skipped, result.n_errors) == (12, 12, 0, 1)
    lines = (out / "episodes.jsonl").read_text().splitlines()
    assert len(lines) == 12
    records = read_records(out / "episodes.jsonl")
    err = records[("cvm", "ps", 1)]
    assert err["status"] == "error" and err["error"] == "RuntimeError: boom"
    assert "Traceback" in err["traceback"] and "boom" in err["traceback"]
    ok = records[("none", "ps", 0)]
    assert ok["status"] == "ok" and ok["seed"] == 10
    assert ok["metrics"]["env_time_limit"] == 8.0 and ok["metrics"]["discount"] == 0.8

    with (out / "summary.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert [(r["predictor"], r["policy"]) for r in rows] == [
        ("none", "goal-seeker"),
        ("none", "ps"),
        ("cvm", "goal-seeker"),
        ("cvm", "ps"),
    ]
    assert [r["n_episodes"] for r in rows] == ["3", "3", "3", "2"]
    assert rows[3]["n_errors"] == "1"
    # goal-seeker (11 chars): seeds 10, 11, 12 → collisions at 11 → rate 1/3
    assert float(rows[0]["collision_mean"]) == pytest.approx(1 / 3)
    assert float(rows[0]["min_distance_to_human_mean"]) == pytest.approx(1.1)
    assert rows[0]["ade_mean"] == "" and float(rows[2]["ade_mean"]) == 0.5
    assert "min_distance_by_action_mean" not in rows[0]  # breakdowns are not scalars
    for key in ("collision_ci_low", "collision_ci_high", "episode_return_mean"):
        assert key in rows[0]

    # Re-running resumes: nothing new to do, the summary is byte-identical.
    summary_before = (out / "summary.csv").read_bytes()
    fake.clear()
    again = run_and_summarise(cfg, out)
    assert (again.n_run, again.n_skipped) == (0, 12) and fake == []
    assert again.n_errors == 1  # a resumed failure still counts
    assert (out / "summary.csv").read_bytes() == summary_before
    # --retry-errors re-runs only the failed key (still failing, recorded again).
    retry = run_and_summarise(cfg, out, retry_errors=True)
    assert retry.n_run == 1 and fake == [("cvm", "predictive-sampler", 11)]
    assert len((out / "episodes.jsonl").read_text().splitlines()) == 13


def test_resume_after_partial_file_and_truncated_line(tmp_path, fake):
    cfg = parse_sweep(SWEEP)
    out = tmp_path / "out"
    run_and_summarise(cfg, out)
    full = (out / "summary.csv").read_bytes()
    lines = (out / "episodes.jsonl").read_text().splitlines()
    # Keep 5 records and half of a sixth (an interrupted write).
    (out / "episodes.jsonl").write_text("\n".join(lines[:5]) + "\n" + lines[5][:20])
    fake.clear()
    result = run_and_summarise(cfg, out)
    assert result.n_run == 7 and result.n_skipped == 5
    assert (out / "summary.csv").read_bytes() == full
    for line in (out / "episodes.jsonl").read_text().splitlines()[6:]:
        json.loads(line)


def test_corrupt_record_in_the_middle_is_an_error(tmp_path):
    path = tmp_path / "episodes.jsonl"
    path.write_text('{"predictor": "cvm"}\n{"x": 1}\n')
    with pytest.raises(SweepError, match="line 1 is not an episode record"):
        read_records(path)


def test_bad_backend_and_workers(tmp_path):
    cfg = parse_sweep(SWEEP)
    with pytest.raises(SweepError, match="backend"):
        run_sweep(cfg, tmp_path, backend="dask")
    with pytest.raises(SweepError, match="workers"):
        run_sweep(cfg, tmp_path, workers=0)


def test_report_written(tmp_path, fake):
    cfg = parse_sweep(SWEEP)
    result = run_sweep(cfg, tmp_path / "out", progress=False, command="thor-sim evaluate s.yaml")
    write_report(result)
    report = (tmp_path / "out" / "report.md").read_text()
    assert f"- fingerprint: `{result.provenance.fingerprint}`" in report
    assert "- command: `thor-sim evaluate s.yaml`" in report
    assert "numpy " in report and "torch " in report and "- git commit: `" in report
    assert "| none | goal-seeker | 3 | 0.33 [" in report
    assert "RuntimeError: boom" in report
    for key in ("safety_plot", "error_plot"):
        assert (tmp_path / "out").joinpath(result.files[key].split("/")[-1]).stat().st_size > 1000


def test_summary_counts_and_warns_about_empty_episodes(caplog):
    """Two of three episodes of cvm / goal-seeker had nobody in them: the cell's
    empty_episode mean is 2/3 and a warning names the cell and the count."""
    import logging

    from agents.experiments.sweep.summary import summarise_records

    sweep = parse_sweep({**SWEEP, "predictors": ["cvm"], "policies": ["goal-seeker"]})
    records = [
        {
            "predictor": "cvm",
            "policy": "goal-seeker",
            "episode": i,
            "status": "ok",
            "metrics": {"collision": False, "empty_episode": empty},
        }
        for i, empty in enumerate([True, False, True])
    ]
    with caplog.at_level(logging.WARNING, logger="agents.experiments.sweep.summary"):
        (row,) = summarise_records(sweep, records)
    assert row["metrics"]["empty_episode"]["mean"] == pytest.approx(2 / 3, abs=0, rel=1e-15)
    assert "cvm / goal-seeker: 2 of 3 episodes had nobody in them" in caplog.text
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="agents.experiments.sweep.summary"):
        summarise_records(sweep, [{**r, "metrics": {"empty_episode": False}} for r in records])
    assert "nobody" not in caplog.text
