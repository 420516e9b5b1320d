"""Bad sweep files and `thor-sim evaluate` invocations: each gives the documented exit code
and a message naming the problem, never a traceback (issue 9, findings 1, 2 and 7).

Episodes are faked in process (the preflight still resolves and resets the real env), so
the whole file runs in seconds.
"""

from __future__ import annotations

import json
import tracemalloc

import pytest
import yaml
from typer.testing import CliRunner

import agents.experiments.sweep.backends as backends_mod
import agents.experiments.sweep.preflight as preflight_mod
import agents.experiments.sweep.run as run_mod
import thor_sim.cli.common as common_mod
from agents.experiments.sweep import parse_sweep, run_sweep
from agents.experiments.sweep.store import OutputLock
from thor_sim.cli.main import app

SWEEP = {
    "predictors": ["none", "cvm"],
    "policies": [
        "goal-seeker",
        {"name": "predictive-sampler", "label": "ps", "params": {"discount": 0.8}},
    ],
    "n_episodes": 2,
    "seed": 10,
    "env": {"time_limit": 8.0},
    "gif": False,
}


def fake_episode(env_config, policy_spec, seed, episode_options=None, *, policy_params=None):
    """A pure function of its inputs; cvm + ps + seed 11 crashes."""
    if env_config.predictor == "cvm" and seed == 11 and policy_spec == "predictive-sampler":
        raise RuntimeError("boom")
    return {"collision": seed % 2 == 0, "min_distance_to_human": seed / 10}


@pytest.fixture
def calls(monkeypatch):
    made = []

    def spy(*args, **kwargs):
        made.append((args[0].predictor, args[1], args[2]))
        return fake_episode(*args, **kwargs)

    monkeypatch.setattr(backends_mod, "run_episode", spy)
    return made


def write(tmp_path, name="sweep.yaml", **changes):
    path = tmp_path / name
    path.write_text(yaml.safe_dump({**SWEEP, **changes}))
    return path


def evaluate(*args):
    result = CliRunner().invoke(app, ["evaluate", *map(str, args), "--no-report"])
    assert "Traceback" not in result.output, result.output
    return result


def expect(result, code, *phrases):
    assert result.exit_code == code, result.output
    for phrase in phrases:
        assert phrase in result.output, result.output


# --------------------------------------------------------------------------- preflight
@pytest.mark.parametrize(
    ("changes", "phrases"),
    [
        ({"predictors": ["none", "cvmm"]}, ["predictors[1] 'cvmm'", "unknown predictor 'cvmm'"]),
        ({"predictors": ["missing.pt"]}, ["predictors[0] 'missing.pt'", "does not exist"]),
        ({"policies": ["goal-seekr"]}, ["policies[0] 'goal-seekr'", "unknown policy"]),
        (
            {"policies": [{"name": "predictive-sampler", "label": "ps", "params": {"discont": 1}}]},
            ["policies[0] 'ps'", "unknown parameter(s) ['discont']"],
        ),
        (
            {"policies": [{"name": "predictive-sampler", "params": {"discount": -1}}]},
            ["policies[0] 'predictive-sampler'", "discount"],
        ),
        ({"env": {"time_limt": 3}}, ["env: unknown env config key(s) ['time_limt']"]),
        ({"env": {"data": "no/such/dir"}}, ["env.data 'no/such/dir'", "cannot read"]),
        ({"bogus": 1}, ["unknown key(s) ['bogus']"]),
        ({"n_episodes": "3"}, ["'n_episodes' must be a positive integer, got '3'"]),
        ({"gif": {"episode": 5}}, ["gif.episode must be an integer in [0, 2)"]),
    ],
)
def test_preflight_refuses_before_any_episode(tmp_path, calls, changes, phrases):
    out = tmp_path / "out"
    expect(evaluate(write(tmp_path, **changes), "--out", out), 2, *phrases)
    assert calls == [] and not out.exists()


def test_unreplayable_data_file_is_refused_in_preflight(tmp_path, calls):
    src = (__import__("pathlib").Path(__file__).parent / "fixtures" / "act_tiny.csv").read_text()
    lines = src.splitlines()
    rows = [lines[0]]
    for line in lines[1:]:  # a 0.5 s step: not the env's 0.4 s
        cells = line.split(",")
        cells[0] = repr(round(float(cells[0]) * 1.25, 6))
        rows.append(",".join(cells))
    data = tmp_path / "slow.csv"
    data.write_text("\n".join(rows) + "\n")
    result = evaluate(write(tmp_path, env={"data": str(data)}), "--out", tmp_path / "out")
    expect(result, 2, "env.data '", "slow.csv")  # blamed on the key holding it
    assert calls == []


def test_not_utf8_missing_and_invalid_yaml(tmp_path, calls):
    binary = tmp_path / "bin.yaml"
    binary.write_bytes(b"predictors: [\xff\xfe]\n")
    expect(evaluate(binary, "--out", tmp_path / "o"), 2, "not a UTF-8 text file")
    expect(evaluate(tmp_path / "nope.yaml", "--out", tmp_path / "o"), 2, "does not exist")
    bad = tmp_path / "bad.yaml"
    bad.write_text("predictors: [\n")
    expect(evaluate(bad, "--out", tmp_path / "o"), 2, "invalid YAML")
    expect(evaluate(write(tmp_path), "--out", tmp_path / "o", "--backend", "dask"), 2, "--backend")


def test_out_is_a_file(tmp_path, calls):
    out = tmp_path / "out"
    out.write_text("not a directory")
    expect(evaluate(write(tmp_path), "--out", out), 2, "exists and is not a directory")
    expect(evaluate(write(tmp_path), "--out", out / "sub"), 2, "is not a directory")


def test_check_runs_only_the_preflight_and_is_fast_for_huge_sweeps(tmp_path, calls):
    path = write(tmp_path, n_episodes=30_000_000)
    result = evaluate(path, "--out", tmp_path / "out", "--check")
    expect(result, 0, "120000000 episodes; 0 already in", "120000000 to run")
    assert calls == []  # nothing ran (speed is for benchmarks, not tests)
    assert not (tmp_path / "out").exists()
    result = evaluate(path, "--out", tmp_path / "out", "--check", "--n-episodes", "3")
    expect(result, 0, "= 12 episodes")


def test_huge_sweep_allocates_nothing_up_front(tmp_path, calls):
    cfg = parse_sweep({**SWEEP, "n_episodes": 30_000_000})

    class Stop(Exception):
        pass

    def stop_after_three(record):
        if len(calls) == 3:
            raise Stop

    tracemalloc.start()
    try:
        with pytest.raises(Stop):
            run_sweep(cfg, tmp_path / "out", progress=False, on_record=stop_after_three)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert len(calls) == 3
    assert peak < 50e6  # a list of 120 M tasks would take gigabytes
    lines = (tmp_path / "out" / "episodes.jsonl").read_text().splitlines()
    assert len(lines) == 3


# --------------------------------------------------------------------------- identity
@pytest.mark.parametrize(
    ("changes", "phrases"),
    [
        ({"seed": 11}, ["differs in: seed of episode 0: 10 → 11"]),
        ({"env": {"time_limit": 9.0}}, ["differs in: env (time_limit: 8.0 → 9.0)"]),
        (
            {"policies": ["goal-seeker", {"name": "predictive-sampler", "label": "ps"}]},
            ["policy 'ps' (params: {\"discount\": 0.8} → {})"],
        ),
    ],
)
def test_resume_refuses_records_of_another_config(tmp_path, calls, changes, phrases):
    out = tmp_path / "out"
    expect(evaluate(write(tmp_path), "--out", out), 1, "1 of 8 episode(s) failed")
    before = (out / "episodes.jsonl").read_bytes()
    calls.clear()
    result = evaluate(write(tmp_path, "changed.yaml", **changes), "--out", out)
    expect(result, 2, "holds records of another configuration", "--fresh", *phrases)
    assert calls == [] and (out / "episodes.jsonl").read_bytes() == before
    # --fresh moves the old outputs aside and runs everything again.
    result = evaluate(write(tmp_path, "changed.yaml", **changes), "--out", out, "--fresh")
    assert result.exit_code in (0, 1) and len(calls) == 8
    (moved,) = (out / "previous").iterdir()
    assert (moved / "episodes.jsonl").read_bytes() == before


def test_code_change_is_a_mismatch(tmp_path, calls, monkeypatch):
    out = tmp_path / "out"
    evaluate(write(tmp_path), "--out", out)
    monkeypatch.setattr(preflight_mod, "source_sha256", lambda: "0" * 64)
    expect(evaluate(write(tmp_path), "--out", out), 2, "differs in: code")


def test_records_without_fingerprint_are_refused(tmp_path, calls):
    out = tmp_path / "out"
    out.mkdir()
    old = {"predictor": "none", "policy": "goal-seeker", "episode": 0, "seed": 10}
    (out / "episodes.jsonl").write_text(json.dumps({**old, "status": "ok", "metrics": {}}) + "\n")
    expect(evaluate(write(tmp_path), "--out", out), 2, "records without a fingerprint")


def test_adding_a_predictor_and_episodes_extends_the_sweep(tmp_path, calls):
    out = tmp_path / "out"
    expect(evaluate(write(tmp_path, predictors=["none"]), "--out", out), 0, "4 run, 0 resumed")
    calls.clear()
    result = evaluate(write(tmp_path, predictors=["none", "cvm"], n_episodes=3), "--out", out)
    expect(result, 1, "8 run, 4 resumed, 1 failed")
    assert sorted(calls) == sorted(
        [("none", "goal-seeker", 12), ("none", "predictive-sampler", 12)]
        + [("cvm", p, s) for p in ("goal-seeker", "predictive-sampler") for s in (10, 11, 12)]
    )


def test_resumed_failures_still_exit_1(tmp_path, calls):
    out = tmp_path / "out"
    expect(evaluate(write(tmp_path), "--out", out), 1, "cvm / ps / episode 1: RuntimeError: boom")
    calls.clear()
    result = evaluate(write(tmp_path), "--out", out)
    expect(result, 1, "0 run, 8 resumed, 1 failed", "cvm / ps / episode 1: RuntimeError: boom")
    assert calls == []


# --------------------------------------------------------------------------- durable output
def test_lock_held_refuses_a_second_run(tmp_path, calls):
    out = tmp_path / "out"
    out.mkdir()
    with OutputLock(out):
        expect(evaluate(write(tmp_path), "--out", out), 2, "is in use by another run")
    assert calls == []
    expect(evaluate(write(tmp_path), "--out", out), 1)  # released: runs


def test_torn_last_line_is_cut_back_every_time(tmp_path, calls):
    out = tmp_path / "out"
    path = out / "episodes.jsonl"
    evaluate(write(tmp_path), "--out", out)
    lines = path.read_text().splitlines()
    for round_ in range(2):
        kept = lines[: 5 - round_]
        path.write_text("\n".join(kept) + "\n" + lines[5][:25])  # an interrupted write
        calls.clear()
        result = evaluate(write(tmp_path), "--out", out)
        expect(result, 1, f"{3 + round_} run, {5 - round_} resumed")
        text = path.read_text()
        assert text.endswith("\n") and lines[5][:25] + "\n" not in text
        assert [json.loads(line)["episode"] is not None for line in text.splitlines()]
        assert len(text.splitlines()) == 8


def test_corrupt_middle_line_is_a_user_error(tmp_path, calls):
    out = tmp_path / "out"
    evaluate(write(tmp_path), "--out", out)
    path = out / "episodes.jsonl"
    lines = path.read_text().splitlines()
    path.write_text("\n".join([lines[0], "garbage", *lines[1:]]) + "\n")
    expect(evaluate(write(tmp_path), "--out", out), 2, "line 2 is not an episode record")


def test_internal_error_exits_70_with_the_traceback_file(tmp_path, calls, monkeypatch):
    def broken(*args, **kwargs):
        raise RuntimeError("summary exploded")

    monkeypatch.setattr(run_mod, "summarise_records", broken)
    monkeypatch.setattr(common_mod, "error_dir", lambda: tmp_path / "errors")
    result = evaluate(write(tmp_path), "--out", tmp_path / "out")
    expect(result, 70, "internal error: RuntimeError: summary exploded", "full traceback is in")
    (trace,) = (tmp_path / "errors").iterdir()
    text = trace.read_text()
    assert "Traceback" in text and "summary exploded" in text
