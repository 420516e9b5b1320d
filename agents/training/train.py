"""Train robot policies with stable-baselines3 on ``ThorSim/WarehouseNav-v1``.

``train_policy`` builds a :class:`~agents.training.vec.BatchedForecastVecEnv` (one predictor call
per step for all envs) of flattened observations, seeds everything from ``seed``, and
writes into ``out``::

    model.zip            the final model (loads by path: agents.registry.get_policy(out))
    policy.json          algo, env config, observation key order, hyper-parameters, and the
                         policy class and keyword arguments by name, so the model loads
                         without unpickling anything (agents.policy_files.trained)
    checkpoints/         periodic CheckpointCallback snapshots
    logs/progress.csv    SB3 logger (plus TensorBoard event files when tensorboard is installed)
    curves.csv, .png     every training episode's return, success, collision vs env steps
    eval/evaluations.npz EvalCallback on the fixed episode set (seeds eval_seed + i)
    best/best_model.zip  the best model on that set (+ best/policy.json: loads by path too)
"""

from __future__ import annotations

import importlib.util
import json
import logging
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Final

import numpy as np

from agents.episodes import EpisodeSet
from agents.models.planner_entry import (
    REFERENCE_METADATA_KEY,
    REFERENCE_PLANNERS,
    with_reference_space,
)
from agents.policy_files.shipped import (
    DEFAULT_ACTION_PRIOR,
    DEFAULT_LR_SCHEDULE,
    DEFAULT_TRAIN_SEED,
)
from agents.policy_files.trained import METADATA_FILE, METADATA_FORMAT, MODEL_FILE, policy_metadata
from agents.training.imitation import ImitationConfig
from agents.training.recipe import (  # noqa: F401 - re-exported: the recipe of a TrainConfig
    LR_SCHEDULES,
    PPO_OPTIMIZER_KWARGS,
    UpdateThreads,
    build_model,
    policy_class_for,
    policy_kwargs_for,
    training_vec_env,
)
from envs.config import EnvConfig
from thor_sim.progress import phase

logger = logging.getLogger(__name__)

ALGOS: Final[tuple[str, ...]] = ("ppo", "a2c")
ACTION_PRIORS: Final[tuple[str, ...]] = ("none", "goal", *REFERENCE_PLANNERS)
"""``goal``: :class:`agents.models.prior_policy.GoalPriorPolicy` (mean action = the goal-seeker's
command + a learned correction); ``predictive-sampler``:
:class:`agents.models.prior_policy.ReferencePriorPolicy` (mean action = that planner's command,
the observation's ``reference`` entry, + a learned correction); ``none``: SB3's
``MlpPolicy``."""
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
        timesteps: total env steps.
        n_envs: parallel envs (one batched predictor call per step per worker).
        n_workers: processes stepping the envs (shard 0 in this process; 1 = all
            in-process). Results do not depend on it for per-person predictors.
        seed: seeds torch, numpy, the action space and env i's first reset (seed + i);
            the default :data:`agents.policy_files.shipped.DEFAULT_TRAIN_SEED` keeps those first episodes out of the
            demo's (0-99), the held-out (5000-5099), the model-selection (10 000+) and
            compare-forecasts' (20 000+) episode sets.
        env: EnvConfig overrides (not ``predictor``).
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
    timesteps: int = 100_000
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
        if self.imitation is not None and not isinstance(self.imitation, ImitationConfig):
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
        """The training env's config."""
        return EnvConfig.from_kwargs(**{**self.env, "predictor": self.predictor})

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


@dataclass(frozen=True)
class TrainResult:
    """What a training run produced."""

    out: Path
    model_path: Path
    timesteps: int
    wall_time: float  # [s]
    steps_per_s: float
    best_eval_reward: float | None
    last_eval_reward: float | None


def eval_env(config: TrainConfig) -> Any:
    """A 1-env monitored VecEnv cycling through the fixed evaluation episode set."""
    from stable_baselines3.common.vec_env import VecMonitor

    episodes = EpisodeSet(config.eval_episodes, config.eval_seed)
    return VecMonitor(training_vec_env(config, 1, episode_seeds=episodes.seeds))


def mean_reward_on_set(model: Any, config: TrainConfig) -> float:
    """Mean undiscounted return of ``model`` (deterministic) on the fixed episode set."""
    from stable_baselines3.common.evaluation import evaluate_policy

    env = eval_env(config)
    try:
        mean, _ = evaluate_policy(
            model, env, n_eval_episodes=config.eval_episodes, deterministic=True
        )
    finally:
        env.close()
    return float(mean)


def run_metadata(model: Any, config: TrainConfig, observation_keys: list[str]) -> dict[str, Any]:
    """``policy.json`` of a run: what the safe loader needs, plus the training config."""
    reference = {} if config.reference is None else {REFERENCE_METADATA_KEY: config.reference}
    return {
        **policy_metadata(
            model, config.algo, observation_keys, {**config.env, "predictor": config.predictor}
        ),
        **reference,
        "train_config": {
            k: (str(v) if isinstance(v, Path) else v) for k, v in asdict(config).items()
        },
    }


def save_trained_policy(model: Any, out: Path, metadata: dict[str, Any]) -> Path:
    """Write ``out/model.zip`` (SB3's ``save``) and ``out/policy.json``; returns the zip."""
    if metadata.get("format") != METADATA_FORMAT:
        raise ValueError(f"metadata must come from policy_metadata (format {METADATA_FORMAT})")
    out.mkdir(parents=True, exist_ok=True)
    model_path = out / MODEL_FILE
    model.save(model_path)
    _write_json(out / METADATA_FILE, metadata)
    return model_path


def _warm_start(model: Any, config: TrainConfig, keys: list[str]) -> dict[str, Any] | None:
    """The imitation warm start of ``config`` applied to ``model`` (None without one);
    its record goes to ``out/imitation.json``."""
    if config.imitation is None:
        return None
    from agents.training.imitation import warm_start

    t0 = time.perf_counter()
    warm = config.out / "warm_start"

    def snapshot(path: Path) -> None:
        save_trained_policy(model, path, run_metadata(model, config, keys))

    with phase("warm start"):
        record = warm_start(
            model,
            config.env_config,
            keys,
            config.imitation,
            seed=config.seed,
            gamma=config.gamma,
            snapshot=snapshot,
            snapshot_dir=warm,
        )
    record["wall_time_s"] = time.perf_counter() - t0
    _write_json(config.out / "imitation.json", record)
    snapshot(warm)  # the clone before any RL, loadable by path (DIR/warm_start)
    return record


def _write_json(path: Path, obj: dict[str, Any]) -> None:
    path.write_text(json.dumps(obj, indent=2, sort_keys=True) + "\n")


def _tensorboard_available() -> bool:
    return importlib.util.find_spec("tensorboard") is not None


def train_policy(config: TrainConfig, *, callback: Any = None) -> TrainResult:
    """Train, checkpoint, evaluate and save ``config.out/model.zip`` (+ ``policy.json``)."""
    from stable_baselines3.common.callbacks import CallbackList, CheckpointCallback
    from stable_baselines3.common.logger import configure
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from agents.training.curves import EpisodeCurves, write_curves
    from agents.training.progress import ProgressEvalCallback, TrainingProgress, training_plan

    out = config.out
    out.mkdir(parents=True, exist_ok=True)
    setup = phase("setup")  # env workers, predictor, model (thor_sim.progress)
    base = training_vec_env(
        config,
        seed=config.seed,
        n_workers=min(config.n_workers, config.n_envs),
        episode_report=False,  # the curves read the outcome only
    )
    observation_keys = list(config.observation_space().spaces)
    venv: Any = VecMonitor(base)
    if config.normalize_reward:
        venv = VecNormalize(venv, norm_obs=False, norm_reward=True, gamma=config.gamma)
    model = build_model(config, venv, observation_keys)
    setup.done()
    imitation = _warm_start(model, config, observation_keys)
    formats = ["csv"] + (["tensorboard"] if _tensorboard_available() else [])
    model.set_logger(configure(str(out / "logs"), formats))
    callbacks: list[Any] = []
    if config.checkpoint_freq:
        callbacks.append(
            CheckpointCallback(
                save_freq=max(1, config.checkpoint_freq // config.n_envs),
                save_path=str(out / "checkpoints"),
                name_prefix="model",
            )
        )
    evaluator = None
    if config.eval_freq:
        evaluator = ProgressEvalCallback(
            eval_env(config),
            n_eval_episodes=config.eval_episodes,
            eval_freq=max(1, config.eval_freq // config.n_envs),
            log_path=str(out / "eval"),
            best_model_save_path=str(out / "best"),
            deterministic=True,
            verbose=0,
        )
        callbacks.append(evaluator)
    callbacks.append(UpdateThreads(config.torch_threads, config.update_threads))
    curves = EpisodeCurves(config.n_envs)
    callbacks.append(curves)
    plan = training_plan(config.timesteps, config.n_envs, config.n_steps, config.eval_freq)
    progress = TrainingProgress(plan, curves)  # rollouts, updates, evaluations, ETA
    callbacks.append(progress)
    if evaluator is not None:
        evaluator.progress = progress
    if callback is not None:
        callbacks.append(callback)
    t0 = time.perf_counter()
    if imitation is not None:
        logger.info("PPO after the warm start of %.1f s", imitation["wall_time_s"])
    model.learn(total_timesteps=config.timesteps, callback=CallbackList(callbacks))
    wall = time.perf_counter() - t0
    saving = phase("saving")  # the model, curves.csv and curves.png
    metadata = {
        **run_metadata(model, config, observation_keys),
        "timesteps": int(model.num_timesteps),
    }
    model_path = save_trained_policy(model, out, metadata)
    if evaluator is not None and (out / "best" / "best_model.zip").is_file():
        # The best model has the final one's architecture: the same metadata lets it load
        # by path (DIR/best/best_model.zip) without the final run's step count.
        best_meta = {k: v for k, v in metadata.items() if k != "timesteps"}
        _write_json(out / "best" / METADATA_FILE, best_meta)
    venv.close()
    evaluations = None
    if evaluator is not None and evaluator.evaluations_results:
        evaluations = (
            np.asarray(evaluator.evaluations_timesteps),
            np.asarray([float(np.mean(r)) for r in evaluator.evaluations_results]),
        )
    write_curves(curves.rows, out, evaluations=evaluations)
    saving.done()
    best = last = None
    if evaluator is not None and evaluator.evaluations_results:
        means = [float(np.mean(r)) for r in evaluator.evaluations_results]
        best, last = max(means), means[-1]
        evaluator.eval_env.close()
    logger.info(
        "trained %s for %d steps in %.1f s -> %s",
        config.algo,
        model.num_timesteps,
        wall,
        model_path,
    )
    return TrainResult(
        out=out,
        model_path=model_path,
        timesteps=int(model.num_timesteps),
        wall_time=wall,
        steps_per_s=model.num_timesteps / wall if wall > 0 else float("nan"),
        best_eval_reward=best,
        last_eval_reward=last,
    )
