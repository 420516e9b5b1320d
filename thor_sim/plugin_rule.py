"""Which objects a ``module:attribute`` name may call: the plugin rule.

A name from the command line, a sweep file, an episode spec or ``gymnasium.make`` is
called only when its target is a plugin:

(a) the target of an entry point an installed package declares in a ``thor_sim.*`` group;
(b) an object marked with :func:`plugin` (its identity is recorded in this module's
    registry; no attribute or name can forge the mark); or
(c) a class or function defined in the user's own source: a module found on ``sys.path``
    (or in the current directory) outside every installed distribution, Python's standard
    library, site-packages and thor-sim itself. A class must have a ``predict`` method.

Whatever the form, attribute paths with a segment starting with ``_``, targets defined
in the standard library and targets defined in thor-sim are refused. A structural match
alone never qualifies an object from an installed package (``stable_baselines3:PPO`` has
``predict``, and its constructor imports any module ``gym.make`` is given).
"""

from __future__ import annotations

import functools
import inspect
import site
import sys
import sysconfig
from importlib import metadata
from pathlib import Path
from typing import Any, Final, TypeVar

T = TypeVar("T")

THOR_SIM_PACKAGES: Final[tuple[str, ...]] = ("thor_sim", "predictors", "envs", "agents")
"""Top-level packages of thor-sim: their code is reached by registry names, never by a
``module:attribute`` name."""

_MARKED: dict[int, Any] = {}
"""id → object of every object marked with :func:`plugin` (the object itself is kept, so
its id cannot be reused by another object while it is in the registry)."""

STDLIB: Final[str] = "Python's standard library"
THOR_SIM: Final[str] = "thor-sim itself"


def plugin(obj: T) -> T:
    """Decorator marking a class or function as a thor-sim plugin.

    A marked object may be named ``module:attribute`` even when its module belongs to an
    installed package (a module of your own needs no mark). Only the object itself is
    marked: not its subclasses, methods or a copy.

    Raises:
        TypeError: ``obj`` is not a class or a Python function.
    """
    if not (inspect.isclass(obj) or inspect.isfunction(obj)):
        raise TypeError(
            f"@thor_sim.plugins.plugin marks a class or a function, got {type(obj).__name__}"
        )
    _MARKED[id(obj)] = obj
    return obj


def is_marked(obj: object) -> bool:
    """True when ``obj`` itself was marked with :func:`plugin` (identity, not equality)."""
    return _MARKED.get(id(obj)) is obj


def how_to_qualify(kind: str, group: str) -> str:
    """The one-line advice an unqualified target's error ends with."""
    return (
        f"to make it a {kind} plugin, define it in a .py file of your own (on the Python path "
        f"or in the current directory), mark it with @thor_sim.plugins.plugin, or declare "
        f"it as an entry point in group {group!r} (see docs/plugins.md)"
    )


def name_problem(module_name: str, attr: str) -> str | None:
    """Why ``module_name:attr`` can never be a plugin, judged from the name alone (nothing
    is imported), else None."""
    private = [p for p in attr.split(".") if p.startswith("_")]
    if private:
        return (
            f"attribute {private[0]!r} starts with '_': private names (and dunders such as "
            "'__call__') are never plugins"
        )
    top = module_name.split(".", 1)[0]
    if top in sys.stdlib_module_names or top == "builtins":
        return f"{module_name!r} is part of {STDLIB}; a plugin is a class or function of yours"
    if top in THOR_SIM_PACKAGES:
        return (
            f"{module_name!r} is part of {THOR_SIM}; its predictors and policies are named by "
            "their registry names (e.g. 'cvm', 'goal-seeker'), never by 'module:attribute'"
        )
    return None


def defining_file(obj: Any) -> str | None:
    """The source file ``obj`` is defined in: a function's code file, a class's module
    file; None for anything else (builtins, instances, methods)."""
    if inspect.isfunction(obj):
        return obj.__code__.co_filename
    if inspect.isclass(obj):
        module = sys.modules.get(getattr(obj, "__module__", "") or "")
        return getattr(module, "__file__", None)
    return None


def origin(module_name: str, file: str | None) -> str | None:
    """Where module ``module_name`` (loaded from ``file``) comes from, when that is not the
    user's own source: the standard library, thor-sim, an installed distribution or a
    module without a source file. None for the user's own source."""
    top = module_name.split(".", 1)[0]
    if top in sys.stdlib_module_names or top == "builtins":
        return STDLIB
    if top in THOR_SIM_PACKAGES:
        return THOR_SIM
    if not file:
        return f"module {module_name!r}, which has no source file"
    path = Path(file).resolve()
    if any(path.is_relative_to(d) for d in _thor_sim_dirs()):
        return THOR_SIM
    dists = _top_level_distributions(tuple(sys.path)).get(top)
    if dists:
        return f"the installed package {sorted(set(dists))[0]!r}"
    for root in _installed_dirs(tuple(sys.path)):
        if path.is_relative_to(root):
            return f"an installed package or Python's library ({root})"
    return None


def _thor_sim_dirs() -> tuple[Path, ...]:
    root = Path(__file__).resolve().parents[1]
    return tuple(root / name for name in THOR_SIM_PACKAGES)


@functools.lru_cache(maxsize=4)
def _top_level_distributions(path: tuple[str, ...]) -> dict[str, list[str]]:
    """Top-level import name → installed distributions providing it (for ``sys.path``
    ``path``; the cache key, as distributions are found on it)."""
    return metadata.packages_distributions()


@functools.lru_cache(maxsize=4)
def _installed_dirs(path: tuple[str, ...]) -> tuple[Path, ...]:
    """Directories holding the standard library and installed packages: the interpreter's
    and its base's library directories, site-packages, and every ``site-packages``,
    ``dist-packages``, ``lib-dynload`` or zip entry of ``sys.path`` ``path``."""
    dirs: set[str] = set()
    bases: list[dict[str, str] | None] = [
        None,
        {"base": sys.base_prefix, "platbase": sys.base_exec_prefix},
    ]
    for variables in bases:
        paths = sysconfig.get_paths(vars=variables) if variables else sysconfig.get_paths()
        dirs.update(paths[k] for k in ("stdlib", "platstdlib", "purelib", "platlib"))
    dirs.update(getattr(site, "getsitepackages", list)())
    dirs.add(site.getusersitepackages())
    for entry in path:
        p = Path(entry)
        if p.name in ("site-packages", "dist-packages", "lib-dynload") or p.suffix == ".zip":
            dirs.add(entry)
    return tuple(sorted({Path(d).resolve() for d in dirs if d}))
