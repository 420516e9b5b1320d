"""Plugins: predictors and policies from the user's own code, without editing the package.

Wherever a predictor or policy name is accepted (command line, sweep YAML, episode specs,
``gymnasium.make(..., predictor=...)``), two more forms resolve here:

* ``module:attribute`` (``my_lab.forecast:KalmanPredictor``, ``plugins:make_policy``): the
  module is imported from ``sys.path`` (the current directory is added at the end, as
  ``python -m`` would have it first; a sweep file's directory is not added) and the
  attribute (dots allowed for nested names) is a class or a factory function;
* a name an installed package declares in the entry-point group ``thor_sim.predictors``
  or ``thor_sim.policies`` (``[project.entry-points."thor_sim.predictors"]`` in its
  ``pyproject.toml``).

Naming a module imports it (its top-level code runs). Its attribute is called only when it
is a plugin by the rule of :mod:`thor_sim.plugin_rule` (an entry point, marked with
:func:`plugin`, or a class / function of the user's own source), so a file cannot call a
library function such as ``yaml:unsafe_load`` with its ``params``; and ``params`` from a
file never set a loader's own options (:func:`check_file_params`). The sweep fingerprint
includes the plugin's source (:func:`plugin_source_sha256`), so editing a plugin makes
resumed records stale. Every problem is a :class:`PluginError` (a ``ValueError``: a user
error, exit code 2) naming the spec. The registries (``predictors.registry``,
``agents.registry``) check the object against their protocol; this module imports none
of ``predictors``, ``envs`` or ``agents``.
"""

from __future__ import annotations

import hashlib
import importlib
import inspect
import os
import re
import sys
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any, Final

from thor_sim.plugin_rule import (
    STDLIB,
    THOR_SIM,
    defining_file,
    how_to_qualify,
    is_marked,
    name_problem,
    origin,
    plugin,
)

__all__ = [
    "ENTRY_POINT_GROUPS",
    "Plugin",
    "PluginError",
    "add_search_roots",
    "call_factory",
    "check_file_params",
    "ensure_cwd_on_path",
    "entry_point_names",
    "import_modules",
    "is_marked",
    "is_module_spec",
    "is_plugin_spec",
    "load_plugin",
    "metric_modules",
    "plugin",
    "plugin_source_sha256",
    "search_roots",
]

ENTRY_POINT_GROUPS: Final[dict[str, str]] = {
    "predictor": "thor_sim.predictors",
    "policy": "thor_sim.policies",
}
"""Plugin kind → the entry-point group installed packages declare plugins in."""

_SPEC: Final[re.Pattern[str]] = re.compile(
    r"^(?P<module>[A-Za-z_]\w*(?:\.[A-Za-z_]\w*)*):(?P<attr>[A-Za-z_]\w*(?:\.[A-Za-z_]\w*)*)$"
)

_SEARCH_ROOTS: list[str] = []
"""Directories plugin modules were imported from in this process (for worker processes)."""


class PluginError(ValueError):
    """A plugin spec that cannot be resolved; the message names the spec."""


FILE_RESERVED_PARAMS: Final[dict[str, str]] = {
    "trust_pickle": "unpickling a model runs code from it: only the command line "
    "(--trust-pickle) or THOR_SIM_TRUST_PICKLE=1 can allow it",
    "env_config": "thor-sim passes the env's own config to a factory that takes it",
}
"""Policy parameters a file (sweep, episode spec) may not set, and why."""


def check_file_params(params: Mapping[str, Any]) -> None:
    """Refuse policy ``params`` read from a file that would set a loader's own options
    (:data:`FILE_RESERVED_PARAMS`); a :class:`PluginError` naming the key."""
    for key, why in FILE_RESERVED_PARAMS.items():
        if key in params:
            raise PluginError(f"params.{key} cannot come from a file: {why}")


@dataclass(frozen=True)
class Plugin:
    """A resolved plugin.

    Attributes:
        spec: what the user wrote (``module:attr`` or an entry-point name).
        target: the object (a class or a factory function).
        module: the module it was imported from.
        source: ``module:attr`` of the object (for an entry point: its value).
        distribution: ``name==version`` of the package declaring the entry point, else None.
    """

    spec: str
    target: Any
    module: str
    source: str
    distribution: str | None = None


def is_module_spec(spec: object) -> bool:
    """True when ``spec`` has the ``module:attribute`` form (dotted identifiers both sides)."""
    return isinstance(spec, str) and _SPEC.match(spec) is not None


def entry_point_names(kind: str) -> list[str]:
    """Names installed packages declare for ``kind`` (``predictor`` or ``policy``)."""
    return sorted({ep.name for ep in _entry_points(kind)})


def _entry_points(kind: str) -> list[metadata.EntryPoint]:
    if kind not in ENTRY_POINT_GROUPS:
        raise ValueError(f"plugin kind must be one of {sorted(ENTRY_POINT_GROUPS)}, got {kind!r}")
    return list(metadata.entry_points(group=ENTRY_POINT_GROUPS[kind]))


def is_plugin_spec(spec: object, kind: str) -> bool:
    """True when ``spec`` names a plugin: ``module:attribute`` or an entry-point name."""
    if not isinstance(spec, str):
        return False
    return is_module_spec(spec) or spec in entry_point_names(kind)


def ensure_cwd_on_path() -> None:
    """Append the current directory to ``sys.path`` (plugins next to the user's files
    import as they would with ``python -m``; appended, so it shadows nothing)."""
    cwd = os.getcwd()
    if cwd not in sys.path and "" not in sys.path:
        sys.path.append(cwd)


def add_search_roots(roots: list[str] | tuple[str, ...]) -> None:
    """Append ``roots`` to ``sys.path`` (worker processes: where the parent found plugins)."""
    for root in roots:
        if root not in sys.path:
            sys.path.append(root)


def search_roots() -> tuple[str, ...]:
    """Directories plugin modules were imported from in this process, plus the current
    directory: what a worker process needs on its ``sys.path`` to import the same plugins."""
    return tuple(dict.fromkeys([*_SEARCH_ROOTS, os.getcwd()]))


def metric_modules() -> tuple[str, ...]:
    """Modules (outside ``thor_sim``) whose functions are registered metrics
    (:func:`thor_sim.metrics.register_metric`): a worker process imports them so that its
    episode reports have the same metrics as the parent's. ``__main__`` is left out (a
    spawned worker re-runs the main script as ``__mp_main__`` itself)."""
    from thor_sim.metrics.registry import METRICS

    names = (getattr(fn, "__module__", None) for fn in METRICS.values())
    return tuple(
        dict.fromkeys(
            n
            for n in names
            if n and not n.startswith("thor_sim.") and n not in ("__main__", "__mp_main__")
        )
    )


def import_modules(names: tuple[str, ...] | list[str]) -> None:
    """Import ``names`` (worker processes: the parent's metric modules); a failure is a
    :class:`PluginError` naming the module."""
    ensure_cwd_on_path()
    for name in names:
        _import(name, f"metric module {name!r}")


def load_plugin(spec: str, kind: str) -> Plugin:
    """Import the plugin ``spec`` of ``kind`` (``predictor`` or ``policy``) and check that
    its target is a plugin by the rule of :mod:`thor_sim.plugin_rule`.

    Raises:
        PluginError: the name can never be a plugin (a private segment, the standard
            library, thor-sim), the module cannot be imported, the attribute is missing,
            the object is not a class or function, it is not a plugin (an installed
            package's object without the mark or an entry point), a class has no
            ``predict``, or the entry-point name is unknown.
    """
    label = f"{kind} plugin {spec!r}"
    distribution = None
    match = _SPEC.match(spec)
    entry_point = match is None
    if match is not None:
        module_name, attr = match.group("module"), match.group("attr")
    else:
        eps = [ep for ep in _entry_points(kind) if ep.name == spec]
        if not eps:
            raise PluginError(
                f"{label}: not a 'module:attribute' spec and no installed package declares "
                f"it in entry-point group {ENTRY_POINT_GROUPS[kind]!r} "
                f"(declared: {entry_point_names(kind)})"
            )
        if len(eps) > 1:
            values = sorted(ep.value for ep in eps)
            raise PluginError(
                f"{label}: declared by several installed packages ({values}); name one with "
                "'module:attribute'"
            )
        ep = eps[0]
        value = ep.value.split("[", 1)[0].strip()
        found = _SPEC.match(value.replace(" ", ""))
        if found is None:
            raise PluginError(f"{label}: entry point value {ep.value!r} is not 'module:attribute'")
        module_name, attr = found.group("module"), found.group("attr")
        if ep.dist is not None:
            distribution = f"{ep.dist.name}=={ep.dist.version}"
    problem = name_problem(module_name, attr)
    if problem is not None:  # refused before anything is imported
        raise PluginError(f"{label}: {problem} (see docs/plugins.md)")
    module = _import(module_name, label)
    target: Any = module
    for part in attr.split("."):
        if not hasattr(target, part):
            names = sorted(n for n in dir(module) if not n.startswith("_"))
            raise PluginError(
                f"{label}: module {module_name!r} ({getattr(module, '__file__', '?')}) has no "
                f"attribute {attr!r}; it defines {names[:20]}"
            )
        target = getattr(target, part)
    if not callable(target):
        raise PluginError(
            f"{label}: {module_name}:{attr} is a {type(target).__name__}, expected a class or "
            f"a factory function returning a {kind}"
        )
    _check_target(target, module, f"{module_name}:{attr}", kind, label, entry_point)
    return Plugin(
        spec=spec,
        target=target,
        module=module_name,
        source=f"{module_name}:{attr}",
        distribution=distribution,
    )


def _check_target(
    target: Any, module: Any, source: str, kind: str, label: str, entry_point: bool
) -> None:
    """Refuse ``target`` (named ``source``) unless it is a plugin: an entry point's target,
    marked, or a class / function of the user's own source; and,
    whatever the form, when it is defined in the standard library or in thor-sim, or is a
    class without ``predict``."""
    defined_in = getattr(target, "__module__", None) or module.__name__
    where = origin(defined_in, defining_file(target))
    if where in (STDLIB, THOR_SIM):
        raise PluginError(
            f"{label}: {source} is not yours: {defined_in!r} is part of {where}; a plugin "
            "is a class or function of yours (see docs/plugins.md)"
        )
    if not entry_point and not is_marked(target):
        how = how_to_qualify(kind, ENTRY_POINT_GROUPS[kind])
        if not (inspect.isclass(target) or inspect.isfunction(target)):
            raise PluginError(
                f"{label}: {source} is a {type(target).__name__}, not a class or function "
                f"defined in your own source; {how}"
            )
        where = origin(module.__name__, getattr(module, "__file__", None)) or where
        if where is not None:
            raise PluginError(
                f"{label}: {source} comes from {where}, and a name only calls plugins; {how}"
            )
    if inspect.isclass(target) and not callable(getattr(target, "predict", None)):
        raise PluginError(
            f"{label}: {source} does not satisfy the {kind.title()} protocol (see "
            "docs/plugins.md): the class has no method predict"
        )


def _import(module_name: str, label: str) -> Any:
    ensure_cwd_on_path()
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        if exc.name is not None and module_name.startswith(exc.name):
            raise PluginError(
                f"{label}: no module named {module_name!r} on the Python path (the current "
                f"directory {os.getcwd()} and sys.path); put the file there or install it"
            ) from None
        raise PluginError(
            f"{label}: importing module {module_name!r} failed: {type(exc).__name__}: {exc}"
        ) from None
    except Exception as exc:  # noqa: BLE001 - the user's module failing to import is their error
        raise PluginError(
            f"{label}: importing module {module_name!r} failed: {type(exc).__name__}: {exc}"
        ) from None
    root = _module_root(module, module_name)
    if root is not None and root not in _SEARCH_ROOTS:
        _SEARCH_ROOTS.append(root)
    return module


def _module_root(module: Any, module_name: str) -> str | None:
    """The ``sys.path`` directory ``module_name`` was found under (None for built-ins)."""
    file = getattr(module, "__file__", None)
    if not file:
        return None
    path = Path(file).resolve()
    depth = module_name.count(".") + (1 if path.name == "__init__.py" else 0)
    return str(path.parents[depth])


def plugin_source_sha256(spec: str, kind: str) -> dict[str, Any]:
    """What of a plugin joins the sweep fingerprint: its ``module:attribute``, the SHA-256
    of the module's source file (a package's ``__init__.py`` covers the whole package
    directory) and, for an entry point, the declaring package and version."""
    plugin = load_plugin(spec, kind)
    module = sys.modules[plugin.module]
    file = getattr(module, "__file__", None)
    digest: str | None = None
    if file:
        path = Path(file)
        if path.name == "__init__.py":
            digest = _tree_sha256(path.parent)
        else:
            digest = hashlib.sha256(path.read_bytes()).hexdigest()
    return {"source": plugin.source, "sha256": digest, "distribution": plugin.distribution}


def _tree_sha256(root: Path) -> str:
    h = hashlib.sha256()
    for file in sorted(root.rglob("*.py")):
        if "__pycache__" in file.parts:
            continue
        h.update(file.relative_to(root).as_posix().encode() + b"\0")
        h.update(hashlib.sha256(file.read_bytes()).digest())
    return h.hexdigest()


def call_factory(plugin: Plugin, kind: str, kwargs: dict[str, Any]) -> Any:
    """``plugin.target(**kwargs)``; a bad keyword or a failing constructor is a
    :class:`PluginError` naming the spec."""
    try:
        return plugin.target(**kwargs)
    except TypeError as exc:
        raise PluginError(
            f"{kind} plugin {plugin.spec!r}: calling {plugin.source} with {sorted(kwargs)} "
            f"failed: {exc}"
        ) from None
