"""Env steps/s per predictor vs the bare pymunk replay loop, one run. Prints JSON.

Usage: python benchmarks/bench_env.py [--steps N]
"""

from __future__ import annotations

import argparse
import json

from envs.benchmark import run_env_benchmark


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    print(json.dumps(run_env_benchmark(n_steps=args.steps, seed=args.seed), sort_keys=True))


if __name__ == "__main__":
    main()
