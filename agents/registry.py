"""Robot policies behind stable-baselines3's ``predict`` protocol.

Every policy answers ``predict(observation, state=None, episode_start=None,
deterministic=False) -> (actions, state)`` for one observation dict of
``ThorSim/WarehouseNav-v1`` (actions (2,)) or a batch with a leading env axis (actions
(N, 2)), so scripted and trained policies share one evaluation loop.

Scripted policies (registry names):

- ``goal-seeker``: turn towards the goal and drive; ignores people.
- ``reactive-stop``: goal-seeker that slows down, then stops, when a visible person is
  ahead within a distance.
- ``predictive-sampler``: samples (speed, turn) commands, rolls the robot forward over the
  12 × 0.4 s forecast horizon and scores each on goal progress, clearance to static
  obstacles (points reconstructed from the range readings) and clearance to the people's
  *forecast* positions at matching time steps.
- ``predictive-mpc``: sampling-based MPC (MPPI) over 12-step command sequences, warm
  started and re-planned every step, on the layout's cost-to-go and clearance fields and
  the forecasts (radius growing with the horizon); needs the layout (from ``env_config``
  or ``layout=``) and the observation's world-frame ``pose``. See :mod:`agents.planners.mpc.planner`.

Plugins: ``module:attribute`` (a class or factory in the user's code) or a name an
installed package declares in the entry-point group ``thor_sim.policies``
(:mod:`thor_sim.plugins`); only a plugin by the rule of :mod:`thor_sim.plugin_rule` is
called (an installed package's class, such as ``stable_baselines3:PPO``, needs the mark or
an entry point). The target is called with the policy parameters, plus
``env_config=`` when its signature takes that keyword, and the result must have SB3's
``predict`` (:func:`check_policy`).

Shipped trained policies load by name (``ppo-cvm``: :mod:`agents.policy_files.shipped`, checked against
the built-in data). Trained stable-baselines3 policies load by path (``DIR`` or ``DIR/model.zip``) wherever a
name is accepted: :func:`get_policy`. Loading runs no code from the files
(:mod:`agents.policy_files.trained`; its names ``TrainedPolicy``, ``load_trained_policy``,
``PolicyFileError``, ``MODEL_FILE``, ``METADATA_FILE`` are re-exported here).
"""

from __future__ import annotations

import inspect
from dataclasses import fields
from pathlib import Path
from typing import Any, Final

from agents.planners.mpc.planner import PredictiveMPC
from agents.planners.sampler.planner import PredictiveSampler, obstacle_points  # noqa: F401 - re-exported
from agents.planners.scripted import GoalSeeker, ReactiveStop
from agents.protocol import (  # noqa: F401 - re-exported
    Observation,
    Policy,
    RobotLimits,
    flatten_observation,
    goal_command,
    is_batched,
    structure_observation,
)
from envs.config import EnvConfig
from envs.robot import holonomic_rollout, unicycle_rollout
from thor_sim.plugins import PluginError, call_factory, is_plugin_spec, load_plugin

__all__ = [
    "GoalSeeker",
    "Policy",
    "PredictiveMPC",
    "PredictiveSampler",
    "ReactiveStop",
    "RobotLimits",
    "available_policies",
    "check_policy",
    "flatten_observation",
    "get_policy",
    "goal_command",
    "holonomic_rollout",
    "is_batched",
    "is_policy_path",
    "is_policy_plugin",
    "obstacle_points",
    "structure_observation",
    "unicycle_rollout",
]

# --------------------------------------------------------------------------- registry
_POLICIES: Final[dict[str, type]] = {
    "goal-seeker": GoalSeeker,
    "reactive-stop": ReactiveStop,
    "predictive-sampler": PredictiveSampler,
    "predictive-mpc": PredictiveMPC,
}


def available_policies() -> list[str]:
    """Registry names: the scripted policies, then the shipped trained ones (other trained
    policies load by path)."""
    from agents.policy_files.shipped import shipped_names

    return [*_POLICIES, *shipped_names()]


def is_policy_plugin(spec: object) -> bool:
    """True when ``spec`` names a policy plugin (``module:attribute`` or an entry point)."""
    return isinstance(spec, str) and spec not in _POLICIES and is_plugin_spec(spec, "policy")


def is_policy_path(spec: str | Path) -> bool:
    """True when ``spec`` names a trained policy on disk rather than a registry name, a
    shipped policy or a plugin."""
    from agents.policy_files.shipped import SHIPPED_POLICIES

    return isinstance(spec, Path) or (
        str(spec) not in _POLICIES
        and str(spec) not in SHIPPED_POLICIES
        and not is_policy_plugin(spec)
    )


def check_policy(obj: Any, where: str) -> Policy:
    """``obj`` if it has SB3's ``predict(observation, state=None, episode_start=None,
    deterministic=False) -> (action, state)``, else a :class:`PluginError` naming ``where``."""
    predict = getattr(obj, "predict", None)
    if not callable(predict):
        raise PluginError(
            f"{where}: {type(obj).__name__} does not satisfy the Policy protocol "
            "(agents.protocol.Policy; see docs/plugins.md): no method predict(observation, "
            "state=None, episode_start=None, deterministic=False) -> (action, state)"
        )
    try:
        inspect.signature(predict).bind(None, state=None, episode_start=None, deterministic=True)
    except TypeError as exc:
        raise PluginError(
            f"{where}: {type(obj).__name__}.predict cannot be called as predict(observation, "
            f"state=..., episode_start=..., deterministic=...): {exc}"
        ) from None
    except ValueError:  # no signature (a builtin): nothing to check
        pass
    return obj


def _plugin_policy(spec: str, env_config: EnvConfig | None, params: dict[str, Any]) -> Policy:
    plugin = load_plugin(spec, "policy")
    kwargs = dict(params)
    try:
        takes_config = "env_config" in inspect.signature(plugin.target).parameters
    except (TypeError, ValueError):
        takes_config = False
    if takes_config:
        kwargs["env_config"] = env_config if env_config is not None else EnvConfig()
    obj = call_factory(plugin, "policy", kwargs)
    return check_policy(obj, f"policy plugin {spec!r} ({plugin.source})")


def get_policy(
    spec: str | Path,
    *,
    env_config: EnvConfig | None = None,
    trust_pickle: bool | None = None,
    **params: Any,
) -> Policy:
    """A policy by registry name or trained-policy path.

    Args:
        spec: one of :func:`available_policies`, a plugin (``module:attribute`` or an
            entry-point name of group ``thor_sim.policies``), or a trained policy: a
            directory holding ``model.zip`` (or the ``.zip`` itself) written by
            :func:`agents.training.train.train_policy` or by plain stable-baselines3 code.
        env_config: the environment the policy drives; scripted policies take their
            :class:`RobotLimits` (and ray range) from it (default: ``EnvConfig()``); a
            trained policy's spaces are checked against it (default: its training env).
        trust_pickle: trained policies only: load with SB3's unpickling ``load`` (runs code
            from the file). None reads ``THOR_SIM_TRUST_PICKLE`` (off unless set to 1).
        **params: scripted-policy parameters (the dataclass fields; unknown ones are an
            error) or a plugin's keyword arguments. Trained policies take none.
    """
    if is_policy_plugin(spec):
        return _plugin_policy(str(spec), env_config, params)
    if not is_policy_path(spec) and str(spec) not in _POLICIES:
        from agents.policy_files.shipped import shipped_policy_dir
        from agents.policy_files.trained import load_trained_policy

        if params:
            raise ValueError(f"shipped policy {spec} takes no parameters, got {sorted(params)}")
        return load_trained_policy(
            shipped_policy_dir(str(spec)), env_config=env_config, trust_pickle=trust_pickle
        )
    if not is_policy_path(spec):
        cls = _POLICIES[str(spec)]
        valid = {f.name for f in fields(cls) if f.init and f.name not in cls.ENV_FIELDS}
        unknown = set(params) - valid
        if unknown:
            raise ValueError(
                f"unknown parameter(s) {sorted(unknown)} for policy {spec!r}; valid: {sorted(valid)}"
            )
        return cls.from_env(env_config if env_config is not None else EnvConfig(), **params)
    if params:
        raise ValueError(f"trained policy {spec} takes no parameters, got {sorted(params)}")
    path = Path(spec)
    if not path.exists():
        raise ValueError(
            f"unknown policy {str(spec)!r}: expected one of {available_policies()}, a plugin "
            "'module:Class', or the path of a trained policy (DIR or DIR/model.zip)"
        )
    from agents.policy_files.trained import load_trained_policy

    return load_trained_policy(path, env_config=env_config, trust_pickle=trust_pickle)


_TRAINED_NAMES: Final[tuple[str, ...]] = (
    "MODEL_FILE",
    "METADATA_FILE",
    "PolicyFileError",
    "TrainedPolicy",
    "load_trained_policy",
)


def __getattr__(name: str) -> Any:
    """Re-export the trained-policy names of :mod:`agents.policy_files.trained` (imported lazily: torch)."""
    if name in _TRAINED_NAMES:
        from agents.policy_files import trained

        return getattr(trained, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
