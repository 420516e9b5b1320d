"""numba's kernel cache keyed on every kernel file (thor_sim.kernel_cache): a kernel whose
compiled callee in another file changed is recompiled, not loaded with the old callee;
every cached kernel of the project goes through the project's locators."""

from __future__ import annotations

import importlib
import os
import subprocess
import sys
import textwrap
from pathlib import Path

from numba.core.registry import CPUDispatcher

from thor_sim import kernel_cache

ROOT = Path(__file__).resolve().parents[1]

CALLER = """
from numba import njit
from kpkg.callee import value

@njit(cache=True)
def caller():
    return value() + 1
"""
CALLEE = """
from numba import njit

@njit(cache=True)
def value():
    return {value}
"""
RUN = """
import sys
from pathlib import Path
sys.path.insert(0, {root!r})
if {install}:
    from thor_sim.kernel_cache import install
    install(Path({root!r}), ("kpkg",))
from kpkg.caller import caller
print(caller())
"""


def _run(root: Path, install: bool) -> int:
    code = RUN.format(root=str(root), install=install)
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    env.pop("NUMBA_CACHE_DIR", None)
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True
    )
    return int(out.stdout.strip().splitlines()[-1])


def _package(root: Path, value: int) -> None:
    (root / "kpkg").mkdir(exist_ok=True)
    (root / "kpkg" / "__init__.py").write_text("")
    (root / "kpkg" / "caller.py").write_text(textwrap.dedent(CALLER))
    (root / "kpkg" / "callee.py").write_text(CALLEE.format(value=value))


def test_a_changed_callee_in_another_file_is_recompiled(tmp_path: Path) -> None:
    plain, keyed = tmp_path / "plain", tmp_path / "keyed"
    for root in (plain, keyed):
        root.mkdir()
        _package(root, 1)
    assert _run(plain, install=False) == 2
    assert _run(keyed, install=True) == 2
    for root in (plain, keyed):
        (root / "kpkg" / "callee.py").write_text(CALLEE.format(value=10))
    # numba's own cache keys the caller on its file only: the old callee's code is loaded
    assert _run(plain, install=False) == 2, "numba no longer caches stale callees"
    assert _run(keyed, install=True) == 11
    assert _run(keyed, install=True) == 11  # and cached again


def test_the_stamp_covers_kernel_files_only(tmp_path: Path) -> None:
    _package(tmp_path, 1)
    (tmp_path / "kpkg" / "plain.py").write_text("X = 1\n")
    before = kernel_cache.kernels_stamp(str(tmp_path), ("kpkg",))
    kernel_cache.kernels_stamp.cache_clear()
    (tmp_path / "kpkg" / "plain.py").write_text("X = 2\n")
    assert kernel_cache.kernels_stamp(str(tmp_path), ("kpkg",)) == before
    kernel_cache.kernels_stamp.cache_clear()
    (tmp_path / "kpkg" / "callee.py").write_text(CALLEE.format(value=3))
    assert kernel_cache.kernels_stamp(str(tmp_path), ("kpkg",)) != before
    kernel_cache.kernels_stamp.cache_clear()


def test_every_cached_kernel_of_the_project_uses_the_project_locators() -> None:
    kernels = []
    for package in kernel_cache.PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            if kernel_cache.MARKER in path.read_bytes() and path.name != "kernel_cache.py":
                module = ".".join(path.relative_to(ROOT).with_suffix("").parts)
                kernels.append(importlib.import_module(module))
    assert len(kernels) >= 20
    found = []
    for module in kernels:
        for name, obj in vars(module).items():
            if (
                isinstance(obj, CPUDispatcher)
                and obj.__module__ == module.__name__
                and hasattr(obj._cache, "_impl")
            ):
                locator = obj._cache._impl._locator
                found.append((module.__name__, name, type(locator).__name__))
    assert len(found) >= 60
    assert [f for f in found if not f[2].startswith("Project")] == []
