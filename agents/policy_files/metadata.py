"""``policy.json``: the metadata written beside a trained ``model.zip`` and read back.

Holds the algo, the observation key order, the env config overrides, from format 2 the
policy class and its keyword arguments by allow-list name and, for policies trained since
recordings were recorded, ``training_recordings``: the recordings the training env drew
episodes from, a list of ``{"name", "hash"}`` as in predictor checkpoints
(:mod:`thor_sim.data.provenance`). A file without the key is "training recordings unknown".
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from agents.policy_files.allowlist import class_name
from agents.policy_files.files import (
    LOADABLE_ALGOS,
    METADATA_FILE,
    METADATA_FORMAT,
    PolicyFileError,
    PolicyFileNotFoundError,
    policy_files,
)
from agents.policy_files.kwargs import describe_policy_kwargs
from envs.config import EnvConfig
from thor_sim.data.errors import DataError
from thor_sim.data.provenance import RecordingRef, parse_refs

TRAINING_RECORDINGS_KEY = "training_recordings"
"""The ``policy.json`` key of the recordings a policy was trained on."""


@dataclass(frozen=True)
class PolicyMetadata:
    """The contents of ``policy.json``.

    Attributes:
        algo: ``ppo`` or ``a2c``.
        observation_keys: Dict observation keys in flattening order.
        env_config: env config overrides the policy was trained with.
        policy_class: allow-list name of the SB3 policy class (None in format-1 files).
        policy_kwargs: the policy's keyword arguments, classes by allow-list name (None in
            format-1 files).
        use_sde: gSDE exploration (None in format-1 files).
        raw: the whole JSON object.
        training_recordings: the recordings the training env drew episodes from (names +
            content hashes); None = unknown (saved before they were recorded).
    """

    algo: str
    observation_keys: tuple[str, ...]
    env_config: dict[str, Any]
    policy_class: str | None
    policy_kwargs: dict[str, Any] | None
    use_sde: bool | None
    raw: dict[str, Any]
    training_recordings: tuple[RecordingRef, ...] | None = None


def read_metadata(path: Path) -> PolicyMetadata:
    """Parse and validate ``policy.json`` (``path``); errors name the file and the field."""
    if not path.is_file():
        raise PolicyFileNotFoundError(
            f"{path} is missing: a trained policy needs the metadata written by "
            "`thor-sim policy train`"
        )
    try:
        raw = json.loads(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError:
        raise PolicyFileError(f"{path}: not UTF-8 text; expected JSON") from None
    except json.JSONDecodeError as exc:
        raise PolicyFileError(
            f"{path}: expected JSON with 'algo' and 'observation_keys' (line {exc.lineno} "
            f"column {exc.colno}: {exc.msg})"
        ) from None
    if not isinstance(raw, dict):
        raise PolicyFileError(f"{path}: expected a JSON object, got {type(raw).__name__}")
    for key in ("algo", "observation_keys"):
        if key not in raw:
            raise PolicyFileError(f"{path}: expected JSON with 'algo' and 'observation_keys'")
    algo = raw["algo"]
    if algo not in LOADABLE_ALGOS:
        raise PolicyFileError(
            f"{path}: unknown algo {algo!r}; expected one of {sorted(LOADABLE_ALGOS)}"
        )
    keys = raw["observation_keys"]
    if (
        not isinstance(keys, list)
        or not keys
        or not all(isinstance(k, str) for k in keys)
        or len(set(keys)) != len(keys)
    ):
        raise PolicyFileError(
            f"{path}: 'observation_keys' must be a non-empty list of distinct names, got {keys!r}"
        )
    env_config = raw.get("env_config", {})
    if not isinstance(env_config, dict):
        raise PolicyFileError(f"{path}: 'env_config' must be an object, got {env_config!r}")
    policy_class = raw.get("policy_class")
    if policy_class is not None and not isinstance(policy_class, str):
        raise PolicyFileError(f"{path}: 'policy_class' must be a name, got {policy_class!r}")
    policy_kwargs = raw.get("policy_kwargs")
    if policy_kwargs is not None and not isinstance(policy_kwargs, dict):
        raise PolicyFileError(f"{path}: 'policy_kwargs' must be an object, got {policy_kwargs!r}")
    use_sde = raw.get("use_sde")
    if use_sde is not None and not isinstance(use_sde, bool):
        raise PolicyFileError(f"{path}: 'use_sde' must be true or false, got {use_sde!r}")
    refs = None
    if TRAINING_RECORDINGS_KEY in raw:
        try:
            refs = parse_refs(
                raw[TRAINING_RECORDINGS_KEY], file=str(path), key=TRAINING_RECORDINGS_KEY
            )
        except DataError as exc:
            raise PolicyFileError(str(exc)) from None
    return PolicyMetadata(
        algo=algo,
        observation_keys=tuple(keys),
        env_config=env_config,
        policy_class=policy_class,
        policy_kwargs=policy_kwargs,
        use_sde=use_sde,
        raw=raw,
        training_recordings=refs,
    )


def policy_metadata(
    model: Any,
    algo: str,
    observation_keys: list[str],
    env_config: Mapping[str, Any],
    training_recordings: Sequence[RecordingRef] | None = None,
) -> dict[str, Any]:
    """The loader's part of ``policy.json`` for an SB3 ``model`` (classes by allow-list name),
    with ``training_recordings`` (the recordings the training env drew from) when given.

    Raises ValueError when the model uses a class the safe loader could not rebuild.
    """
    if algo not in LOADABLE_ALGOS:
        raise ValueError(f"algo must be one of {list(LOADABLE_ALGOS)}, got {algo!r}")
    refs = (
        {}
        if training_recordings is None
        else {TRAINING_RECORDINGS_KEY: [ref.to_dict() for ref in training_recordings]}
    )
    return {
        "format": METADATA_FORMAT,
        "algo": algo,
        "observation_keys": list(observation_keys),
        "env_config": dict(env_config),
        "policy_class": class_name(type(model.policy), "policy"),
        "policy_kwargs": describe_policy_kwargs(model.policy_kwargs),
        "use_sde": bool(model.use_sde),
        **refs,
    }


def policy_training_recordings(path: str | Path) -> tuple[RecordingRef, ...] | None:
    """The recordings trained policy ``path`` (its directory, ``model.zip`` or
    ``policy.json``) was trained on; None = unknown (no ``policy.json``, or one saved before
    they were recorded). A malformed value is a :class:`PolicyFileError` naming the file."""
    path = Path(path)
    meta_path = path if path.name == METADATA_FILE else policy_files(path)[1]
    if not meta_path.is_file():
        return None
    return read_metadata(meta_path).training_recordings


def training_env_config(meta: PolicyMetadata, meta_path: Path) -> EnvConfig:
    """The env config recorded in ``policy.json`` (errors name the file)."""
    try:
        return EnvConfig.from_kwargs(**meta.env_config)
    except (TypeError, ValueError) as exc:
        raise PolicyFileError(f"{meta_path}: env_config: {exc}") from None
