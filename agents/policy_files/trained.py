"""Trained stable-baselines3 policies on disk: written by :mod:`agents.training.train` or by plain
SB3 code, loaded safely.

A trained policy is a directory holding::

    model.zip     stable-baselines3's archive (``model.save``)
    policy.json   our metadata: algo, observation key order, env config, the policy class
                  and its keyword arguments *by name* (written by ``thor-sim policy train``)

A zip from plain SB3 code (PPO, A2C, SAC, TD3 on the env's Dict observation with
``MultiInputPolicy``, or on ``gymnasium.wrappers.FlattenObservation`` of it) evaluates by
path without ``policy.json``: the observation handling is read from the plain JSON fields
SB3 writes beside each pickled space and checked against the env (:mod:`agents.policy_files.plain`);
DQN (discrete actions) is refused.

Loading never executes code from these files. SB3's own ``load`` unpickles the
``:serialized:`` entries of the archive's ``data`` JSON with cloudpickle, which runs any
code a crafted file contains. :func:`load_trained_policy` instead

1. opens the archive with :mod:`zipfile` and parses ``data`` as plain JSON; pickled
   entries are never unpickled (only the class reference SB3 stores for ``policy_class``
   is read, by tokenising the pickle stream with :mod:`pickletools` without running it);
2. rebuilds the observation and action spaces from the env config and checks them against
   the plain fields SB3 writes beside each pickled space (``_shape``, ``dtype``, ``low``,
   ``high``), and against the env the policy was trained in;
3. takes the policy class and its keyword arguments (``net_arch``, ``activation_fn``, ...)
   from plain JSON, resolving class names through an allow-list
   (:func:`allowed_class_names`);
4. builds the SB3 policy and loads ``policy.pth`` with ``torch.load(weights_only=True)``,
   refusing missing, unexpected, mis-shaped or non-finite tensors.

Every problem is a :class:`PolicyFileError` (a ``ValueError``) whose one-line message
names the file. Files you trust that the safe loader cannot read (custom classes) load
with SB3's unpickling ``load`` only on explicit request: ``trust_pickle=True`` or the
environment variable ``THOR_SIM_TRUST_PICKLE=1``.

This module holds :class:`TrainedPolicy` and :func:`load_trained_policy` and re-exports
the names of the modules doing each step: :mod:`agents.policy_files.files` (paths, errors,
opt-in), :mod:`agents.policy_files.metadata` (``policy.json``), :mod:`agents.policy_files.archive` (the archive
without unpickling), :mod:`agents.policy_files.spaces` (space rebuild and checks),
:mod:`agents.policy_files.allowlist` (allowed classes), :mod:`agents.policy_files.kwargs` (policy keyword
arguments) and :mod:`agents.policy_files.build` (policy construction and weight checks).
"""

import logging
import zipfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from agents.models.planner_entry import (
    REFERENCE_ENTRY,
    REFERENCE_METADATA_KEY,
    reference_planner,
    with_reference,
    with_reference_space,
)
from agents.policy_files.allowlist import allowed_class_names, class_name, register_allowed_class
from agents.policy_files.archive import ModelArchive, pickled_global, read_model_archive
from agents.policy_files.build import build_policy, check_weights, policy_state_dict
from agents.policy_files.files import (
    DATA_ENTRY,
    LOADABLE_ALGOS,
    METADATA_FILE,
    METADATA_FORMAT,
    MODEL_FILE,
    TRUST_PICKLE_ENV,
    WEIGHTS_ENTRY,
    PolicyFileError,
    PolicyFileNotFoundError,
    policy_files,
    resolve_model_path,
    trust_pickle_from_env,
)
from agents.policy_files.kwargs import describe_policy_kwargs
from agents.policy_files.metadata import (
    PolicyMetadata,
    policy_metadata,
    read_metadata,
    training_env_config,
)
from agents.policy_files.plain import (
    PLAIN_ALGOS,
    ObservationLayout,
    check_action_space,
    infer_algo,
    observation_layout,
)
from agents.policy_files.spaces import (
    action_space,
    check_space,
    compare_env_spaces,
    flat_observation_space,
    observation_dict_space,
)
from agents.protocol import flatten_observation
from envs.config import EnvConfig

__all__ = [
    "DATA_ENTRY",
    "LOADABLE_ALGOS",
    "METADATA_FILE",
    "METADATA_FORMAT",
    "MODEL_FILE",
    "TRUST_PICKLE_ENV",
    "WEIGHTS_ENTRY",
    "ModelArchive",
    "PolicyFileError",
    "PolicyFileNotFoundError",
    "PolicyMetadata",
    "TrainedPolicy",
    "action_space",
    "allowed_class_names",
    "class_name",
    "describe_policy_kwargs",
    "flat_observation_space",
    "load_trained_policy",
    "observation_dict_space",
    "pickled_global",
    "policy_files",
    "policy_metadata",
    "read_metadata",
    "read_model_archive",
    "register_allowed_class",
    "resolve_model_path",
    "training_env_config",
    "trained_env_overrides",
    "trust_pickle_from_env",
]

logger = logging.getLogger(__name__)


class TrainedPolicy:
    """A stable-baselines3 policy trained on the env's flattened or Dict observations.

    Flat models: accepts the env's Dict observations (single or batched) and flattens them
    in the training key order (``policy.json``, or the env's order for a plain zip); flat
    observations pass through. Dict models (``MultiInputPolicy``): the Dict observation
    goes to SB3 as is.

    Attributes:
        policy: the SB3 policy module (``ActorCriticPolicy``); ``predict`` is SB3's.
        keys: observation key order.
        metadata: ``policy.json`` (for a plain zip: what was inferred, ``source: sb3-zip``).
        path: the ``model.zip``.
        trusted: True when loaded with SB3's unpickling ``load`` (explicit opt-in).
        dict_observation: True for a Dict-observation model.
        reference: the scripted planner whose action the policy observes as the entry
            ``reference`` (:mod:`agents.models.planner_entry`; added to Dict observations that lack
            it), or None.
    """

    def __init__(
        self,
        policy: Any,
        keys: tuple[str, ...],
        metadata: dict[str, Any],
        path: Path,
        *,
        trusted: bool = False,
        dict_observation: bool = False,
        reference: Any = None,
    ) -> None:
        self.policy = policy
        self.reference = reference
        self.keys = keys
        self.metadata = metadata
        self.path = path
        self.trusted = trusted
        self.dict_observation = dict_observation
        shape = policy.observation_space.shape
        self.obs_dim = None if dict_observation or shape is None else int(np.prod(shape))

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, Any]:
        """SB3 ``predict`` on the flattened (or Dict) observation: actions (2,) or (N, 2)."""
        if self.dict_observation:
            if not isinstance(observation, Mapping):
                raise ValueError(
                    f"policy {self.path} observes the env's Dict observation, got "
                    f"{type(observation).__name__}"
                )
            missing = [k for k in self.keys if k not in observation]
            if missing:
                raise ValueError(f"policy {self.path}: observation lacks entries {missing}")
            obs = {k: np.asarray(observation[k], dtype=np.float32) for k in self.keys}
            return self.policy.predict(obs, state, episode_start, deterministic)
        flat = observation
        if isinstance(observation, Mapping):
            if self.reference is not None and REFERENCE_ENTRY not in observation:
                observation = with_reference(observation, self.reference, episode_start)
            flat = flatten_observation(observation, self.keys)
        flat = np.asarray(flat)
        if flat.shape[-1] != self.obs_dim:
            raise ValueError(
                f"policy {self.path} expects {self.obs_dim} observation values, got "
                f"{flat.shape[-1]}; evaluate it with the env config it was trained on "
                f"({self.metadata.get('env_config', {})})"
            )
        return self.policy.predict(flat, state, episode_start, deterministic)

    @property
    def env_config(self) -> dict[str, Any]:
        """The env config overrides the policy was trained with."""
        return dict(self.metadata.get("env_config", {}))


def load_trained_policy(
    spec: str | Path,
    *,
    env_config: EnvConfig | None = None,
    trust_pickle: bool | None = None,
) -> TrainedPolicy:
    """Load ``DIR`` (or ``DIR/model.zip``) without executing code from the files.

    Args:
        spec: the run directory or its ``model.zip``; ``policy.json`` sits beside the zip.
        env_config: the env the policy will drive; its spaces must match the training
            env's (default: the env config recorded in ``policy.json``).
        trust_pickle: load with SB3's unpickling ``load`` (runs code from the file; for
            files you trust only). None reads ``THOR_SIM_TRUST_PICKLE``.

    Raises:
        PolicyFileError: any problem, naming the file (``PolicyFileNotFoundError`` when a
            file is missing).
    """
    path, meta_path = policy_files(spec)
    trust = trust_pickle_from_env() if trust_pickle is None else bool(trust_pickle)
    if not meta_path.is_file():
        return _load_plain_zip(path, env_config, trust)
    meta = read_metadata(meta_path)
    trained_config = training_env_config(meta, meta_path)
    config = env_config if env_config is not None else trained_config
    trained_space = observation_dict_space(trained_config)
    dict_space = observation_dict_space(config)
    if env_config is not None:
        compare_env_spaces(trained_space, dict_space, str(path))
    planner = _reference_planner(meta, meta_path, config)
    if planner is not None:
        dict_space = with_reference_space(dict_space)
    # The policy reads its own entries (in its order); entries the env added later (a
    # newer observation schema) are not part of its input and do not stop it loading.
    env_keys = tuple(dict_space.spaces)
    missing = [k for k in meta.observation_keys if k not in env_keys]
    if missing:
        raise PolicyFileError(
            f"{meta_path}: observation_keys {list(meta.observation_keys)} name entries the "
            f"env's observation {sorted(env_keys)} lacks: the env has no {missing}"
        )
    obs_space = flat_observation_space(dict_space, meta.observation_keys)
    act_space = action_space()
    if trust:
        sb3_policy = _load_with_pickle(path, meta.algo)
        check_weights(policy_state_dict(sb3_policy), policy_state_dict(sb3_policy), path)
        if sb3_policy.observation_space.shape != obs_space.shape:
            raise PolicyFileError(
                f"{path}: observation_space shape {sb3_policy.observation_space.shape} differs "
                f"from the env's {obs_space.shape}"
            )
    else:
        archive = read_model_archive(path)
        hint = f" (env n_people={config.n_people}, n_rays={config.n_rays})"
        check_space(archive.data, "observation_space", obs_space, path, hint)
        check_space(archive.data, "action_space", act_space, path, "")
        sb3_policy = build_policy(archive, meta, meta_path, obs_space, act_space)
    return TrainedPolicy(
        sb3_policy, meta.observation_keys, meta.raw, path, trusted=trust, reference=planner
    )


def _reference_planner(meta: PolicyMetadata, meta_path: Path, config: EnvConfig) -> Any:
    """The scripted planner computing the ``reference`` entry the policy observes
    (``policy.json`` :data:`REFERENCE_METADATA_KEY`), built for ``config``; None without."""
    name = meta.raw.get(REFERENCE_METADATA_KEY)
    if name is None:
        return None
    try:
        return reference_planner(name, config)
    except ValueError as exc:
        raise PolicyFileError(f"{meta_path}: {REFERENCE_METADATA_KEY}: {exc}") from None


def trained_env_overrides(spec: str | Path, *, predictor: str | None = None) -> dict[str, Any]:
    """The env config overrides recorded in ``policy.json`` beside the model (errors name
    the file); ``{}`` for a plain SB3 zip without one.

    ``predictor`` (the one given on the command line, if any) replaces the recorded one. A
    file never chooses code to run: without it, a recorded predictor that is a plugin
    (``module:attribute`` or an entry-point name) is a :class:`PolicyFileError` naming
    the key."""
    _, meta_path = policy_files(spec)
    if not meta_path.is_file():
        return {} if predictor is None else {"predictor": predictor}
    meta = read_metadata(meta_path)
    training_env_config(meta, meta_path)  # a bad policy.json is named as such
    overrides = dict(meta.env_config)
    if predictor is not None:
        return {**overrides, "predictor": predictor}
    recorded = overrides.get("predictor")
    from predictors.registry import is_predictor_plugin

    if is_predictor_plugin(recorded):
        raise PolicyFileError(
            f"{meta_path}: env_config.predictor {recorded!r} names a plugin, and a file may "
            f"not choose code to run; pass it yourself (--predictor {recorded}) or choose "
            "another predictor"
        )
    return overrides


def _load_plain_zip(path: Path, env_config: EnvConfig | None, trust: bool) -> TrainedPolicy:
    """A zip from plain SB3 code: observation handling inferred from its plain JSON and
    checked against the env (``env_config``, default ``EnvConfig()``)."""
    config = env_config if env_config is not None else EnvConfig()
    dict_space = observation_dict_space(config)
    hint = (
        f" (env n_people={config.n_people}, n_rays={config.n_rays}, ray_range={config.ray_range}"
        "; no policy.json beside it: read as a plain stable-baselines3 zip and checked against "
        "this env, whose settings come from --env / the sweep's env)"
    )
    archive = read_model_archive(path)  # plain JSON and tensors only, also when trusting
    layout: ObservationLayout = observation_layout(archive.data, dict_space, path, hint)
    act_space = action_space()
    check_action_space(archive.data, act_space, path)
    algo = infer_algo(archive.data, path)
    if algo not in PLAIN_ALGOS:
        raise PolicyFileError(f"{path}: {algo.upper()} models cannot drive this env")
    obs_space = (
        type(dict_space)({k: dict_space.spaces[k] for k in layout.keys})
        if layout.kind == "dict"
        else flat_observation_space(dict_space, layout.keys)
    )
    raw = {
        "source": "sb3-zip",
        "algo": algo,
        "observation": layout.kind,
        "observation_keys": list(layout.keys),
        "env_config": {},
        "sb3_version": archive.sb3_version,
    }
    if trust:
        sb3_policy = _load_with_pickle(path, algo)
    else:
        meta = PolicyMetadata(
            algo=algo,
            observation_keys=layout.keys,
            env_config={},
            policy_class=None,
            policy_kwargs=None,
            use_sde=None,
            raw=raw,
        )
        sb3_policy = build_policy(archive, meta, path, obs_space, act_space)
    return TrainedPolicy(
        sb3_policy,
        layout.keys,
        raw,
        path,
        trusted=trust,
        dict_observation=layout.kind == "dict",
    )


def _load_with_pickle(path: Path, algo: str) -> Any:
    """SB3's own ``load`` (unpickles the file: trusted files only)."""
    from stable_baselines3 import A2C, PPO, SAC, TD3

    try:
        with zipfile.ZipFile(path) as archive:
            members = set(archive.namelist())
    except (zipfile.BadZipFile, zipfile.LargeZipFile, OSError, EOFError) as exc:
        raise PolicyFileError(f"{path}: not a readable zip archive ({exc})") from None
    if not any(name.endswith("optimizer.pth") for name in members):
        # SB3's load needs the optimizer states (policy.optimizer.pth, actor.optimizer.pth,
        # ...); thor-sim writes policy files without them and reads them safely.
        raise PolicyFileError(
            f"{path}: has no optimizer state (*optimizer.pth), which SB3's unpickling load "
            "needs; a policy file written by thor-sim loads without --trust-pickle"
        )
    logger.warning("loading %s with SB3's unpickling load (trust_pickle): it can run code", path)
    try:
        model = {"ppo": PPO, "a2c": A2C, "sac": SAC, "td3": TD3}[algo].load(path, device="cpu")
    except Exception as exc:  # noqa: BLE001 - whatever SB3 raises, the file is at fault
        raise PolicyFileError(
            f"{path}: SB3 could not load it ({type(exc).__name__}: {exc})"
        ) from None
    return model.policy
