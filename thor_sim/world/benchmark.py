"""Speed of the replay physics: the full :class:`ReplayWorld` loop and a bare pymunk loop.

The bare loop is the yardstick of ``thor-sim bench env`` (env steps/s are reported as a
ratio to it) and ``benchmarks/bench_replay.py``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np

from thor_sim.data.model import Recording
from thor_sim.world.index import recording_index
from thor_sim.world.layout import Layout
from thor_sim.world.replay import ReplayWorld
from thor_sim.world.space import person_body, static_parts, static_space


def replay_steps_per_s(
    recording: Recording,
    layout: Layout,
    *,
    step: float = 0.4,
    physics_dt: float = 0.1,
    person_radius: float = 0.27,
    repeats: int = 3,
) -> float:
    """Env-style steps/s of the full replay loop: ``advance(step)`` + ``people_state()``
    over the whole recording (best of ``repeats``)."""
    world = ReplayWorld(layout, recording, physics_dt=physics_dt, person_radius=person_radius)
    n_steps = int((recording.times[-1] - recording.times[0]) / step + 1e-9)
    best = math.inf
    for _ in range(repeats):
        world.reset(float(recording.times[0]))
        start = time.perf_counter()
        for _ in range(n_steps):
            world.advance(step)
            world.people_state()
        best = min(best, time.perf_counter() - start)
    return n_steps / best


def bare_replay_steps_per_s(
    recording: Recording,
    layout: Layout,
    *,
    step: float = 0.4,
    physics_dt: float = 0.1,
    person_radius: float = 0.27,
    repeats: int = 3,
    clock: Callable[[], float] = time.perf_counter,
) -> float:
    """Steps/s of a bare pymunk loop moving the same kinematic bodies (best of ``repeats``;
    ``clock`` [s]: wall time, or e.g. ``time.process_time`` for CPU time).

    Everything is precomputed as Python lists: per substep, the rows to add/remove and
    every present body's velocity; the timed loop only adds/removes bodies, sets
    velocities and calls ``space.step``. The space holds the same static shapes as
    :class:`ReplayWorld`.
    """
    n_steps = int((recording.times[-1] - recording.times[0]) / step + 1e-9)
    n_sub = max(1, math.ceil(step / physics_dt - 1e-9))
    h = step / n_sub
    t0 = float(recording.times[0])
    sub_times = t0 + h * np.arange(n_steps * n_sub + 1)
    index = recording_index(recording)
    positions, valid, _ = index.interpolate(np.arange(recording.n_agents), sub_times)
    with np.errstate(invalid="ignore"):
        vel = np.nan_to_num(np.diff(positions, axis=1) / h, nan=0.0)  # (P, S, 2)
    plan: list[tuple[list[int], list[int], list[tuple[int, tuple[float, float]]]]] = []
    vel_py = vel.transpose(1, 0, 2).tolist()
    pos_py = positions.transpose(1, 0, 2).tolist()
    for s in range(n_steps * n_sub):
        before, after = valid[:, s], valid[:, s + 1]
        present = np.flatnonzero(before).tolist()
        plan.append(
            (
                np.flatnonzero(before & ~after).tolist(),
                np.flatnonzero(after & ~before).tolist(),
                [(r, tuple(vel_py[s][r])) for r in present],
            )
        )
    parts = static_parts(layout)
    best = math.inf
    for _ in range(repeats):
        space = static_space(parts)
        people = [person_body(person_radius) for _ in range(recording.n_agents)]
        for row in np.flatnonzero(valid[:, 0]).tolist():
            body, shape = people[row]
            body.position = tuple(pos_py[0][row])
            space.add(body, shape)
        start = clock()
        for s, (leaving, entering, moves) in enumerate(plan):
            for row, v in moves:
                people[row][0].velocity = v
            space.step(h)
            for row in leaving:
                space.remove(*people[row])
            for row in entering:
                body, shape = people[row]
                body.position = tuple(pos_py[s + 1][row])
                space.add(body, shape)
        best = min(best, clock() - start)
    return n_steps / best
