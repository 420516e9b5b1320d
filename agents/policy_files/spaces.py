"""The env's spaces rebuilt from its config and checked against a policy's record of them.

SB3 writes plain fields (``_shape``, ``dtype``, ``low``, ``high``) beside each pickled
space; :func:`check_space` compares them with the env's spaces without unpickling.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from agents.policy_files.files import PolicyFileError
from envs.config import EnvConfig


def observation_dict_space(config: EnvConfig) -> Any:
    """The env's Dict observation space for ``config`` (the env's own schema)."""
    from envs.observation import ObservationSchema

    return ObservationSchema(config.n_people, config.n_rays, config.ray_range).space()


def action_space() -> Any:
    """The env's action space: Box(-1, 1, (2,), float32)."""
    from gymnasium import spaces

    return spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)


def flat_observation_space(dict_space: Any, keys: tuple[str, ...]) -> Any:
    """Box (D,) of ``dict_space`` flattened in ``keys`` order (as :func:`flatten_observation`)."""
    from gymnasium import spaces

    boxes = [dict_space.spaces[k] for k in keys]
    low = np.concatenate([b.low.ravel() for b in boxes])
    high = np.concatenate([b.high.ravel() for b in boxes])
    return spaces.Box(low, high, dtype=np.float32)


def _parse_array_str(text: str) -> tuple[list[float], list[float]] | None:
    """(head, tail) values of numpy's ``str`` of an array; tail is empty unless the
    printout was summarised with ``...``. None when the text is not such a printout."""
    tokens = text.replace("[", " ").replace("]", " ").split()
    try:
        if "..." in tokens:
            i = tokens.index("...")
            return [float(t) for t in tokens[:i]], [float(t) for t in tokens[i + 1 :]]
        return [float(t) for t in tokens], []
    except ValueError:
        return None


def _same(a: float, b: float) -> bool:
    if math.isinf(a) or math.isinf(b):
        return a == b
    return math.isclose(a, b, rel_tol=1e-6, abs_tol=1e-7)


def check_space(data: Mapping[str, Any], key: str, expected: Any, path: Path, hint: str) -> None:
    """Compare ``data[key]`` (SB3's record of a Box space) with the env's ``expected`` Box."""
    if key not in data:
        raise PolicyFileError(f"{path}: entry 'data' has no {key!r}; cannot check the policy")
    entry = data[key]
    kind = entry.get(":type:", "") if isinstance(entry, dict) else ""
    if ".Box'" not in kind:
        raise PolicyFileError(
            f"{path}: {key} is {kind or type(entry).__name__!r}; the safe loader reads Box "
            "spaces (policies trained on flattened observations)"
        )
    shape = entry.get("_shape", entry.get("shape"))
    if not isinstance(shape, list) or not all(isinstance(n, int) for n in shape):
        raise PolicyFileError(
            f"{path}: {key} has no plain shape field; it cannot be checked without unpickling"
        )
    if tuple(shape) != expected.shape:
        raise PolicyFileError(
            f"{path}: {key} shape {tuple(shape)} differs from the env's {expected.shape}{hint}"
        )
    dtype = entry.get("dtype")
    if dtype != expected.dtype.name:
        raise PolicyFileError(
            f"{path}: {key} dtype {dtype!r} differs from the env's {expected.dtype.name!r}"
        )
    for bound in ("low", "high"):
        text = entry.get(bound)
        if not isinstance(text, str):
            continue
        parsed = _parse_array_str(text)
        if parsed is None:
            continue
        head, tail = parsed
        values = getattr(expected, bound).ravel().astype(np.float64)
        if not tail and len(head) != len(values):
            raise PolicyFileError(
                f"{path}: {key} {bound} has {len(head)} values, the env's {len(values)}"
            )
        if tail and len(shape) != 1:
            continue  # summarised N-d printouts are not position-exact
        pairs = list(enumerate(head)) + [
            (len(values) - len(tail) + i, v) for i, v in enumerate(tail)
        ]
        for i, v in pairs:
            if not 0 <= i < len(values) or not _same(v, float(values[i])):
                env_v = float(values[i]) if 0 <= i < len(values) else None
                raise PolicyFileError(
                    f"{path}: {key} {bound}[{i}] is {v} in the file but {env_v} in the env{hint}"
                )


def compare_env_spaces(trained: Any, current: Any, where: str) -> None:
    """Name the first observation entry whose shape or bounds differ between two envs."""
    for key in sorted(set(trained.spaces) | set(current.spaces)):
        a, b = trained.spaces.get(key), current.spaces.get(key)
        if a is None or b is None:
            raise PolicyFileError(
                f"{where}: observation entry {key!r} exists only in the "
                f"{'current' if a is None else 'training'} env"
            )
        if a.shape != b.shape:
            raise PolicyFileError(
                f"{where}: observation entry {key!r} has shape {a.shape} in the env the policy "
                f"was trained in but {b.shape} in this env"
            )
        for bound in ("low", "high"):
            x, y = getattr(a, bound), getattr(b, bound)
            if not np.array_equal(x, y):
                i = int(np.flatnonzero(x != y)[0])
                raise PolicyFileError(
                    f"{where}: observation entry {key!r} {bound} is {float(x[i])} in the env the "
                    f"policy was trained in but {float(y[i])} in this env"
                )
