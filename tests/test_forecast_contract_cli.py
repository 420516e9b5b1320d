"""The forecast contract from the command line: the crash-prone plugins (they corrupted the
heap or ran with exit 0 before) in subprocesses, ``thor-sim predictors check``, and the
preflight probe's timing report."""

from __future__ import annotations

import json
import logging
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import yaml
from bad_predictors import PLUGIN_SOURCE, SLOW, Wrong
from typer.testing import CliRunner

from agents.experiments.sweep import parse_sweep
from envs.config import EnvConfig
from envs.forecast_probe import SLOW_CALL_SECONDS, probe_predictor
from predictors import Forecast
from predictors.contract import ForecastContractError
from thor_sim.cli.main import app

ROOT = Path(__file__).resolve().parents[1]
THOR_SIM = Path(sys.executable).parent / "thor-sim"
SWEEP = {
    "policies": ["goal-seeker"],
    "n_episodes": 1,
    "seed": 0,
    "env": {"time_limit": 2.0, "n_people": 4},
    "gif": False,
}


def _plugin_dir(tmp_path: Path) -> Path:
    (tmp_path / "bad_plugin.py").write_text(PLUGIN_SOURCE)
    return tmp_path


def _sweep(directory: Path, predictor: str, name: str = "sweep.yaml") -> Path:
    path = directory / name
    path.write_text(yaml.safe_dump({**SWEEP, "predictors": [predictor]}))
    return path


def _evaluate(d: Path) -> subprocess.CompletedProcess:
    """``thor-sim evaluate sweep.yaml --out out --no-report`` in ``d``, in a subprocess."""
    return subprocess.run(
        [str(THOR_SIM), "evaluate", "sweep.yaml", "--out", "out", "--no-report"],
        cwd=d,
        capture_output=True,
        text=True,
        timeout=600,
    )


def test_the_segfaulting_horizon_is_a_one_line_error_from_thor_sim_evaluate(tmp_path):
    """(B, 5000, 2) forecasts crashed the process with SIGSEGV (rc 139)."""
    d = _plugin_dir(tmp_path)
    _sweep(d, "bad_plugin:Horizon5000")
    run = _evaluate(d)
    assert run.returncode == 2, run.stderr
    assert "Traceback" not in run.stderr + run.stdout
    (line,) = [ln for ln in run.stderr.splitlines() if ln.startswith("error:")]
    assert line == (
        "error: sweep.yaml: predictors[0] 'bad_plugin:Horizon5000': predictor 'plugin-bad': "
        "Forecast.positions must have shape (10, 12, 2), got (10, 5000, 2)"
    )
    assert not (d / "out" / "episodes.jsonl").exists()  # refused before any episode


CASES = {
    "Horizon8": "Forecast.positions must have shape (10, 12, 2), got (10, 8, 2)",
    "Horizon100": "Forecast.positions must have shape (10, 12, 2), got (10, 100, 2)",
    "Horizon20Probs": "Forecast.positions must have shape (10, 12, 2), got (10, 20, 2)",
    "Declared8": "predictor 'plugin-bad' declares pred_len = 8, but the env forecasts 12 steps",
    "NoReturn": "predict returned None, expected a predictors.protocol.Forecast",
    "BareArray": "predict returned an ndarray float64 (10, 12, 2)",
    "Float16": "Forecast.positions must be float32 or float64, got float16",
    "Raises": "predict raised RuntimeError: model exploded",
}

_DRIVER = textwrap.dedent(
    """
    import json, sys
    from pathlib import Path
    import yaml
    from typer.testing import CliRunner
    from thor_sim.cli.main import app

    sweep = json.loads(sys.argv[1])
    out = {}
    for case in json.loads(sys.argv[2]):
        Path(case + ".yaml").write_text(yaml.safe_dump({**sweep, "predictors": ["bad_plugin:" + case]}))
        r = CliRunner().invoke(app, ["evaluate", case + ".yaml", "--out", "o_" + case, "--no-report"])
        out[case] = [r.exit_code, r.output]
    for spec in ("bad_plugin:Horizon100", "bad_plugin:Times1000"):
        r = CliRunner().invoke(app, ["predictors", "check", spec])
        out[spec] = [r.exit_code, r.output]
    print(json.dumps(out))
    """
)


def test_crash_prone_plugins_give_one_line_errors_in_a_subprocess(tmp_path):
    """Horizons 8/100/20-with-probabilities, a declared pred_len 8, a missing return, a
    bare array, float16 and a raising predict: each is refused in preflight (exit 2, one
    line naming the sweep key and the predictor), in one subprocess so heap corruption
    could not take the test run down. Before: exit 0 with wrong numbers, rc 134 (double
    free), exit 70."""
    d = _plugin_dir(tmp_path)
    run = subprocess.run(
        [sys.executable, "-c", _DRIVER, json.dumps(SWEEP), json.dumps(list(CASES))],
        cwd=d,
        capture_output=True,
        text=True,
        timeout=1200,
    )
    assert run.returncode == 0, run.stderr[-3000:]
    results = json.loads(run.stdout.splitlines()[-1])
    for case, phrase in CASES.items():
        code, output = results[case]
        assert code == 2, (case, output)
        assert "Traceback" not in output
        (line,) = [ln for ln in output.splitlines() if ln.startswith("error:")]
        assert line.startswith(f"error: {case}.yaml: predictors[0] 'bad_plugin:{case}': "), line
        assert phrase in line, line
        assert not (d / f"o_{case}" / "episodes.jsonl").exists()
    code, output = results["bad_plugin:Horizon100"]
    assert code == 2 and output.strip() == (
        "error: predictor 'plugin-bad': Forecast.positions must have shape (10, 12, 2), "
        "got (10, 100, 2)"
    )
    code, output = results["bad_plugin:Times1000"]
    assert code == 0 and "forecast contract ok on 10 people" in output
    assert "warning: 10 of 10 forecasts imply a step faster than 20 m/s" in output


def test_a_slice_that_breaks_the_contract_fails_only_its_episode(tmp_path):
    """A predictor that passes preflight and then returns NaN for one person: the sweep
    exits 1 and the episode record names the predictor and the rule."""
    d = _plugin_dir(tmp_path)
    _sweep(d, "bad_plugin:FastNaN")
    run = _evaluate(d)
    assert run.returncode == 1, run.stderr
    (record,) = [json.loads(x) for x in (d / "out" / "episodes.jsonl").read_text().splitlines()]
    assert record["status"] == "error" and record["predictor"] == "bad_plugin:FastNaN"
    assert record["error"].startswith(
        "ForecastContractError: predictor 'plugin-bad': positions of person 0 of "
    )
    assert "predicts_trajectory = True" in record["error"]


def test_predictors_check_reports_a_builtin_and_json():
    result = CliRunner().invoke(app, ["predictors", "check", "cvm", "--json"])
    assert result.exit_code == 0, result.output
    report = json.loads(result.output)
    assert report["ok"] is True and report["name"] == "cvm" and report["n_people"] == 10
    assert report["n_implausible"] == 0 and report["slow"] is False
    assert report["recording"].endswith(".csv") and report["seconds_per_call"] > 0
    text = CliRunner().invoke(app, ["predictors", "check", "oracle"])
    assert (
        text.exit_code == 0 and "oracle (oracle): forecast contract ok on 10 people" in text.output
    )


def test_predictors_check_refuses_an_unknown_name_in_one_line():
    result = CliRunner().invoke(app, ["predictors", "check", "cvmm"])
    assert result.exit_code == 2 and result.output.startswith("error: unknown predictor 'cvmm'")
    assert len(result.output.strip().splitlines()) == 1


def test_probe_times_a_slow_predictor_and_preflight_warns(caplog):
    """Per-call time on the sweep's own data and the projected predictor time, a warning
    above SLOW_CALL_SECONDS (no timeout)."""
    from agents.experiments.sweep.preflight import _probe

    slow = SLOW["slow"]()
    config = EnvConfig.from_kwargs(predictor="none", time_limit=2.0)
    probe = probe_predictor(slow, config)
    assert probe.slow and probe.seconds > SLOW_CALL_SECONDS and probe.n_people == 10
    sweep = parse_sweep({**SWEEP, "predictors": ["cvm"], "n_episodes": 3})
    with caplog.at_level(logging.INFO, logger="agents.experiments.sweep.preflight"):
        _probe(slow, config, sweep, "s.yaml: predictors[0] 'slow'")
    (warning,) = [r for r in caplog.records if r.levelno == logging.WARNING]
    message = warning.getMessage()
    # 2 s / 0.4 s = 5 steps + the reset = 6 calls per episode, x 3 episodes x 1 policy
    assert "s.yaml: predictors[0] 'slow': " in message and "at most 18 calls" in message
    assert "slow: more than 50 ms per call" in message
    caplog.clear()
    with caplog.at_level(logging.INFO, logger="agents.experiments.sweep.preflight"):
        _probe(Wrong(lambda b, p: Forecast(positions=p)), config, sweep, "w")
    assert [r.levelno for r in caplog.records] == [logging.INFO]


def test_probe_names_the_predictor_of_a_raising_or_wrong_predict():
    config = EnvConfig.from_kwargs(predictor="none")
    with pytest.raises(ForecastContractError, match=r"^predictor 'wrong': predict raised Runtime"):
        probe_predictor(Wrong(lambda b, p: (_ for _ in ()).throw(RuntimeError("x"))), config)
    with pytest.raises(ForecastContractError, match="got float16"):
        probe_predictor(Wrong(lambda b, p: Forecast(p.astype(np.float16))), config)


def test_a_bad_slice_in_a_training_shard_stops_training_with_its_message(tmp_path, monkeypatch):
    """A ShardedVecEnv worker whose env gets a contract-breaking forecast sends the error
    back: the parent raises it (before: the worker died and the parent saw EOFError)."""
    from agents.training.vec import make_vec_env

    monkeypatch.syspath_prepend(str(_plugin_dir(tmp_path)))
    monkeypatch.chdir(tmp_path)
    config = {"time_limit": 4.0, "n_people": 4, "n_rays": 8, "predictor": "bad_plugin:NaNInWorkers"}
    with pytest.raises(ForecastContractError, match="^predictor 'plugin-bad': positions of person"):
        venv = make_vec_env(config, 2, seed=0, n_workers=2)
        try:
            venv.reset()
            venv.step(np.zeros((2, 2)))
        finally:
            venv.close()


def test_probe_time_leaves_out_the_first_calls_costs():
    """A predictor whose first call pays a 0.2 s first-use cost and then answers at once:
    the per-call time is the median of the later calls, so it is not called slow and the
    projected sweep time is not 0.2 s per call."""
    import time

    calls: list[int] = []

    def make(batch, positions):
        calls.append(1)
        if len(calls) == 1:
            time.sleep(0.2)
        return Forecast(positions=positions)

    config = EnvConfig.from_kwargs(predictor="none", time_limit=2.0)
    probe = probe_predictor(Wrong(make), config)
    assert len(calls) == 6  # the checked first call and 5 timed ones
    assert not probe.slow and probe.seconds < 0.05
