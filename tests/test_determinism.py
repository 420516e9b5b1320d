"""Same inputs => bit-identical physics, whatever the garbage collector does in between.

A ``ReplayWorld`` builds a fresh pymunk space on every reset. When the old space is freed
(by the cyclic garbage collector, at a moment that depends on the process's allocation
history, e.g. on PYTHONHASHSEED), pymunk removes its shapes and fires the ``separate``
callback of every contact still active there. Those callbacks must not touch the world's
contact counters of the NEW space, or a robot that ended the previous episode against a
wall or a person no longer takes its commanded velocity in the next one.
"""

from __future__ import annotations

import gc
import hashlib
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import build_box_room as room
from conftest import build_standing_person as still_person

from envs.warehouse_nav import WarehouseNavEnv
from thor_sim.world.replay import ReplayWorld

ROOT = Path(__file__).resolve().parents[1]
# The training test's tiny task (8 s episodes on one recording, no predictor).
ENV = {
    "time_limit": 8.0,
    "n_people": 2,
    "n_rays": 8,
    "data": "builtin:train",  # run 1 is a training run (builtin:eval holds runs 4-6)
    "recording": "THOR-Magni_SYN_SC2_R1.csv",
    "min_route_length": 4.0,
    "predictor": "none",
}


def _world_ending_in_contact(person: bool) -> ReplayWorld:
    """A world whose robot is pushing against a wall (or a still person) right now."""
    world = ReplayWorld(room(), still_person((3.0, 5.0)))
    if person:
        world.add_robot(0.3, (2.0, 5.0))
        world.set_robot_velocity((1.0, 0.0), 0.0)
    else:
        world.add_robot(0.3, (0.5, 5.0))
        world.set_robot_velocity((-1.0, 0.0), 0.0)
    world.advance(1.2)
    assert world.robot_in_contact()
    return world


@pytest.mark.parametrize("person", [False, True], ids=["wall", "person"])
def test_freeing_the_old_space_does_not_touch_the_new_episode(person: bool) -> None:
    world = _world_ending_in_contact(person)
    world.reset(0.0)
    world.add_robot(0.3, (5.0, 2.0))
    gc.collect()  # frees the previous space now: pymunk fires its pending separates
    assert not world.robot_in_contact()
    # A robot in free space takes its command at once (exact), as in a fresh world.
    world.set_robot_velocity((0.5, 0.25), 0.0)
    np.testing.assert_array_equal(world.robot_velocity(), [0.5, 0.25])
    world.advance(0.4)
    fresh = ReplayWorld(room(), still_person((3.0, 5.0)))
    fresh.add_robot(0.3, (5.0, 2.0))
    fresh.set_robot_velocity((0.5, 0.25), 0.0)
    fresh.advance(0.4)
    np.testing.assert_array_equal(world.robot_pose()[0], fresh.robot_pose()[0])
    np.testing.assert_array_equal(world.robot_velocity(), fresh.robot_velocity())


def env_rollout_digest(gc_every: int | None) -> str:
    """SHA-256 of the rewards and robot poses of two interleaved envs driving at full speed
    (episodes end against walls) for 120 steps each; ``gc_every``: force a garbage collection
    every that many steps (None: the collector is disabled throughout)."""
    h = hashlib.sha256()
    enabled = gc.isenabled()
    gc.disable()
    try:
        envs = [WarehouseNavEnv(**ENV) for _ in range(2)]
        rng = np.random.default_rng(0)
        for i, env in enumerate(envs):
            env.reset(seed=i)
        for t in range(120):
            for env in envs:
                action = np.array([1.0, rng.uniform(-0.3, 0.3)], dtype=np.float32)
                _, reward, terminated, truncated, info = env.step(action)
                h.update(np.float64(reward).tobytes())
                h.update(np.asarray(info["robot_pose"], dtype=np.float64).tobytes())
                if terminated or truncated:
                    env.reset()
            if gc_every is not None and t % gc_every == gc_every - 1:
                gc.collect()
    finally:
        if enabled:
            gc.enable()
    return h.hexdigest()


_SUBPROCESS = (
    "from test_determinism import env_rollout_digest; print(env_rollout_digest(gc_every=3))"
)


def test_env_rollouts_identical_whatever_the_gc_and_hash_seed() -> None:
    """Two envs in one process give the same trajectories with the collector off, forced
    every 5 or 3 steps, and in a fresh process with another PYTHONHASHSEED."""
    reference = env_rollout_digest(gc_every=None)
    assert env_rollout_digest(gc_every=5) == reference
    env = {**os.environ, "PYTHONHASHSEED": "3", "PYTHONPATH": f"{ROOT}{os.pathsep}{ROOT / 'tests'}"}
    done = subprocess.run(
        [sys.executable, "-c", _SUBPROCESS],
        capture_output=True,
        text=True,
        env=env,
        cwd=ROOT,
        check=True,
    )
    assert done.stdout.strip() == reference
