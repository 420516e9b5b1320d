"""A training run's configuration: :class:`TrainConfig`, whose field defaults are the
defaults of ``thor-sim policy train`` (the command line reads them from here), and the
allowed values of its named choices.

Imports neither torch nor stable-baselines3 (the command line imports it at start-up).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final

from agents.models.planner_entry import REFERENCE_PLANNERS, with_reference_space
from agents.policy_files.shipped import (
    DEFAULT_ACTION_PRIOR,
    DEFAULT_LR_SCHEDULE,
    DEFAULT_TIMESTEPS,
    DEFAULT_TRAIN_SEED,
)
from envs.config import EnvConfig
from thor_sim.data.builtin import BUILTIN_TRAIN

if TYPE_CHECKING:
    from agents.training.imitation import ImitationConfig

LR_SCHEDULES: Final[tuple[str, ...]] = ("constant", "linear")
"""``constant``: Adam's step size stays ``learning_rate``; ``linear``: it falls linearly
from ``learning_rate`` to 0 over the run (:class:`agents.training.recipe.LinearSchedule`)."""
ALGOS: Final[tuple[str, ...]] = ("ppo", "a2c")
ACTION_PRIORS: Final[tuple[str, ...]] = ("none", "goal", *REFERENCE_PLANNERS)
"""``predictive-mpc`` (the default, :data:`agents.policy_files.shipped.DEFAULT_ACTION_PRIOR`)
and ``predictive-sampler``: :class:`agents.models.prior_policy.ReferencePriorPolicy` (mean
action = that planner's command, the observation's ``reference`` entry, + a learned
correction); ``goal``: :class:`agents.models.prior_policy.GoalPriorPolicy` (mean action = the
goal-seeker's command + a learned correction); ``none``: SB3's ``MlpPolicy``."""
EXTRACTORS: Final[tuple[str, ...]] = ("set", "flat")
"""``set``: :class:`agents.models.extractor.PeopleSetExtractor` (default); ``flat``: SB3's MLP on
the flattened vector (people as fixed slots)."""


@dataclass(frozen=True)
class TrainConfig:
    """A training run.

    Attributes:
        out: output directory.
        algo: ``ppo`` or ``a2c``.
        predictor: predictor in the loop (registry name or checkpoint path).
        timesteps: total env steps (default
            :data:`agents.policy_files.shipped.DEFAULT_TIMESTEPS`, the shipped recipe's).
        n_envs: parallel envs (one batched predictor call per step per worker).
        n_workers: processes stepping the envs (shard 0 in this process; 1 = all
            in-process). Results do not depend on it for per-person predictors.
        seed: seeds torch, numpy, the action space and env i's first reset (seed + i);
            the default :data:`agents.policy_files.shipped.DEFAULT_TRAIN_SEED` keeps those first episodes out of the
            demo's (0-99), the held-out (5000-5099), the model-selection (10 000+) and
            compare-forecasts' (20 000+) episode sets.
        env: EnvConfig overrides (not ``predictor``); without ``data`` (or with ``data``
            None) the training env replays the built-in training split ``builtin:train``.
        n_steps: rollout length per env between updates.
        batch_size, n_epochs, learning_rate, gamma: algorithm hyper-parameters
            (``batch_size``/``n_epochs`` are PPO only).
        lr_schedule: ``constant`` or ``linear`` (``learning_rate`` falling to 0 over the
            run) (:data:`agents.training.recipe.LR_SCHEDULES`).
        net_arch: hidden layer sizes of the policy and value MLPs.
        checkpoint_freq: env steps between checkpoints (0 = none).
        eval_freq: env steps between evaluations on the fixed episode set (0 = none).
        eval_episodes: episodes of that set.
        eval_seed: its base seed (episode i resets with eval_seed + i).
        torch_threads: torch intra-op threads while collecting rollouts (1 is fastest
            for the per-step forward of a small network; the env workers use the other
            cores).
        update_threads: torch intra-op threads in the update between rollouts, when the
            env workers wait (:class:`agents.training.recipe.UpdateThreads`). On this project's
            2-core machines 2 threads gave the same weights bit for bit as 1 (the
            shipped policy retrained both ways), in less time.
        extractor: features extractor, one of :data:`EXTRACTORS`.
        normalize_reward: scale rewards by a running estimate of the discounted return's
            standard deviation (SB3 ``VecNormalize(norm_obs=False)``); training only, so
            nothing needs saving with the policy.
        action_prior: ``predictive-mpc`` (default: mean action = the MPC planner's
            command on the observation + learned correction,
            :class:`agents.models.prior_policy.ReferencePriorPolicy`), ``predictive-sampler``
            (the same with the stateless sampler's command), ``goal`` (mean action =
            goal-seeking command + learned correction,
            :class:`agents.models.prior_policy.GoalPriorPolicy`) or ``none`` (SB3's
            ``MlpPolicy``) (:data:`ACTION_PRIORS`).
        log_std_init: initial log standard deviation of the Gaussian actions (PPO's
            exploration; default −1, σ ≈ 0.37; SB3's default 0 is σ = 1 on the [-1, 1]
            action range).
        imitation: optional warm start before ``learn()`` (an
            :class:`agents.training.imitation.ImitationConfig` or its keys as a dict):
            behaviour-clone a scripted expert's demonstrations into the policy (and its
            value head), then run PPO for ``timesteps``; writes ``imitation.json``.
    """

    out: Path
    algo: str = "ppo"
    predictor: str = "cvm"
    timesteps: int = DEFAULT_TIMESTEPS
    n_envs: int = 8
    n_workers: int = 2
    seed: int = DEFAULT_TRAIN_SEED
    env: dict[str, Any] = field(default_factory=dict)
    n_steps: int = 256
    batch_size: int = 256
    n_epochs: int = 5
    learning_rate: float = 3e-4
    lr_schedule: str = DEFAULT_LR_SCHEDULE
    gamma: float = 0.99
    net_arch: tuple[int, ...] = (64, 64)
    checkpoint_freq: int = 50_000
    eval_freq: int = 20_000
    eval_episodes: int = 10
    eval_seed: int = 10_000
    torch_threads: int = 1
    update_threads: int = 2
    extractor: str = "set"
    normalize_reward: bool = False
    action_prior: str = DEFAULT_ACTION_PRIOR
    log_std_init: float = -1.0
    imitation: ImitationConfig | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "out", Path(self.out))
        if self.imitation is not None:
            from agents.training.imitation import ImitationConfig

            if not isinstance(self.imitation, ImitationConfig):
                object.__setattr__(self, "imitation", ImitationConfig.from_mapping(self.imitation))
        if self.imitation is not None and self.imitation.value_pretrain and self.normalize_reward:
            raise ValueError(
                "imitation.value_pretrain fits the value head to unscaled returns: it needs "
                "normalize_reward false (or set imitation.value_pretrain false)"
            )
        object.__setattr__(self, "net_arch", tuple(int(v) for v in self.net_arch))
        if self.extractor not in EXTRACTORS:
            raise ValueError(f"extractor must be one of {list(EXTRACTORS)}, got {self.extractor!r}")
        if not isinstance(self.normalize_reward, bool):
            raise ValueError(
                f"normalize_reward must be true or false, got {self.normalize_reward!r}"
            )
        if self.action_prior not in ACTION_PRIORS:
            raise ValueError(
                f"action_prior must be one of {list(ACTION_PRIORS)}, got {self.action_prior!r}"
            )
        if self.reference is not None and self.imitation is not None:
            raise ValueError(
                f"the imitation warm start is not available with action_prior "
                f"{self.action_prior!r}: it clones into the goal-prior or plain policy "
                f"(action_prior 'goal' or 'none'; --action-prior on the command line)"
            )
        v = self.log_std_init
        if isinstance(v, bool) or not isinstance(v, int | float) or not -5 <= v <= 2:
            raise ValueError(f"log_std_init must be a number in [-5, 2], got {v!r}")
        object.__setattr__(self, "log_std_init", float(v))
        if self.lr_schedule not in LR_SCHEDULES:
            raise ValueError(
                f"lr_schedule must be one of {list(LR_SCHEDULES)}, got {self.lr_schedule!r}"
            )
        if self.algo not in ALGOS:
            raise ValueError(f"algo must be one of {list(ALGOS)}, got {self.algo!r}")
        for name in (
            "timesteps",
            "n_envs",
            "n_workers",
            "n_steps",
            "batch_size",
            "n_epochs",
            "eval_episodes",
            "torch_threads",
            "update_threads",
        ):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v < 1:
                raise ValueError(f"{name} must be a positive integer, got {v!r}")
        for name in ("checkpoint_freq", "eval_freq", "seed", "eval_seed"):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v < 0:
                raise ValueError(f"{name} must be an integer >= 0, got {v!r}")
        if not (self.learning_rate > 0 and 0 < self.gamma <= 1):
            raise ValueError(
                f"need learning_rate > 0 and 0 < gamma <= 1, got {self.learning_rate}, {self.gamma}"
            )
        if not self.net_arch or min(self.net_arch) < 1:
            raise ValueError(f"net_arch must be positive layer sizes, got {self.net_arch}")
        if "predictor" in self.env:
            raise ValueError("set the predictor with TrainConfig.predictor, not env['predictor']")
        EnvConfig.from_kwargs(**self.env)  # validates the overrides

    @property
    def env_config(self) -> EnvConfig:
        """The training env's config (data: ``env['data']``, default ``builtin:train``)."""
        data = self.env.get("data")
        return EnvConfig.from_kwargs(
            **{
                **self.env,
                "data": BUILTIN_TRAIN if data is None else data,
                "predictor": self.predictor,
            }
        )

    @property
    def reference(self) -> str | None:
        """The scripted planner whose action is the observation's ``reference`` entry
        (``action_prior`` one of :data:`agents.models.planner_entry.REFERENCE_PLANNERS`), else None."""
        return self.action_prior if self.action_prior in REFERENCE_PLANNERS else None

    def observation_space(self) -> Any:
        """The Dict observation the policy sees: the env's, plus ``reference`` when set."""
        from agents.policy_files.spaces import observation_dict_space

        space = observation_dict_space(self.env_config)
        return space if self.reference is None else with_reference_space(space)
