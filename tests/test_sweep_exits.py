"""Plugin code that exits or raises KeyboardInterrupt stays inside the exit-code contract
(issue 26, finding 4): in the preflight it is a user error naming the plugin (exit 2, one
line, no run directory); during episodes it fails the episode (exit 1 at the end, the
record says what the plugin did) and the sweep goes on. A policy returning something other
than ``(action, state)`` is refused with what it returned.

Every case runs ``thor-sim evaluate`` in a subprocess: an exit or KeyboardInterrupt that
escaped would end the real process (in process, pytest would catch it).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]

PREDICTOR = """
import os
import numpy as np
from predictors.protocol import Forecast

CALLS = [0]
MODE = {mode!r}
AFTER = {after}  # calls made normally first (the preflight makes at most 8)


class P:
    name = "exiting"
    pred_len = 12
    predicts_trajectory = True
    predicts_actions = False
    needs_actions = False
    needs_agent_class = False
    needs_future = False

    def predict(self, batch):
        CALLS[0] += 1
        if CALLS[0] > AFTER:
            if MODE == "exit0":
                raise SystemExit(0)
            raise KeyboardInterrupt
        last = batch.positions[:, -1]
        steps = np.arange(1, 13) * batch.dt
        return Forecast(
            positions=last[:, None, :] + steps[None, :, None] * batch.velocities[:, -1][:, None, :]
        )
"""

POLICY = """
import numpy as np

CALLS = [0]
MODE = {mode!r}
AFTER = {after}


class Pol:
    def predict(self, observation, state=None, episode_start=None, deterministic=False):
        CALLS[0] += 1
        if CALLS[0] > AFTER:
            if MODE == "exit0":
                raise SystemExit(0)
            if MODE == "bare":
                return np.array([0.5, 0.0], dtype=np.float32)
            raise KeyboardInterrupt
        goal = observation["robot"][:2]
        turn = float(np.clip(2.0 * np.arctan2(goal[1], goal[0]), -1.0, 1.0))
        return np.array([1.0, turn], dtype=np.float32), state
"""


INIT_EXIT = """
import sys


class P:
    name = "init-exit"
    pred_len = 12
    predicts_trajectory = True
    predicts_actions = False
    needs_actions = False
    needs_agent_class = False
    needs_future = False

    def __init__(self):
        sys.exit(4)

    def predict(self, *args, **kwargs):
        raise AssertionError("never called")
"""


def sweep_file(tmp_path: Path, predictor: str = "cvm", policy: str = "goal-seeker") -> Path:
    path = tmp_path / "sweep.yaml"
    path.write_text(
        yaml.safe_dump(
            {
                "predictors": [predictor],
                "policies": [policy],
                "n_episodes": 2,
                "env": {"time_limit": 6.0, "n_people": 4, "terminate_on_collision": False},
                "gif": False,
            }
        )
    )
    return path


def evaluate(tmp_path: Path, sweep: Path, *extra: str) -> subprocess.CompletedProcess[str]:
    cmd = [sys.executable, "-m", "thor_sim.cli.main", "evaluate", str(sweep)]
    cmd += ["--out", str(tmp_path / "out"), "--json", *extra]
    return subprocess.run(
        cmd,
        cwd=tmp_path,  # plugin modules are found in the current directory
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        capture_output=True,
        text=True,
        timeout=300,
    )


def one_line_error(proc: subprocess.CompletedProcess[str]) -> str:
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert "Traceback" not in proc.stderr, proc.stderr
    errors = [line for line in lines if line.startswith("error: ")]
    assert len(errors) == 1, proc.stderr
    return errors[0]


def records(tmp_path: Path) -> list[dict]:
    text = (tmp_path / "out" / "episodes.jsonl").read_text()
    return sorted((json.loads(line) for line in text.splitlines()), key=lambda r: r["episode"])


# --------------------------------------------------------------------------- preflight
@pytest.mark.parametrize(
    ("module", "source", "spec", "key", "what"),
    [
        ("exitimp", "import sys\nsys.exit(3)\n", "predictor", "predictors[0]", "SystemExit(3)"),
        ("kbdimp", "raise KeyboardInterrupt\n", "predictor", "predictors[0]", "KeyboardInterrupt"),
        ("exitpol", "import sys\nsys.exit(3)\n", "policy", "policies[0]", "SystemExit(3)"),
        ("kbdpol", "raise KeyboardInterrupt\n", "policy", "policies[0]", "KeyboardInterrupt"),
        ("initpol", INIT_EXIT, "policy", "policies[0]", "SystemExit(4)"),
        ("initpred", INIT_EXIT, "predictor", "predictors[0]", "SystemExit(4)"),
    ],
)
def test_a_plugin_exiting_on_import_or_instantiation_is_a_user_error(
    tmp_path, module, source, spec, key, what
):
    (tmp_path / f"{module}.py").write_text(source)
    target = f"{module}:P"
    sweep = sweep_file(tmp_path, **{spec: target})
    proc = evaluate(tmp_path, sweep)
    assert proc.returncode == 2, proc.stderr
    line = one_line_error(proc)
    assert f"{key} {target!r}" in line, line
    assert f"{what} raised at {tmp_path / module}.py:" in line, line
    assert "a plugin must raise an exception, not exit" in line, line
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    ("mode", "what"), [("exit0", "SystemExit(0)"), ("kbd", "KeyboardInterrupt")]
)
def test_a_predictor_exiting_in_the_preflight_is_a_user_error(tmp_path, mode, what):
    (tmp_path / "exiting.py").write_text(PREDICTOR.format(mode=mode, after=0))
    proc = evaluate(tmp_path, sweep_file(tmp_path, predictor="exiting:P"))
    assert proc.returncode == 2, proc.stderr
    line = one_line_error(proc)
    assert "predictors[0] 'exiting:P'" in line, line
    assert f"{what} raised at {tmp_path / 'exiting.py'}:" in line and "(predict)" in line, line
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    ("mode", "what"), [("exit0", "SystemExit(0)"), ("kbd", "KeyboardInterrupt")]
)
def test_a_policy_exiting_in_the_preflight_is_a_user_error(tmp_path, mode, what):
    (tmp_path / "exitpolicy.py").write_text(POLICY.format(mode=mode, after=0))
    proc = evaluate(tmp_path, sweep_file(tmp_path, policy="exitpolicy:Pol"))
    assert proc.returncode == 2, proc.stderr
    line = one_line_error(proc)
    assert "policies[0] 'exitpolicy:Pol'" in line and f"{what} raised at" in line, line
    assert not (tmp_path / "out").exists()


def test_a_policy_returning_a_bare_array_says_what_it_returned(tmp_path):
    (tmp_path / "barepolicy.py").write_text(POLICY.format(mode="bare", after=0))
    proc = evaluate(tmp_path, sweep_file(tmp_path, policy="barepolicy:Pol"))
    assert proc.returncode == 2, proc.stderr
    line = one_line_error(proc)
    assert "policies[0] 'barepolicy:Pol'" in line, line
    assert "predict returned an array of shape (2,) (float32)" in line, line
    assert "expected a tuple (action, state)" in line, line
    assert "got ()" not in line


# --------------------------------------------------------------------------- episodes
@pytest.mark.parametrize(
    ("mode", "what", "workers"),
    [("exit0", "SystemExit(0)", 1), ("kbd", "KeyboardInterrupt", 1), ("exit0", "SystemExit(0)", 2)],
)
def test_a_predictor_exiting_during_episodes_fails_them_and_the_sweep_goes_on(
    tmp_path, mode, what, workers
):
    source = PREDICTOR.format(mode=mode, after=9)
    if workers > 1:  # pool workers import the plugin afresh: exit there from the first call
        source = source.replace("if CALLS[0] > AFTER:", "if CALLS[0] > AFTER or IN_WORKER:")
        source += (
            "\nimport multiprocessing\n\nIN_WORKER = multiprocessing.parent_process() is not None\n"
        )
    (tmp_path / "exiting.py").write_text(source)
    sweep = sweep_file(tmp_path, predictor="exiting:P")
    proc = evaluate(tmp_path, sweep, "--workers", str(workers))
    assert proc.returncode == 1, proc.stderr
    recs = records(tmp_path)
    assert [(r["episode"], r["status"]) for r in recs] == [(0, "error"), (1, "error")]
    for r in recs:
        assert r["error"].startswith(f"{what} raised at {tmp_path / 'exiting.py'}:"), r["error"]
        assert "(predict)" in r["error"] and "must not exit" in r["error"]
    out = json.loads(proc.stdout)
    assert out["n_errors"] == 2 and len(out["failures"]) == 2
    assert (tmp_path / "out" / "report.md").is_file()
    assert "2 of 2 episode(s) failed" in proc.stderr


def test_a_policy_interrupting_one_episode_fails_only_that_episode(tmp_path):
    # Calls 1 (preflight probe) to 4 act normally; call 5 (episode 0) raises; episode 1
    # runs on.
    source = POLICY.format(mode="kbd", after=4).replace(
        "if CALLS[0] > AFTER:", "if CALLS[0] == AFTER + 1:"
    )
    (tmp_path / "kbdpolicy.py").write_text(source)
    proc = evaluate(tmp_path, sweep_file(tmp_path, policy="kbdpolicy:Pol"))
    assert proc.returncode == 1, proc.stderr
    recs = records(tmp_path)
    assert [(r["episode"], r["status"]) for r in recs] == [(0, "error"), (1, "ok")]
    assert recs[0]["error"].startswith(f"KeyboardInterrupt raised at {tmp_path / 'kbdpolicy.py'}:")
    assert "KeyboardInterrupt" in recs[0]["traceback"]
    assert recs[1]["metrics"]["episode_steps"] > 0
