"""Plain SB3 on the env: ``PPO("MultiInputPolicy", gym.make("ThorSim/WarehouseNav-v1"))``
with torch's default intra-op threads vs one thread (:mod:`agents.training.torch_threads`).

Each setting runs in its own process (torch's thread count is process-wide): one warm-up
``learn`` of ``--n-steps`` (compiles and loads the env's kernels), then ``--rounds`` timed
``learn`` calls of ``--n-steps`` each (a rollout of that many steps and one PPO update).
Reports seconds per rollout+update (median of the rounds) per setting, the ratio, and the
machine's cores. Prints one JSON object; about a minute on 2 cores.

    .venv/bin/python benchmarks/bench_plain_sb3.py [--n-steps 512] [--rounds 3]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time


def _child(threads: int | None, n_steps: int, rounds: int) -> dict[str, object]:
    """Time ``rounds`` learn calls in this process with ``threads`` (None: torch's default)."""
    import gymnasium as gym
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.logger import Logger

    import envs  # noqa: F401 - registers ThorSim/WarehouseNav-v1

    if threads is not None:
        torch.set_num_threads(threads)
    env = gym.make("ThorSim/WarehouseNav-v1")
    model = PPO("MultiInputPolicy", env, n_steps=n_steps, batch_size=64, n_epochs=1, seed=0)
    model.set_logger(Logger(folder=None, output_formats=[]))  # no /tmp/SB3-<time> folders
    model.learn(n_steps)  # warm-up
    times = []
    for _ in range(rounds):
        t0 = time.perf_counter()
        model.learn(n_steps, reset_num_timesteps=False)
        times.append(time.perf_counter() - t0)
    return {
        "torch_threads": int(torch.get_num_threads()),
        "s_per_rollout": round(statistics.median(times), 3),
        "rounds_s": [round(t, 3) for t in times],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n-steps", type=int, default=512)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--child", choices=["default", "1"], help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        threads = None if args.child == "default" else 1
        print(json.dumps(_child(threads, args.n_steps, args.rounds)))
        return
    results = {}
    for setting in ("default", "1"):
        out = subprocess.run(
            [
                sys.executable,
                __file__,
                "--child",
                setting,
                "--n-steps",
                str(args.n_steps),
                "--rounds",
                str(args.rounds),
            ],
            check=True,
            capture_output=True,
            text=True,
        )
        results[setting] = json.loads(out.stdout.strip().splitlines()[-1])
    default, one = results["default"], results["1"]
    print(
        json.dumps(
            {
                "benchmark": "plain_sb3_ppo_torch_threads",
                "cpu_count": os.cpu_count(),
                "n_steps": args.n_steps,
                "default_threads": default,
                "one_thread": one,
                "speedup_one_thread": round(
                    float(default["s_per_rollout"]) / float(one["s_per_rollout"]), 2
                ),
            }
        )
    )


if __name__ == "__main__":
    main()
