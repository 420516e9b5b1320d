"""The classes a policy file may name, by kind: the safe loader imports nothing else.

A policy file names its SB3 policy class and the classes in its keyword arguments
(activation, features extractor, optimizer) by name; names resolve through this table to
classes imported from our own dependencies, never from anything the file says.
"""

from __future__ import annotations

import importlib
from typing import Final

from agents.policy_files.files import TRUST_PICKLE_ENV, PolicyFileError

# kind -> accepted name -> "module:attribute". Only these classes can be named by a policy
# file; they are imported from our own dependencies, never from anything the file says.
_ALLOWED: Final[dict[str, dict[str, str]]] = {
    "policy": {
        "ActorCriticPolicy": "stable_baselines3.common.policies:ActorCriticPolicy",
        "MlpPolicy": "stable_baselines3.common.policies:ActorCriticPolicy",
        # plain SB3 zips (no policy.json): Dict observations and the off-policy algorithms
        "MultiInputActorCriticPolicy": "stable_baselines3.common.policies:MultiInputActorCriticPolicy",
        "SACPolicy": "stable_baselines3.sac.policies:SACPolicy",
        "SACMultiInputPolicy": "stable_baselines3.sac.policies:MultiInputPolicy",
        "TD3Policy": "stable_baselines3.td3.policies:TD3Policy",
        "TD3MultiInputPolicy": "stable_baselines3.td3.policies:MultiInputPolicy",
        # The project's residual policy (agents.models.prior_policy; imported when named).
        "GoalPriorPolicy": "agents.models.prior_policy:GoalPriorPolicy",
        "ReferencePriorPolicy": "agents.models.prior_policy:ReferencePriorPolicy",
    },
    "activation": {
        name: f"torch.nn:{name}"
        for name in (
            "CELU",
            "ELU",
            "GELU",
            "Hardtanh",
            "Identity",
            "LeakyReLU",
            "Mish",
            "ReLU",
            "ReLU6",
            "SELU",
            "SiLU",
            "Sigmoid",
            "Softplus",
            "Tanh",
        )
    },
    "features_extractor": {
        "FlattenExtractor": "stable_baselines3.common.torch_layers:FlattenExtractor",
        "CombinedExtractor": "stable_baselines3.common.torch_layers:CombinedExtractor",
        # The project's people-as-a-set extractor (agents.models.extractor; imported when named).
        "PeopleSetExtractor": "agents.models.extractor:PeopleSetExtractor",
    },
    "optimizer": {name: f"torch.optim:{name}" for name in ("Adam", "AdamW", "RMSprop", "SGD")},
}


# Qualified names under which earlier versions of thor-sim pickled the project's classes
# (before agents/ had subpackages): accepted for the allow-listed class of the same short
# name, here only, never through a generic dotted-path import.
_FORMER_QUALIFIED_NAMES: Final[dict[str, dict[str, str]]] = {
    "policy": {
        "agents.prior_policy.GoalPriorPolicy": "GoalPriorPolicy",
        "agents.prior_policy.ReferencePriorPolicy": "ReferencePriorPolicy",
    },
    "features_extractor": {"agents.extractor.PeopleSetExtractor": "PeopleSetExtractor"},
}


def register_allowed_class(kind: str, name: str, target: str) -> None:
    """Allow policy files to name ``target`` (``"module:Class"``) as ``name`` of ``kind``.

    ``kind`` is ``policy``, ``activation``, ``features_extractor`` or ``optimizer``. The
    module is imported only when a file names the class.
    """
    if kind not in _ALLOWED:
        raise ValueError(f"kind must be one of {sorted(_ALLOWED)}, got {kind!r}")
    module, sep, attr = target.partition(":")
    if not sep or not module or not attr:
        raise ValueError(f"target must be 'module:Class', got {target!r}")
    _ALLOWED[kind][name] = target


def allowed_class_names(kind: str) -> list[str]:
    """Names a policy file may use for classes of ``kind`` (see :func:`register_allowed_class`)."""
    return sorted(_ALLOWED[kind])


def _import_target(target: str) -> type:
    module, _, attr = target.partition(":")
    return getattr(importlib.import_module(module), attr)


def qualified_name(cls: type) -> str:
    return f"{cls.__module__}.{cls.__qualname__}"


def allowed_class(kind: str, name: str, where: str) -> type:
    """The allow-listed class ``name`` (short or fully qualified) of ``kind``.

    A fully qualified name also matches an entry registered under another short name
    (``stable_baselines3.sac.policies.MultiInputPolicy`` is ``SACMultiInputPolicy``)."""
    table = _ALLOWED[kind]
    name = _FORMER_QUALIFIED_NAMES.get(kind, {}).get(name, name)
    short = name.rsplit(".", 1)[-1]
    if short in table:
        cls = _import_target(table[short])
        module = table[short].partition(":")[0]
        if "." not in name or name in (qualified_name(cls), f"{module}.{short}"):
            return cls
    if "." in name:
        for target in table.values():
            module, _, attr = target.partition(":")
            if attr == short and name == f"{module}.{attr}":
                cls = _import_target(target)
                if qualified_name(cls) == name:
                    return cls
    raise PolicyFileError(
        f"{where}: {kind.replace('_', ' ')} {name!r} is not on the safe loader's allow-list "
        f"{sorted(table)}; load a file you trust with --trust-pickle / {TRUST_PICKLE_ENV}=1"
    )


def class_name(cls: type, kind: str) -> str:
    """The allow-list name under which ``cls`` is written to ``policy.json``."""
    for name, target in sorted(_ALLOWED[kind].items()):
        if _import_target(target) is cls and not (kind == "policy" and name == "MlpPolicy"):
            return name
    raise ValueError(
        f"{qualified_name(cls)} is not an allowed {kind} class; allowed: {allowed_class_names(kind)}"
    )
