"""Building the SB3 policy of an archive from plain JSON and loading its checked weights."""

from __future__ import annotations

import inspect
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from agents.policy_files.allowlist import allowed_class, qualified_name
from agents.policy_files.archive import ModelArchive, pickled_global, plain_items
from agents.policy_files.files import TRUST_PICKLE_ENV, WEIGHTS_ENTRY, PolicyFileError
from agents.policy_files.kwargs import kwargs_text, normalise_kwargs
from agents.policy_files.metadata import PolicyMetadata


def _policy_class(archive: ModelArchive, meta: PolicyMetadata, meta_path: Path) -> type:
    """The SB3 policy class: policy.json's name and the zip's class reference must agree."""
    from_meta = (
        allowed_class("policy", meta.policy_class, f"{meta_path}: policy_class")
        if meta.policy_class is not None
        else None
    )
    from_zip = None
    entry = archive.data.get("policy_class")
    if entry is not None:
        payload = entry.get(":serialized:") if isinstance(entry, dict) else None
        ref = pickled_global(payload) if isinstance(payload, str) else None
        if ref is None:
            raise PolicyFileError(
                f"{archive.path}: policy_class is not a plain reference to a class (it is "
                "pickled by value: code the safe loader will not run); load a file you trust "
                f"with --trust-pickle / {TRUST_PICKLE_ENV}=1"
            )
        from_zip = allowed_class("policy", ref, f"{archive.path}: policy_class")
    if from_meta is not None and from_zip is not None and from_meta is not from_zip:
        raise PolicyFileError(
            f"{archive.path}: policy_class {qualified_name(from_zip)} differs from {meta_path}'s "
            f"{meta.policy_class!r}"
        )
    cls = from_meta or from_zip
    if cls is None:
        raise PolicyFileError(f"{archive.path}: no policy_class in the archive or {meta_path}")
    return cls


def build_policy(
    archive: ModelArchive, meta: PolicyMetadata, meta_path: Path, obs_space: Any, act_space: Any
) -> Any:
    """The SB3 policy of the archive, built from plain JSON and loaded with its weights."""
    import torch

    cls = _policy_class(archive, meta, meta_path)
    zip_kwargs = archive.data.get("policy_kwargs")
    kwargs: dict[str, Any] | None = None
    if zip_kwargs is not None:
        plain = plain_items(zip_kwargs)
        if not isinstance(plain, dict):
            raise PolicyFileError(f"{archive.path}: policy_kwargs must be an object, got {plain!r}")
        kwargs = normalise_kwargs(plain, f"{archive.path}: policy_kwargs")
    if meta.policy_kwargs is not None:
        from_meta = normalise_kwargs(meta.policy_kwargs, f"{meta_path}: policy_kwargs")
        if kwargs is not None and kwargs != from_meta:
            raise PolicyFileError(
                f"{archive.path}: policy_kwargs {kwargs_text(kwargs)} differ from {meta_path}'s "
                f"{kwargs_text(from_meta)}"
            )
        kwargs = from_meta
    if kwargs is None:
        raise PolicyFileError(f"{archive.path}: no policy_kwargs in the archive or {meta_path}")
    use_sde = archive.data.get("use_sde", meta.use_sde if meta.use_sde is not None else False)
    if not isinstance(use_sde, bool):
        raise PolicyFileError(f"{archive.path}: use_sde must be true or false, got {use_sde!r}")
    if meta.use_sde is not None and "use_sde" in archive.data and meta.use_sde != use_sde:
        raise PolicyFileError(f"{archive.path}: use_sde differs from {meta_path}'s")
    kwargs = dict(kwargs)
    if kwargs.pop("use_sde", use_sde) != use_sde:  # SAC repeats it in policy_kwargs
        raise PolicyFileError(f"{archive.path}: policy_kwargs use_sde differs from use_sde")
    if "use_sde" in inspect.signature(cls).parameters:
        kwargs["use_sde"] = use_sde
    elif use_sde:
        raise PolicyFileError(f"{archive.path}: use_sde is true but {cls.__name__} has no gSDE")
    try:
        with torch.random.fork_rng(devices=[]):  # construction draws init weights
            policy = cls(obs_space, act_space, lambda _: 0.0, **kwargs)
    except (TypeError, ValueError) as exc:
        raise PolicyFileError(
            f"{archive.path}: cannot build {cls.__name__} from {kwargs_text(kwargs)} ({exc})"
        ) from None
    expected = policy_state_dict(policy)
    check_weights(archive.weights, expected, archive.path)
    policy.load_state_dict(archive.weights, strict=True)
    policy.set_training_mode(False)
    return policy


def policy_state_dict(policy: Any) -> dict[str, Any]:
    return dict(policy.state_dict())


def check_weights(weights: Mapping[str, Any], expected: Mapping[str, Any], path: Path) -> None:
    """Same tensor names and shapes as the policy built for the env; all values finite."""
    import torch

    where = f"{path}:{WEIGHTS_ENTRY}"
    missing = sorted(set(expected) - set(weights))
    unexpected = sorted(set(weights) - set(expected))
    if missing or unexpected:
        raise PolicyFileError(
            f"{where}: tensors do not match the policy (missing {missing[:5]}, unexpected "
            f"{unexpected[:5]})"
        )
    for name, ref in expected.items():
        tensor = weights[name]
        if tuple(tensor.shape) != tuple(ref.shape):
            raise PolicyFileError(
                f"{where}: tensor {name!r} has shape {tuple(tensor.shape)}, the policy for this "
                f"env expects {tuple(ref.shape)}"
            )
        if not torch.is_floating_point(tensor):
            raise PolicyFileError(
                f"{where}: tensor {name!r} has dtype {tensor.dtype}; expected floating point"
            )
        if not bool(torch.isfinite(tensor).all()):
            n_bad = int((~torch.isfinite(tensor)).sum())
            raise PolicyFileError(
                f"{where}: tensor {name!r} has {n_bad} non-finite value(s) (NaN/inf); "
                "refusing a corrupt or diverged policy"
            )
