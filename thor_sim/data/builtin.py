"""The built-in data set: a synthetic THÖR-MAGNI-Act warehouse, generated once and cached.

Commands that get no data path use :func:`default_tracklets` / :func:`default_recordings`.
The set (scenario ``sc23``, the preset's default runs, seed 0) is generated on first use
into ``$THOR_SIM_CACHE`` (default ``~/.cache/thor-sim``) under a directory named after a
hash of the generator's source files and parameters, so any change to the generator or
the layout regenerates it (older sets of the same parameters are then removed). Generation writes into a temporary sibling directory that is
renamed into place when complete, so an interrupted run never leaves a partial set.

Recordings are stored one ``.npz`` per run (:mod:`thor_sim.data.archive`). This module
imports the generator (lazily); the generator never imports this module.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import json
import logging
import os
import shutil
import tempfile
import time
from importlib import resources
from pathlib import Path
from typing import Final

import numpy as np

from thor_sim.data.archive import load_recording_npz, load_recordings_npz, save_recordings
from thor_sim.data.model import Recording, TrackletSet

logger = logging.getLogger(__name__)

__all__ = [
    "CACHE_ENV",
    "cache_key",
    "cache_root",
    "default_data_dir",
    "default_recordings",
    "default_tracklets",
    "load_recording_npz",
    "load_recordings_npz",
    "save_recordings",
]

CACHE_ENV: Final[str] = "THOR_SIM_CACHE"
"""Environment variable overriding the cache root."""
DEFAULT_SCENARIO: Final[str] = "sc23"
DEFAULT_SEED: Final[int] = 0

_KEY_PACKAGES: Final[tuple[str, ...]] = ("synthetic", "data", "world")
"""Subpackages whose every ``.py`` file keys the cache: the generator and everything it
uses (a hand-kept file list goes stale when code moves between modules)."""
_KEY_ASSETS: Final[tuple[str, ...]] = ("assets/layouts/thor_magni.yaml",)
"""Data files (relative to the package) that also key the cache."""


def _key_sources() -> list[str]:
    """Package-relative paths of every file keying the cache, sorted."""
    root = Path(str(resources.files("thor_sim")))
    files = [
        p.relative_to(root).as_posix() for pkg in _KEY_PACKAGES for p in (root / pkg).rglob("*.py")
    ]
    return sorted(files) + list(_KEY_ASSETS)


# ---------------------------------------------------------------------- the cache
def cache_root() -> Path:
    """``$THOR_SIM_CACHE`` or ``~/.cache/thor-sim``."""
    env = os.environ.get(CACHE_ENV)
    return Path(env).expanduser() if env else Path.home() / ".cache" / "thor-sim"


def cache_key(scenario: str = DEFAULT_SCENARIO, seed: int = DEFAULT_SEED) -> str:
    """Hex digest of the generator sources, the layout, numpy's version and the parameters."""
    from thor_sim.synthetic.generator import GeneratorConfig

    digest = hashlib.sha256()
    root = resources.files("thor_sim")
    for rel in _key_sources():
        digest.update(rel.encode())
        digest.update(root.joinpath(rel).read_bytes())
    params = GeneratorConfig(scenario=scenario, seed=seed).as_dict()
    digest.update(json.dumps(params, sort_keys=True).encode())
    digest.update(np.__version__.encode())
    return digest.hexdigest()[:16]


def _complete(directory: Path) -> bool:
    from thor_sim.synthetic.generator import MANIFEST_FILE, RECORDINGS_DIR, TRACKLETS_FILE

    return (
        (directory / MANIFEST_FILE).is_file()
        and (directory / TRACKLETS_FILE).is_file()
        and (directory / RECORDINGS_DIR).is_dir()
    )


def default_data_dir(*, regenerate: bool = False) -> Path:
    """Directory of the built-in set (``merged_data.csv``, ``recordings/``, ``manifest.json``).

    Generated on first use (or when missing, stale, or ``regenerate``) and cached.
    """
    from thor_sim.synthetic.generator import GeneratorConfig, generate_dataset, write_dataset

    root = cache_root()
    target = root / f"{DEFAULT_SCENARIO}-seed{DEFAULT_SEED}-{cache_key()}"
    if _complete(target) and not regenerate:
        _touch(target)
        return target
    root.mkdir(parents=True, exist_ok=True)
    logger.info("generating the built-in data set into %s", target)
    dataset = generate_dataset(GeneratorConfig(scenario=DEFAULT_SCENARIO, seed=DEFAULT_SEED))
    tmp = Path(tempfile.mkdtemp(prefix=".partial-", dir=root))
    try:
        write_dataset(dataset, tmp)
        if target.exists():
            shutil.rmtree(target)
        try:
            os.replace(tmp, target)
        except OSError:
            if not _complete(target):  # a concurrent writer did not win either
                raise
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
    _prune(root, keep=target)
    return target


KEEP_DATA_SETS = 3
"""Built-in data sets (other generator versions) kept in the cache: the most recently
used ones, so checkouts of different versions sharing a cache do not regenerate each
other's data on every switch."""

IN_USE_SECONDS = 86_400.0
"""A set used within this time [s] is never removed, however many versions share the cache:
another checkout's run may still be reading it (its workers load recordings lazily)."""


def _touch(directory: Path) -> None:
    """Mark ``directory`` as used now (its mtime orders :func:`_prune`)."""
    with contextlib.suppress(OSError):  # a read-only cache is still usable
        os.utime(directory)


def _prune(root: Path, *, keep: Path) -> None:
    """Remove the built-in sets beyond the :data:`KEEP_DATA_SETS` most recently used ones
    that nobody used within :data:`IN_USE_SECONDS`."""
    others = [
        p for p in root.glob(f"{DEFAULT_SCENARIO}-seed{DEFAULT_SEED}-*") if p.is_dir() and p != keep
    ]
    others.sort(key=lambda p: p.stat().st_mtime, reverse=True)
    now = time.time()
    for stale in others[KEEP_DATA_SETS - 1 :]:
        if now - stale.stat().st_mtime < IN_USE_SECONDS:
            continue
        logger.info("removing least recently used built-in data set %s", stale)
        shutil.rmtree(stale, ignore_errors=True)


@functools.lru_cache(maxsize=1)
def default_tracklets() -> TrackletSet:
    """The built-in tracklets (format A file of :func:`default_data_dir`)."""
    from thor_sim.data.loaders import load_tracklets
    from thor_sim.synthetic.generator import TRACKLETS_FILE

    return load_tracklets(default_data_dir() / TRACKLETS_FILE, format="act")


@functools.lru_cache(maxsize=1)
def _cached_recordings() -> tuple[Recording, ...]:
    from thor_sim.synthetic.generator import RECORDINGS_DIR

    return tuple(load_recordings_npz(default_data_dir() / RECORDINGS_DIR))


def default_recordings() -> list[Recording]:
    """The built-in processed recordings (0.4 s grid), one per run (read-only arrays)."""
    return list(_cached_recordings())
