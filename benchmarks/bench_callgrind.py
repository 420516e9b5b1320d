"""Instructions per env step, counted by valgrind's callgrind: ``bench env``'s recording,
seeded random-action episodes (resets and episode ends in the loop), one row per
``--rows`` entry (a predictor, or ``reactive``: cvm with ``human_model: reactive``).
Prints JSON.

Wall-clock and even CPU-time figures move by several per cent between runs on a shared
machine; an instruction count does not (the same code and inputs give the same count to
a few parts in ten thousand), so two versions of the code can be compared by a change
far smaller than the timing noise. An instruction of the env's Python costs more time
than one of pymunk's C, so a count is a proxy for time, not a time: ``ratio_to_cvm``
compares rows of the same run.

Each row runs in its own process under ``valgrind --tool=callgrind --instr-atstart=no``:
the env is built and warmed up (300 steps) with counting off, then ``callgrind_control``
turns it on for ``--steps`` steps and off again. About 3 minutes per row of 200 steps;
the rows run two at a time. Needs valgrind (the Debian package ``valgrind``); without it
the benchmark prints ``{"skipped": ...}`` and exits 0.

Usage: python benchmarks/bench_callgrind.py [--steps N] [--rows cvm,reactive]
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

_POLL_S = 0.2


def _worker(row: str, n_steps: int, folder: Path) -> None:
    """The counted process: warm up with counting off, signal, wait, run, signal."""
    import numpy as np
    from _rows import row_env

    from envs.benchmark import busiest_recording
    from envs.config import EnvConfig
    from envs.rollout import action_list_actor, rollout
    from envs.warehouse_nav import WarehouseNavEnv

    recording, _ = busiest_recording(WarehouseNavEnv(config=EnvConfig(predictor="none")))
    env = row_env(row, recording)
    warm_up = 300
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, size=(max(n_steps, warm_up), 2)).astype(np.float32)
    rollout(env, action_list_actor(actions), seed=0, max_steps=warm_up)
    (folder / "ready").write_text(str(os.getpid()))
    while not (folder / "go").exists():
        time.sleep(_POLL_S)
    done, seed = 0, 0
    while done < n_steps:
        result = rollout(
            env, lambda obs, step, d=done: actions[d + step], seed=seed, max_steps=n_steps - done
        )
        done += result.n_steps
        seed = None  # later episodes continue the env's random stream
    (folder / "done").touch()
    while not (folder / "end").exists():
        time.sleep(_POLL_S)


def _wait_for(path: Path, process: subprocess.Popen[bytes], what: str) -> None:
    while not path.exists():
        if process.poll() is not None:
            raise RuntimeError(f"the {what} process ended early (exit {process.returncode})")
        time.sleep(_POLL_S)


def _start(row: str, n_steps: int, folder: Path) -> subprocess.Popen[bytes]:
    command = [
        "valgrind",
        "--tool=callgrind",
        "--instr-atstart=no",
        f"--callgrind-out-file={folder / 'callgrind.out'}",
        sys.executable,
        __file__,
        "--worker",
        row,
        "--steps",
        str(n_steps),
        "--folder",
        str(folder),
    ]
    log = (folder / "valgrind.log").open("wb")
    # A fixed hash seed: string hashing, and so dict and set layouts, the same every run.
    env = dict(os.environ, PYTHONHASHSEED="0")
    return subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=log, env=env)


def _count(row: str, process: subprocess.Popen[bytes], folder: Path) -> int:
    """Turn counting on for the worker's timed steps; the total instructions counted."""
    _wait_for(folder / "ready", process, row)
    pid = (folder / "ready").read_text()
    subprocess.run(["callgrind_control", "-i", "on", pid], check=True, capture_output=True)
    (folder / "go").touch()
    _wait_for(folder / "done", process, row)
    subprocess.run(["callgrind_control", "-i", "off", pid], check=True, capture_output=True)
    (folder / "end").touch()
    if process.wait() != 0:
        raise RuntimeError(f"valgrind exited {process.returncode} (see {folder}/valgrind.log)")
    text = (folder / "callgrind.out").read_text()
    found = re.search(r"^totals: (\d+)", text, re.MULTILINE)
    if found is None:
        raise RuntimeError(f"no instruction total in {folder}/callgrind.out")
    return int(found.group(1))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--rows", default="cvm,reactive")
    parser.add_argument("--worker", help=argparse.SUPPRESS)
    parser.add_argument("--folder", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        _worker(args.worker, args.steps, Path(args.folder))
        return
    if args.steps < 1:
        parser.error(f"--steps must be at least 1, got {args.steps}")
    rows = [r for r in args.rows.split(",") if r]
    missing = [t for t in ("valgrind", "callgrind_control") if shutil.which(t) is None]
    if missing:
        print(json.dumps({"skipped": f"not installed: {', '.join(missing)} (apt: valgrind)"}))
        return
    counts: dict[str, int] = {}
    with tempfile.TemporaryDirectory(prefix="bench-callgrind-") as tmp:
        for first in range(0, len(rows), 2):  # two rows at a time (one per core)
            pair = rows[first : first + 2]
            folders = {row: Path(tmp) / f"{first + i}" for i, row in enumerate(pair)}
            for folder in folders.values():
                folder.mkdir()
            processes = {row: _start(row, args.steps, folders[row]) for row in pair}
            for row in pair:
                counts[row] = _count(row, processes[row], folders[row])
    per_step = {row: counts[row] / args.steps for row in rows}
    out: dict[str, Any] = {"steps": args.steps, "instructions_per_step": per_step}
    if "cvm" in per_step:
        out["ratio_to_cvm"] = {row: v / per_step["cvm"] for row, v in per_step.items()}
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
