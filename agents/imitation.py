"""Imitation warm start: behaviour-clone a scripted expert into the PPO policy before RL.

As CrowdNav pretrains its value network by imitation of ORCA before reinforcement
learning, :func:`warm_start` (the optional ``TrainConfig.imitation`` step of
:func:`agents.train.train_policy`) does three things to a freshly built SB3 model:

1. :func:`collect_demonstrations`: ``demo_envs`` independent envs (env ``i``'s first
   episode resets with ``demo_seed + i``, later ones continue its random stream, as the
   training envs do) are driven by the expert (default ``predictive-mpc``, one instance
   per env) until each has at least ``demo_steps / demo_envs`` steps (its last episode
   runs to its end, so every episode is whole). Recorded per step: the flattened observation the learned
   policy sees (D,), the expert's normalised action (2,) and the discounted return from
   that step to the episode's end (reward units; 0 after the last step, also at a time
   limit). Envs are independent, so the result does not depend on ``demo_workers``.
2. :func:`behaviour_clone`: ``epochs`` passes of minibatch Adam on
   ``-log N(a_expert | μ(o), σ)`` with σ = ``exp(log_std)`` held fixed (a weighted MSE on
   the policy's mean action) plus ``value_coef`` × MSE of the value head against the
   returns (``value_pretrain``). The last ``validation_fraction`` of the episodes is held
   out and reported.
3. the policy's ``log_std`` (PPO's exploration noise) is set to ``log_std``.

Same seed → same demonstrations and same weights (torch seeded; the caller sets the
torch threads).
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, fields
from typing import Any

import numpy as np

from envs.config import EnvConfig

logger = logging.getLogger(__name__)

RESET_TRIES = 5
"""Unseeded resets retried this many times when the env cannot sample an episode."""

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
    """

    expert: str = "predictive-mpc"
    demo_steps: int = 20_000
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

    def __post_init__(self) -> None:
        from agents.policies import available_policies

        if self.expert not in available_policies():
            raise ValueError(
                f"imitation.expert must be one of {available_policies()}, got {self.expert!r}"
            )
        for name in ("demo_steps", "demo_envs", "demo_workers", "epochs", "batch_size"):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v < 1:
                raise ValueError(f"imitation.{name} must be a positive integer, got {v!r}")
        if self.demo_steps < self.demo_envs:
            raise ValueError(
                f"imitation.demo_steps ({self.demo_steps}) must be >= demo_envs ({self.demo_envs})"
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
class Demonstrations:
    """Expert steps of finished episodes, episode after episode.

    Attributes:
        observations: (N, D) float32 flattened observations (the training key order).
        actions: (N, 2) float32 the expert's normalised actions.
        returns: (N,) float32 discounted return from each step [reward units].
        episode: (N,) int episode index (0..n_episodes-1) of each step.
        n_episodes, n_collisions, n_successes: finished episodes and their outcomes.
        env_steps: env steps run (= N: every episode is recorded whole).
        wall_time: [s] of the collection.
    """

    observations: np.ndarray
    actions: np.ndarray
    returns: np.ndarray
    episode: np.ndarray
    n_episodes: int
    n_collisions: int
    n_successes: int
    env_steps: int
    wall_time: float


def _discounted(rewards: Sequence[float], gamma: float) -> np.ndarray:
    """(T,) discounted returns of one episode's rewards (0 after its last step)."""
    out = np.empty(len(rewards), dtype=np.float64)
    acc = 0.0
    for t in range(len(rewards) - 1, -1, -1):
        acc = rewards[t] + gamma * acc
        out[t] = acc
    return out


def _collect_env(
    config: EnvConfig, keys: tuple[str, ...], expert: str, seed: int, quota: int,
    gamma: float,
) -> dict[str, Any]:  # fmt: skip
    """One env's demonstrations: whole episodes from ``seed`` until >= ``quota`` steps."""
    from agents.evaluation import make_env
    from agents.policies import get_policy
    from agents.policy_base import flatten_observation

    env = make_env(config)
    policy = get_policy(expert, env_config=config)
    obs_rows: list[np.ndarray] = []
    act_rows: list[np.ndarray] = []
    ret_rows: list[np.ndarray] = []
    lengths: list[int] = []
    collisions = successes = steps = 0
    try:
        obs, _ = env.reset(seed=seed)
        while sum(lengths) < quota:
            ep_obs, ep_act, ep_rew = [], [], []
            done, start = False, True
            metrics: dict[str, Any] = {}
            while not done:
                action, _ = policy.predict(obs, episode_start=np.array([start]), deterministic=True)
                action = np.asarray(action, dtype=np.float32).reshape(2)
                ep_obs.append(flatten_observation(obs, keys))
                ep_act.append(action)
                obs, reward, terminated, truncated, info = env.step(action)
                ep_rew.append(float(reward))
                steps += 1
                start, done = False, bool(terminated or truncated)
                metrics = info.get("episode_metrics", {}) if done else metrics
            obs_rows.append(np.stack(ep_obs))
            act_rows.append(np.stack(ep_act))
            ret_rows.append(_discounted(ep_rew, gamma))
            lengths.append(len(ep_rew))
            collisions += bool(metrics.get("collision", False))
            successes += bool(metrics.get("success", False))
            obs = _reset(env)
    finally:
        env.close()
    return {
        "observations": obs_rows, "actions": act_rows, "returns": ret_rows,
        "collisions": collisions, "successes": successes, "steps": steps,
    }  # fmt: skip


def _reset(env: Any) -> Any:
    """An unseeded reset (the env's stream continues), retried if no route is sampled."""
    for attempt in range(RESET_TRIES):
        try:
            return env.reset()[0]
        except ValueError as exc:
            if attempt == RESET_TRIES - 1:
                raise
            logger.warning("demonstration env: reset failed (%s); drawing again", exc)
    raise AssertionError("unreachable")


def collect_demonstrations(
    env_config: EnvConfig,
    keys: Sequence[str],
    config: ImitationConfig,
    *,
    seed: int,
    gamma: float,
) -> Demonstrations:
    """The expert's demonstrations (see the module docstring); ``seed`` is used when
    ``config.demo_seed`` is None. ``env_config.predictor`` must be a name or path."""
    if not isinstance(env_config.predictor, str):
        raise ValueError(
            "demonstrations need the predictor as a registry name or checkpoint path, got "
            f"{type(env_config.predictor).__name__}"
        )
    base = seed if config.demo_seed is None else config.demo_seed
    quotas = np.diff(np.linspace(0, config.demo_steps, config.demo_envs + 1).round().astype(int))
    jobs = [
        (env_config, tuple(keys), config.expert, base + i, int(q), gamma)
        for i, q in enumerate(quotas)
    ]
    t0 = time.perf_counter()
    workers = min(config.demo_workers, config.demo_envs)
    if workers == 1:
        parts = [_collect_env(*job) for job in jobs]
    else:
        import multiprocessing as mp

        with ProcessPoolExecutor(workers, mp_context=mp.get_context("forkserver")) as pool:
            parts = list(pool.map(_collect_env, *zip(*jobs, strict=True)))
    episodes = [(o, a, r) for p in parts for o, a, r in zip(
        p["observations"], p["actions"], p["returns"], strict=True)]  # fmt: skip
    demos = Demonstrations(
        observations=np.concatenate([e[0] for e in episodes]).astype(np.float32),
        actions=np.concatenate([e[1] for e in episodes]).astype(np.float32),
        returns=np.concatenate([e[2] for e in episodes]).astype(np.float32),
        episode=np.concatenate([np.full(len(e[2]), i) for i, e in enumerate(episodes)]),
        n_episodes=len(episodes),
        n_collisions=sum(p["collisions"] for p in parts),
        n_successes=sum(p["successes"] for p in parts),
        env_steps=sum(p["steps"] for p in parts),
        wall_time=time.perf_counter() - t0,
    )
    logger.info(
        "%s demonstrations: %d steps of %d episodes (collision %.2f, success %.2f) in %.1f s",
        config.expert, len(demos.actions), demos.n_episodes,
        demos.n_collisions / demos.n_episodes, demos.n_successes / demos.n_episodes,
        demos.wall_time,
    )  # fmt: skip
    return demos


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
        train_steps=len(fit), validation_steps=len(held),
        action_mse_before=mse0, action_mse_after=mse1,
        validation_mse_before=val0, validation_mse_after=val1,
        nll_before=nll0, nll_after=nll1, value_mse_before=v0, value_mse_after=v1,
        wall_time=time.perf_counter() - t0,
    )  # fmt: skip
    logger.info(
        "behaviour cloning: action MSE %.4f -> %.4f (held out %.4f -> %.4f), value MSE "
        "%.2f -> %.2f, %.1f s", mse0, mse1, val0, val1, v0, v1, result.wall_time,
    )  # fmt: skip
    return result


def warm_start(
    model: Any,
    env_config: EnvConfig,
    keys: Sequence[str],
    config: ImitationConfig,
    *,
    seed: int,
    gamma: float,
) -> dict[str, Any]:
    """Collect demonstrations and clone them into ``model.policy``; returns a JSON-able
    record (``imitation.json`` of a run): the config, the demonstrations' size and
    outcomes, the cloning's losses and both wall times [s]."""
    demos = collect_demonstrations(env_config, keys, config, seed=seed, gamma=gamma)
    clone = behaviour_clone(model.policy, demos, config, seed=seed)
    return {
        "config": asdict(config),
        "demo_seed": seed if config.demo_seed is None else config.demo_seed,
        "demonstrations": {
            "steps": int(len(demos.actions)),
            "env_steps": demos.env_steps,
            "episodes": demos.n_episodes,
            "collision_rate": demos.n_collisions / demos.n_episodes,
            "success_rate": demos.n_successes / demos.n_episodes,
            "wall_time_s": demos.wall_time,
        },
        "cloning": asdict(clone),
    }
