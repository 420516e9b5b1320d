"""The figures behind the ``gap_fill`` default, on a split of the built-in recordings.

For k = 1..8: the error [m] of linear interpolation over artificially removed k-step spans
inside fully tracked stretches (median, 90th percentile); the real gaps of the recordings
(count per number of missing steps) and the share of gaps (and of their missing steps) a
bound of k steps (k x dt seconds) covers; the share of person-steps between each person's
first and last tracked sample that are untracked, without filling and with the env's
default ``gap_fill``.

Usage: ``python benchmarks/bench_gap_fill.py [--split eval|train]`` (default ``eval``: the
recordings episodes replay).

Prints one JSON object: {"data", "dt", "recordings", "gap_fill", "untracked_share":
{"unfilled", "filled"}, "k": {k: {"median", "p90", "samples", "gaps_covered",
"gap_steps_covered"}}, "gap_lengths": {n: count}}.
"""

from __future__ import annotations

import argparse
import json
from collections import Counter

import numpy as np

from envs.config import EnvConfig
from thor_sim.data.builtin import BUILTIN_PREFIX, SPLITS, default_recordings
from thor_sim.data.coverage import coverage
from thor_sim.world.gap_fill import fill_gaps, gaps, interpolation_errors


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--split", choices=SPLITS, default="eval", help="built-in split")
    split = parser.parse_args().split
    recordings = default_recordings(split)
    lengths = Counter(b - a - 1 for rec in recordings for _, a, b in gaps(rec.valid))
    n_gaps, n_steps = sum(lengths.values()), sum(n * c for n, c in lengths.items())
    table = {}
    for k in range(1, 9):
        errors = np.concatenate([interpolation_errors(rec, k) for rec in recordings])
        covered = [(n, c) for n, c in lengths.items() if n <= k]
        table[k] = {
            "median": round(float(np.median(errors)), 3),
            "p90": round(float(np.percentile(errors, 90)), 3),
            "samples": int(errors.size),
            "gaps_covered": round(sum(c for _, c in covered) / n_gaps, 3),
            "gap_steps_covered": round(sum(n * c for n, c in covered) / n_steps, 3),
        }
    gap_fill = EnvConfig().gap_fill
    filled = [fill_gaps(rec, gap_fill).recording for rec in recordings]
    out = {
        "data": BUILTIN_PREFIX + split,
        "dt": round(recordings[0].dt, 6),
        "recordings": len(recordings),
        "gap_fill": gap_fill,
        "untracked_share": {
            "unfilled": round(float(coverage(recordings).missing_share or 0.0), 4),
            "filled": round(float(coverage(filled).missing_share or 0.0), 4),
        },
        "k": table,
        "gap_lengths": dict(sorted(lengths.items())),
    }
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
