"""A trained policy's files on disk, the errors that name them, and the trust-pickle opt-in.

A trained policy is a directory holding ``model.zip`` (stable-baselines3's archive) and
``policy.json`` (our metadata, :mod:`agents.policy_files.metadata`). Every problem loading them is a
:class:`PolicyFileError` whose one-line message names the file.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Final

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


class PolicyFileError(ValueError):
    """A trained-policy file that cannot be loaded safely; the message names the file."""


class PolicyFileNotFoundError(PolicyFileError, FileNotFoundError):
    """No trained policy at the given path."""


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


def trust_pickle_from_env() -> bool:
    """The ``THOR_SIM_TRUST_PICKLE`` opt-in: ``1``/``true``/``yes`` on, unset/``0``/``false``/
    ``no``/empty off; anything else is an error."""
    value = os.environ.get(TRUST_PICKLE_ENV, "").strip().lower()
    if value in ("", "0", "false", "no"):
        return False
    if value in ("1", "true", "yes"):
        return True
    raise ValueError(f"{TRUST_PICKLE_ENV} must be 1 or 0, got {os.environ[TRUST_PICKLE_ENV]!r}")
