"""The built-in data set: a synthetic THÖR-MAGNI-Act warehouse, generated once and cached.

Commands that get no data path use :func:`default_tracklets` / :func:`default_recordings`.
The set (scenario ``sc23``, the preset's default runs, seed 0) is generated on first use
into ``$THOR_SIM_CACHE`` (default ``~/.cache/thor-sim``) under a directory named after a
hash of the generator's source files and parameters, so any change to the generator or
the layout regenerates it (older sets of the same parameters are then removed). Generation writes into a temporary sibling directory that is
renamed into place when complete, so an interrupted run never leaves a partial set.

Recordings are stored one ``.npz`` per run (:func:`save_recordings`), written with fixed
zip timestamps so that identical recordings give byte-identical files.
"""

from __future__ import annotations

import functools
import hashlib
import json
import logging
import os
import shutil
import tempfile
import zipfile
from collections.abc import Sequence
from importlib import resources
from pathlib import Path
from typing import Final

import numpy as np

from thor_sim.data.errors import DataError
from thor_sim.data.model import Recording, TrackletSet

logger = logging.getLogger(__name__)

CACHE_ENV: Final[str] = "THOR_SIM_CACHE"
"""Environment variable overriding the cache root."""
DEFAULT_SCENARIO: Final[str] = "sc23"
DEFAULT_SEED: Final[int] = 0

_NPZ_FIELDS: Final[tuple[str, ...]] = (
    "name",
    "scenario",
    "times",
    "ag_ids",
    "agent_class",
    "positions",
    "valid",
    "actions",
)
_KEY_SOURCES: Final[tuple[str, ...]] = (
    "synthetic/__init__.py",
    "synthetic/behaviours.py",
    "synthetic/scenarios.py",
    "synthetic/simulation.py",
    "synthetic/generator.py",
    "world/layout.py",
    "world/planner.py",
    "assets/layouts/thor_magni.yaml",
    "data/builtin.py",
    "data/model.py",
    "data/vocab.py",
    "data/processing.py",
    "data/tracklets.py",
    "data/formats/act.py",
)
"""Files (relative to the package) whose content keys the cache."""


# ---------------------------------------------------------------------- npz recordings
def _write_npz(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """An ``.npz`` readable by ``np.load`` with fixed entry timestamps (byte-reproducible)."""
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_STORED) as archive:
        for key, value in arrays.items():
            info = zipfile.ZipInfo(f"{key}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            with archive.open(info, "w", force_zip64=True) as handle:
                array = value if value.ndim == 0 else np.ascontiguousarray(value)
                np.lib.format.write_array(handle, array, allow_pickle=False)


def save_recordings(recordings: Sequence[Recording], directory: str | Path) -> list[Path]:
    """Write one ``<name>.npz`` per recording (name without ``.csv``) into ``directory``.

    Returns the paths, in input order. Raises DataError for duplicate recording names.
    """
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    names = [r.name for r in recordings]
    if len(set(names)) != len(names):
        raise DataError(f"duplicate recording names in {names}", file=str(out))
    paths = []
    for rec in recordings:
        path = out / f"{Path(rec.name).stem}.npz"
        _write_npz(
            path,
            {
                "name": np.array(rec.name),
                "scenario": np.array(rec.scenario),
                "times": rec.times,
                "ag_ids": np.array(rec.ag_ids, dtype=str),
                "agent_class": np.asarray(rec.agent_class, dtype=np.int64),
                "positions": rec.positions,
                "valid": rec.valid,
                "actions": np.asarray(rec.actions, dtype=np.int64),
            },
        )
        paths.append(path)
    return paths


def load_recording_npz(path: str | Path) -> Recording:
    """Read one recording written by :func:`save_recordings`."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            missing = [k for k in _NPZ_FIELDS if k not in data.files]
            if missing:
                raise DataError(f"recording archive lacks {missing}", file=str(path))
            arrays = {k: data[k] for k in _NPZ_FIELDS}
    except (OSError, ValueError, zipfile.BadZipFile) as exc:
        if isinstance(exc, DataError):
            raise
        raise DataError(f"cannot read recording archive: {exc}", file=str(path)) from None
    return Recording(
        name=str(arrays["name"]),
        scenario=str(arrays["scenario"]),
        source=str(path),
        times=arrays["times"].astype(np.float64),
        ag_ids=tuple(str(a) for a in arrays["ag_ids"]),
        agent_class=arrays["agent_class"].astype(np.int64),
        positions=arrays["positions"].astype(np.float64),
        valid=arrays["valid"].astype(bool),
        actions=arrays["actions"].astype(np.int64),
    )


def load_recordings_npz(directory: str | Path) -> list[Recording]:
    """Every ``*.npz`` recording of ``directory``.

    Order: as listed in the parent's ``manifest.json`` (``recordings``) when present,
    else by file name.
    """
    directory = Path(directory)
    if not directory.is_dir():
        raise FileNotFoundError(f"no recordings directory: {directory}")
    files = sorted(directory.glob("*.npz"))
    manifest = directory.parent / "manifest.json"
    if manifest.is_file():
        order = json.loads(manifest.read_text(encoding="utf-8")).get("recordings", [])
        rank = {Path(name).stem: i for i, name in enumerate(order)}
        files.sort(key=lambda p: (rank.get(p.stem, len(rank)), p.name))
    if not files:
        raise DataError("no .npz recordings", file=str(directory))
    return [load_recording_npz(p) for p in files]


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
    for rel in _KEY_SOURCES:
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
    for stale in root.glob(f"{DEFAULT_SCENARIO}-seed{DEFAULT_SEED}-*"):
        if stale != target and stale.is_dir():
            logger.info("removing stale built-in data set %s", stale)
            shutil.rmtree(stale, ignore_errors=True)
    return target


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
