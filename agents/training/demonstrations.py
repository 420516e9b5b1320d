"""Demonstrations: a scripted expert's actions on the observations a learned policy sees.

:func:`collect_demonstrations` runs ``n_envs`` independent envs (env ``i``'s first episode
resets with ``seed + i``, later ones continue its random stream, as training envs do),
one expert instance per env, until each has at least ``steps / n_envs`` steps (its last
episode runs to its end, so every episode is whole). Per step it records the flattened
observation (D,) in the training key order, the expert's normalised action (2,) and the
discounted return from that step to the episode's end (reward units; 0 after the last
step, also at a time limit).

With ``learner`` (a trained-policy directory) the *learner* drives (deterministic
actions) while the expert only labels each observation: DAgger's aggregation step (Ross
et al., 2011), which shows the expert the states the learner's own mistakes lead to. The
returns are then the learner's. Envs are independent, so the result does not depend on
``workers``.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from envs.config import EnvConfig

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class Demonstrations:
    """Labelled steps of whole episodes, episode after episode.

    Attributes:
        observations: (N, D) float32 flattened observations (the training key order).
        actions: (N, 2) float32 the expert's normalised actions.
        returns: (N,) float32 discounted return from each step [reward units] (of the
            policy that drove).
        episode: (N,) int episode index (0..n_episodes-1) of each step.
        n_episodes, n_collisions, n_successes: episodes and their outcomes.
        wall_time: [s] of the collection.
    """

    observations: np.ndarray
    actions: np.ndarray
    returns: np.ndarray
    episode: np.ndarray
    n_episodes: int
    n_collisions: int
    n_successes: int
    wall_time: float

    def __len__(self) -> int:
        return len(self.actions)

    def summary(self) -> dict[str, Any]:
        """Steps, episodes, outcome rates and wall time [s], JSON-able."""
        n = max(1, self.n_episodes)
        return {
            "steps": len(self),
            "episodes": self.n_episodes,
            "collision_rate": self.n_collisions / n,
            "success_rate": self.n_successes / n,
            "wall_time_s": self.wall_time,
        }


def concat(parts: Sequence[Demonstrations]) -> Demonstrations:
    """One set of all ``parts`` in order (episode indices renumbered)."""
    offsets = np.cumsum([0] + [p.n_episodes for p in parts])
    return Demonstrations(
        observations=np.concatenate([p.observations for p in parts]),
        actions=np.concatenate([p.actions for p in parts]),
        returns=np.concatenate([p.returns for p in parts]),
        episode=np.concatenate([p.episode + o for p, o in zip(parts, offsets, strict=False)]),
        n_episodes=int(offsets[-1]),
        n_collisions=sum(p.n_collisions for p in parts),
        n_successes=sum(p.n_successes for p in parts),
        wall_time=sum(p.wall_time for p in parts),
    )


def discounted(rewards: Sequence[float], gamma: float) -> np.ndarray:
    """(T,) discounted returns of one episode's rewards (0 after its last step)."""
    out = np.empty(len(rewards), dtype=np.float64)
    acc = 0.0
    for t in range(len(rewards) - 1, -1, -1):
        acc = rewards[t] + gamma * acc
        out[t] = acc
    return out


def _collect_env(
    config: EnvConfig,
    keys: tuple[str, ...],
    expert: str,
    seed: int,
    quota: int,
    gamma: float,
    learner: str | None,
) -> dict[str, Any]:
    """One env's episodes from ``seed`` until >= ``quota`` steps."""
    from agents.episodes import make_env
    from agents.protocol import flatten_observation
    from agents.registry import get_policy
    from agents.training.vec import unseeded_reset

    env = make_env(config)
    policy = get_policy(expert, env_config=config)
    driver = None if learner is None else get_policy(learner, env_config=config)
    rows: dict[str, list[np.ndarray]] = {"observations": [], "actions": [], "returns": []}
    collisions = successes = steps = 0
    try:
        obs, _ = env.reset(seed=seed)
        while steps < quota:
            ep_obs, ep_act, ep_rew = [], [], []
            done, start = False, True
            metrics: dict[str, Any] = {}
            while not done:
                label, _ = policy.predict(obs, episode_start=np.array([start]), deterministic=True)
                label = np.asarray(label, dtype=np.float32).reshape(2)
                action = label
                if driver is not None:
                    action = np.asarray(driver.predict(obs, deterministic=True)[0], np.float32)
                ep_obs.append(flatten_observation(obs, keys))
                ep_act.append(label)
                obs, reward, terminated, truncated, info = env.step(action.reshape(2))
                ep_rew.append(float(reward))
                steps += 1
                start, done = False, bool(terminated or truncated)
                metrics = info.get("episode_metrics", {}) if done else metrics
            rows["observations"].append(np.stack(ep_obs))
            rows["actions"].append(np.stack(ep_act))
            rows["returns"].append(discounted(ep_rew, gamma))
            collisions += bool(metrics.get("collision", False))
            successes += bool(metrics.get("success", False))
            obs = unseeded_reset(env, "demonstration env")[0]
    finally:
        env.close()
    return {**rows, "collisions": collisions, "successes": successes}


def collect_demonstrations(
    env_config: EnvConfig,
    keys: Sequence[str],
    *,
    expert: str,
    steps: int,
    n_envs: int,
    seed: int,
    gamma: float,
    workers: int = 1,
    learner: Path | None = None,
) -> Demonstrations:
    """See the module docstring. ``env_config.predictor`` must be a name or path (each
    worker builds its own); ``learner``: a trained-policy directory that drives."""
    if not isinstance(env_config.predictor, str):
        raise ValueError(
            "demonstrations need the predictor as a registry name or checkpoint path, got "
            f"{type(env_config.predictor).__name__}"
        )
    if not 1 <= n_envs <= steps:
        raise ValueError(f"need 1 <= n_envs <= steps, got n_envs={n_envs}, steps={steps}")
    quotas = np.diff(np.linspace(0, steps, n_envs + 1).round().astype(int))
    drive = None if learner is None else str(learner)
    jobs = [
        (env_config, tuple(keys), expert, seed + i, int(q), gamma, drive)
        for i, q in enumerate(quotas)
    ]
    t0 = time.perf_counter()
    workers = min(workers, n_envs)
    if workers == 1:
        parts = [_collect_env(*job) for job in jobs]
    else:
        import multiprocessing as mp

        with ProcessPoolExecutor(workers, mp_context=mp.get_context("forkserver")) as pool:
            parts = list(pool.map(_collect_env, *zip(*jobs, strict=True)))
    episodes = [
        (o, a, r)
        for p in parts
        for o, a, r in zip(p["observations"], p["actions"], p["returns"], strict=True)
    ]
    demos = Demonstrations(
        observations=np.concatenate([e[0] for e in episodes]).astype(np.float32),
        actions=np.concatenate([e[1] for e in episodes]).astype(np.float32),
        returns=np.concatenate([e[2] for e in episodes]).astype(np.float32),
        episode=np.concatenate([np.full(len(e[2]), i) for i, e in enumerate(episodes)]),
        n_episodes=len(episodes),
        n_collisions=sum(p["collisions"] for p in parts),
        n_successes=sum(p["successes"] for p in parts),
        wall_time=time.perf_counter() - t0,
    )
    s = demos.summary()
    logger.info(
        "%s labels, %s driving: %d steps of %d episodes (collision %.2f, success %.2f) in %.1f s",
        expert,
        drive or "expert",
        s["steps"],
        s["episodes"],
        s["collision_rate"],
        s["success_rate"],
        s["wall_time_s"],
    )
    return demos
