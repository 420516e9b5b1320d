"""Trained stable-baselines3 policies on disk: written by :mod:`agents.train`, loaded safely.

A trained policy is a directory holding::

    model.zip     stable-baselines3's archive (``model.save``)
    policy.json   our metadata: algo, observation key order, env config, the policy class
                  and its keyword arguments *by name*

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
"""

from __future__ import annotations

import base64
import binascii
import importlib
import io
import json
import logging
import math
import os
import pickletools
import re
import zipfile
import zlib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np

from agents.policies import flatten_observation
from envs.config import EnvConfig

logger = logging.getLogger(__name__)

MODEL_FILE: Final[str] = "model.zip"
METADATA_FILE: Final[str] = "policy.json"
"""Written next to a trained model: algo, env config, observation key order, policy class."""
DATA_ENTRY: Final[str] = "data"
WEIGHTS_ENTRY: Final[str] = "policy.pth"
TRUST_PICKLE_ENV: Final[str] = "THOR_SIM_TRUST_PICKLE"
"""Set to ``1`` to load trained policies with SB3's unpickling ``load`` (trusted files only)."""
METADATA_FORMAT: Final[int] = 2
"""``policy.json`` format: 2 adds ``policy_class``, ``policy_kwargs`` and ``use_sde``."""
LOADABLE_ALGOS: Final[tuple[str, ...]] = ("ppo", "a2c")

_MAX_DATA_BYTES: Final[int] = 64 * 2**20
_MAX_WEIGHTS_BYTES: Final[int] = 2 * 2**30
_CLASS_REPR: Final[re.Pattern[str]] = re.compile(r"^<class '([A-Za-z_][\w.]*)'>$")


class PolicyFileError(ValueError):
    """A trained-policy file that cannot be loaded safely; the message names the file."""


class PolicyFileNotFoundError(PolicyFileError, FileNotFoundError):
    """No trained policy at the given path."""


# --------------------------------------------------------------------------- allow-list
# kind -> accepted name -> "module:attribute". Only these classes can be named by a policy
# file; they are imported from our own dependencies, never from anything the file says.
_ALLOWED: Final[dict[str, dict[str, str]]] = {
    "policy": {
        "ActorCriticPolicy": "stable_baselines3.common.policies:ActorCriticPolicy",
        "MlpPolicy": "stable_baselines3.common.policies:ActorCriticPolicy",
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
    },
    "optimizer": {name: f"torch.optim:{name}" for name in ("Adam", "AdamW", "RMSprop", "SGD")},
}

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
)
_DICT_KWARGS: Final[tuple[str, ...]] = ("features_extractor_kwargs", "optimizer_kwargs")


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


def _qualified(cls: type) -> str:
    return f"{cls.__module__}.{cls.__qualname__}"


def _allowed_class(kind: str, name: str, where: str) -> type:
    """The allow-listed class ``name`` (short or fully qualified) of ``kind``."""
    table = _ALLOWED[kind]
    short = name.rsplit(".", 1)[-1]
    if short in table:
        cls = _import_target(table[short])
        module = table[short].partition(":")[0]
        if "." not in name or name in (_qualified(cls), f"{module}.{short}"):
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
        f"{_qualified(cls)} is not an allowed {kind} class; allowed: {allowed_class_names(kind)}"
    )


# --------------------------------------------------------------------------- files
def resolve_model_path(spec: str | Path) -> Path:
    """``DIR/model.zip`` for a directory, the path itself for a file."""
    path = Path(spec)
    if path.is_dir():
        path = path / MODEL_FILE
    if not path.is_file():
        raise PolicyFileNotFoundError(f"no trained policy at {path}")
    return path


def policy_files(spec: str | Path) -> tuple[Path, Path]:
    """(model.zip, policy.json) of a trained policy: what determines its behaviour."""
    path = resolve_model_path(spec)
    return path, path.parent / METADATA_FILE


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
    """

    algo: str
    observation_keys: tuple[str, ...]
    env_config: dict[str, Any]
    policy_class: str | None
    policy_kwargs: dict[str, Any] | None
    use_sde: bool | None
    raw: dict[str, Any]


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
    return PolicyMetadata(
        algo=algo,
        observation_keys=tuple(keys),
        env_config=env_config,
        policy_class=policy_class,
        policy_kwargs=policy_kwargs,
        use_sde=use_sde,
        raw=raw,
    )


@dataclass(frozen=True)
class ModelArchive:
    """What the safe loader reads from an SB3 ``model.zip``.

    Attributes:
        path: the archive.
        data: the ``data`` JSON; ``:serialized:`` payloads are kept as opaque strings.
        weights: the ``policy.pth`` state dict, name → tensor (loaded with
            ``torch.load(weights_only=True)``).
        sb3_version: ``_stable_baselines3_version`` when present.
    """

    path: Path
    data: dict[str, Any]
    weights: dict[str, Any]
    sb3_version: str | None


def read_model_archive(path: Path) -> ModelArchive:
    """Read ``data`` (plain JSON) and ``policy.pth`` (tensors only) from an SB3 zip."""
    import torch

    try:
        archive = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, zipfile.LargeZipFile, OSError, EOFError) as exc:
        raise PolicyFileError(
            f"{path}: not a readable zip archive ({exc}); expected the model.zip written by "
            "stable-baselines3"
        ) from None
    with archive:
        names = set(archive.namelist())
        infos = archive.infolist()
        start = min((info.header_offset for info in infos), default=0)
        if start != 0:
            # zipfile found an end record at the end of the file but the entries do not
            # start at byte 0: a truncated file whose tail is an embedded archive (SB3
            # stores policy.pth, itself a zip, uncompressed), or data prepended to a zip.
            raise PolicyFileError(
                f"{path}: not a stable-baselines3 model.zip: its entries start at byte {start} "
                "(a truncated file, or something prepended to an archive)"
            )
        for entry in (DATA_ENTRY, WEIGHTS_ENTRY):
            if entry not in names:
                raise PolicyFileError(
                    f"{path}: no {entry!r} entry in the archive (has {sorted(names)}); "
                    "expected a stable-baselines3 model.zip"
                )
        data_bytes = _read_entry(archive, path, DATA_ENTRY, _MAX_DATA_BYTES)
        weight_bytes = _read_entry(archive, path, WEIGHTS_ENTRY, _MAX_WEIGHTS_BYTES)
        version = None
        if "_stable_baselines3_version" in names:
            raw_version = _read_entry(archive, path, "_stable_baselines3_version", 1024)
            version = raw_version.decode("utf-8", errors="replace").strip()
    try:
        data = json.loads(data_bytes.decode("utf-8"))
    except UnicodeDecodeError:
        raise PolicyFileError(f"{path}: entry 'data' is not UTF-8 text; expected JSON") from None
    except json.JSONDecodeError as exc:
        raise PolicyFileError(
            f"{path}: entry 'data' is not valid JSON (line {exc.lineno} column {exc.colno}: "
            f"{exc.msg})"
        ) from None
    if not isinstance(data, dict):
        raise PolicyFileError(
            f"{path}: entry 'data' must be a JSON object, got {type(data).__name__}"
        )
    try:
        weights = torch.load(io.BytesIO(weight_bytes), map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001 - any failure to parse the entry is a bad file
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
        raise PolicyFileError(
            f"{path}: entry {WEIGHTS_ENTRY!r} is not a tensors-only torch file "
            f"({type(exc).__name__}: {first[:200]})"
        ) from None
    if not isinstance(weights, Mapping) or not all(
        isinstance(k, str) and isinstance(v, torch.Tensor) for k, v in weights.items()
    ):
        raise PolicyFileError(
            f"{path}: entry {WEIGHTS_ENTRY!r} must hold a state dict (name -> tensor), got "
            f"{type(weights).__name__}"
        )
    return ModelArchive(path=path, data=data, weights=dict(weights), sb3_version=version)


def _read_entry(archive: zipfile.ZipFile, path: Path, name: str, limit: int) -> bytes:
    info = archive.getinfo(name)
    if info.file_size > limit:
        raise PolicyFileError(
            f"{path}: entry {name!r} is {info.file_size} bytes uncompressed (limit {limit})"
        )
    try:
        with archive.open(info) as fh:
            content = fh.read(limit + 1)
    except (zipfile.BadZipFile, zlib.error, EOFError, OSError, NotImplementedError) as exc:
        raise PolicyFileError(
            f"{path}: entry {name!r} cannot be read ({type(exc).__name__}: {exc}); "
            "the archive is truncated or corrupt"
        ) from None
    if len(content) > limit:
        raise PolicyFileError(f"{path}: entry {name!r} exceeds {limit} bytes uncompressed")
    return content


# --------------------------------------------------------------------------- plain JSON
def pickled_global(payload: str) -> str | None:
    """``module.name`` when a base64 pickle is nothing but a reference to a global.

    Tokenises the stream with :func:`pickletools.genops` (nothing is imported or run).
    Returns None for anything else: a class pickled by value (code), a call, an object.
    """
    try:
        raw = base64.b64decode(payload, validate=True)
    except (binascii.Error, ValueError, TypeError):
        return None
    strings: list[str] = []
    ref: str | None = None
    try:
        for opcode, arg, _ in pickletools.genops(raw):
            name = opcode.name
            if name in ("PROTO", "FRAME", "MEMOIZE", "PUT", "BINPUT", "LONG_BINPUT"):
                continue
            if name in ("SHORT_BINUNICODE", "BINUNICODE", "UNICODE", "BINUNICODE8"):
                strings.append(str(arg))
            elif name == "STACK_GLOBAL" and ref is None and len(strings) == 2:
                ref = f"{strings[0]}.{strings[1]}"
            elif name == "GLOBAL" and ref is None and not strings:
                ref = str(arg).replace(" ", ".")
            elif name == "STOP":
                break
            else:
                return None
    except (ValueError, EOFError, IndexError, KeyError, TypeError):
        return None
    return ref


def _plain_items(entry: Any) -> Any:
    """A ``data`` value with the pickle bookkeeping removed: plain JSON as written by SB3
    (first-level attributes of a serialized object, non-JSON ones as their ``str``)."""
    if isinstance(entry, dict) and ":serialized:" in entry:
        return {k: v for k, v in entry.items() if k not in (":type:", ":serialized:")}
    return entry


def _class_ref(value: Any) -> str | None:
    """``module.Class`` from SB3's ``str`` of a class (``"<class 'torch.nn...ReLU'>"``)."""
    if isinstance(value, str):
        match = _CLASS_REPR.match(value)
        if match:
            return match.group(1)
    return None


def _normalise_kwargs(raw: Mapping[str, Any], where: str) -> dict[str, Any]:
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
            out[key] = _allowed_class(_KWARG_KINDS[key], name, label)
        elif key == "net_arch":
            out[key] = _net_arch(value, label)
        elif key in _BOOL_KWARGS:
            if not isinstance(value, bool):
                raise PolicyFileError(f"{label} must be true or false, got {value!r}")
            out[key] = value
        elif key == "log_std_init":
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
                f"{sorted(['net_arch', 'log_std_init', *_KWARG_KINDS, *_BOOL_KWARGS, *_DICT_KWARGS])})"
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
        unknown = set(value) - {"pi", "vf"}
        if unknown:
            raise PolicyFileError(f"{label} has unknown key(s) {sorted(unknown)}; expected pi, vf")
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


def policy_metadata(
    model: Any, algo: str, observation_keys: list[str], env_config: Mapping[str, Any]
) -> dict[str, Any]:
    """The loader's part of ``policy.json`` for an SB3 ``model`` (classes by allow-list name).

    Raises ValueError when the model uses a class the safe loader could not rebuild.
    """
    if algo not in LOADABLE_ALGOS:
        raise ValueError(f"algo must be one of {list(LOADABLE_ALGOS)}, got {algo!r}")
    return {
        "format": METADATA_FORMAT,
        "algo": algo,
        "observation_keys": list(observation_keys),
        "env_config": dict(env_config),
        "policy_class": class_name(type(model.policy), "policy"),
        "policy_kwargs": describe_policy_kwargs(model.policy_kwargs),
        "use_sde": bool(model.use_sde),
    }


# --------------------------------------------------------------------------- spaces
def observation_dict_space(config: EnvConfig) -> Any:
    """The env's Dict observation space for ``config`` (as ``WarehouseNavEnv`` builds it)."""
    from gymnasium import spaces

    from envs.warehouse_nav import observation_layout

    entries = observation_layout(config.n_people, config.n_rays, config.ray_range)
    return spaces.Dict(
        {
            name: spaces.Box(low, high, shape=(int(np.prod(shape)),), dtype=np.float32)
            for name, (low, high, shape) in entries.items()
        }
    )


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


def _check_space(data: Mapping[str, Any], key: str, expected: Any, path: Path, hint: str) -> None:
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


def _compare_env_spaces(trained: Any, current: Any, where: str) -> None:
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


# --------------------------------------------------------------------------- the policy
class TrainedPolicy:
    """A stable-baselines3 policy trained on flattened observations.

    Accepts the env's Dict observations (single or batched) and flattens them in the
    training key order stored in ``policy.json``; flat observations pass through.

    Attributes:
        policy: the SB3 policy module (``ActorCriticPolicy``); ``predict`` is SB3's.
        keys: observation key order.
        metadata: ``policy.json``.
        path: the ``model.zip``.
        trusted: True when loaded with SB3's unpickling ``load`` (explicit opt-in).
    """

    def __init__(
        self,
        policy: Any,
        keys: tuple[str, ...],
        metadata: dict[str, Any],
        path: Path,
        *,
        trusted: bool = False,
    ) -> None:
        self.policy = policy
        self.keys = keys
        self.metadata = metadata
        self.path = path
        self.trusted = trusted
        self.obs_dim = int(np.prod(policy.observation_space.shape))

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, Any]:
        """SB3 ``predict`` on the flattened observation: actions (2,) or (N, 2)."""
        flat = observation
        if isinstance(observation, Mapping):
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


def training_env_config(meta: PolicyMetadata, meta_path: Path) -> EnvConfig:
    """The env config recorded in ``policy.json`` (errors name the file)."""
    try:
        return EnvConfig.from_kwargs(**meta.env_config)
    except (TypeError, ValueError) as exc:
        raise PolicyFileError(f"{meta_path}: env_config: {exc}") from None


def trust_pickle_from_env() -> bool:
    """The ``THOR_SIM_TRUST_PICKLE`` opt-in: ``1``/``true``/``yes`` on, unset/``0``/``false``/
    ``no``/empty off; anything else is an error."""
    value = os.environ.get(TRUST_PICKLE_ENV, "").strip().lower()
    if value in ("", "0", "false", "no"):
        return False
    if value in ("1", "true", "yes"):
        return True
    raise ValueError(f"{TRUST_PICKLE_ENV} must be 1 or 0, got {os.environ[TRUST_PICKLE_ENV]!r}")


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
    meta = read_metadata(meta_path)
    trained_config = training_env_config(meta, meta_path)
    config = env_config if env_config is not None else trained_config
    trained_space = observation_dict_space(trained_config)
    dict_space = observation_dict_space(config)
    if env_config is not None:
        _compare_env_spaces(trained_space, dict_space, str(path))
    env_keys = tuple(dict_space.spaces)
    if set(meta.observation_keys) != set(env_keys):
        raise PolicyFileError(
            f"{meta_path}: observation_keys {list(meta.observation_keys)} do not match the env's "
            f"observation entries {sorted(env_keys)}"
        )
    obs_space = flat_observation_space(dict_space, meta.observation_keys)
    act_space = action_space()
    trust = trust_pickle_from_env() if trust_pickle is None else bool(trust_pickle)
    if trust:
        sb3_policy = _load_with_pickle(path, meta.algo)
        _check_weights(_state_dict(sb3_policy), _state_dict(sb3_policy), path)
        if sb3_policy.observation_space.shape != obs_space.shape:
            raise PolicyFileError(
                f"{path}: observation_space shape {sb3_policy.observation_space.shape} differs "
                f"from the env's {obs_space.shape}"
            )
    else:
        archive = read_model_archive(path)
        hint = f" (env n_people={config.n_people}, n_rays={config.n_rays})"
        _check_space(archive.data, "observation_space", obs_space, path, hint)
        _check_space(archive.data, "action_space", act_space, path, "")
        sb3_policy = _build_policy(archive, meta, meta_path, obs_space, act_space)
    return TrainedPolicy(sb3_policy, meta.observation_keys, meta.raw, path, trusted=trust)


def _load_with_pickle(path: Path, algo: str) -> Any:
    """SB3's own ``load`` (unpickles the file: trusted files only)."""
    from stable_baselines3 import A2C, PPO

    logger.warning("loading %s with SB3's unpickling load (trust_pickle): it can run code", path)
    try:
        model = {"ppo": PPO, "a2c": A2C}[algo].load(path, device="cpu")
    except Exception as exc:  # noqa: BLE001 - whatever SB3 raises, the file is at fault
        raise PolicyFileError(
            f"{path}: SB3 could not load it ({type(exc).__name__}: {exc})"
        ) from None
    return model.policy


def _policy_class(archive: ModelArchive, meta: PolicyMetadata, meta_path: Path) -> type:
    """The SB3 policy class: policy.json's name and the zip's class reference must agree."""
    from_meta = (
        _allowed_class("policy", meta.policy_class, f"{meta_path}: policy_class")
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
        from_zip = _allowed_class("policy", ref, f"{archive.path}: policy_class")
    if from_meta is not None and from_zip is not None and from_meta is not from_zip:
        raise PolicyFileError(
            f"{archive.path}: policy_class {_qualified(from_zip)} differs from {meta_path}'s "
            f"{meta.policy_class!r}"
        )
    cls = from_meta or from_zip
    if cls is None:
        raise PolicyFileError(f"{archive.path}: no policy_class in the archive or {meta_path}")
    return cls


def _build_policy(
    archive: ModelArchive, meta: PolicyMetadata, meta_path: Path, obs_space: Any, act_space: Any
) -> Any:
    """The SB3 policy of the archive, built from plain JSON and loaded with its weights."""
    import torch

    cls = _policy_class(archive, meta, meta_path)
    zip_kwargs = archive.data.get("policy_kwargs")
    kwargs: dict[str, Any] | None = None
    if zip_kwargs is not None:
        plain = _plain_items(zip_kwargs)
        if not isinstance(plain, dict):
            raise PolicyFileError(f"{archive.path}: policy_kwargs must be an object, got {plain!r}")
        kwargs = _normalise_kwargs(plain, f"{archive.path}: policy_kwargs")
    if meta.policy_kwargs is not None:
        from_meta = _normalise_kwargs(meta.policy_kwargs, f"{meta_path}: policy_kwargs")
        if kwargs is not None and kwargs != from_meta:
            raise PolicyFileError(
                f"{archive.path}: policy_kwargs {_describe(kwargs)} differ from {meta_path}'s "
                f"{_describe(from_meta)}"
            )
        kwargs = from_meta
    if kwargs is None:
        raise PolicyFileError(f"{archive.path}: no policy_kwargs in the archive or {meta_path}")
    use_sde = archive.data.get("use_sde", meta.use_sde if meta.use_sde is not None else False)
    if not isinstance(use_sde, bool):
        raise PolicyFileError(f"{archive.path}: use_sde must be true or false, got {use_sde!r}")
    if meta.use_sde is not None and "use_sde" in archive.data and meta.use_sde != use_sde:
        raise PolicyFileError(f"{archive.path}: use_sde differs from {meta_path}'s")
    try:
        with torch.random.fork_rng(devices=[]):  # construction draws init weights
            policy = cls(obs_space, act_space, lambda _: 0.0, use_sde=use_sde, **kwargs)
    except (TypeError, ValueError) as exc:
        raise PolicyFileError(
            f"{archive.path}: cannot build {cls.__name__} from {_describe(kwargs)} ({exc})"
        ) from None
    expected = _state_dict(policy)
    _check_weights(archive.weights, expected, archive.path)
    policy.load_state_dict(archive.weights, strict=True)
    policy.set_training_mode(False)
    return policy


def _describe(kwargs: Mapping[str, Any]) -> str:
    return (
        "{"
        + ", ".join(
            f"{k}: {v.__name__ if isinstance(v, type) else v!r}" for k, v in sorted(kwargs.items())
        )
        + "}"
    )


def _state_dict(policy: Any) -> dict[str, Any]:
    return dict(policy.state_dict())


def _check_weights(weights: Mapping[str, Any], expected: Mapping[str, Any], path: Path) -> None:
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
