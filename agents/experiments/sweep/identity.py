"""Fingerprints of everything that determines an episode record, and run provenance.

A record's fingerprint has one digest per *component* (:data:`COMPONENTS`):

- ``code``: SHA-256 of the source files of the packages thor_sim, envs, predictors and
  agents (not the version string, which does not change with edits);
- ``env``: the full resolved :class:`envs.config.EnvConfig` (every field, defaults included,
  without ``predictor``);
- ``data`` and ``layout``: the bytes of the recordings and layout files (the built-in
  data directory and the shipped layout when unset);
- ``predictor``: the predictor spec and its checkpoint file's bytes;
- ``policy``: the policy spec, its parameters and its model files' bytes;
- for a plugin predictor or policy (``module:Class``, :mod:`thor_sim.plugins`), also its
  module's source bytes (:func:`plugin_description`), so editing the plugin makes resumed
  records stale;

plus the episode seed. Digests are the first 16 hex digits of SHA-256 over canonical JSON.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import platform
import subprocess
from collections.abc import Mapping
from importlib import metadata
from pathlib import Path
from typing import Any, Final

COMPONENTS: Final[tuple[str, ...]] = ("code", "env", "data", "layout", "predictor", "policy")
"""Fingerprint components, in the order mismatches are reported."""
SHARED: Final[tuple[str, ...]] = ("code", "env", "data", "layout")
"""Components shared by every cell of a sweep."""
PACKAGES: Final[tuple[str, ...]] = ("thor_sim", "envs", "predictors", "agents")
"""Packages whose source is part of the ``code`` component."""

_CHUNK: Final[int] = 1 << 20


def digest(obj: Any) -> str:
    """16-hex-digit SHA-256 of ``obj`` as canonical JSON (sorted keys)."""
    text = json.dumps(obj, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]


def file_sha256(path: Path) -> str:
    """Full SHA-256 of a file's bytes (cached per process by path, size and mtime)."""
    st = Path(path).stat()
    return _file_sha256(str(Path(path).resolve()), st.st_size, st.st_mtime_ns)


@functools.lru_cache(maxsize=4096)
def _file_sha256(path: str, size: int, mtime_ns: int) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        while chunk := fh.read(_CHUNK):
            h.update(chunk)
    return h.hexdigest()


def tree_sha256(path: Path, suffixes: tuple[str, ...] | None = None) -> str:
    """SHA-256 over a file, or over every regular file below a directory (relative path
    and bytes, in sorted order; symlinked directories are not followed)."""
    path = Path(path)
    if path.is_file():
        return file_sha256(path)
    if not path.is_dir():
        raise FileNotFoundError(f"{path} does not exist")
    h = hashlib.sha256()
    files: list[Path] = []
    for root, dirs, names in os.walk(path, followlinks=False):
        dirs[:] = sorted(d for d in dirs if d != "__pycache__")
        for name in names:
            if suffixes is None or name.endswith(suffixes):
                files.append(Path(root) / name)
    for file in sorted(files):
        if not file.is_file():
            continue
        h.update(file.relative_to(path).as_posix().encode("utf-8") + b"\0")
        h.update(file_sha256(file).encode("ascii"))
    return h.hexdigest()


@functools.lru_cache(maxsize=1)
def source_sha256() -> str:
    """SHA-256 of the ``.py`` sources of :data:`PACKAGES` (the ``code`` component)."""
    import importlib

    h = hashlib.sha256()
    for name in PACKAGES:
        module = importlib.import_module(name)
        root = Path(module.__file__ or "").parent
        h.update(name.encode() + b"\0" + tree_sha256(root, (".py",)).encode())
    return h.hexdigest()


def plugin_description(spec: str, kind: str) -> dict[str, Any]:
    """What of plugin ``spec`` (``predictor`` or ``policy``) joins the fingerprint: its
    ``module:attribute``, its module's source SHA-256 (a package: every ``.py`` below it)
    and, for an entry point, the declaring distribution and version."""
    from thor_sim.plugins import plugin_source_sha256

    return plugin_source_sha256(spec, kind)


def git_revision() -> str:
    """``<commit>`` or ``<commit> (dirty)`` of the source checkout, or ``unknown``
    (an installed package, or git missing)."""
    root = Path(__file__).resolve().parents[3]
    try:
        commit = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout.strip()
        status = subprocess.run(
            ["git", "-C", str(root), "status", "--porcelain", "--", *PACKAGES],
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return f"{commit} (dirty)" if status else commit


def versions() -> dict[str, str]:
    """Python and key library versions (from the installed metadata, no imports)."""
    out = {"python": platform.python_version()}
    for dist in ("thor-sim", "numpy", "torch", "gymnasium", "pymunk", "stable-baselines3"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = "not installed"
    return out


def describe_differences(old: Mapping[str, Any] | None, new: Mapping[str, Any]) -> str:
    """``key: old → new`` for the top-level keys whose values differ (``…`` when the old
    description is unknown)."""
    if old is None:
        return "(the previous value is not recorded)"
    parts = []
    for key in sorted(set(old) | set(new)):
        if old.get(key) != new.get(key):
            parts.append(f"{key}: {_short(old.get(key))} → {_short(new.get(key))}")
    return ", ".join(parts) if parts else "(same description, different digest)"


def _short(value: Any) -> str:
    text = json.dumps(value, sort_keys=True, default=str)
    return text if len(text) <= 40 else text[:18] + "…" + text[-18:]
