"""A stable-baselines3 features extractor that treats the observed people as a set.

:class:`PeopleSetExtractor` reads the *flattened* ``ThorSim/WarehouseNav-v1``
observation (the layout of :func:`agents.protocol.flatten_observation` in the given
key order) and splits it back into its entries with
:class:`envs.observation.ObservationSchema`:

- every per-person entry (:data:`envs.observation.PER_PERSON_SHAPES`: state, class and
  action one-hots, forecast, forecast mask and forecast action probabilities) goes
  through ONE shared per-person MLP, so slot k is treated like any other slot;
- the person embeddings are pooled with masked attention (scores from the person and
  robot embeddings, softmax over present people only) and a masked max, so the output
  is invariant to the order of the people and unaffected by absent slots
  (``people_mask == 0``);
- every other entry (``robot``, ``ranges`` and any entry the schema adds, except those
  in ``ignore``) goes through a robot/goal/range MLP.

Inputs are scaled by ``1 / min(bound, input_scale)`` per value (bounds from the
observation space), so metres and one-hots have comparable ranges without running
statistics. Usable from plain SB3 code::

    from agents.models.extractor import PeopleSetExtractor, extractor_kwargs
    PPO("MlpPolicy", venv, policy_kwargs=dict(
        features_extractor_class=PeopleSetExtractor,
        features_extractor_kwargs=extractor_kwargs(n_people=8, n_rays=16),
        net_arch=[64, 64]))
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any, Final

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn
from torch.nn import functional as F

from envs.observation import ADDITIVE_ENTRIES, PER_PERSON_SHAPES, ObservationSchema

MASK_ENTRY: Final[str] = "people_mask"
SPARSE_ENTRY: Final[str] = "forecast_action_probs"
"""All zeros when the predictor forecasts no actions (``cvm``, ``none``): 168 of the 219
features of a person, skipped by the first layer whenever the whole batch has none."""
DEFAULT_IGNORE: Final[tuple[str, ...]] = ("pose",)
"""Entries left out by default: ``pose`` is world-frame (x, y, heading); the policy sees
the goal and people in the robot frame, which generalises across the lab."""


def extractor_kwargs(
    n_people: int,
    n_rays: int,
    *,
    keys: Sequence[str] | None = None,
    person_dim: int = 64,
    robot_dim: int = 64,
    input_scale: float = 5.0,
    ignore: Sequence[str] = DEFAULT_IGNORE,
    extra_entries: Mapping[str, int] | None = None,
) -> dict[str, Any]:
    """Plain-JSON ``features_extractor_kwargs`` (``keys`` default: the sorted entry names,
    the order of gymnasium's ``Dict`` space and of ``FlattenObservation``; entries beyond
    the schema, e.g. ``{"reference": 2}``, go to the robot branch)."""
    extra = {str(k): int(v) for k, v in (extra_entries or {}).items()}
    schema = ObservationSchema(n_people, n_rays, 1.0).entries()
    names = sorted([*schema, *extra]) if keys is None else keys
    out = {
        "n_people": int(n_people),
        "n_rays": int(n_rays),
        "keys": [str(k) for k in names],
        "person_dim": int(person_dim),
        "robot_dim": int(robot_dim),
        "input_scale": float(input_scale),
        "ignore": [str(k) for k in ignore],
    }
    if extra:
        out["extra_entries"] = extra
    return out


def _mlp(d_in: int, d_out: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(d_in, d_out), nn.ReLU(), nn.Linear(d_out, d_out), nn.ReLU())


def _mlp_apply(mlp: nn.Sequential, x: torch.Tensor) -> torch.Tensor:
    """``mlp(x)`` for an :func:`_mlp` (Linear, ReLU, Linear, ReLU) without module calls."""
    first, second = mlp[0], mlp[2]
    return F.relu(
        F.linear(F.relu(F.linear(x, first.weight, first.bias)), second.weight, second.bias)
    )


class PeopleSetExtractor(BaseFeaturesExtractor):
    """Flat observation (B, D) → features (B, robot_dim + 2 * person_dim).

    Args:
        observation_space: the flat Box (D,) of the observation in ``keys`` order.
        n_people, n_rays: the env's K and R (``EnvConfig.n_people`` / ``n_rays``).
        keys: entry order of the flat vector (every entry of the schema, once).
        person_dim: width of the per-person encoder and of each pooled vector.
        robot_dim: width of the robot/goal/range branch.
        input_scale: values are divided by ``min(bound, input_scale)``.
        ignore: non-person entries left out of the robot branch.
        extra_entries: entries beyond the schema (name → size), e.g. the ``reference``
            action of :class:`agents.models.planner_entry.ReferenceActionWrapper`; robot branch.
    """

    def __init__(
        self,
        observation_space: spaces.Box,
        n_people: int,
        n_rays: int,
        keys: Sequence[str],
        person_dim: int = 64,
        robot_dim: int = 64,
        input_scale: float = 5.0,
        ignore: Sequence[str] = DEFAULT_IGNORE,
        extra_entries: Mapping[str, int] | None = None,
    ) -> None:
        schema = ObservationSchema(int(n_people), int(n_rays), 1.0).entries()
        entries = {name: math.prod(shape) for name, (_, _, shape) in schema.items()}
        for name, size in (extra_entries or {}).items():
            if name in entries or isinstance(size, bool) or not isinstance(size, int) or size < 1:
                raise ValueError(
                    f"extra_entries must map new entry names to sizes >= 1, got {name!r}: {size!r}"
                )
            entries[str(name)] = size
        keys = [str(k) for k in keys]
        # A policy trained before an additive entry existed reads the entries it had.
        needed = sorted(set(entries) - (set(ADDITIVE_ENTRIES) - set(keys)))
        if sorted(keys) != needed or len(set(keys)) != len(keys):
            raise ValueError(
                f"keys {keys} must name every observation entry {sorted(entries)} once"
            )
        sizes = {name: entries[name] for name in keys}
        total = sum(sizes.values())
        if observation_space.shape != (total,):
            raise ValueError(
                f"observation space shape {observation_space.shape} does not match "
                f"n_people={n_people}, n_rays={n_rays} ({total} values)"
            )
        super().__init__(observation_space, features_dim=robot_dim + 2 * person_dim)
        self.n_people = int(n_people)
        high = np.asarray(observation_space.high, dtype=np.float64)
        scale = 1.0 / np.minimum(np.where(np.isfinite(high), high, input_scale), input_scale)
        offsets, start = {}, 0
        for name in keys:
            offsets[name] = (start, start + sizes[name])
            start += sizes[name]
        person = [n for n in keys if n in PER_PERSON_SHAPES]
        robot = [n for n in keys if n not in PER_PERSON_SHAPES and n not in set(ignore)]
        if MASK_ENTRY not in person:
            raise ValueError(f"the observation has no {MASK_ENTRY!r} entry")
        # Index tensors: person features (K, P) gathered from the flat vector, robot (Rb,).
        k = self.n_people
        per = [
            np.arange(offsets[n][0], offsets[n][1]).reshape(k, -1)
            for n in person  # entry (K, *shape) flattened C-order: row i = person i
        ]
        person_index = np.concatenate(per, axis=1)
        robot_index = np.concatenate([np.arange(*offsets[n]) for n in robot])
        mask_at = offsets[MASK_ENTRY][0]
        # Derived from the kwargs, so not part of the state dict (persistent=False).
        buffers = {
            "person_index": torch.as_tensor(person_index, dtype=torch.long),
            "person_flat": torch.as_tensor(person_index.reshape(-1), dtype=torch.long),
            "robot_index": torch.as_tensor(robot_index, dtype=torch.long),
            "person_scale": torch.as_tensor(scale[person_index], dtype=torch.float32),
            "robot_scale": torch.as_tensor(scale[robot_index], dtype=torch.float32),
        }
        for name, value in buffers.items():
            self.register_buffer(name, value, persistent=False)
        self.mask_slice = (mask_at, mask_at + k)
        # Every person's features share their entries' bounds, so the scale can multiply
        # the first layer's (H, P) weight instead of the (B, K, P) input.
        rows = scale[person_index]
        self.scale_in_weight = bool((rows == rows[0]).all())
        # The person columns left when the batch has no action forecasts (zeros add
        # nothing to the first layer's output, nor to its weight's gradient).
        sparse = np.zeros(person_index.shape[1], dtype=bool)
        at = 0
        for n, cols in zip(person, per, strict=True):
            sparse[at : at + cols.shape[1]] = n == SPARSE_ENTRY
            at += cols.shape[1]
        kept = np.flatnonzero(~sparse)
        self.sparse_slice = offsets[SPARSE_ENTRY] if sparse.any() and kept.size else None
        for name, value in {
            "kept_cols": torch.as_tensor(kept, dtype=torch.long),
            "person_flat_kept": torch.as_tensor(person_index[:, kept].reshape(-1)),
            "person_scale_kept": torch.as_tensor(scale[person_index[:, kept]], dtype=torch.float32),
        }.items():
            self.register_buffer(name, value, persistent=False)
        self.person_encoder = _mlp(person_index.shape[1], person_dim)
        self.robot_encoder = _mlp(len(robot_index), robot_dim)
        self.score = nn.Sequential(
            nn.Linear(person_dim + robot_dim, person_dim), nn.Tanh(), nn.Linear(person_dim, 1)
        )

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        """(B, D) → (B, features_dim).

        Written for speed (PPO calls it per step on a small batch and on every minibatch
        of the update), with the outputs and gradients of the direct formulation
        (:meth:`reference_forward`, kept for the equivalence tests): ``index_select``
        gathers, the modules' weights applied without module calls, the input scale applied to
        the person encoder's first weight, the action-forecast columns left out of that
        layer when the batch has none (:data:`SPARSE_ENTRY`), the score layer split
        into its person and robot halves (the robot half once per observation, not per
        person), one fill for every absent score, and the max pool reading the masked
        embeddings directly (they are >= 0 after the final ReLU, absent ones exactly 0).
        """
        b, k = observations.shape[0], self.n_people
        first, second = self.person_encoder[0], self.person_encoder[2]
        weight, scale, index = first.weight, self.person_scale, self.person_flat
        sparse = self.sparse_slice
        if sparse is not None and not bool(observations[:, sparse[0] : sparse[1]].any()):
            weight = weight.index_select(1, self.kept_cols)
            scale, index = self.person_scale_kept, self.person_flat_kept
        people = observations.index_select(1, index).view(b, k, -1)  # (B, K, P)
        robot = _mlp_apply(
            self.robot_encoder, observations.index_select(1, self.robot_index) * self.robot_scale
        )
        present = observations[:, self.mask_slice[0] : self.mask_slice[1]] > 0.5  # (B, K)
        if self.scale_in_weight:
            z = F.linear(people, weight * scale[0], first.bias)
        else:
            z = F.linear(people * scale, weight, first.bias)
        h = F.relu(F.linear(F.relu(z), second.weight, second.bias))
        h = h * present.unsqueeze(-1)  # (B, K, H)
        hidden, out = self.score[0], self.score[2]
        d = h.shape[-1]
        z = F.linear(h, hidden.weight[:, :d])  # the person half of score([h, robot])
        z = z + F.linear(robot, hidden.weight[:, d:], hidden.bias).unsqueeze(1)
        scores = F.linear(torch.tanh(z), out.weight, out.bias).squeeze(-1)  # (B, K)
        # Absent scores get the lowest finite value: exp(.) == 0 beside anyone present,
        # and uniform weights over (all-zero) embeddings when nobody is.
        scores = scores.masked_fill(~present, torch.finfo(scores.dtype).min)
        weights = torch.softmax(scores, dim=1)
        attended = (weights.unsqueeze(-1) * h).sum(dim=1)  # (B, H); bmm is slower backwards
        pooled = h.amax(dim=1)  # absent rows are 0 <= every present one; nobody → 0
        return torch.cat([robot, attended, pooled], dim=1)

    def reference_forward(self, observations: torch.Tensor) -> torch.Tensor:
        """The direct formulation of :meth:`forward` (same outputs and gradients)."""
        robot = self.robot_encoder(observations[:, self.robot_index] * self.robot_scale)
        people = observations[:, self.person_index] * self.person_scale  # (B, K, P)
        present = observations[:, self.mask_slice[0] : self.mask_slice[1]] > 0.5  # (B, K)
        h = self.person_encoder(people)  # (B, K, H)
        # Absent slots are zeroed before scoring so nothing of theirs reaches the output.
        h = h * present.unsqueeze(-1)
        r = robot.unsqueeze(1).expand(-1, h.shape[1], -1)
        scores = self.score(torch.cat([h, r], dim=-1)).squeeze(-1)  # (B, K)
        scores = scores.masked_fill(~present, float("-inf"))
        anyone = present.any(dim=1, keepdim=True)  # (B, 1)
        weights = torch.softmax(torch.where(anyone, scores, torch.zeros_like(scores)), dim=1)
        weights = torch.where(present, weights, torch.zeros_like(weights))
        attended = (weights.unsqueeze(-1) * h).sum(dim=1)  # (B, H)
        neg = torch.finfo(h.dtype).min
        pooled = h.masked_fill(~present.unsqueeze(-1), neg).max(dim=1).values
        pooled = torch.where(anyone, pooled, torch.zeros_like(pooled))
        return torch.cat([robot, attended, pooled], dim=1)


def default_policy_kwargs(
    n_people: int, n_rays: int, *, keys: Sequence[str] | None = None
) -> dict[str, Any]:
    """The training recipe's ``policy_kwargs``: the set extractor and [64, 64] heads."""
    return {
        "features_extractor_class": PeopleSetExtractor,
        "features_extractor_kwargs": extractor_kwargs(n_people, n_rays, keys=keys),
        "net_arch": [64, 64],
    }
