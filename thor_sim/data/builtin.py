"""The built-in data set: a synthetic THÖR-MAGNI-Act warehouse, generated once and cached,
in two named, disjoint splits.

The set is 18 runs of scenario ``sc23`` (seed 0): six runs each of ``SC2`` (static robot),
``SC3A`` and ``SC3B`` (moving robot), named ``THOR-Magni_SYN_<tag>_R<k>.csv``. It is split by
whole runs: per tag, runs 1-3 are ``builtin:train`` and runs 4-6 ``builtin:eval``, so each
split holds every scenario and no run is in both. Training entry points (``predictors
train|cv|defaults``, ``policy train``, the default checkpoints) default to the training
split, evaluation entry points (the env, ``evaluate``, ``demo``, ``policy eval``, ``predictors
eval``) to the evaluation split; :func:`builtin_split` is the one place a data argument is
resolved.

The set is generated on first use into ``$THOR_SIM_CACHE`` (default ``~/.cache/thor-sim``)
under a directory named after a hash of the generator's source files and parameters, so any
change to the generator or the layout regenerates it (older sets of the same parameters are
then removed). Each split is a complete data set directory (``<set>/train/``,
``<set>/eval/``: ``manifest.json`` naming its split, ``merged_data.csv`` of its own
recordings' tracklets, ``recordings/*.npz``), so passing a split's directory as a data path
gives what its name gives. Generation writes into a temporary sibling directory that is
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
import re
import shutil
import tempfile
import time
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Final

import numpy as np

from thor_sim.data.archive import load_recording_npz, load_recordings_npz, save_recordings
from thor_sim.data.errors import DataError
from thor_sim.data.model import Recording, TrackletSet

if TYPE_CHECKING:
    from thor_sim.synthetic.generator import GeneratorConfig, SyntheticDataset

logger = logging.getLogger(__name__)

__all__ = [
    "BUILTIN_EVAL",
    "BUILTIN_PREFIX",
    "BUILTIN_TRAIN",
    "CACHE_ENV",
    "SPLITS",
    "builtin_split",
    "cache_key",
    "cache_root",
    "data_label",
    "default_data_dir",
    "default_recordings",
    "default_tracklets",
    "load_recording_npz",
    "load_recordings_npz",
    "save_recordings",
    "split_of",
]

CACHE_ENV: Final[str] = "THOR_SIM_CACHE"
"""Environment variable overriding the cache root."""
DEFAULT_SCENARIO: Final[str] = "sc23"
DEFAULT_SEED: Final[int] = 0
BUILTIN_RUNS: Final[int] = 18
"""Runs of the built-in set (six per run tag ``SC2``, ``SC3A``, ``SC3B``)."""

SPLITS: Final[tuple[str, ...]] = ("train", "eval")
"""The splits of the built-in set, in the order their directories are written."""
BUILTIN_PREFIX: Final[str] = "builtin:"
BUILTIN_TRAIN: Final[str] = "builtin:train"
"""The training split's name as a data argument (runs 1-3 of every run tag)."""
BUILTIN_EVAL: Final[str] = "builtin:eval"
"""The evaluation split's name as a data argument (runs 4-6 of every run tag)."""
_RUN_NAME: Final[re.Pattern[str]] = re.compile(
    r"THOR-Magni_SYN_(?P<tag>[A-Za-z0-9]+)_R(?P<k>\d+)\.csv"
)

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


# ---------------------------------------------------------------------- split names
def builtin_split(
    data: str | os.PathLike[str] | None, *, default: str, key: str | None = None
) -> str | None:
    """The split (``"train"`` / ``"eval"``) a data argument names, or None for a path.

    ``data`` None (no data given) means the split ``default`` (``"train"`` for training
    entry points, ``"eval"`` for evaluation ones); ``"builtin:train"`` / ``"builtin:eval"``
    name a split. Any other ``builtin:`` name is refused.

    Raises:
        DataError: for an unknown ``builtin:`` name, listing the two names (after ``key:``,
            the config key or option that gave it, when given).
    """
    if default not in SPLITS:
        raise ValueError(f"default split must be one of {list(SPLITS)}, got {default!r}")
    if data is None:
        return default
    text = os.fspath(data)
    if not text.startswith(BUILTIN_PREFIX):
        return None
    split = text[len(BUILTIN_PREFIX) :]
    if split not in SPLITS:
        raise DataError(
            f"{key + ': ' if key else ''}unknown built-in data {text!r}: the built-in splits are "
            f"{BUILTIN_TRAIN!r} and {BUILTIN_EVAL!r}"
        )
    return split


def data_label(data: str | os.PathLike[str] | None, *, default: str) -> str:
    """What a data argument means, for people and fingerprints: ``builtin:<split>`` for the
    built-in data (given by name or by default), else the path as given."""
    split = builtin_split(data, default=default)
    return BUILTIN_PREFIX + split if split is not None else os.fspath(data)  # type: ignore[arg-type]


def _run_tag(run_name: str) -> str:
    match = _RUN_NAME.fullmatch(run_name)
    if match is None:
        raise ValueError(f"not a built-in run name: {run_name!r}")
    return match["tag"]


def split_of(run_name: str, runs_per_tag: int) -> str:
    """The split of run ``run_name`` (``THOR-Magni_SYN_<tag>_R<k>.csv``) in a set with
    ``runs_per_tag`` runs of its tag: ``"train"`` for k <= runs_per_tag // 2, else ``"eval"``."""
    match = _RUN_NAME.fullmatch(run_name)
    if match is None:
        raise ValueError(f"not a built-in run name: {run_name!r}")
    return "train" if int(match["k"]) <= runs_per_tag // 2 else "eval"


# ---------------------------------------------------------------------- the cache
def cache_root() -> Path:
    """``$THOR_SIM_CACHE`` or ``~/.cache/thor-sim``."""
    env = os.environ.get(CACHE_ENV)
    return Path(env).expanduser() if env else Path.home() / ".cache" / "thor-sim"


def _generator_config(
    scenario: str = DEFAULT_SCENARIO, seed: int = DEFAULT_SEED
) -> GeneratorConfig:
    """What the built-in set is generated from (:data:`BUILTIN_RUNS` runs)."""
    from thor_sim.synthetic.generator import GeneratorConfig

    return GeneratorConfig(scenario=scenario, runs=BUILTIN_RUNS, seed=seed)


def cache_key(scenario: str = DEFAULT_SCENARIO, seed: int = DEFAULT_SEED) -> str:
    """Hex digest of the generator sources, the layout, numpy's version and the parameters."""
    digest = hashlib.sha256()
    root = resources.files("thor_sim")
    for rel in _key_sources():
        digest.update(rel.encode())
        digest.update(root.joinpath(rel).read_bytes())
    params = _generator_config(scenario, seed).as_dict()
    digest.update(json.dumps(params, sort_keys=True).encode())
    digest.update(np.__version__.encode())
    return digest.hexdigest()[:16]


def _complete(directory: Path) -> bool:
    from thor_sim.synthetic.generator import MANIFEST_FILE, RECORDINGS_DIR, TRACKLETS_FILE

    return all(
        (directory / split / MANIFEST_FILE).is_file()
        and (directory / split / TRACKLETS_FILE).is_file()
        and (directory / split / RECORDINGS_DIR).is_dir()
        for split in SPLITS
    )


def _write_splits(dataset: SyntheticDataset, out: Path) -> None:
    """Write each split of ``dataset`` as a data set directory ``out/<split>/``."""
    from thor_sim.data.tracklets import extract_tracklets
    from thor_sim.synthetic.generator import MANIFEST_FILE, SyntheticDataset, write_dataset

    tags = [_run_tag(run.name) for run in dataset.runs]
    per_tag = {tag: tags.count(tag) for tag in tags}
    names = {
        split: [
            r.name
            for r, tag in zip(dataset.runs, tags, strict=True)
            if split_of(r.name, per_tag[tag]) == split
        ]
        for split in SPLITS
    }
    for split in SPLITS:
        if not names[split]:
            raise ValueError(f"the built-in {split} split would be empty (runs per tag {per_tag})")
        keep = [i for i, r in enumerate(dataset.runs) if r.name in names[split]]
        recordings = tuple(dataset.recordings[i] for i in keep)
        tracklets, report = extract_tracklets(recordings)
        part = SyntheticDataset(
            dataset.config,
            tuple(dataset.runs[i] for i in keep),
            recordings,
            tracklets,
            report,
            dataset.timeouts,
        )
        directory = write_dataset(part, out / split)
        manifest = part.manifest()
        manifest.pop("timeouts")  # counted over the whole set, not per split
        manifest["timeouts_all_runs"] = dataset.timeouts
        manifest["split"] = {
            "name": BUILTIN_PREFIX + split,
            "rule": "per run tag, runs R1..R(n/2) train, the rest eval",
            "train": names["train"],
            "eval": names["eval"],
        }
        text = json.dumps(manifest, indent=2, sort_keys=True) + "\n"
        (directory / MANIFEST_FILE).write_text(text, encoding="utf-8")


def default_data_dir(split: str = "eval", *, regenerate: bool = False) -> Path:
    """Directory of a split of the built-in set (``merged_data.csv``, ``recordings/``,
    ``manifest.json``): ``split`` ``"train"`` or ``"eval"``.

    Both splits are generated on first use (or when missing, stale, or ``regenerate``) and
    cached.
    """
    from thor_sim.synthetic.generator import generate_dataset

    if split not in SPLITS:
        raise ValueError(f"split must be one of {list(SPLITS)}, got {split!r}")
    root = cache_root()
    target = root / f"{DEFAULT_SCENARIO}-seed{DEFAULT_SEED}-{cache_key()}"
    if _complete(target) and not regenerate:
        _touch(target)
        return target / split
    root.mkdir(parents=True, exist_ok=True)
    logger.info("generating the built-in data set into %s", target)
    started = time.perf_counter()
    dataset = generate_dataset(_generator_config())
    tmp = Path(tempfile.mkdtemp(prefix=".partial-", dir=root))
    try:
        _write_splits(dataset, tmp)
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
    logger.info("generated the built-in data set in %.0f s", time.perf_counter() - started)
    _prune(root, keep=target)
    return target / split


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


def _check_split(split: str) -> str:
    if split not in SPLITS:
        raise ValueError(f"split must be one of {list(SPLITS)}, got {split!r}")
    return split


@functools.lru_cache(maxsize=len(SPLITS))
def default_tracklets(split: str = "eval") -> TrackletSet:
    """The tracklets of a built-in split (format A file of :func:`default_data_dir`)."""
    from thor_sim.data.loaders import load_tracklets
    from thor_sim.synthetic.generator import TRACKLETS_FILE

    return load_tracklets(default_data_dir(_check_split(split)) / TRACKLETS_FILE, format="act")


@functools.lru_cache(maxsize=len(SPLITS))
def _cached_recordings(split: str) -> tuple[Recording, ...]:
    from thor_sim.synthetic.generator import RECORDINGS_DIR

    return tuple(load_recordings_npz(default_data_dir(split) / RECORDINGS_DIR))


def default_recordings(split: str = "eval") -> list[Recording]:
    """The processed recordings of a built-in split (0.4 s grid), one per run (read-only
    arrays)."""
    return list(_cached_recordings(_check_split(split)))
