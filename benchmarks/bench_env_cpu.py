"""``bench env``'s rows timed in CPU time (``time.process_time``) instead of wall time,
in one run. Prints JSON.

On a loaded machine wall-clock rates move with the other processes, so the ratio to the
bare replay loop moves too; the CPU time of this process moves much less. Same recording,
seeded episodes, random actions, resets in the loop and bare loop as ``thor-sim bench
env`` (:func:`envs.benchmark.run_env_benchmark` with ``clock=time.process_time``; the
bare loop timed first and last, the faster kept); every row is the best of ``--repeats``
passes. Reports microseconds per env step and the ratio to the bare loop.

Usage: python benchmarks/bench_env_cpu.py [--steps N] [--repeats R] [--predictors none,cvm]
"""

from __future__ import annotations

import argparse
import json
import time

from envs.benchmark import run_env_benchmark
from thor_sim.data.errors import DataError


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--predictors",
        default="none,cvm",
        help="comma-separated predictors (reactive people always run with cvm)",
    )
    args = parser.parse_args()
    names = tuple(p for p in args.predictors.split(",") if p)
    if args.steps < 100:
        parser.error(f"--steps must be at least 100 (as for thor-sim bench env), got {args.steps}")
    if args.repeats < 1:
        parser.error(f"--repeats must be at least 1, got {args.repeats}")
    if "cvm" not in names:
        parser.error(f"--predictors must include cvm (the reactive row's), got {args.predictors!r}")
    try:
        result = run_env_benchmark(
            n_steps=args.steps,
            seed=args.seed,
            predictors=names,
            repeats=args.repeats,
            clock=time.process_time,
        )
    except DataError as exc:  # an unknown predictor, a checkpoint or plugin that fails
        parser.error(f"--predictors: {exc}")
    us = {k: 1e6 / v for k, v in result["steps_per_s"].items()}
    print(
        json.dumps(
            {
                "cpu_us_per_step": us,
                "bare_cpu_us_per_step": 1e6 / result["bare_replay_steps_per_s"],
                "ratio_to_bare": result["ratio_to_bare"],
                "reactive_over_cvm": us["reactive"] / us["cvm"],
                "forecast_memo_hit_rate": result["forecast_memo_hit_rate"],
                "recording": result["recording"],
                "n_steps": args.steps,
                "repeats": args.repeats,
            },
            sort_keys=True,
        )
    )


if __name__ == "__main__":
    main()
