"""``bench env``'s rows timed in CPU time (``time.process_time``) instead of wall time,
in one run. Prints JSON.

On a loaded machine wall-clock rates move with the other processes, so the ratio to the
bare replay loop moves too; the CPU time of this process moves much less. Same recording,
seeded episodes, random actions, resets in the loop and bare loop as ``thor-sim bench
env`` (the bare loop timed first and last, the faster kept); every row is the best of
``--repeats`` passes. Reports microseconds per env step and the ratio to the bare loop.

Usage: python benchmarks/bench_env_cpu.py [--steps N] [--repeats R]
"""

from __future__ import annotations

import argparse
import json
import time

from envs.benchmark import busiest_recording, env_steps_per_s
from envs.config import EnvConfig
from envs.warehouse_nav import WarehouseNavEnv
from thor_sim.world.benchmark import bare_replay_steps_per_s

ROWS: dict[str, tuple[str, dict[str, str]]] = {
    "none": ("none", {}),
    "cvm": ("cvm", {}),
    "reactive": ("cvm", {"human_model": "reactive"}),
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    clock = time.process_time
    probe = WarehouseNavEnv(config=EnvConfig(predictor="none"))
    name, _ = busiest_recording(probe)
    rec = next(r for r in probe.recordings if r.name == name)
    physics_dt = probe.config.dt / probe.config.substeps

    def bare() -> float:
        rate = bare_replay_steps_per_s(
            rec, probe.layout, physics_dt=physics_dt, repeats=args.repeats, clock=clock
        )
        return 1e6 / rate

    bare_first = bare()
    us: dict[str, float] = {}
    for row, (predictor, extra) in ROWS.items():
        rate, _ = env_steps_per_s(
            predictor,
            n_steps=args.steps,
            seed=args.seed,
            config={"recording": name, **extra},
            repeats=args.repeats,
            clock=clock,
        )
        us[row] = 1e6 / rate
    bare_us = min(bare_first, bare())
    print(
        json.dumps(
            {
                "cpu_us_per_step": us,
                "bare_cpu_us_per_step": bare_us,
                "ratio_to_bare": {k: bare_us / v for k, v in us.items()},
                "reactive_over_cvm": us["reactive"] / us["cvm"],
                "recording": name,
                "n_steps": args.steps,
                "repeats": args.repeats,
            },
            sort_keys=True,
        )
    )


if __name__ == "__main__":
    main()
