"""Process-wide caches of tables derived from immutable objects (recordings, layouts).

One pattern for all of them: :func:`by_identity` keeps one value per object (compared by
identity, held weakly, so a recording or layout that is no longer used frees its tables).
"""

from __future__ import annotations

import functools
import weakref
from collections.abc import Callable
from typing import TypeVar

_K = TypeVar("_K")
_V = TypeVar("_V")


def by_identity(build: Callable[[_K], _V]) -> Callable[[_K], _V]:
    """Wrap ``build(obj)`` so each object is built once per process (weakly cached)."""
    cache: weakref.WeakKeyDictionary[_K, _V] = weakref.WeakKeyDictionary()

    @functools.wraps(build)
    def cached(obj: _K) -> _V:
        found = cache.get(obj)
        if found is None:
            found = cache[obj] = build(obj)
        return found

    return cached
