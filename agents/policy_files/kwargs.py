"""SB3 policy keyword arguments as plain JSON: validated on load, named on save.

``net_arch``, ``activation_fn``, ... are read from the plain JSON SB3 writes beside the
pickled ``policy_kwargs`` (and from ``policy.json``), with classes resolved through
:mod:`agents.policy_files.allowlist`; any keyword the safe loader cannot rebuild is refused.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Mapping
from typing import Any, Final

from agents.policy_files.allowlist import allowed_class, class_name
from agents.policy_files.files import PolicyFileError

_CLASS_REPR: Final[re.Pattern[str]] = re.compile(r"^<class '([A-Za-z_][\w.]*)'>$")

_KWARG_KINDS: Final[dict[str, str]] = {
    "activation_fn": "activation",
    "features_extractor_class": "features_extractor",
    "optimizer_class": "optimizer",
}
_BOOL_KWARGS: Final[tuple[str, ...]] = (
    "ortho_init",
    "full_std",
    "use_expln",
    "squash_output",
    "share_features_extractor",
    "normalize_images",
    "use_sde",
)
_FLOAT_KWARGS: Final[tuple[str, ...]] = ("log_std_init", "clip_mean")
_DICT_KWARGS: Final[tuple[str, ...]] = (
    "features_extractor_kwargs",
    "optimizer_kwargs",
    "prior_kwargs",  # agents.models.prior_policy.GoalPriorPolicy
)


def _class_ref(value: Any) -> str | None:
    """``module.Class`` from SB3's ``str`` of a class (``"<class 'torch.nn...ReLU'>"``)."""
    if isinstance(value, str):
        match = _CLASS_REPR.match(value)
        if match:
            return match.group(1)
    return None


def normalise_kwargs(raw: Mapping[str, Any], where: str) -> dict[str, Any]:
    """Validated policy keyword arguments with allow-listed classes resolved."""
    out: dict[str, Any] = {}
    for key, value in raw.items():
        label = f"{where}[{key!r}]"
        if key == "device":
            continue  # SB3's load drops it too: the device is ours to choose
        if key in _KWARG_KINDS:
            name = _class_ref(value) or value
            if not isinstance(name, str):
                raise PolicyFileError(f"{label} must be a class name, got {value!r}")
            out[key] = allowed_class(_KWARG_KINDS[key], name, label)
        elif key == "net_arch":
            out[key] = _net_arch(value, label)
        elif key in _BOOL_KWARGS:
            if not isinstance(value, bool):
                raise PolicyFileError(f"{label} must be true or false, got {value!r}")
            out[key] = value
        elif key == "n_critics":
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise PolicyFileError(f"{label} must be an integer >= 1, got {value!r}")
            out[key] = value
        elif key in _FLOAT_KWARGS:
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise PolicyFileError(f"{label} must be a number, got {value!r}")
            if not math.isfinite(value):
                raise PolicyFileError(f"{label} must be finite, got {value!r}")
            out[key] = float(value)
        elif key in _DICT_KWARGS:
            if value is None:
                out[key] = None
                continue
            if not isinstance(value, dict) or ":serialized:" in value:
                raise PolicyFileError(
                    f"{label} must be plain JSON (an object of numbers, strings, booleans); "
                    f"got {_short(value)}"
                )
            out[key] = value
        else:
            raise PolicyFileError(
                f"{label}: keyword {key!r} is not supported by the safe loader (supported: "
                f"{sorted(['net_arch', 'n_critics', *_FLOAT_KWARGS, *_KWARG_KINDS, *_BOOL_KWARGS, *_DICT_KWARGS])})"
            )
    return out


def _net_arch(value: Any, label: str) -> Any:
    def layers(v: Any) -> list[int]:
        if not isinstance(v, list) or not all(
            isinstance(n, int) and not isinstance(n, bool) and n >= 1 for n in v
        ):
            raise PolicyFileError(f"{label} must list positive layer sizes, got {v!r}")
        return list(v)

    if isinstance(value, dict):
        unknown = set(value) - {"pi", "vf", "qf"}
        if unknown:
            raise PolicyFileError(
                f"{label} has unknown key(s) {sorted(unknown)}; expected pi, vf (actor-critic) "
                "or pi, qf (SAC, TD3)"
            )
        return {k: layers(v) for k, v in value.items()}
    return layers(value)


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 120 else text[:117] + "..."


def describe_policy_kwargs(policy_kwargs: Mapping[str, Any]) -> dict[str, Any]:
    """``policy_kwargs`` with classes replaced by their allow-list names (for policy.json)."""
    out: dict[str, Any] = {}
    for key, value in policy_kwargs.items():
        if key in _KWARG_KINDS and isinstance(value, type):
            out[key] = class_name(value, _KWARG_KINDS[key])
        elif key == "net_arch" and isinstance(value, tuple):
            out[key] = list(value)
        else:
            json.dumps(value)  # anything else must already be plain JSON
            out[key] = value
    return out


def kwargs_text(kwargs: Mapping[str, Any]) -> str:
    return (
        "{"
        + ", ".join(
            f"{k}: {v.__name__ if isinstance(v, type) else v!r}" for k, v in sorted(kwargs.items())
        )
        + "}"
    )
