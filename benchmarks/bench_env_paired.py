"""Two checkouts of thor-sim side by side: CPU time per env step of ``bench env``'s rows,
the two taking turns. Prints JSON.

Compares the code of two trees (``--a`` and ``--b``, e.g. a clean clone of main and a
working tree) on the same machine at the same time: one long-lived worker process per
tree (its ``PYTHONPATH`` the tree), each asked in turn for one pass of a row; which tree
goes first alternates between rounds. A pass is ``--steps`` steps of ``bench env``'s
recording (seeded random actions, resets and episode ends in the loop, one thread, the
forecast memo emptied first) in CPU time of the worker (``time.process_time``), or one
pass of the bare replay loop (row ``bare``). Rows: ``bare``, ``reactive`` (cvm with
``human_model: reactive``) or a predictor name.

Reports per tree and row the fastest and the median pass [µs per step], the ratios of
the targets (the bare loop's time over a row's: the share of the bare loop's rate; a
reactive step over a cvm step) on the fastest and on the median passes, and per row the
median over rounds of b's pass over a's (the paired change; an unchanged row shows the
noise).

Usage: python benchmarks/bench_env_paired.py --a TREE --b TREE [--rounds 30]
    [--rows bare,cvm,reactive,tf-agent-action] [--steps 1500]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any


def _worker(n_steps: int) -> None:
    """Answer each row name on stdin with one pass's CPU µs per step on stdout."""
    import numpy as np
    import torch
    from _rows import row_env

    from envs.benchmark import busiest_recording
    from envs.config import EnvConfig
    from envs.rollout import action_list_actor, rollout
    from envs.warehouse_nav import WarehouseNavEnv
    from thor_sim.world.benchmark import bare_replay_steps_per_s

    torch.set_num_threads(1)
    probe = WarehouseNavEnv(config=EnvConfig(predictor="none"))
    recording, _ = busiest_recording(probe)
    rec = next(r for r in probe.recordings if r.name == recording)
    physics_dt = probe.config.dt / probe.config.substeps
    actions = np.random.default_rng(0).uniform(-1, 1, size=(n_steps, 2)).astype(np.float32)
    envs: dict[str, WarehouseNavEnv] = {}

    def make(row: str) -> WarehouseNavEnv:
        env = row_env(row, recording)
        rollout(env, action_list_actor(actions), seed=0, max_steps=20)  # warm-up
        return env

    def one_pass(env: WarehouseNavEnv) -> float:
        memo = getattr(env.predictor, "memo", None)  # a learned predictor's forecast memo
        if memo is not None:
            memo.clear()
        done, seed = 0, 0
        start = time.process_time()
        while done < n_steps:
            result = rollout(
                env,
                lambda obs, step, d=done: actions[d + step],
                seed=seed,
                max_steps=n_steps - done,
            )
            done += result.n_steps
            seed = None  # later episodes continue the env's random stream
        return (time.process_time() - start) / n_steps * 1e6

    for line in sys.stdin:
        row = line.strip()
        if row == "bare":
            rate = bare_replay_steps_per_s(
                rec, probe.layout, physics_dt=physics_dt, repeats=1, clock=time.process_time
            )
            us = 1e6 / rate
        else:
            if row not in envs:
                envs[row] = make(row)
            us = one_pass(envs[row])
        print(json.dumps({"row": row, "us": us}), flush=True)


def _start(tree: Path, n_steps: int) -> subprocess.Popen[str]:
    env = dict(os.environ, PYTHONPATH=str(tree))
    command = [sys.executable, __file__, "--worker", "--steps", str(n_steps)]
    return subprocess.Popen(
        command, cwd=tree, env=env, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
    )


def _ask(process: subprocess.Popen[str], row: str) -> float:
    assert process.stdin is not None and process.stdout is not None
    process.stdin.write(row + "\n")
    process.stdin.flush()
    line = process.stdout.readline()
    if not line:
        raise RuntimeError(f"a worker ended early (exit {process.wait()})")
    return float(json.loads(line)["us"])


def _ratios(best: dict[str, float]) -> dict[str, float]:
    out = {}
    for row, us in best.items():
        if row != "bare" and "bare" in best:
            out[f"{row}_share_of_bare"] = best["bare"] / us
    if "reactive" in best and "cvm" in best:
        out["reactive_over_cvm"] = best["reactive"] / best["cvm"]
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--a", type=Path, help="the first tree (e.g. a clean clone of main)")
    parser.add_argument("--b", type=Path, help="the second tree")
    parser.add_argument("--rounds", type=int, default=30)
    parser.add_argument("--rows", default="bare,cvm,reactive,tf-agent-action")
    parser.add_argument("--steps", type=int, default=1500)
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        _worker(args.steps)
        return
    for name in ("a", "b"):
        tree = getattr(args, name)
        if tree is None or not (tree / "thor_sim").is_dir():
            parser.error(f"--{name} must be a thor-sim checkout (a folder with thor_sim/)")
    if args.rounds < 1 or args.steps < 1:
        parser.error("--rounds and --steps must be at least 1")
    rows = [r for r in args.rows.split(",") if r]
    trees = {"a": args.a.resolve(), "b": args.b.resolve()}
    workers = {side: _start(tree, args.steps) for side, tree in trees.items()}
    passes: dict[str, dict[str, list[float]]] = {s: {r: [] for r in rows} for s in trees}
    try:
        for row in rows:  # a warm-up pass each (kernels, the recording's tables)
            for process in workers.values():
                _ask(process, row)
        for r in range(args.rounds):
            order = ("a", "b") if r % 2 == 0 else ("b", "a")
            for row in rows:
                for side in order:
                    passes[side][row].append(_ask(workers[side], row))
    finally:
        for process in workers.values():
            if process.stdin is not None:
                process.stdin.close()
            process.wait()
    out: dict[str, Any] = {"rounds": args.rounds, "steps": args.steps}
    for side, tree in trees.items():
        best = {row: min(v) for row, v in passes[side].items()}
        median = {row: statistics.median(v) for row, v in passes[side].items()}
        out[side] = {
            "tree": str(tree),
            "us_per_step_best": best,
            "us_per_step_median": median,
            "ratios_best": _ratios(best),
            "ratios_median": _ratios(median),
        }
    out["b_over_a_median"] = {
        row: statistics.median(
            b / a for a, b in zip(passes["a"][row], passes["b"][row], strict=True)
        )
        for row in rows
    }
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
