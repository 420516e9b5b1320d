"""A residual action parameterisation: the policy's mean action is a goal-seeking
command computed from the observation plus a learned correction.

:class:`GoalPriorPolicy` is SB3's ``ActorCriticPolicy`` whose Gaussian mean is
``prior(obs) + action_net(latent)``, where ``prior`` is the ``goal-seeker``'s command
(:func:`agents.protocol.goal_command`) on the goal vector of the observation's
``robot`` entry. SB3 initialises ``action_net`` with gain 0.01, so an untrained policy
drives like the goal-seeker (plus exploration noise) and PPO learns the corrections
around people instead of learning to reach a goal from random actions. Usable from plain
SB3 code (the prior's settings are plain JSON in ``prior_kwargs``)::

    from agents.models.prior_policy import GoalPriorPolicy, goal_prior_kwargs
    PPO(GoalPriorPolicy, venv, policy_kwargs=dict(
        features_extractor_class=PeopleSetExtractor,
        features_extractor_kwargs=extractor_kwargs(8, 16),
        prior_kwargs=goal_prior_kwargs(EnvConfig(), keys), log_std_init=-1.0,
        net_arch=[64, 64]))

The safe loader knows the class by name (``agents.policy_files.allowlist``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any, Final

import torch
from stable_baselines3.common.distributions import DiagGaussianDistribution, Distribution
from stable_baselines3.common.policies import ActorCriticPolicy
from torch import nn
from torch.nn import functional as F

from envs.config import ROBOT_MODELS, EnvConfig
from envs.observation import ObservationSchema

GOAL_TURN_GAIN: Final[float] = 2.0  # [1/s] the goal-seeker's turn gain
GOAL_SLOWDOWN: Final[float] = 0.8  # [m] the goal-seeker's slow-down distance
ROBOT_ENTRY: Final[str] = "robot"


def goal_prior_kwargs(
    env: EnvConfig,
    keys: Sequence[str] | None = None,
    *,
    turn_gain: float = GOAL_TURN_GAIN,
    slowdown_distance: float = GOAL_SLOWDOWN,
) -> dict[str, Any]:
    """Plain-JSON ``prior_kwargs`` of :class:`GoalPriorPolicy` for the flat observation in
    ``keys`` order (default: the sorted entry names, as ``FlattenObservation`` orders)."""
    entries = ObservationSchema(env.n_people, env.n_rays, env.ray_range).entries()
    names = sorted(entries) if keys is None else [str(k) for k in keys]
    if sorted(names) != sorted(entries):
        raise ValueError(f"keys {names} must name every observation entry {sorted(entries)}")
    offset = 0
    for name in names:
        if name == ROBOT_ENTRY:
            break
        offset += math.prod(entries[name][2])
    return {
        "goal_index": int(offset),  # robot[0:2] = goal (x, y) in the robot frame [m]
        "robot_model": str(env.robot_model),
        "turn_scale": float(turn_gain / env.max_turn_rate),  # normalised turn per rad
        "slowdown_distance": float(slowdown_distance),
    }


PRIOR_KEYS: Final[tuple[str, ...]] = (
    "goal_index",
    "robot_model",
    "turn_scale",
    "slowdown_distance",
)


def check_keys_and_index(
    prior: Mapping[str, Any], keys: Sequence[str], index_key: str, what: str, obs_dim: int
) -> None:
    """Refuse ``prior`` unless its keys are exactly ``keys`` and ``prior[index_key]`` is
    an integer index of 2 values (``what``) inside the (obs_dim,) observation."""
    if set(prior) != set(keys):
        raise ValueError(
            f"prior_kwargs must have exactly the keys {list(keys)}, got {sorted(prior)}"
        )
    index = prior[index_key]
    if isinstance(index, bool) or not isinstance(index, int) or not 0 <= index <= obs_dim - 2:
        raise ValueError(
            f"prior_kwargs.{index_key} must be an integer in [0, {obs_dim - 2}] ({what} "
            f"inside the {obs_dim}-wide observation), got {index!r}"
        )


def check_prior_kwargs(prior: Mapping[str, Any], obs_dim: int) -> None:
    """Refuse ``prior_kwargs`` (e.g. read from a policy zip) that :func:`goal_prior` would
    misread: missing or unknown keys, a goal index outside the (obs_dim,) observation,
    an unknown robot model, a non-finite or non-positive turn scale, a negative or
    non-finite slow-down distance."""
    check_keys_and_index(prior, PRIOR_KEYS, "goal_index", "the goal (x, y)", obs_dim)
    if prior["robot_model"] not in ROBOT_MODELS:
        raise ValueError(
            f"prior_kwargs.robot_model must be one of {list(ROBOT_MODELS)}, "
            f"got {prior['robot_model']!r}"
        )
    for name, low_ok in (("turn_scale", False), ("slowdown_distance", True)):
        v = prior[name]
        bad = isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v)
        if bad or v < 0 or (v == 0 and not low_ok):
            expected = "a finite number >= 0" if low_ok else "a finite number > 0"
            raise ValueError(f"prior_kwargs.{name} must be {expected}, got {v!r}")


def goal_prior(obs: torch.Tensor, prior: Mapping[str, Any]) -> torch.Tensor:
    """(B, D) flat observations → (B, 2) goal-seeking normalised actions (the torch
    twin of :func:`agents.protocol.goal_command`)."""
    i = int(prior["goal_index"])
    gx, gy = obs[:, i], obs[:, i + 1]
    distance = torch.hypot(gx, gy)
    slow = float(prior["slowdown_distance"])
    scale = (distance / slow).clamp(max=1.0) if slow > 0 else torch.ones_like(distance)
    if prior["robot_model"] == "holonomic":
        unit = torch.stack([gx, gy], dim=1) / distance.clamp(min=1e-9).unsqueeze(1)
        return unit * scale.unsqueeze(1)
    bearing = torch.atan2(gy, gx)
    turn = (float(prior["turn_scale"]) * bearing).clamp(-1.0, 1.0)
    speed = torch.cos(bearing).clamp(min=0.0) * scale
    near = distance <= 1e-9
    out = torch.stack([speed, turn], dim=1)
    return torch.where(near.unsqueeze(1), torch.zeros_like(out), out)


_LOG_SQRT_2PI: Final[float] = math.log(math.sqrt(2 * math.pi))
"""The constant of ``torch.distributions.Normal.log_prob``, computed as it computes it."""


def _sequential(layers: nn.Sequential, x: torch.Tensor) -> torch.Tensor:
    """``layers(x)`` with Linear and Tanh applied as functions (other modules called)."""
    for layer in layers:
        if type(layer) is nn.Linear:
            x = F.linear(x, layer.weight, layer.bias)
        elif type(layer) is nn.Tanh:
            x = torch.tanh(x)
        else:
            x = layer(x)
    return x


class GoalPriorPolicy(ActorCriticPolicy):
    """``ActorCriticPolicy`` with mean action ``goal_prior(obs) + action_net(latent)``.

    Args:
        prior_kwargs: :func:`goal_prior_kwargs` (plain JSON).
        *args, **kwargs: as ``ActorCriticPolicy`` (flat Box observations, a 2-D Box
            action space, Gaussian actions without gSDE).
    """

    def __init__(self, *args: Any, prior_kwargs: Mapping[str, Any], **kwargs: Any) -> None:
        if kwargs.get("use_sde"):
            raise ValueError("GoalPriorPolicy needs Gaussian actions (use_sde false)")
        self.prior_kwargs = dict(prior_kwargs)
        super().__init__(*args, **kwargs)
        if not isinstance(self.action_dist, DiagGaussianDistribution):
            raise ValueError("GoalPriorPolicy needs a continuous (Box) action space")
        self.check_prior(int(math.prod(self.observation_space.shape)))

    def check_prior(self, obs_dim: int) -> None:
        """Refuse ``prior_kwargs`` this class would misread (:func:`check_prior_kwargs`)."""
        check_prior_kwargs(self.prior_kwargs, obs_dim)

    def prior(self, obs: torch.Tensor) -> torch.Tensor:
        """(B, D) flat observations → (B, 2) prior mean actions."""
        return goal_prior(obs, self.prior_kwargs)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        return {**super()._get_constructor_parameters(), "prior_kwargs": self.prior_kwargs}

    def _latents(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        features = self.extract_features(obs)
        if self.share_features_extractor:
            return self.mlp_extractor(features)
        pi_features, vf_features = features
        return (
            self.mlp_extractor.forward_actor(pi_features),
            self.mlp_extractor.forward_critic(vf_features),
        )

    def _dist(self, obs: torch.Tensor, latent_pi: torch.Tensor) -> Distribution:
        mean = self.action_net(latent_pi) + self.prior(obs.float())
        return self.action_dist.proba_distribution(mean, self.log_std)

    def forward(
        self, obs: torch.Tensor, deterministic: bool = False
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Actions (B, 2), values (B, 1) and log-probabilities (B,) of (B, D) observations.

        With a shared extractor (SB3's default) it runs the modules' operations directly
        (:func:`_sequential`, the Gaussian sample and log-density written out as
        ``torch.distributions.Normal`` computes them): PPO calls it once per env step, and
        the module and distribution objects cost as much as the arithmetic there. Same
        outputs and random draws as the module path, bit for bit (tested).
        """
        obs = self.obs_to_tensor_checked(obs)
        if not self.share_features_extractor:
            return self._module_forward(obs, deterministic)
        features = self.features_extractor(obs.float())
        latent_vf = _sequential(self.mlp_extractor.value_net, features)
        actions, mean, std = self._fast_actions(obs, features, deterministic)
        log_prob = (-((actions - mean) ** 2) / (2 * std**2) - std.log() - _LOG_SQRT_2PI).sum(dim=1)
        values = F.linear(latent_vf, self.value_net.weight, self.value_net.bias)
        return actions.reshape((-1, *self.action_space.shape)), values, log_prob  # type: ignore[misc]

    def _predict(self, observation: torch.Tensor, deterministic: bool = False) -> torch.Tensor:
        """SB3 ``predict``'s actions: :meth:`forward`'s, without the value and log-density."""
        obs = self.obs_to_tensor_checked(observation)
        if not self.share_features_extractor:
            return super()._predict(obs, deterministic)
        return self._fast_actions(obs, self.features_extractor(obs.float()), deterministic)[0]

    def _fast_actions(
        self, obs: torch.Tensor, features: torch.Tensor, deterministic: bool
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(actions, Gaussian mean, std), each (B, 2), from the shared features."""
        latent_pi = _sequential(self.mlp_extractor.policy_net, features)
        action_net = self.action_net
        mean = F.linear(latent_pi, action_net.weight, action_net.bias) + self.prior(obs.float())
        std = torch.ones_like(mean) * self.log_std.exp()  # DiagGaussianDistribution
        if deterministic:
            return mean, mean, std
        # Normal.rsample: loc + ε·scale, ε from Tensor.normal_
        eps = torch.empty(mean.shape, dtype=mean.dtype, device=mean.device).normal_()
        return mean + eps * std, mean, std

    def _module_forward(
        self, obs: torch.Tensor, deterministic: bool
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """:meth:`forward` through SB3's modules and distribution (the reference path)."""
        latent_pi, latent_vf = self._latents(obs)
        distribution = self._dist(obs, latent_pi)
        actions = distribution.get_actions(deterministic=deterministic)
        log_prob = distribution.log_prob(actions)
        actions = actions.reshape((-1, *self.action_space.shape))  # type: ignore[misc]
        return actions, self.value_net(latent_vf), log_prob

    def evaluate_actions(
        self, obs: torch.Tensor, actions: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None]:
        obs = self.obs_to_tensor_checked(obs)
        latent_pi, latent_vf = self._latents(obs)
        distribution = self._dist(obs, latent_pi)
        return (
            self.value_net(latent_vf),
            distribution.log_prob(actions),
            distribution.entropy(),
        )

    def get_distribution(self, obs: torch.Tensor) -> Distribution:
        obs = self.obs_to_tensor_checked(obs)
        features = super(ActorCriticPolicy, self).extract_features(obs, self.pi_features_extractor)
        return self._dist(obs, self.mlp_extractor.forward_actor(features))

    @staticmethod
    def obs_to_tensor_checked(obs: Any) -> torch.Tensor:
        """The flat (B, D) observation tensor (Dict observations are not supported)."""
        if not isinstance(obs, torch.Tensor) or obs.dim() != 2:
            raise ValueError("GoalPriorPolicy needs flat (B, D) Box observations")
        return obs


REFERENCE_PRIOR_KEYS: Final[tuple[str, ...]] = ("reference_index",)


def reference_prior_kwargs(keys: Sequence[str], sizes: Mapping[str, int]) -> dict[str, Any]:
    """Plain-JSON ``prior_kwargs`` of :class:`ReferencePriorPolicy`: where the
    ``reference`` entry (:mod:`agents.models.planner_entry`) starts in the flat observation whose
    entries ``keys`` (in order) have ``sizes``."""
    from agents.models.planner_entry import REFERENCE_ENTRY

    names = [str(k) for k in keys]
    if REFERENCE_ENTRY not in names:
        raise ValueError(f"keys {names} have no {REFERENCE_ENTRY!r} entry")
    offset = sum(int(sizes[n]) for n in names[: names.index(REFERENCE_ENTRY)])
    return {"reference_index": int(offset)}


class ReferencePriorPolicy(GoalPriorPolicy):
    """``ActorCriticPolicy`` with mean action ``reference + action_net(latent)``: the
    observation's ``reference`` entry (a scripted planner's action, added by
    :class:`agents.models.planner_entry.ReferenceActionWrapper`) plus a learned correction —
    residual reinforcement learning over that planner. An untrained policy drives like
    the planner (plus exploration noise).

    Args:
        prior_kwargs: :func:`reference_prior_kwargs` (plain JSON).
    """

    def check_prior(self, obs_dim: int) -> None:
        check_keys_and_index(
            self.prior_kwargs,
            REFERENCE_PRIOR_KEYS,
            "reference_index",
            "the reference action",
            obs_dim,
        )

    def prior(self, obs: torch.Tensor) -> torch.Tensor:
        i = int(self.prior_kwargs["reference_index"])
        return obs[:, i : i + 2]
