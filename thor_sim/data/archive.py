"""Recordings stored one ``.npz`` per run, written with fixed zip timestamps so identical
recordings give byte-identical files (the built-in data set's ``recordings/`` directory).

Read with ``allow_pickle=False``: an archive is data, never code.
"""

from __future__ import annotations

import json
import zipfile
from collections.abc import Sequence
from pathlib import Path
from typing import Final

import numpy as np

from thor_sim.data.errors import DataError
from thor_sim.data.model import Recording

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
