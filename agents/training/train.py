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
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from agents.episodes import EpisodeSet
from agents.models.planner_entry import REFERENCE_METADATA_KEY
from agents.policy_files.trained import METADATA_FILE, METADATA_FORMAT, MODEL_FILE, policy_metadata
from agents.training.config import (  # noqa: F401 - re-exported: the run's configuration
    ACTION_PRIORS,
    ALGOS,
    EXTRACTORS,
    LR_SCHEDULES,
    TrainConfig,
)
from agents.training.recipe import (  # noqa: F401 - re-exported: the recipe of a TrainConfig
    PPO_OPTIMIZER_KWARGS,
    UpdateThreads,
    build_model,
    policy_class_for,
    policy_kwargs_for,
    training_vec_env,
)
from thor_sim.data.provenance import RecordingRef, recording_refs
from thor_sim.progress import phase

logger = logging.getLogger(__name__)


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


def training_recordings(config: TrainConfig) -> tuple[RecordingRef, ...]:
    """Names and content hashes of the recordings the training env of ``config`` draws
    episodes from (its data, default ``builtin:train``, and its ``recording`` selection)."""
    from envs.sources import get_recordings, select_recordings

    env = config.env_config
    return recording_refs(select_recordings(get_recordings(env.data), env.recording))


def run_metadata(model: Any, config: TrainConfig, observation_keys: list[str]) -> dict[str, Any]:
    """``policy.json`` of a run: what the safe loader needs, the recordings the training env
    draws episodes from (``training_recordings``), plus the training config."""
    reference = {} if config.reference is None else {REFERENCE_METADATA_KEY: config.reference}
    return {
        **policy_metadata(
            model,
            config.algo,
            observation_keys,
            {**config.env, "predictor": config.predictor},
            training_recordings=training_recordings(config),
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
