"""Replay speed: the full ReplayWorld loop vs a bare pymunk loop moving the same bodies.

Replays a 4-minute recording with 10 people (synthetic: smooth elliptical walks with
tracking gaps in a 19 × 8 m hall with two shelves; or ``--builtin`` for the first built-in
recording on the default layout) and prints one JSON object:

    replay_steps_per_s   env-style steps of ``advance(step)`` + ``people_state()``
    bare_steps_per_s     the same bodies moved by a bare loop (precomputed velocities,
                         add/remove on visibility changes, ``space.step``)
    ratio                replay / bare

Usage: ``.venv/bin/python benchmarks/bench_replay.py [--people N] [--builtin]``
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from thor_sim.data.model import TIME_STEP, Recording
from thor_sim.data.vocab import ACTION_INDEX
from thor_sim.world.benchmark import bare_replay_steps_per_s, replay_steps_per_s
from thor_sim.world.layout import Layout, Obstacle, Station, default_layout


def hall() -> Layout:
    """A 19 × 8 m hall with two shelves in the middle."""

    def box(x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
        return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])

    return Layout(
        name="bench_hall",
        bounds=(-9.5, -4.0, 9.5, 4.0),
        obstacles=(
            Obstacle("shelf_1", "shelf", box(-4.0, -0.6, -1.0, 0.6)),
            Obstacle("shelf_2", "shelf", box(1.0, -0.6, 4.0, 0.6)),
        ),
        stations=(Station("goal_1", "goal", np.array([8.8, 2.7])),),
    )


def synthetic_recording(n_people: int = 10, duration: float = 240.0, seed: int = 0) -> Recording:
    """People walking ellipses around the shelves at ~1 m/s, each with two tracking gaps."""
    rng = np.random.default_rng(seed)
    times = TIME_STEP * np.arange(int(round(duration / TIME_STEP)) + 1)
    a = rng.uniform(6.0, 8.5, n_people)[:, None]  # semi-axes [m]
    b = rng.uniform(1.6, 3.2, n_people)[:, None]
    omega = rng.uniform(0.7, 1.3, n_people)[:, None] / np.sqrt((a**2 + b**2) / 2)  # [rad/s]
    phase = rng.uniform(0.0, 2 * np.pi, n_people)[:, None]
    direction = rng.choice([-1.0, 1.0], n_people)[:, None]
    angle = phase + direction * omega * times[None, :]
    positions = np.stack([a * np.cos(angle), b * np.sin(angle)], axis=-1)
    valid = np.ones((n_people, len(times)), dtype=bool)
    for row in range(n_people):
        for start in rng.integers(0, len(times) - 40, size=2):
            valid[row, start : start + rng.integers(5, 40)] = False
    positions[~valid] = np.nan
    actions = np.where(valid, ACTION_INDEX["Walk"], -1)
    return Recording(
        name="bench_synthetic",
        scenario="bench",
        source="<bench_replay>",
        times=times,
        ag_ids=tuple(f"Helmet_{i + 1}" for i in range(n_people)),
        agent_class=np.full(n_people, 4),
        positions=positions,
        valid=valid,
        actions=actions,
    )


def builtin_scene() -> tuple[Recording, Layout]:
    from thor_sim.data.builtin import default_recordings

    return default_recordings()[0], default_layout()


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--people", type=int, default=10)
    parser.add_argument("--step", type=float, default=0.4, help="env step [s]")
    parser.add_argument("--physics-dt", type=float, default=0.1, help="physics substep [s]")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--builtin", action="store_true", help="use the built-in recordings")
    args = parser.parse_args(argv)
    if args.builtin:
        recording, layout = builtin_scene()
    else:
        recording, layout = synthetic_recording(args.people), hall()
    kwargs = {"step": args.step, "physics_dt": args.physics_dt, "repeats": 1}
    bare = replay = 0.0
    for _ in range(args.repeats):  # interleaved, best of each: robust to background load
        bare = max(bare, bare_replay_steps_per_s(recording, layout, **kwargs))
        replay = max(replay, replay_steps_per_s(recording, layout, **kwargs))
    result = {
        "benchmark": "replay",
        "recording": recording.name,
        "duration_s": recording.duration,
        "people": recording.n_agents,
        "mean_visible": float(recording.valid.sum(axis=0).mean()),
        "step_s": args.step,
        "physics_dt_s": args.physics_dt,
        "replay_steps_per_s": round(replay, 1),
        "bare_steps_per_s": round(bare, 1),
        "ratio": round(replay / bare, 3),
    }
    sys.stdout.write(json.dumps(result, sort_keys=True) + "\n")


if __name__ == "__main__":
    main()
