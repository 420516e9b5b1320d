"""Killing a `--workers 2` sweep leaves no worker processes behind (issue 9, finding 7):
SIGTERM is turned into a clean stop (exit 143, pool terminated); after SIGKILL of the
parent the workers get SIGTERM from the kernel (PR_SET_PDEATHSIG)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")


def children(pid: int, marker: str = "") -> set[int]:
    """Live (non-zombie) processes whose parent is ``pid`` (and whose command line
    contains ``marker``)."""
    found = set()
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            status = (entry / "status").read_text()
        except OSError:
            continue
        fields = dict(line.split(":\t", 1) for line in status.splitlines() if ":\t" in line)
        if fields.get("PPid", "").strip() != str(pid) or fields["State"].startswith("Z"):
            continue
        try:
            cmdline = (entry / "cmdline").read_bytes().decode(errors="replace")
        except OSError:
            continue
        if marker in cmdline:
            found.add(int(entry.name))
    return found


def alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/status").read_text().split("State:\t", 1)[1][0]
    except (OSError, IndexError):
        return False
    return state != "Z"


def test_sigterm_stops_a_two_worker_sweep_and_its_workers(tmp_path):
    sweep = tmp_path / "sweep.yaml"
    sweep.write_text(
        yaml.safe_dump(
            {
                "predictors": ["none"],
                "policies": ["goal-seeker"],
                "n_episodes": 10_000,
                "env": {"time_limit": 40.0},
                "gif": False,
            }
        )
    )
    cmd = [sys.executable, "-m", "thor_sim.cli.main", "evaluate", str(sweep)]
    cmd += ["--out", str(tmp_path / "out"), "--workers", "2", "--json"]
    proc = subprocess.Popen(
        cmd,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    try:
        deadline = time.monotonic() + 120
        while len(children(proc.pid, "spawn_main")) < 2 and time.monotonic() < deadline:
            assert proc.poll() is None, proc.stderr.read().decode()
            time.sleep(0.1)
        time.sleep(1.0)  # let the workers get busy
        workers = children(proc.pid)  # the pool workers (and multiprocessing's helpers)
        assert len(workers) >= 2
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=60) == 128 + signal.SIGTERM
        assert "interrupted by SIGTERM" in proc.stderr.read().decode()
        deadline = time.monotonic() + 30
        while any(alive(p) for p in workers) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not [p for p in workers if alive(p)]
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


POOL_SCRIPT = """
import multiprocessing, os, sys, time
from concurrent.futures import ProcessPoolExecutor
from agents.experiments.sweep.backends import die_with_parent

if __name__ == "__main__":
    ctx = multiprocessing.get_context("spawn")
    pool = ProcessPoolExecutor(2, mp_context=ctx, initializer=die_with_parent,
                               initargs=(os.getpid(),))
    for i in range(2):
        pool.submit(os.mkdir, os.path.join(sys.argv[1], f"started{i}"))
    for _ in range(4):
        pool.submit(time.sleep, 600)
    time.sleep(600)
"""


def test_pool_workers_die_when_the_parent_is_killed(tmp_path):
    script = tmp_path / "pool.py"
    script.write_text(POOL_SCRIPT)
    proc = subprocess.Popen(
        [sys.executable, str(script), str(tmp_path)], env={**os.environ, "PYTHONPATH": str(ROOT)}
    )
    try:
        deadline = time.monotonic() + 60
        while len(list(tmp_path.glob("started*"))) < 2 and time.monotonic() < deadline:
            assert proc.poll() is None
            time.sleep(0.05)
        workers = children(proc.pid, "spawn_main")
        assert len(workers) == 2
        proc.kill()  # SIGKILL: no handler runs in the parent
        proc.wait()
        deadline = time.monotonic() + 20
        while any(alive(p) for p in workers) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not [p for p in workers if alive(p)]
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


# ----------------------------------------------------------------- --workers 1 (issue 27)
SLOW_POLICY = """
import time
import numpy as np


class Slow:
    '''Turn towards the goal and drive; 20 ms per decision (so a signal lands inside an
    episode). Deterministic: the sleep changes no result.'''

    def predict(self, observation, state=None, episode_start=None, deterministic=False):
        time.sleep(0.02)
        goal = observation["robot"][:2]
        turn = float(np.clip(2.0 * np.arctan2(goal[1], goal[0]), -1.0, 1.0))
        return np.array([1.0, turn], dtype=np.float32), state
"""

N_SERIAL = 6


def serial_sweep(tmp_path: Path) -> Path:
    (tmp_path / "slow_policy.py").write_text(SLOW_POLICY)
    path = tmp_path / "sweep.yaml"
    path.write_text(
        yaml.safe_dump(
            {
                "predictors": ["cvm"],
                "policies": ["slow_policy:Slow"],
                "n_episodes": N_SERIAL,
                "env": {"time_limit": 8.0, "n_people": 4, "terminate_on_collision": False},
                "gif": False,
            }
        )
    )
    return path


def serial_cmd(tmp_path: Path, out: str) -> list[str]:
    cmd = [sys.executable, "-m", "thor_sim.cli.main", "evaluate", str(serial_sweep(tmp_path))]
    return [*cmd, "--out", str(tmp_path / out), "--workers", "1", "--json", "--no-report"]


def run_serial(tmp_path: Path, out: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        serial_cmd(tmp_path, out),
        cwd=tmp_path,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        capture_output=True,
        text=True,
        timeout=300,
    )


def metrics_by_episode(path: Path) -> dict[int, dict]:
    recs = [json.loads(line) for line in path.read_text().splitlines()]
    assert len({r["episode"] for r in recs}) == len(recs), "an episode recorded twice"
    return {r["episode"]: r for r in recs}


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory) -> dict[int, dict]:
    tmp_path = tmp_path_factory.mktemp("uninterrupted")
    proc = run_serial(tmp_path, "out")
    assert proc.returncode == 0, proc.stderr
    return metrics_by_episode(tmp_path / "out" / "episodes.jsonl")


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_stops_a_one_worker_sweep_and_a_rerun_matches(tmp_path, signum, uninterrupted):
    episodes = tmp_path / "out" / "episodes.jsonl"
    proc = subprocess.Popen(
        serial_cmd(tmp_path, "out"),
        cwd=tmp_path,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.monotonic() + 180
        while time.monotonic() < deadline:
            assert proc.poll() is None, proc.stderr.read()
            if episodes.is_file() and len(episodes.read_text().splitlines()) >= 1:
                break
            time.sleep(0.02)
        time.sleep(0.15)  # inside the next episode (each takes > 0.4 s)
        proc.send_signal(signum)
        assert proc.wait(timeout=60) == 128 + signum
        stderr = proc.stderr.read()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert f"interrupted by {signal.Signals(signum).name}" in stderr, stderr
    kept = metrics_by_episode(episodes)
    assert 1 <= len(kept) < N_SERIAL
    assert all(r["status"] == "ok" for r in kept.values()), kept
    for episode, rec in kept.items():
        assert rec["metrics"] == uninterrupted[episode]["metrics"]

    rerun = run_serial(tmp_path, "out")
    assert rerun.returncode == 0, rerun.stderr
    assert json.loads(rerun.stdout)["n_skipped"] == len(kept)
    resumed = metrics_by_episode(episodes)
    assert sorted(resumed) == list(range(N_SERIAL))
    assert {e: r["metrics"] for e, r in resumed.items()} == {
        e: r["metrics"] for e, r in uninterrupted.items()
    }


SLOW_IMPORT = """
import pathlib
import time

pathlib.Path("importing").touch()
try:
    time.sleep(120)
except BaseException as exc:  # a plugin that turns the interruption into its own error
    if {swallow}:
        raise RuntimeError("plugin cleanup failed") from exc
    raise
"""


@pytest.mark.parametrize("swallow", [False, True])
@pytest.mark.parametrize("check", [False, True])
def test_a_signal_during_the_preflight_is_the_sweeps_interruption(tmp_path, swallow, check):
    """The handler is installed before the preflight, and the flag (not the exception
    type) decides: SIGTERM while a plugin imports exits 143, even when the plugin turns the
    interruption into another exception; nothing is written."""
    (tmp_path / "slow_import.py").write_text(SLOW_IMPORT.format(swallow=swallow))
    sweep = tmp_path / "sweep.yaml"
    sweep.write_text(
        yaml.safe_dump(
            {
                "predictors": ["slow_import:P"],
                "policies": ["goal-seeker"],
                "n_episodes": 2,
                "gif": False,
            }
        )
    )
    cmd = [sys.executable, "-m", "thor_sim.cli.main", "evaluate", str(sweep)]
    cmd += ["--out", str(tmp_path / "out"), *(["--check"] if check else [])]
    proc = subprocess.Popen(
        cmd,
        cwd=tmp_path,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.monotonic() + 120
        while not (tmp_path / "importing").exists() and time.monotonic() < deadline:
            assert proc.poll() is None, proc.stderr.read()
            time.sleep(0.02)
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=60) == 128 + signal.SIGTERM
        stderr = proc.stderr.read()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert "interrupted by SIGTERM" in stderr, stderr
    assert "error:" not in stderr and "Traceback" not in stderr, stderr
    assert not (tmp_path / "out").exists()
