"""A plain stable-baselines3 ``model.zip`` (no ``policy.json``): what it observes and acts.

SB3 writes plain JSON fields beside each pickled space in the zip's ``data`` entry; this
module reads only those (never the pickles) and checks them against the env's spaces
(:class:`envs.observation.ObservationSchema`):

* a ``Dict`` observation space (``MultiInputPolicy``): the ``spaces`` field is the text
  ``"{'forecast': Box(-50.0, 50.0, (48,), float32), ...}"``; every entry's name, shape,
  dtype and (scalar) bounds must equal the env's;
* a flat ``Box`` (trained on ``gymnasium.wrappers.FlattenObservation`` of the env): its
  ``_shape``, ``dtype`` and the ``low``/``high`` printouts must equal the env's Dict
  flattened in its key order (gymnasium's ``flatten``); a differing bound names the entry.

Either may lack the entries the schema added later (``ADDITIVE_ENTRIES`` of
:mod:`envs.observation`, e.g. ``people_interpolated``): the model is given its own entries.

The action space must be the env's ``Box(-1, 1, (2,), float32)``: a ``Discrete`` action
space (DQN) is refused, thor-sim has no discretising wrapper. :func:`infer_algo` names the
algorithm from the hyper-parameter fields SB3 writes (only for messages and the
trusted-pickle path).
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np

from agents.policy_files.files import PolicyFileError
from agents.policy_files.spaces import _parse_array_str, check_space

PLAIN_ALGOS: Final[tuple[str, ...]] = ("ppo", "a2c", "sac", "td3")
"""Algorithms whose plain zips evaluate (continuous actions)."""

_ENTRY: Final[re.Pattern[str]] = re.compile(r"'(?P<key>[^']+)':\s*(?P<kind>\w+)\(")
_BOX_TAIL: Final[re.Pattern[str]] = re.compile(r"\((?P<shape>[\d,\s]*)\),\s*(?P<dtype>\w+)\s*$")


@dataclass(frozen=True)
class ObservationLayout:
    """How a model observes the env.

    Attributes:
        kind: ``dict`` (the env's Dict observation as is) or ``flat`` (flattened).
        keys: observation entries in the model's order (``flat``: the flattening order).
    """

    kind: str
    keys: tuple[str, ...]


@dataclass(frozen=True)
class _BoxText:
    shape: tuple[int, ...]
    dtype: str
    low: float | None  # None: not one scalar in the printout
    high: float | None


def _split_entries(text: str) -> list[tuple[str, str, str]]:
    """(key, kind, body) of each ``'key': Kind(body)`` in SB3's text of a Dict space."""
    matches = list(_ENTRY.finditer(text))
    out = []
    for i, m in enumerate(matches):
        end = matches[i + 1].start() if i + 1 < len(matches) else len(text)
        body = text[m.end() : end].rstrip().rstrip("}").rstrip().rstrip(",").rstrip()
        if not body.endswith(")"):
            raise ValueError(f"entry {m.group('key')!r}: unterminated {m.group('kind')}(...)")
        out.append((m.group("key"), m.group("kind"), body[:-1]))
    return out


def _parse_box(body: str) -> _BoxText | None:
    tail = _BOX_TAIL.search(body)
    if tail is None:
        return None
    shape = tuple(int(n) for n in tail.group("shape").replace(" ", "").split(",") if n)
    bounds = body[: tail.start()].rstrip().rstrip(",")

    def scalar(text: str) -> float | None:
        try:
            return float(text)
        except ValueError:
            return None

    parts = [p.strip() for p in bounds.split(",")] if "[" not in bounds else []
    low, high = (scalar(parts[0]), scalar(parts[1])) if len(parts) == 2 else (None, None)
    return _BoxText(shape=shape, dtype=tail.group("dtype"), low=low, high=high)


def dict_entries(entry: Mapping[str, Any], path: Path) -> dict[str, _BoxText]:
    """The entries of a Dict observation space from SB3's plain ``spaces`` text."""
    text = entry.get("spaces")
    if not isinstance(text, str):
        raise PolicyFileError(
            f"{path}: observation_space is a Dict without a plain 'spaces' field; it cannot be "
            "checked without unpickling"
        )
    try:
        parts = _split_entries(text)
    except ValueError as exc:
        raise PolicyFileError(f"{path}: observation_space spaces: {exc}") from None
    if not parts:
        raise PolicyFileError(f"{path}: observation_space is a Dict with no entries ({text[:80]})")
    out: dict[str, _BoxText] = {}
    for key, kind, body in parts:
        box = _parse_box(body) if kind == "Box" else None
        if box is None:
            raise PolicyFileError(
                f"{path}: observation entry {key!r} is {kind}({body[:60]}); the env's entries are "
                "1-D float32 Box spaces"
            )
        out[key] = box
    return out


def _uniform(values: np.ndarray) -> float | None:
    flat = values.ravel()
    return float(flat[0]) if flat.size and bool(np.all(flat == flat[0])) else None


def _same(a: float, b: float) -> bool:
    if math.isinf(a) or math.isinf(b):
        return a == b
    return math.isclose(a, b, rel_tol=1e-6, abs_tol=1e-7)


def check_dict_observation(
    entry: Mapping[str, Any], dict_space: Any, path: Path, hint: str
) -> ObservationLayout:
    """The model's Dict entries against the env's, naming the first entry that differs."""
    from envs.observation import ADDITIVE_ENTRIES

    model = dict_entries(entry, path)
    env = dict_space.spaces
    for key in model:
        if key not in env:
            raise PolicyFileError(
                f"{path}: observation entry {key!r} of the model is not in this env's "
                f"observation (entries {list(env)})"
            )
    for key in env:
        if key not in model and key not in ADDITIVE_ENTRIES:
            raise PolicyFileError(
                f"{path}: this env's observation entry {key!r} is not in the model's observation "
                f"space (the model has {list(model)}): it was trained on another observation"
            )
    for key, box in model.items():
        space = env[key]
        if box.shape != space.shape:
            raise PolicyFileError(
                f"{path}: observation entry {key!r} has shape {box.shape} in the model but "
                f"{space.shape} in this env{hint}"
            )
        if box.dtype != space.dtype.name:
            raise PolicyFileError(
                f"{path}: observation entry {key!r} has dtype {box.dtype} in the model but "
                f"{space.dtype.name} in this env"
            )
        for bound, value in (("low", box.low), ("high", box.high)):
            env_value = _uniform(getattr(space, bound))
            if value is not None and (env_value is None or not _same(value, env_value)):
                raise PolicyFileError(
                    f"{path}: observation entry {key!r} {bound} is {value} in the model but "
                    f"{env_value if env_value is not None else 'per-element'} in this env{hint}"
                )
    if list(model) != [k for k in env if k in model]:
        raise PolicyFileError(
            f"{path}: observation entries are in the order {list(model)} in the model but "
            f"{list(env)} in this env"
        )
    return ObservationLayout(kind="dict", keys=tuple(model))


def check_flat_observation(
    data: Mapping[str, Any], dict_space: Any, path: Path, hint: str
) -> ObservationLayout:
    """A flat Box model against the env's Dict flattened in key order; a differing bound
    names the entry it falls in."""
    from agents.policy_files.spaces import flat_observation_space
    from envs.observation import ADDITIVE_ENTRIES

    keys = tuple(dict_space.spaces)
    entry = data["observation_space"]
    shape = entry.get("_shape", entry.get("shape"))
    older = tuple(k for k in keys if k not in ADDITIVE_ENTRIES)  # before the additive entries
    if isinstance(shape, list) and tuple(shape) == flat_observation_space(dict_space, older).shape:
        keys = older
    flat = flat_observation_space(dict_space, keys)
    sizes = [int(np.prod(dict_space.spaces[k].shape)) for k in keys]
    if isinstance(shape, list) and tuple(shape) != flat.shape:
        layout = ", ".join(f"{k} {n}" for k, n in zip(keys, sizes, strict=True))
        raise PolicyFileError(
            f"{path}: observation_space is a flat Box of shape {tuple(shape)}, this env's "
            f"observation flattened (gymnasium FlattenObservation) is {flat.shape} "
            f"({layout}){hint}"
        )
    ends = np.cumsum(sizes)
    for bound in ("low", "high"):
        text = entry.get(bound)
        parsed = _parse_array_str(text) if isinstance(text, str) else None
        if parsed is None or parsed[1]:
            continue  # summarised printouts: check_space checks what it can
        values = getattr(flat, bound).astype(np.float64)
        for i, v in enumerate(parsed[0][: len(values)]):
            if not _same(v, float(values[i])):
                k = keys[int(np.searchsorted(ends, i, side="right"))]
                raise PolicyFileError(
                    f"{path}: observation_space {bound}[{i}] is {v} in the model but "
                    f"{float(values[i])} in this env (observation entry {k!r} when flattened "
                    f"in the order {list(keys)}){hint}"
                )
    check_space(data, "observation_space", flat, path, hint)
    return ObservationLayout(kind="flat", keys=keys)


def observation_layout(
    data: Mapping[str, Any], dict_space: Any, path: Path, hint: str
) -> ObservationLayout:
    """How the plain zip's model observes the env (checked against ``dict_space``)."""
    entry = data.get("observation_space")
    if not isinstance(entry, dict):
        raise PolicyFileError(f"{path}: entry 'data' has no observation_space; not an SB3 model")
    kind = str(entry.get(":type:", ""))
    if ".Dict'" in kind:
        return check_dict_observation(entry, dict_space, path, hint)
    if ".Box'" in kind:
        return check_flat_observation(data, dict_space, path, hint)
    raise PolicyFileError(
        f"{path}: observation_space is {kind or '?'}; expected the env's Dict observation "
        "(MultiInputPolicy) or a flat Box of it (FlattenObservation)"
    )


def check_action_space(data: Mapping[str, Any], expected: Any, path: Path) -> None:
    """The model's action space must be the env's Box; Discrete (DQN) is refused."""
    entry = data.get("action_space")
    kind = str(entry.get(":type:", "")) if isinstance(entry, dict) else ""
    if ".Discrete'" in kind or ".MultiDiscrete'" in kind:
        n = entry.get("n") if isinstance(entry, dict) else None
        raise PolicyFileError(
            f"{path}: action_space is {kind.split('.')[-1].rstrip(chr(39) + '>')}"
            f"{f'({n})' if n is not None else ''} (a DQN-style model with discrete actions); "
            f"this env's actions are continuous {expected} and thor-sim has no discretising "
            "wrapper: train PPO, A2C, SAC or TD3 on the env's Box actions"
        )
    check_space(data, "action_space", expected, path, "")


def infer_algo(data: Mapping[str, Any], path: Path) -> str:
    """The SB3 algorithm that wrote ``data``, from its hyper-parameter fields."""
    if "exploration_rate" in data or "exploration_fraction" in data:
        return "dqn"
    if "clip_range" in data:
        return "ppo"
    if "policy_delay" in data or "target_policy_noise" in data:
        return "td3"
    if "target_entropy" in data or "ent_coef_optimizer" in data:
        return "sac"
    if "gae_lambda" in data and "n_steps" in data:
        return "a2c"
    raise PolicyFileError(
        f"{path}: cannot tell which stable-baselines3 algorithm wrote this model (none of the "
        f"fields of {list(PLAIN_ALGOS)}); expected a model.zip of PPO, A2C, SAC or TD3"
    )
