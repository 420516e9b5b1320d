"""Trained policies shipped with the package, loadable by name (``ppo-cvm``).

A shipped policy is a trained-policy directory (``model.zip`` + ``policy.json``, loaded
without unpickling by :mod:`agents.trained`) plus ``shipped.json`` recording the
content hash of the built-in data it was trained on
(:func:`predictors.defaults.data_hash` of the built-in tracklets) and its training
config. :func:`shipped_policy_dir` resolves a name to the packaged
``agents/policies_shipped/<name>/`` when its data hash equals the current built-in
data's, else to a retrained copy in ``$THOR_SIM_CACHE/policies/<hash>/<name>/``, else
refuses naming the command that retrains it (``thor-sim policy defaults``).
"""

from __future__ import annotations

import functools
import json
import logging
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

from agents.trained_files import METADATA_FILE, MODEL_FILE

logger = logging.getLogger(__name__)

SHIPPED_DIR: Final[Path] = Path(__file__).parent / "policies_shipped"
KEY_FILE: Final[str] = "shipped.json"
OPTIMIZER_ENTRY: Final[str] = "policy.optimizer.pth"
RETRAIN_COMMAND: Final[str] = "thor-sim policy defaults"


@dataclass(frozen=True)
class ShippedSpec:
    """How a shipped policy is trained: the default recipe with this predictor in the
    observation, ``timesteps`` env steps, training seed ``seed``."""

    predictor: str
    timesteps: int
    seed: int = 0


SHIPPED_POLICIES: Final[dict[str, ShippedSpec]] = {
    "ppo-cvm": ShippedSpec(predictor="cvm", timesteps=300_000),
}
"""Name → recipe of every policy ``thor-sim policy defaults`` trains."""


class ShippedPolicyError(ValueError):
    """A shipped policy is missing or was trained on other data (a user error: retrain)."""


def shipped_names() -> list[str]:
    """Names of the shipped policies."""
    return list(SHIPPED_POLICIES)


def builtin_data_key() -> str:
    """Content hash of the built-in data (16 hex digits), as the predictor checkpoints use."""
    from predictors.defaults import data_hash
    from thor_sim.data.builtin import default_tracklets

    return data_hash(default_tracklets())


def cache_dir(name: str, key: str) -> Path:
    """Where ``thor-sim policy defaults`` writes ``name`` trained on data ``key``."""
    from predictors.registry import cache_dir as predictors_cache

    return predictors_cache().parent / "policies" / key / name


def recorded_key(directory: Path) -> str | None:
    """The data hash in ``directory/shipped.json`` (None when missing or unreadable)."""
    try:
        value = json.loads((directory / KEY_FILE).read_text()).get("data_hash")
    except (OSError, ValueError, AttributeError):
        return None
    return value if isinstance(value, str) else None


def _complete(directory: Path) -> bool:
    return all((directory / f).is_file() for f in (MODEL_FILE, METADATA_FILE, KEY_FILE))


@functools.lru_cache(maxsize=8)
def shipped_policy_dir(name: str, key: str | None = None) -> Path:
    """The directory of shipped policy ``name`` for the data with hash ``key`` (default:
    the built-in data's). Raises :class:`ShippedPolicyError` naming the retrain command."""
    if name not in SHIPPED_POLICIES:
        raise ShippedPolicyError(
            f"unknown shipped policy {name!r}; expected one of {shipped_names()}"
        )
    key = builtin_data_key() if key is None else key
    packaged = SHIPPED_DIR / name
    if _complete(packaged) and recorded_key(packaged) == key:
        return packaged
    cached = cache_dir(name, key)
    if _complete(cached) and recorded_key(cached) == key:
        return cached
    if _complete(packaged):
        raise ShippedPolicyError(
            f"shipped policy {name!r} ({packaged}) was trained on built-in data "
            f"{recorded_key(packaged)}, but the built-in data is now {key} (its generator "
            f"changed); retrain it with `{RETRAIN_COMMAND}` (writes {cached})"
        )
    raise ShippedPolicyError(
        f"no trained {name!r} for the built-in data {key}: run `{RETRAIN_COMMAND}` "
        f"(writes {cached})"
    )


def train_shipped(
    name: str, *, ship: bool = False, timesteps: int | None = None, **train: Any
) -> Path:
    """Train ``name`` with its recipe into the cache (and copy it into the package with
    ``ship``); returns the directory holding it. ``train``: TrainConfig overrides."""
    from agents.train import TrainConfig, train_policy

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
    from ``source`` into ``agents/policies_shipped/<name>/``."""
    if not _complete(source):
        raise ShippedPolicyError(f"{source}: needs {MODEL_FILE}, {METADATA_FILE} and {KEY_FILE}")
    target = SHIPPED_DIR / name
    target.mkdir(parents=True, exist_ok=True)
    for f in (METADATA_FILE, KEY_FILE, "curves.png"):
        if (source / f).is_file():
            shutil.copyfile(source / f, target / f)
    _small_zip(source / MODEL_FILE, target / MODEL_FILE)
    shipped_policy_dir.cache_clear()
    return target
