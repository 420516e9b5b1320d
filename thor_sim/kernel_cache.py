"""numba's on-disk kernel cache, invalidated when any kernel file of the project changes.

numba's ``cache=True`` keys a compiled kernel on its own source file only. A kernel that
calls a compiled function of another file (the fused forward calls the encoding kernels,
the forecast memo calls the fused forward, ...) would keep the machine code of that
callee's previous version after the callee's file alone changes: old numbers from new
code. :func:`install` adds cache locators in front of numba's for the files of the given
packages, whose source stamp is the file's own content hash *and* a hash of every file
of those packages that holds a cached kernel: a change of any of them recompiles every
kernel of the project (once; the cache is then reused as before). Files outside the
packages keep numba's own locators.

Importing :mod:`thor_sim` installs it for thor-sim's packages (``thor_sim``, ``predictors``,
``envs``, ``agents``), before any of their kernels is defined.
"""

from __future__ import annotations

import functools
import hashlib
import logging
from collections.abc import Sequence
from pathlib import Path
from typing import Any

logger = logging.getLogger(__name__)

PACKAGES = ("thor_sim", "predictors", "envs", "agents")
"""thor-sim's top-level packages (kernels may call each other's across them)."""

MARKER = b"cache=True"
"""A file whose text holds this defines (or may define) a cached kernel."""


@functools.cache
def kernels_stamp(root: str, packages: tuple[str, ...]) -> bytes:
    """SHA-256 over the relative path and content of every ``.py`` file under
    ``root/<package>`` that holds :data:`MARKER`, in sorted order."""
    digest = hashlib.sha256()
    base = Path(root)
    for package in packages:
        for path in sorted((base / package).rglob("*.py")):
            text = path.read_bytes()
            if MARKER in text:
                digest.update(path.relative_to(base).as_posix().encode())
                digest.update(hashlib.sha256(text).digest())
    return digest.digest()


def _locator_classes(root: Path, packages: tuple[str, ...]) -> list[type]:
    """Subclasses of numba's source-file locators for the files under ``root/<package>``."""
    from numba.core import caching

    prefixes = tuple(str(root / p) + "/" for p in packages)

    def stamp(self: Any) -> bytes:
        own = super(type(self), self).get_source_stamp()
        return hashlib.sha256(own + kernels_stamp(str(root), packages)).digest()

    def from_function(cls: type, py_func: Any, py_file: str) -> Any:
        if not str(Path(py_file).resolve()).startswith(prefixes):
            return None
        return super(cls, cls).from_function(py_func, py_file)

    classes = []
    for base in (
        caching.UserProvidedCacheLocator,
        caching.InTreeCacheLocator,
        caching.UserWideCacheLocator,
    ):
        classes.append(
            type(
                f"Project{base.__name__}",
                (base,),
                {
                    "get_source_stamp": stamp,
                    "from_function": classmethod(from_function),
                    "project_root": str(root),
                },
            )
        )
    return classes


def install(root: Path, packages: Sequence[str]) -> bool:
    """Put the project locators of ``root/<package>`` first in numba's list (idempotent).
    Returns False, with a warning, when this numba has no such locators (its own cache
    then applies unchanged)."""
    try:
        from numba.core import caching

        impl = caching.CacheImpl
        current = impl._locator_classes
    except (ImportError, AttributeError) as exc:  # another numba layout
        logger.warning("numba kernel cache: cannot key on every kernel file (%s)", exc)
        return False
    root = root.resolve()
    if any(getattr(c, "project_root", None) == str(root) for c in current):
        return True
    impl._locator_classes = [*_locator_classes(root, tuple(packages)), *current]
    return True


install(Path(__file__).resolve().parent.parent, PACKAGES)
