"""Imitation warm start: behaviour-clone a scripted expert into the PPO policy before RL.

As CrowdNav pretrains its value network by imitation of ORCA before reinforcement
learning, :func:`warm_start` (the optional ``TrainConfig.imitation`` step of
:func:`agents.training.train.train_policy`) does, to a freshly built SB3 model:

1. demonstrations (:func:`agents.training.demonstrations.collect_demonstrations`): the expert
   (default ``predictive-mpc``) drives ``demo_envs`` envs for ``demo_steps`` steps from
   seeds ``demo_seed + i``;
2. :func:`behaviour_clone`: ``epochs`` passes of minibatch Adam on
   ``-log N(a_expert | μ(o), σ)`` with σ = ``exp(log_std)`` held fixed (a weighted MSE on
   the policy's mean action) plus ``value_coef`` × MSE of the value head against the
   returns (``value_pretrain``). The last ``validation_fraction`` of the episodes is held
   out and reported;
3. ``dagger_rounds`` times (DAgger): the clone drives ``dagger_steps`` more steps
   (seeds continue after the previous round's), the expert labels them, and the clone
   is fitted again (``epochs`` passes) on everything collected so far;
4. the policy's ``log_std`` (PPO's initial exploration noise) stays at ``log_std``.

Same seed → same demonstrations and same weights (torch seeded; the caller sets the
torch threads).
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

from agents.training.demonstrations import Demonstrations, collect_demonstrations, concat
from envs.config import EnvConfig

logger = logging.getLogger(__name__)

MAX_GRAD_NORM = 1.0
"""Gradient-norm clip of the cloning's Adam steps."""


@dataclass(frozen=True)
class ImitationConfig:
    """The warm start before PPO (``TrainConfig.imitation``).

    Attributes:
        expert: policy name of the demonstrator (any registry policy; it must accept the
            env's Dict observation, one env at a time).
        demo_steps: env steps of demonstrations (all envs together; each env's last
            episode runs to its end, so a few more).
        demo_envs: independent demonstration envs (each gets ``demo_steps / demo_envs``).
        demo_seed: env ``i``'s first demonstration episode resets with ``demo_seed + i``;
            None: the training seed. Keep it out of the evaluation sets (demo 0-99,
            held-out 5000+).
        demo_workers: processes collecting (1 = in this process); results do not depend on it.
        epochs: passes over the demonstrations.
        batch_size: minibatch size [steps].
        learning_rate: Adam step size of the cloning.
        log_std: log standard deviation of the policy's Gaussian during cloning and
            afterwards (PPO's initial exploration; SB3's default is 0).
        value_pretrain: also fit the value head to the demonstrations' discounted returns.
        value_coef: weight of the value loss.
        validation_fraction: share of the episodes (the last ones) held out of the cloning.
        dagger_rounds: DAgger rounds after the first cloning (0 = plain behaviour cloning).
            The defaults (12 000 + 2 × 8 000 steps) are the measured recipe
            (docs/training.md).
        dagger_steps: env steps the clone drives per round (all envs together).
    """

    expert: str = "predictive-mpc"
    demo_steps: int = 12_000
    demo_envs: int = 8
    demo_seed: int | None = None
    demo_workers: int = 2
    epochs: int = 10
    batch_size: int = 256
    learning_rate: float = 1e-3
    log_std: float = -1.0
    value_pretrain: bool = True
    value_coef: float = 0.05
    validation_fraction: float = 0.1
    dagger_rounds: int = 2
    dagger_steps: int = 8_000

    def __post_init__(self) -> None:
        from agents.registry import available_policies

        if self.expert not in available_policies():
            raise ValueError(
                f"imitation.expert must be one of {available_policies()}, got {self.expert!r}"
            )
        for name in (
            "demo_steps",
            "demo_envs",
            "demo_workers",
            "epochs",
            "batch_size",
            "dagger_steps",
        ):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v < 1:
                raise ValueError(f"imitation.{name} must be a positive integer, got {v!r}")
        v = self.dagger_rounds
        if not isinstance(v, int) or isinstance(v, bool) or v < 0:
            raise ValueError(f"imitation.dagger_rounds must be an integer >= 0, got {v!r}")
        for name in ("demo_steps", "dagger_steps"):
            if getattr(self, name) < self.demo_envs:
                raise ValueError(
                    f"imitation.{name} ({getattr(self, name)}) must be >= demo_envs "
                    f"({self.demo_envs})"
                )
        seed = self.demo_seed
        if seed is not None and (not isinstance(seed, int) or isinstance(seed, bool) or seed < 0):
            raise ValueError(f"imitation.demo_seed must be an integer >= 0 or null, got {seed!r}")
        for name, ok, expected in (
            ("learning_rate", lambda v: v > 0, "a number > 0"),
            ("log_std", lambda v: -5 <= v <= 2, "a number in [-5, 2]"),
            ("value_coef", lambda v: v >= 0, "a number >= 0"),
            ("validation_fraction", lambda v: 0 <= v < 1, "a number in [0, 1)"),
        ):
            v = getattr(self, name)
            if not isinstance(v, int | float) or isinstance(v, bool) or not math.isfinite(v):
                raise ValueError(f"imitation.{name} must be {expected}, got {v!r}")
            if not ok(v):
                raise ValueError(f"imitation.{name} must be {expected}, got {v!r}")
        if not isinstance(self.value_pretrain, bool):
            raise ValueError(
                f"imitation.value_pretrain must be true or false, got {self.value_pretrain!r}"
            )

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any]) -> ImitationConfig:
        """From plain keys (a config file or the CLI); unknown keys are an error."""
        if not isinstance(data, Mapping):
            raise ValueError(
                f"imitation must be a mapping of {sorted(f.name for f in fields(cls))}, "
                f"got {type(data).__name__}"
            )
        valid = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - valid)
        if unknown:
            raise ValueError(f"unknown imitation key(s) {unknown}; valid: {sorted(valid)}")
        return cls(**dict(data))


@dataclass(frozen=True)
class CloneResult:
    """What the cloning did (losses are means over the steps of the set).

    Attributes:
        train_steps, validation_steps: demonstration steps fitted / held out.
        action_mse_before, action_mse_after: MSE of the deterministic action (the mean,
            clipped to [-1, 1]) against the expert's, on the fitted steps [normalised²].
        validation_mse_before, validation_mse_after: the same on the held-out steps
            (NaN when none).
        nll_before, nll_after: −log-likelihood of the expert's actions (σ = exp(log_std)).
        value_mse_before, value_mse_after: value head vs the returns on the fitted steps.
        wall_time: [s].
    """

    train_steps: int
    validation_steps: int
    action_mse_before: float
    action_mse_after: float
    validation_mse_before: float
    validation_mse_after: float
    nll_before: float
    nll_after: float
    value_mse_before: float
    value_mse_after: float
    wall_time: float


def _split(demos: Demonstrations, fraction: float) -> tuple[np.ndarray, np.ndarray]:
    """Indices of the fitted and the held-out steps (the last ``fraction`` of episodes)."""
    n_val = int(math.floor(demos.n_episodes * fraction))
    cut = demos.n_episodes - n_val
    idx = np.arange(len(demos.actions))
    return idx[demos.episode < cut], idx[demos.episode >= cut]


def _measure(policy: Any, demos: Demonstrations, idx: np.ndarray) -> tuple[float, float, float]:
    """(action MSE, NLL, value MSE) of ``policy`` on the steps ``idx``."""
    import torch

    if not len(idx):
        return float("nan"), float("nan"), float("nan")
    se = nll = vse = 0.0
    with torch.no_grad():
        for lo in range(0, len(idx), 4096):
            sel = idx[lo : lo + 4096]
            obs = torch.as_tensor(demos.observations[sel])
            act = torch.as_tensor(demos.actions[sel])
            values, log_prob, _ = policy.evaluate_actions(obs, act)
            mean = policy.get_distribution(obs).distribution.mean.clamp(-1.0, 1.0)
            se += float(((mean - act) ** 2).sum(dim=1).sum()) / act.shape[1]
            nll -= float(log_prob.sum())
            vse += float(((values.flatten() - torch.as_tensor(demos.returns[sel])) ** 2).sum())
    return se / len(idx), nll / len(idx), vse / len(idx)


def behaviour_clone(
    policy: Any, demos: Demonstrations, config: ImitationConfig, *, seed: int
) -> CloneResult:
    """Fit ``policy`` (an SB3 ``ActorCriticPolicy`` with a Gaussian over 2 actions) to the
    demonstrations in place; its ``log_std`` ends at ``config.log_std``."""
    import torch

    if not hasattr(policy, "log_std"):
        raise ValueError(
            f"behaviour cloning needs a Gaussian policy with log_std, got {type(policy).__name__}"
        )
    t0 = time.perf_counter()
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    fit, held = _split(demos, config.validation_fraction)
    with torch.no_grad():
        policy.log_std.fill_(config.log_std)
    mse0, nll0, v0 = _measure(policy, demos, fit)
    val0 = _measure(policy, demos, held)[0]
    params = [p for p in policy.parameters() if p is not policy.log_std]
    optimizer = torch.optim.Adam(params, lr=config.learning_rate)
    obs_all = torch.as_tensor(demos.observations)
    act_all = torch.as_tensor(demos.actions)
    ret_all = torch.as_tensor(demos.returns)
    policy.set_training_mode(True)
    for epoch in range(config.epochs):
        order = fit[rng.permutation(len(fit))]
        total = 0.0
        for lo in range(0, len(order), config.batch_size):
            sel = torch.as_tensor(order[lo : lo + config.batch_size])
            values, log_prob, _ = policy.evaluate_actions(obs_all[sel], act_all[sel])
            loss = -log_prob.mean()
            if config.value_pretrain:
                loss = loss + config.value_coef * ((values.flatten() - ret_all[sel]) ** 2).mean()
            optimizer.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(params, MAX_GRAD_NORM)
            optimizer.step()
            total += float(loss.item()) * len(sel)
        logger.info("behaviour cloning epoch %d: loss %.4f", epoch + 1, total / max(1, len(fit)))
    policy.set_training_mode(False)
    mse1, nll1, v1 = _measure(policy, demos, fit)
    val1 = _measure(policy, demos, held)[0]
    result = CloneResult(
        train_steps=len(fit),
        validation_steps=len(held),
        action_mse_before=mse0,
        action_mse_after=mse1,
        validation_mse_before=val0,
        validation_mse_after=val1,
        nll_before=nll0,
        nll_after=nll1,
        value_mse_before=v0,
        value_mse_after=v1,
        wall_time=time.perf_counter() - t0,
    )
    logger.info(
        "behaviour cloning: action MSE %.4f -> %.4f (held out %.4f -> %.4f), value MSE "
        "%.2f -> %.2f, %.1f s",
        mse0,
        mse1,
        val0,
        val1,
        v0,
        v1,
        result.wall_time,
    )
    return result


def warm_start(
    model: Any,
    env_config: EnvConfig,
    keys: Sequence[str],
    config: ImitationConfig,
    *,
    seed: int,
    gamma: float,
    snapshot: Callable[[Path], None] | None = None,
    snapshot_dir: Path | None = None,
) -> dict[str, Any]:
    """Demonstrations, cloning and DAgger rounds into ``model.policy`` (module docstring).

    Args:
        model: an SB3 on-policy model (its ``policy`` is changed in place).
        env_config: the training env (predictor by name or path).
        keys: flat observation entry order.
        config: the warm start.
        seed: torch/shuffling seed, and the demonstration seed when ``config.demo_seed``
            is None.
        gamma: discount of the value targets.
        snapshot, snapshot_dir: DAgger only: ``snapshot(dir)`` saves the current model as
            a trained-policy directory the worker processes load (``snapshot_dir``).

    Returns:
        A JSON-able record (``imitation.json`` of a run): the config, every round's
        demonstrations and cloning, and the wall time [s] of collection and cloning.
    """
    if config.dagger_rounds and (snapshot is None or snapshot_dir is None):
        raise ValueError("DAgger rounds need snapshot and snapshot_dir to hand the clone over")
    base = seed if config.demo_seed is None else config.demo_seed
    collect = {
        "expert": config.expert,
        "n_envs": config.demo_envs,
        "gamma": gamma,
        "workers": config.demo_workers,
    }
    data = collect_demonstrations(env_config, keys, steps=config.demo_steps, seed=base, **collect)
    rounds = [{"demonstrations": data.summary()}]
    clone = behaviour_clone(model.policy, data, config, seed=seed)
    rounds[0]["cloning"] = asdict(clone)
    for r in range(1, config.dagger_rounds + 1):
        assert snapshot is not None and snapshot_dir is not None
        snapshot(snapshot_dir)
        more = collect_demonstrations(
            env_config,
            keys,
            steps=config.dagger_steps,
            seed=base + r * config.demo_envs,
            learner=snapshot_dir,
            **collect,
        )
        data = concat([data, more])
        clone = behaviour_clone(model.policy, data, config, seed=seed + r)
        rounds.append({"demonstrations": more.summary(), "cloning": asdict(clone)})
    return {
        "config": asdict(config),
        "demo_seed": base,
        "steps": len(data),
        "rounds": rounds,
        "collection_s": sum(r["demonstrations"]["wall_time_s"] for r in rounds),
        "cloning_s": sum(r["cloning"]["wall_time"] for r in rounds),
    }
