"""The recipe's rollout buffer: SB3's ``RolloutBuffer`` with the same samples, fewer copies.

SB3's buffer allocates a fresh (n_steps, n_envs, D) observation array every rollout,
copies each step's observations twice into it (``np.array(obs)``, then the row), copies
the whole array once more to flatten it for the update, and gathers every minibatch
twice (numpy fancy indexing, then ``torch.tensor``). :class:`RecipeRolloutBuffer` keeps
one env-major (n_envs, n_steps, D) array for the whole run (flattening it is a view),
writes each step's observations once and gathers a minibatch with one
``torch.index_select``. The samples are SB3's value for value (the same minibatch order,
from the same ``np.random.permutation``); everything but the observations is SB3's code.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.type_aliases import RolloutBufferSamples


class RecipeRolloutBuffer(RolloutBuffer):
    """``RolloutBuffer`` for flat ``Box`` observations (the recipe's), same samples.

    Args: as SB3's ``RolloutBuffer`` (``observation_space`` must be a ``Box``).
    """

    def __init__(
        self,
        buffer_size: int,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        device: torch.device | str = "auto",
        gae_lambda: float = 1,
        gamma: float = 0.99,
        n_envs: int = 1,
    ) -> None:
        if not isinstance(observation_space, spaces.Box):
            raise ValueError(
                "RecipeRolloutBuffer needs a Box observation space (flat observations), "
                f"got {type(observation_space).__name__}"
            )
        self._store: np.ndarray | None = None  # (n_envs, buffer_size, *obs_shape)
        super().__init__(
            buffer_size,
            observation_space,
            action_space,
            device=device,
            gae_lambda=gae_lambda,
            gamma=gamma,
            n_envs=n_envs,
        )

    def reset(self) -> None:
        """SB3's reset; the observations are a (buffer_size, n_envs, ...) view of the
        run's env-major store (every row is written by :meth:`add` before it is read)."""
        super().reset()  # its zeroed observation array is allocated but never touched
        if self._store is None:
            shape = (self.n_envs, self.buffer_size, *self.obs_shape)
            self._store = np.zeros(shape, dtype=self.observation_space.dtype)
        self.observations = self._store.swapaxes(0, 1)

    def add(
        self,
        obs: np.ndarray,
        action: np.ndarray,
        reward: np.ndarray,
        episode_start: np.ndarray,
        value: torch.Tensor,
        log_prob: torch.Tensor,
    ) -> None:
        """SB3's ``add`` (Box observations), the observations copied once into the store."""
        if len(log_prob.shape) == 0:
            log_prob = log_prob.reshape(-1, 1)  # as SB3: a 0-d tensor
        action = action.reshape((self.n_envs, self.action_dim))
        self.observations[self.pos] = obs
        self.actions[self.pos] = np.array(action)
        self.rewards[self.pos] = np.array(reward)
        self.episode_starts[self.pos] = np.array(episode_start)
        self.values[self.pos] = value.clone().cpu().numpy().flatten()
        self.log_probs[self.pos] = log_prob.clone().cpu().numpy()
        self.pos += 1
        if self.pos == self.buffer_size:
            self.full = True

    def _get_samples(self, batch_inds: np.ndarray, env: Any = None) -> RolloutBufferSamples:
        """SB3's minibatch ``batch_inds``; the observations gathered by ``index_select``
        from the flattened store (a view after ``get`` flattened the buffer)."""
        index = torch.from_numpy(np.asarray(batch_inds, dtype=np.int64))
        source = torch.from_numpy(np.ascontiguousarray(self.observations))
        observations = source.index_select(0, index).to(self.device)
        data = (
            self.actions[batch_inds],
            self.values[batch_inds].flatten(),
            self.log_probs[batch_inds].flatten(),
            self.advantages[batch_inds].flatten(),
            self.returns[batch_inds].flatten(),
        )
        return RolloutBufferSamples(observations, *tuple(map(self.to_torch, data)))
