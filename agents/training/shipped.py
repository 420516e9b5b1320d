"""Training the shipped policies (``thor-sim policy defaults [--ship]``).

Kept apart from :mod:`agents.policy_files.shipped` (name → directory), which the policy registry
imports: resolving a name never imports the trainer.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

from agents.policy_files.files import METADATA_FILE, MODEL_FILE
from agents.policy_files.shipped import (
    KEY_FILE,
    OPTIMIZER_ENTRY,
    SHIPPED_DIR,
    SHIPPED_POLICIES,
    ShippedPolicyError,
    builtin_data_key,
    cache_dir,
    is_complete,
    shipped_policy_dir,
)


def train_shipped(
    name: str, *, ship: bool = False, timesteps: int | None = None, **train: Any
) -> Path:
    """Train ``name`` with its recipe into the cache (and copy it into the package with
    ``ship``); returns the directory holding it. ``train``: TrainConfig overrides."""
    from agents.training.train import TrainConfig, train_policy

    spec = SHIPPED_POLICIES[name]
    key = builtin_data_key()
    out = cache_dir(name, key)
    config = TrainConfig(
        out=out,
        predictor=spec.predictor,
        timesteps=spec.timesteps if timesteps is None else timesteps,
        seed=spec.seed,
        **train,
    )
    result = train_policy(config)
    record = {
        "name": name,
        "data_hash": key,
        "predictor": spec.predictor,
        "timesteps": result.timesteps,
        "seed": spec.seed,
        "wall_time_s": result.wall_time,
    }
    (out / KEY_FILE).write_text(json.dumps(record, indent=2, sort_keys=True) + "\n")
    shipped_policy_dir.cache_clear()
    if not ship:
        return out
    return copy_to_package(name, out)


def _small_zip(source: Path, target: Path) -> None:
    """Copy an SB3 archive without the optimizer state (the safe loader never reads it;
    it is twice the size of the weights), deflated."""
    import zipfile

    with zipfile.ZipFile(source) as src:
        entries = [(i.filename, src.read(i)) for i in src.infolist()]
    with zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as dst:
        for name, data in entries:
            if name != OPTIMIZER_ENTRY:
                dst.writestr(name, data)


def copy_to_package(name: str, source: Path) -> Path:
    """Copy the files a shipped policy needs (model, policy.json, shipped.json, curves)
    from ``source`` into ``agents/policy_files/policies_shipped/<name>/``."""
    if not is_complete(source):
        raise ShippedPolicyError(f"{source}: needs {MODEL_FILE}, {METADATA_FILE} and {KEY_FILE}")
    target = SHIPPED_DIR / name
    target.mkdir(parents=True, exist_ok=True)
    for f in (METADATA_FILE, KEY_FILE, "curves.png"):
        if (source / f).is_file():
            shutil.copyfile(source / f, target / f)
    _small_zip(source / MODEL_FILE, target / MODEL_FILE)
    shipped_policy_dir.cache_clear()
    return target
