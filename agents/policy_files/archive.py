"""Reading an SB3 ``model.zip`` without unpickling: the ``data`` JSON and tensor weights.

``data`` is parsed as plain JSON (``:serialized:`` pickles stay opaque strings; a class
reference is read by tokenising the pickle with :mod:`pickletools`, never run) and
``policy.pth`` is loaded with ``torch.load(weights_only=True)``.
"""

from __future__ import annotations

import base64
import binascii
import io
import json
import pickletools
import zipfile
import zlib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

from agents.policy_files.files import DATA_ENTRY, WEIGHTS_ENTRY, PolicyFileError

_MAX_DATA_BYTES: Final[int] = 64 * 2**20
_MAX_WEIGHTS_BYTES: Final[int] = 2 * 2**30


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


def plain_items(entry: Any) -> Any:
    """A ``data`` value with the pickle bookkeeping removed: plain JSON as written by SB3
    (first-level attributes of a serialized object, non-JSON ones as their ``str``)."""
    if isinstance(entry, dict) and ":serialized:" in entry:
        return {k: v for k, v in entry.items() if k not in (":type:", ":serialized:")}
    return entry
