"""Run policies on a fixed, seeded episode set of ``ThorSim/WarehouseNav-v1``.

Episode ``i`` of an episode set with base seed ``s`` is ``env.reset(seed=s + i)``: the
same start, goal and recording window for every predictor × policy, so comparisons are
paired. Each episode is a pure function of (env config, policy, seed): the same inputs
give bit-identical results in any process.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import logging
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np

from agents.registry import Policy, get_policy, is_policy_path
from envs.config import EnvConfig
from envs.rollout import policy_actor
from envs.rollout import rollout as run_rollout
from envs.warehouse_nav import WarehouseNavEnv
from predictors import Predictor, get_predictor
from thor_sim.errors import UserError
from thor_sim.plugins import check_file_params

logger = logging.getLogger(__name__)

PolicyStepHook = Callable[[WarehouseNavEnv, Any, int, np.ndarray], None]
"""``hook(env, policy, step, action)`` before each policy step: ``env`` holds state
``step`` (0-based; state 0 is the reset state), ``policy`` the checked policy that just
chose ``action`` (2,) on it (its ``planned_path``, when it has one, is for this state).
Observing only: the episode is the same with or without a hook."""

RETURN_KEY: Final[str] = "episode_return"
STEPS_KEY: Final[str] = "episode_steps"
"""Keys :func:`run_episode` adds to the episode metrics."""


@dataclass(frozen=True)
class EpisodeSet:
    """``n_episodes`` episodes seeded ``base_seed + i``."""

    n_episodes: int
    base_seed: int = 0

    def __post_init__(self) -> None:
        for name, low in (("n_episodes", 1), ("base_seed", 0)):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v < low:
                raise ValueError(f"{name} must be an integer >= {low}, got {v!r}")

    @property
    def seeds(self) -> range:
        """Reset seed of every episode, in episode order (lazy: no list is built)."""
        return range(self.base_seed, self.base_seed + self.n_episodes)


@functools.lru_cache(maxsize=16)
def _cached_predictor(spec: str) -> Predictor:
    """One predictor instance per spec and process (checkpoints load once)."""
    return get_predictor(spec)


@functools.lru_cache(maxsize=8)
def _cached_trained_policy(
    path: str, mtime: float, spaces: tuple[int, int, float] | None = None
) -> Policy:
    """A trained policy loaded once per file version and observation shape
    (``spaces`` = env n_people, n_rays, ray_range: a plain SB3 zip is checked against them)."""
    if spaces is None:
        return get_policy(Path(path))
    n_people, n_rays, ray_range = spaces
    config = EnvConfig(n_people=n_people, n_rays=n_rays, ray_range=ray_range)
    return get_policy(Path(path), env_config=config)


def make_env_config(env_config: Mapping[str, Any] | EnvConfig) -> EnvConfig:
    """An :class:`EnvConfig` from keyword overrides (or as is)."""
    if isinstance(env_config, EnvConfig):
        return env_config
    if not isinstance(env_config, Mapping):
        raise ValueError(
            f"env_config must be a dict of EnvConfig fields, got {type(env_config).__name__}"
        )
    return EnvConfig.from_kwargs(**dict(env_config))


def make_env(
    env_config: Mapping[str, Any] | EnvConfig, render_mode: str | None = None
) -> WarehouseNavEnv:
    """A WarehouseNavEnv; predictors given by name/path are loaded once per process."""
    config = make_env_config(env_config)
    if isinstance(config.predictor, str | Path):
        config = dataclasses.replace(config, predictor=_cached_predictor(str(config.predictor)))
    return WarehouseNavEnv(config, render_mode=render_mode)


def resolve_policy(
    policy_spec: str | Path | Policy, env_config: EnvConfig, params: Mapping[str, Any] | None = None
) -> Policy:
    """A policy object: instances as is, names via the registry, trained paths cached.

    ``params`` come from a file (a sweep's ``params:``): the loader's own options
    (``trust_pickle``) are refused (:func:`thor_sim.plugins.check_file_params`)."""
    check_file_params(params or {})
    if not isinstance(policy_spec, str | Path):
        if params:
            raise ValueError("policy parameters need a policy name, not an instance")
        return policy_spec
    if is_policy_path(policy_spec) and not params:
        path = Path(policy_spec)
        if path.exists():
            resolved = path.resolve()
            spaces = (env_config.n_people, env_config.n_rays, env_config.ray_range)
            return _cached_trained_policy(str(resolved), resolved.stat().st_mtime, spaces)
    return get_policy(policy_spec, env_config=env_config, **dict(params or {}))


class PolicyOutputError(UserError):
    """A policy's ``predict`` returned something other than ``(action, state)`` with an
    action of shape (2,); the message says what it returned."""


def _describe(value: Any) -> str:
    """What a value is, for an error message (``an array of shape (2,) (float32)``)."""
    if value is None:
        return "None"
    if isinstance(value, np.ndarray):
        return f"an array of shape {value.shape} ({value.dtype})"
    if isinstance(value, tuple | list):
        return f"a {type(value).__name__} of {len(value)} item(s)"
    if isinstance(value, bool | int | float | np.number):
        return f"a number ({value!r})"
    return f"a {type(value).__name__}"


def check_policy_output(output: Any, name: str) -> tuple[np.ndarray, Any]:
    """``(action (2,) float32, state)`` of what ``predict`` returned, checked.

    Raises:
        PolicyOutputError: not a pair ``(action, state)``, or an action that is not a
            finite numeric array of shape (2,); naming the policy and what it returned.
    """
    expected = (
        "expected a tuple (action, state): action an array of shape (2,) (speed and turn "
        "commands in [-1, 1]), state None or the policy's recurrent state "
        "(stable-baselines3's convention)"
    )
    if not isinstance(output, tuple | list) or len(output) != 2:
        raise PolicyOutputError(
            f"policy {name!r}: predict returned {_describe(output)}; {expected}"
        )
    action, state = output
    try:
        array = np.asarray(action)
    except (ValueError, TypeError):
        array = np.asarray(None, dtype=object)
    if array.dtype.kind not in "iuf" or array.shape != (2,):
        raise PolicyOutputError(
            f"policy {name!r}: predict returned an action that is {_describe(action)}; {expected}"
        )
    if not np.all(np.isfinite(array)):
        raise PolicyOutputError(
            f"policy {name!r}: predict returned a non-finite action {array.tolist()}; {expected}"
        )
    return array.astype(np.float32), state


class CheckedPolicy:
    """``policy`` whose every ``predict`` output goes through :func:`check_policy_output`
    (other attributes, such as ``planned_path``, are the policy's)."""

    def __init__(self, policy: Policy, name: str) -> None:
        self._policy = policy
        self._name = name

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, Any]:
        """The policy's ``predict``, checked."""
        output = self._policy.predict(
            observation, state=state, episode_start=episode_start, deterministic=deterministic
        )
        return check_policy_output(output, self._name)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._policy, name)


def rollout(
    env: WarehouseNavEnv,
    policy: Policy,
    seed: int,
    episode_options: Mapping[str, Any] | None = None,
    on_frame: Callable[[np.ndarray], None] | None = None,
    *,
    name: str | None = None,
    on_step: PolicyStepHook | None = None,
) -> dict[str, Any]:
    """Run one episode to its end with ``policy.predict(obs, deterministic=True)``.

    Every ``predict`` output is checked (:func:`check_policy_output`; ``name`` names the
    policy in its errors, default its ``name`` attribute or class).

    Returns the episode metrics plus ``episode_return`` (sum of rewards) and
    ``episode_steps``. ``on_frame`` receives every rendered frame (needs
    ``render_mode="rgb_array"``); the frames then show the policy's ``planned_path``.
    ``on_step`` (:data:`PolicyStepHook`) sees every state and the action chosen on it.
    """
    label = name or getattr(policy, "name", None) or type(policy).__name__
    checked = CheckedPolicy(policy, str(label))
    actor = policy_actor(checked, show_plan_on=env if on_frame is not None else None)
    if on_step is not None:
        actor = _observed_actor(actor, env, checked, on_step)
    result = run_rollout(env, actor, seed=seed, options=episode_options, on_frame=on_frame)
    assert result.metrics is not None  # no step bound: the episode ran to its end
    metrics = dict(result.metrics)
    for key in (RETURN_KEY, STEPS_KEY):
        if key in metrics:
            raise ValueError(f"episode metric {key!r} clashes with the key run_episode adds")
    metrics[RETURN_KEY] = result.total_reward
    metrics[STEPS_KEY] = result.n_steps
    return metrics


def _observed_actor(
    actor: Callable[[dict[str, np.ndarray], int], np.ndarray],
    env: WarehouseNavEnv,
    policy: CheckedPolicy,
    hook: PolicyStepHook,
) -> Callable[[dict[str, np.ndarray], int], np.ndarray]:
    """``actor`` that hands the env, the policy, the step and its action to ``hook``."""

    def act(obs: dict[str, np.ndarray], step: int) -> np.ndarray:
        action = actor(obs, step)
        hook(env, policy, step, action)
        return action

    return act


def run_episode(
    env_config: Mapping[str, Any] | EnvConfig,
    policy_spec: str | Path | Policy,
    seed: int,
    episode_options: Mapping[str, Any] | None = None,
    *,
    policy_params: Mapping[str, Any] | None = None,
    on_step: PolicyStepHook | None = None,
) -> dict[str, Any]:
    """One episode: ``info["episode_metrics"]`` plus ``episode_return`` and ``episode_steps``.

    Args:
        env_config: :class:`EnvConfig` keyword overrides (or a config).
        policy_spec: policy name, trained-policy path, or a policy object.
        seed: the reset seed.
        episode_options: ``reset(options=...)`` (recording, start_time, robot_start, goal).
        policy_params: scripted-policy parameters.
        on_step: observes every state and action (:data:`PolicyStepHook`; the episode
            trace of :mod:`agents.experiments.episode_trace`).
    """
    env = make_env(env_config)
    try:
        policy = resolve_policy(policy_spec, env.config, policy_params)
        name = str(policy_spec) if isinstance(policy_spec, str | Path) else None
        return rollout(env, policy, seed, episode_options, name=name, on_step=on_step)
    finally:
        env.close()


def render_episode(
    env_config: Mapping[str, Any] | EnvConfig,
    policy_spec: str | Path | Policy,
    seed: int,
    path: str | Path,
    *,
    policy_params: Mapping[str, Any] | None = None,
    episode_options: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """Run one episode like :func:`run_episode` and write its animation (GIF/MP4) to
    ``path`` at the env's ``metadata["render_fps"]`` (1 / dt: real time). Frames show
    the policy's ``planned_path`` when it has one; their title names the predictor, the
    policy, the seed, the time and the outcome so far."""
    from thor_sim.progress import phase
    from thor_sim.world.render import write_animation

    env = make_env(env_config, render_mode="rgb_array")
    frames: list[np.ndarray] = []
    fps = float(env.metadata["render_fps"])
    # progress: frames rendered (at most one per step and the first), then the encoding
    drawn = phase("frames", total=env.config.max_steps + 1)

    def on_frame(frame: np.ndarray) -> None:
        frames.append(frame)
        drawn.advance()

    try:
        policy = resolve_policy(policy_spec, env.config, policy_params)
        name = policy_spec if isinstance(policy_spec, str | Path) else type(policy_spec).__name__
        env.render_labels = {"policy": str(name), "seed": str(seed)}
        metrics = rollout(env, policy, seed, episode_options, on_frame=on_frame)
    finally:
        env.close()
        drawn.update(total=len(frames))  # the episode may end before its time limit
        drawn.done()
    with phase("encoding", frames=len(frames)):
        write_animation(frames, Path(path), fps=fps)
    return metrics


def evaluate_policy_on_set(
    env_config: Mapping[str, Any] | EnvConfig,
    policy_spec: str | Path | Policy,
    episodes: EpisodeSet,
    *,
    policy_params: Mapping[str, Any] | None = None,
) -> list[dict[str, Any]]:
    """:func:`run_episode` for every episode of the set, in episode order (an
    ``episodes`` progress phase, :mod:`thor_sim.progress`)."""
    from thor_sim.progress import phase

    results = []
    with phase("episodes", total=len(episodes.seeds)) as progress:
        for seed in episodes.seeds:
            results.append(run_episode(env_config, policy_spec, seed, policy_params=policy_params))
            progress.advance()
    return results


def summarise(results: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Mean and 95% CI of every scalar metric (``thor_sim.metrics.aggregate``)."""
    from thor_sim.metrics import aggregate

    return aggregate(results)


def json_line(record: Mapping[str, Any]) -> str:
    """One JSON line (sorted keys; non-finite floats → null) for ``episodes.jsonl``."""
    return json.dumps(_jsonable(record), sort_keys=True, allow_nan=False)


def _jsonable(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, bool | np.bool_):
        return bool(value)
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        f = float(value)
        return f if math.isfinite(f) else None
    return value
