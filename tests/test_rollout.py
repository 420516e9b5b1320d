"""The one episode loop (envs/rollout.py): steps, hooks, step bound, reset handling."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import build_env

from envs.rollout import action_list_actor, policy_actor, rollout


def _manual(env, seed: int, actions: np.ndarray) -> tuple[float, int, dict | None]:
    """The same episode stepped by hand."""
    env.reset(seed=seed)
    total, steps, metrics = 0.0, 0, None
    for a in actions:
        _, reward, terminated, truncated, info = env.step(a)
        total += float(reward)
        steps += 1
        if terminated or truncated:
            metrics = info["episode_metrics"]
            break
    return total, steps, metrics


def test_rollout_equals_stepping_by_hand() -> None:
    actions = np.tile(np.array([[0.6, 0.1]], dtype=np.float32), (200, 1))
    total, steps, metrics = _manual(build_env(), 3, actions)
    seen: list[int] = []
    result = rollout(
        build_env(),
        action_list_actor(actions),
        seed=3,
        on_step=lambda step, *_: seen.append(step),
    )
    assert metrics is not None  # the 20 s time limit ends the episode within 200 steps
    assert (result.total_reward, result.n_steps) == (total, steps)
    assert result.metrics == metrics
    assert seen == list(range(steps))


def test_step_bound_leaves_metrics_to_the_caller() -> None:
    actions = np.zeros((5, 2), dtype=np.float32)
    result = rollout(build_env(), action_list_actor(actions), seed=0, max_steps=5)
    assert result.n_steps == 5 and result.metrics is None


def test_frames_after_reset_and_every_step() -> None:
    env = build_env()
    env.render_mode = "rgb_array"
    frames: list[np.ndarray] = []
    rollout(env, action_list_actor(np.zeros((3, 2))), seed=0, max_steps=3, on_frame=frames.append)
    assert len(frames) == 4 and frames[0].ndim == 3


def test_reset_obs_is_exclusive_with_seed() -> None:
    env = build_env()
    obs, _ = env.reset(seed=0)
    with pytest.raises(ValueError, match="not both"):
        rollout(env, action_list_actor([[0.0, 0.0]]), seed=0, reset_obs=obs)


class _Recorder:
    """A policy recording what it is called with."""

    def __init__(self) -> None:
        self.calls: list[tuple[object, bool]] = []

    def predict(self, obs, state=None, episode_start=None, deterministic=False):
        self.calls.append((state, bool(episode_start[0])))
        return np.zeros(2), len(self.calls)


def test_policy_actor_carries_state_and_marks_the_first_step() -> None:
    policy = _Recorder()
    rollout(build_env(), policy_actor(policy), seed=0, max_steps=3)
    assert policy.calls == [(None, True), (1, False), (2, False)]
