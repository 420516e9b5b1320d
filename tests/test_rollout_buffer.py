"""The recipe's rollout buffer gives SB3's samples bit for bit, with fewer copies."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from gymnasium import spaces
from stable_baselines3.common.buffers import RolloutBuffer

from agents.training.rollout_buffer import RecipeRolloutBuffer

OBS = spaces.Box(-np.inf, np.inf, shape=(7,), dtype=np.float32)
ACT = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)


def _fill(buffer: RolloutBuffer, rng: np.random.Generator, n_steps: int, n_envs: int) -> None:
    for _ in range(n_steps):
        buffer.add(
            rng.standard_normal((n_envs, 7)).astype(np.float32),
            rng.uniform(-1, 1, (n_envs, 2)).astype(np.float32),
            rng.standard_normal(n_envs).astype(np.float32),
            rng.random(n_envs) < 0.2,
            torch.as_tensor(rng.standard_normal((n_envs, 1)), dtype=torch.float32),
            torch.as_tensor(rng.standard_normal(n_envs), dtype=torch.float32),
        )
    last = torch.as_tensor(rng.standard_normal((n_envs, 1)), dtype=torch.float32)
    buffer.compute_returns_and_advantage(last_values=last, dones=rng.random(n_envs) < 0.5)


def _samples(cls: type, batch_size: int | None) -> list[list[torch.Tensor]]:
    """Minibatches of two rollouts (the second reuses the buffer) filled identically."""
    n_steps, n_envs = 6, 3
    buffer = cls(n_steps, OBS, ACT, device="cpu", gae_lambda=0.95, gamma=0.9, n_envs=n_envs)
    rng = np.random.default_rng(0)
    np.random.seed(1)  # get() draws the minibatch order from numpy's global generator
    out = []
    for _ in range(2):
        buffer.reset()
        _fill(buffer, rng, n_steps, n_envs)
        out.extend([list(batch) for batch in buffer.get(batch_size)])
    return out


@pytest.mark.parametrize("batch_size", [4, None])
def test_samples_equal_sb3s_bit_for_bit(batch_size: int | None) -> None:
    ours, theirs = _samples(RecipeRolloutBuffer, batch_size), _samples(RolloutBuffer, batch_size)
    assert len(ours) == len(theirs) == (2 * 5 if batch_size == 4 else 2)
    for mine, sb3 in zip(ours, theirs, strict=True):
        for a, b in zip(mine, sb3, strict=True):
            assert a.dtype == b.dtype and a.shape == b.shape
            assert torch.equal(a, b)


def test_observations_copied_once_into_one_store() -> None:
    buffer = RecipeRolloutBuffer(4, OBS, ACT, device="cpu", n_envs=2)
    store = buffer._store  # noqa: SLF001 - the run's one array
    obs = np.arange(14, dtype=np.float32).reshape(2, 7)
    for _ in range(4):
        buffer.add(obs, np.zeros((2, 2)), np.zeros(2), np.zeros(2), torch.zeros(2), torch.zeros(2))
    assert np.shares_memory(buffer.observations, store)
    np.testing.assert_array_equal(store[1, 3], obs[1])  # env-major: env 1, step 3
    buffer.compute_returns_and_advantage(torch.zeros(2), np.zeros(2))
    batch = next(buffer.get(8))
    assert np.shares_memory(buffer.observations, store)  # flattening was a view
    assert batch.observations.shape == (8, 7)
    buffer.reset()
    assert buffer._store is store  # noqa: SLF001 - reused by the next rollout


def test_refuses_dict_observations() -> None:
    space = spaces.Dict({"a": OBS})
    with pytest.raises(ValueError, match="needs a Box observation space .* got Dict"):
        RecipeRolloutBuffer(4, space, ACT, device="cpu")


def test_ppo_weights_equal_with_sb3s_buffer() -> None:
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env

    def weights(**kwargs: object) -> dict[str, torch.Tensor]:
        env = make_vec_env("Pendulum-v1", n_envs=2, seed=0)
        model = PPO(
            "MlpPolicy", env, n_steps=32, batch_size=16, n_epochs=2, seed=0, device="cpu", **kwargs
        )
        model.learn(total_timesteps=128)
        return model.policy.state_dict()

    ours, theirs = weights(rollout_buffer_class=RecipeRolloutBuffer), weights()
    assert ours.keys() == theirs.keys()
    for name in ours:
        assert torch.equal(ours[name], theirs[name]), name
