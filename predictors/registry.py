"""Predictor names → predictors. Resolving a name never trains a model.

* Untrained baselines (``none``, ``oracle``, ``cvm``, ``cvm-mean``, ``cvm-gauss``) are built
  from :data:`BUILTIN_PREDICTORS`.
* A trained model's name (``tf-agent-action``, ...) loads its default checkpoint for the
  built-in data (:func:`default_checkpoint_path`): the one cached by
  ``thor-sim predictors defaults`` (or ``thor-sim demo``) for the current built-in data
  set, else the one shipped in ``predictors/checkpoints/`` provided the data hash recorded
  in it equals the hash of the current built-in tracklets (a shipped checkpoint trained on
  another version of the built-in data is refused, not used). When neither exists the
  error names the command that creates it.
* ``module:attribute`` (a class or factory in the user's code) or a name installed
  packages declare in the entry-point group ``thor_sim.predictors`` is a plugin
  (:mod:`thor_sim.plugins`; only a plugin by the rule of :mod:`thor_sim.plugin_rule` is
  called), called with the keyword arguments and checked against the
  :class:`~predictors.protocol.Predictor` protocol (:func:`check_predictor`).
* Anything else is a checkpoint path (:func:`predictors.checkpoint.load_predictor`).
"""

from __future__ import annotations

import functools
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any, Final

from predictors.baselines import ConstantVelocityPredictor, NoPredictor, OraclePredictor
from predictors.protocol import Predictor
from predictors.specs import MODEL_SPECS
from thor_sim.data.errors import DataError
from thor_sim.plugins import PluginError, call_factory, is_plugin_spec, load_plugin

SHIPPED_DIR: Final[Path] = Path(__file__).parent / "checkpoints"
"""Default checkpoints shipped with the package, ``<name>.pt``."""


def _cvm_factory(kind: str) -> Callable[..., Predictor]:
    def make(**kwargs: Any) -> Predictor:
        return ConstantVelocityPredictor(mode=kind, **kwargs)

    return make


BUILTIN_PREDICTORS: Final[dict[str, Callable[..., Predictor]]] = {
    "cvm": _cvm_factory("last"),
    "cvm-mean": _cvm_factory("mean"),
    "cvm-gauss": _cvm_factory("gauss"),
    "oracle": OraclePredictor,
    "none": NoPredictor,
}
"""Predictors that need no training, by registry name."""


def trained_model_names() -> list[str]:
    """Registry names of the trainable transformer models (the paper's 8)."""
    return list(MODEL_SPECS)


def available_predictors() -> list[str]:
    """Every registry name: the untrained baselines, then the trainable models."""
    return [*BUILTIN_PREDICTORS, *trained_model_names()]


def cache_dir() -> Path:
    """Root of the checkpoint cache (outside the repository):
    ``$THOR_SIM_CACHE`` (default ``~/.cache/thor-sim``) ``/checkpoints``."""
    root = os.environ.get("THOR_SIM_CACHE")
    return (Path(root).expanduser() if root else Path.home() / ".cache" / "thor-sim") / (
        "checkpoints"
    )


def builtin_cache_dir() -> Path | None:
    """Cache directory of the default checkpoints for the current built-in data set, keyed
    by the data set's generator key (a hash of its sources and parameters, computed without
    generating anything); None when the built-in data is not installed."""
    try:
        from thor_sim.data.builtin import cache_key
    except ModuleNotFoundError:
        return None
    return cache_dir() / f"builtin-{cache_key()}"


def default_checkpoint_path(name: str) -> Path:
    """The default checkpoint of trained model ``name``: cached for the current built-in
    data (by ``thor-sim predictors defaults``), else shipped when it was trained on the
    current built-in data (checked by data hash). Never trains.

    Raises:
        DataError: ``name`` is not a trained model, it has no default checkpoint, or the
            shipped one was trained on other built-in data.
    """
    if name not in MODEL_SPECS:
        raise DataError(f"no default checkpoint for {name!r}; expected one of {list(MODEL_SPECS)}")
    cached_dir = builtin_cache_dir()
    cached = None if cached_dir is None else cached_dir / f"{name}.pt"
    if cached is not None and cached.is_file():
        return cached
    shipped = SHIPPED_DIR / f"{name}.pt"
    if shipped.is_file():
        recorded, current = _shipped_data_hashes(shipped)
        if recorded == current:
            return shipped
        raise DataError(
            f"the shipped {name} checkpoint {shipped} was trained on built-in data with hash "
            f"{recorded}, but the current built-in data hashes to {current}; "
            f"retrain it with `thor-sim predictors defaults --models {name}` (or `--ship` to "
            "replace the shipped one), or pass a checkpoint path"
        )
    candidates = [p for p in (cached, shipped) if p is not None]
    raise DataError(
        f"no default checkpoint for {name!r} (looked for {', '.join(map(str, candidates))}); "
        f"create it with `thor-sim predictors defaults --models {name}` (or `thor-sim demo`), "
        "or pass a checkpoint path"
    )


@functools.lru_cache(maxsize=1)
def _builtin_data_hash() -> str:
    from predictors.checkpoint import data_hash
    from thor_sim.data.builtin import default_tracklets

    return data_hash(default_tracklets("train"))  # the default checkpoints' training data


def _shipped_data_hashes(path: Path) -> tuple[str | None, str]:
    """(data hash recorded in shipped checkpoint ``path``, hash of the current built-in
    tracklets); computing the latter generates the built-in data once if it is missing."""
    stat = path.stat()
    return _recorded_data_hash(str(path), stat.st_mtime_ns, stat.st_size), _builtin_data_hash()


@functools.lru_cache(maxsize=64)
def _recorded_data_hash(path: str, mtime_ns: int, size: int) -> str | None:
    """The data hash a checkpoint file records, read once per file version (the registry
    resolves the same name many times; the file is re-read when it changes)."""
    from predictors.checkpoint import read_checkpoint

    return read_checkpoint(path).get("extra", {}).get("data_hash")


_FLAGS: Final[tuple[str, ...]] = (
    "predicts_trajectory",
    "predicts_actions",
    "needs_actions",
    "needs_agent_class",
    "needs_future",
)


def check_predictor(obj: Any, where: str) -> Predictor:
    """``obj`` if it satisfies the :class:`Predictor` protocol, else a :class:`PluginError`
    naming ``where`` and every missing or mistyped attribute."""
    problems = [f"no attribute {a!r}" for a in ("name", "pred_len", *_FLAGS) if not hasattr(obj, a)]
    if not callable(getattr(obj, "predict", None)):
        problems.append("no method predict(batch: ObservedBatch) -> Forecast")
    if not problems:
        if not isinstance(obj.name, str) or not obj.name:
            problems.append(f"name must be a non-empty str, got {obj.name!r}")
        p = obj.pred_len
        if isinstance(p, bool) or not isinstance(p, int) or p < 1:
            problems.append(f"pred_len must be an int >= 1, got {p!r}")
        problems += [
            f"{a} must be True or False, got {getattr(obj, a)!r}"
            for a in _FLAGS
            if not isinstance(getattr(obj, a), bool)
        ]
    if problems:
        raise PluginError(
            f"{where}: {type(obj).__name__} does not satisfy the Predictor protocol "
            f"(predictors.protocol.Predictor; see docs/plugins.md): {'; '.join(problems)}"
        )
    return obj


def _plugin_predictor(spec: str, kwargs: dict[str, Any]) -> Predictor:
    plugin = load_plugin(spec, "predictor")
    obj = call_factory(plugin, "predictor", kwargs)
    return check_predictor(obj, f"predictor plugin {spec!r} ({plugin.source})")


def is_predictor_plugin(spec: object) -> bool:
    """True when ``spec`` names a predictor plugin rather than a registry name or a path."""
    text = str(spec) if isinstance(spec, str | Path) else None
    if text is None or text in BUILTIN_PREDICTORS or text in MODEL_SPECS:
        return False
    return is_plugin_spec(text, "predictor")


def get_predictor(spec: str | Path | Predictor, **kwargs: Any) -> Predictor:
    """Resolve a predictor.

    Args:
        spec: a Predictor (returned as is), a registry name, or a checkpoint path. A
            trainable model's name loads its default checkpoint
            (:func:`default_checkpoint_path`; never trains). ``module:attribute`` or an
            entry-point name is a plugin (see the module docstring).
        kwargs: constructor arguments of untrained predictors (e.g. ``sigma`` for
            ``cvm-gauss``, ``pred_len``).
    """
    if isinstance(spec, Predictor) and not isinstance(spec, str | Path):
        return spec
    text = str(spec)
    if text in BUILTIN_PREDICTORS:
        return BUILTIN_PREDICTORS[text](**kwargs)
    if text in MODEL_SPECS:
        if kwargs:
            raise ValueError(f"trained model {text!r} takes no keyword arguments, got {kwargs}")
        path = default_checkpoint_path(text)
    elif isinstance(spec, str) and is_predictor_plugin(text):
        return _plugin_predictor(text, kwargs)
    else:
        path = Path(text)
        if path.suffix not in (".pt", ".pth") and not path.exists():
            raise DataError(
                f"unknown predictor {text!r}; expected a checkpoint path, 'module:Class' "
                f"(a plugin) or one of {available_predictors()}"
            )
    from predictors.checkpoint import load_predictor  # torch only for trained models

    return load_predictor(path)
