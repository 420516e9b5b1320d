"""Trained policies shipped with the package, loadable by name (``ppo-cvm``).

A shipped policy is a trained-policy directory (``model.zip`` + ``policy.json``, loaded
without unpickling by :mod:`agents.policy_files.trained`) plus ``shipped.json`` recording the
content hash of the built-in data it was trained on
(:func:`predictors.defaults.data_hash` of the built-in tracklets) and its training
config. :func:`shipped_policy_dir` resolves a name to the packaged
``agents/policy_files/policies_shipped/<name>/`` when its data hash equals the current built-in
data's, else to a retrained copy in ``$THOR_SIM_CACHE/policies/<hash>/<name>/``, else
refuses naming the command that retrains it (``thor-sim policy defaults``).
"""

from __future__ import annotations

import functools
import json
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Final

from agents.policy_files.files import METADATA_FILE, MODEL_FILE

logger = logging.getLogger(__name__)

SHIPPED_DIR: Final[Path] = Path(__file__).parent / "policies_shipped"
KEY_FILE: Final[str] = "shipped.json"
OPTIMIZER_ENTRY: Final[str] = "policy.optimizer.pth"
RETRAIN_COMMAND: Final[str] = "thor-sim policy defaults"


DEFAULT_TRAIN_SEED: Final[int] = 1000
"""Default training seed of ``policy train``, ``compare-forecasts`` and the shipped
recipes: env i's first training episode resets with 1000 + i, disjoint from every
evaluation episode set of the project."""


DEFAULT_TIMESTEPS: Final[int] = 400_000
"""The full default budget of ``policy train`` and the shipped recipe (residual over
``predictive-mpc``: about 5 min on this project's 2-core machines, evaluation callbacks
included: ``thor-sim policy defaults``)."""
DEFAULT_LR_SCHEDULE: Final[str] = "linear"
"""Default learning-rate schedule (:data:`agents.training.recipe.LR_SCHEDULES`) of the recipe."""
DEFAULT_ACTION_PRIOR: Final[str] = "predictive-mpc"
"""Default action prior of ``policy train``, ``compare-forecasts`` and the shipped recipes
(:data:`agents.training.train.ACTION_PRIORS`): residual learning over the MPC planner."""


@dataclass(frozen=True)
class ShippedSpec:
    """How a shipped policy is trained: the default recipe with this predictor in the
    observation, ``timesteps`` env steps, training seed ``seed`` (env i's first episode
    resets with ``seed + i``: 1000 keeps them out of the demo's episodes 0-99, the held-out
    5000-5099, the model-selection set 10 000+ and compare-forecasts' 20 000+)."""

    predictor: str
    timesteps: int
    seed: int = DEFAULT_TRAIN_SEED


SHIPPED_POLICIES: Final[dict[str, ShippedSpec]] = {
    "ppo-cvm": ShippedSpec(predictor="cvm", timesteps=DEFAULT_TIMESTEPS),
}
"""Name → recipe of every policy ``thor-sim policy defaults`` trains."""


class ShippedPolicyError(ValueError):
    """A shipped policy is missing or was trained on other data (a user error: retrain)."""


def shipped_names() -> list[str]:
    """Names of the shipped policies."""
    return list(SHIPPED_POLICIES)


def builtin_data_key() -> str:
    """Content hash of the built-in training split (16 hex digits; the shipped policies
    train on ``builtin:train``), as the predictor checkpoints use."""
    from predictors.defaults import data_hash
    from thor_sim.data.builtin import default_tracklets

    return data_hash(default_tracklets("train"))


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


def is_complete(directory: Path) -> bool:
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
    if is_complete(packaged) and recorded_key(packaged) == key:
        return packaged
    cached = cache_dir(name, key)
    if is_complete(cached) and recorded_key(cached) == key:
        return cached
    if is_complete(packaged):
        raise ShippedPolicyError(
            f"shipped policy {name!r} ({packaged}) was trained on built-in data "
            f"{recorded_key(packaged)}, but the built-in data is now {key} (its generator "
            f"changed); retrain it with `{RETRAIN_COMMAND}` (writes {cached})"
        )
    raise ShippedPolicyError(
        f"no trained {name!r} for the built-in data {key}: run `{RETRAIN_COMMAND}` "
        f"(writes {cached})"
    )
