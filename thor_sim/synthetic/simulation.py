"""Vectorised crowd simulation of the synthetic warehouse at a high rate (default 20 Hz).

All runs are simulated at once: agents live in (R, P) slots (R runs, up to P helmets each,
unused slots inactive), so every per-step operation is one numpy call over all people;
only discrete events (a leg ends, a pause ends) are handled per agent in Python.

Motion model, per person and step:

- desired velocity: towards the point ``lookahead`` metres ahead on the (densely resampled)
  planner polyline (pure pursuit, so corners are rounded) at the leg's preferred speed, with
  Ornstein–Uhlenbeck speed noise and a lateral stride jitter (an OU velocity across the
  walking direction, also for group members), decelerating into pauses
  and, after a pause, speeding up gently from ``depart_speed`` at ``depart_accel``; while
  paused, towards the standing point plus a slow OU sway; group members walk abreast of the
  leader (a formation point beside it that turns with its low-passed heading, keeping their
  side), the large-object partner retraces the leader's trail at a fixed gap;
- social-force terms: anisotropic exponential repulsion from other people (with a small
  sidestep to the right), from the robot and from walls/obstacles;
- first-order relaxation to the desired velocity (time constant ``tau``) with bounded
  acceleration and speed;
- the tracked head's lateral gait sway at each person's stride frequency, added to the
  step as a position offset (the dynamics see the velocity without it);
- hard constraints after integration: overlapping people are pushed apart, people are
  pushed out of the robot and out of obstacles (clearance ≥ radius).

Tracking dropouts (occlusions) are drawn afterwards as Poisson gaps per helmet.
"""

from __future__ import annotations

import logging

import numpy as np

from thor_sim.data.model import Recording
from thor_sim.data.vocab import NO_ACTION
from thor_sim.synthetic.crowd import _clip_norm, _Crowd
from thor_sim.synthetic.scenarios import RunSpec
from thor_sim.synthetic.sim_config import SimulationConfig
from thor_sim.world.layout import Layout
from thor_sim.world.planner import Planner, PlannerConfig, sample_path

__all__ = ["SimulationConfig", "simulate_runs"]

logger = logging.getLogger(__name__)


def _robot_tracks(
    runs: list[RunSpec],
    layout: Layout,
    config: SimulationConfig,
    n_steps: int,
    rng: np.random.Generator,
) -> np.ndarray:
    """Robot positions (R, n_steps, 2) [m]: static, parked, or looping between its areas."""
    start = layout.areas_of("robot_start")
    park = layout.areas_of("robot_park")
    if not start or not park:
        raise ValueError(f"layout {layout.name!r} needs a robot_start and a robot_park area")
    a, b = start[0].center, park[0].center
    dt = 1.0 / config.rate
    robot_planner = Planner(layout, PlannerConfig(clearance=config.robot_radius + 0.05))
    there = sample_path(robot_planner.plan(a, b), config.robot_speed * dt)
    back = there[::-1]
    hold = int(round(config.robot_pause * config.rate))
    loop = np.concatenate([there, np.repeat(b[None], hold, 0), back, np.repeat(a[None], hold, 0)])
    tracks = np.empty((len(runs), n_steps, 2))
    for r, run in enumerate(runs):
        if run.robot == "moving":
            phase = int(rng.integers(len(loop)))
            idx = (phase + np.arange(n_steps)) % len(loop)
            tracks[r] = loop[idx]
        else:
            tracks[r] = a if run.robot == "static" else b
    return tracks


def simulate_runs(
    runs: list[RunSpec],
    layout: Layout,
    rng: np.random.Generator,
    config: SimulationConfig | None = None,
) -> tuple[list[Recording], dict[str, int]]:
    """Simulate every run at ``config.rate``.

    Returns:
        One raw Recording per run (times from 0 s at 1/rate, positions (P, T, 2) [m], NaN
        during tracking dropouts, per-step actions) and counters (``timeouts``: legs ended
        by their deadline; ``steps``: simulated steps).
    """
    config = config or SimulationConfig()
    if not runs:
        raise ValueError("no runs to simulate")
    dt = 1.0 / config.rate
    n_steps = int(round(max(r.duration for r in runs) * config.rate)) + 1
    crowd = _Crowd(runs, layout, config, rng)
    robot = _robot_tracks(runs, layout, config, n_steps, rng)
    hist = np.zeros((crowd.n, n_steps, 2))
    cum = np.zeros((crowd.n, n_steps))
    labels = np.full((crowd.n, n_steps), NO_ACTION, dtype=np.int64)
    hist[:, 0] = crowd.pos
    _, remaining0 = crowd.desired_velocity(1, hist, cum)
    labels[:, 0] = crowd.labels(0.0, remaining0)
    for t in range(1, n_steps):
        now = t * dt
        crowd.noise()
        v_des, remaining = crowd.desired_velocity(t, hist, cum)
        acc = (v_des - crowd.vel) / config.tau + crowd.forces(robot[:, t])
        acc = _clip_norm(acc, config.max_accel)
        vel = _clip_norm(crowd.vel + acc * dt, config.max_speed)
        old = crowd.pos
        sway = crowd.gait_sway(vel)
        step = _clip_norm(vel * dt + sway, config.max_speed * dt)
        crowd.pos = np.where(crowd.active[:, None], old + step, old)
        crowd.constrain(robot[:, t])
        crowd.vel = (crowd.pos - old - sway) / dt
        hist[:, t] = crowd.pos
        cum[:, t] = cum[:, t - 1] + np.linalg.norm(crowd.pos - old, axis=1)
        labels[:, t] = crowd.labels(now, remaining)
        crowd.events(now, remaining)
    valid = _tracking(crowd, n_steps, config, rng)
    recordings = []
    for r, run in enumerate(runs):
        steps = int(round(run.duration * config.rate)) + 1
        rows = np.arange(r * crowd.slots, r * crowd.slots + len(run.agents))
        ok = valid[rows, :steps]
        positions = np.where(ok[..., None], hist[rows, :steps], np.nan)
        recordings.append(
            Recording(
                name=run.name,
                scenario=run.scenario,
                source=f"synthetic:{run.name}",
                times=np.round(np.arange(steps) * dt, 6),
                ag_ids=tuple(a.ag_id for a in run.agents),
                agent_class=crowd.agent_class[rows].copy(),
                positions=positions,
                valid=ok,
                actions=labels[rows, :steps].copy(),
            )
        )
    logger.info(
        "simulated %d runs, %d steps at %g Hz, %d leg timeouts",
        len(runs),
        n_steps,
        config.rate,
        crowd.n_timeouts,
    )
    return recordings, {"timeouts": crowd.n_timeouts, "steps": n_steps}


def _tracking(
    crowd: _Crowd, n_steps: int, config: SimulationConfig, rng: np.random.Generator
) -> np.ndarray:
    """Tracking validity (A, n_steps): Poisson dropouts of uniform length per helmet."""
    duration = n_steps / config.rate
    n_max = int(np.ceil(config.gap_rate * duration * 3 + 10))
    starts = rng.uniform(0.0, duration, size=(crowd.n, n_max))
    lengths = rng.uniform(*config.gap_duration, size=(crowd.n, n_max))
    counts = rng.poisson(config.gap_rate * duration, size=crowd.n)
    use = np.arange(n_max)[None, :] < np.minimum(counts, n_max)[:, None]
    t = np.arange(n_steps) / config.rate
    valid = np.ones((crowd.n, n_steps), dtype=bool)
    for k in range(n_max):
        inside = (t[None, :] >= starts[:, k, None]) & (
            t[None, :] < (starts[:, k] + lengths[:, k])[:, None]
        )
        valid &= ~(inside & use[:, k, None])
    return valid & crowd.active[:, None]
