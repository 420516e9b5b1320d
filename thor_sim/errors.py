"""Which exceptions are the user's (exit code 2) and which are bugs (exit code 70).

The rule, applied by the command line (:func:`thor_sim.cli.common.user_errors`) and by a
sweep's preflight (:mod:`agents.experiments.sweep.preflight`) through :func:`is_user_error`:

1. :class:`UserError` and its subclasses are user errors wherever they come from: raise
   one (or a subclass: ``SweepError``, ``ForecastContractError``, ...) for bad input, with
   a message naming the file, key or field and what was expected.
2. A ``ValueError`` is a user error when a ``raise`` statement raised it in code that is not
   a library (thor-sim's own validators, ``raise ValueError("n_people must be ...")``, or a
   plugin's). The same type raised by Python itself (an unpacking or a conversion error,
   a wrong argument), by numpy or by any other library — even inside thor-sim's code — is
   a bug. :func:`is_user_error` with ``lookup_and_type=True`` (the preflight) applies the
   same test to ``TypeError`` and ``LookupError``.
3. An ``OSError`` about a path the user gave is a user error: missing, not a directory, a
   directory, permission denied, a read-only file system, a full disk or quota; so are
   bytes that are not text (``UnicodeError``) and text that is not JSON
   (``json.JSONDecodeError``): what they decode is a file's content.
4. Inside plugin code (``plugin=True``: a boundary that knows it called a plugin), any
   ``Exception`` raised in the user's own source (a file outside thor-sim, the standard
   library and installed packages) is the user's; :func:`raised_where` names the line.

Everything else is a bug: the command line writes the traceback to a file and exits 70.
``SystemExit`` and ``KeyboardInterrupt`` raised by plugin code are handled by the sweep
(:mod:`agents.experiments.sweep.preflight`, :mod:`agents.experiments.sweep.backends`); a real Ctrl-C or SIGTERM
is :class:`thor_sim.interrupt.Interrupted`.
"""

from __future__ import annotations

import contextlib
import dis
import errno
import json
import site
import sys
import sysconfig
from pathlib import Path
from types import TracebackType
from typing import Final


class UserError(ValueError):
    """Bad input from the user (a file, key, name or parameter); the message names it and
    says what was expected. A ``ValueError``, so ``except ValueError`` still catches it."""


_PACKAGES: Final[tuple[str, ...]] = ("thor_sim", "envs", "predictors", "agents")
_ROOT: Final[Path] = Path(__file__).resolve().parents[1]
OWN_DIRS: Final[tuple[str, ...]] = tuple(str(_ROOT / name) for name in _PACKAGES)
"""Source directories of thor-sim's own packages."""


def _library_dirs() -> tuple[str, ...]:
    """The standard library and every installed-packages directory of this interpreter
    (the environment's, the system's and the user's ``site-packages``/``dist-packages``)."""
    paths = sysconfig.get_paths()
    dirs = {paths[key] for key in ("stdlib", "platstdlib", "purelib", "platlib") if key in paths}
    with contextlib.suppress(AttributeError):  # virtualenv's old site.py lacks these
        dirs.update(site.getsitepackages())
        dirs.add(site.getusersitepackages())
    dirs.update(p for p in sys.path if Path(p).name in ("site-packages", "dist-packages"))
    return tuple(sorted({str(Path(d).resolve()) for d in dirs if d}))


_LIBRARY_DIRS: Final[tuple[str, ...]] = _library_dirs()
_RAISE: Final[int] = dis.opmap["RAISE_VARARGS"]
_PATH_ERRNOS: Final[frozenset[int]] = frozenset(
    {
        errno.ENOENT,
        errno.ENOTDIR,
        errno.EISDIR,
        errno.EACCES,
        errno.EPERM,
        errno.EROFS,
        errno.ENOSPC,
        errno.EDQUOT,
        errno.ENAMETOOLONG,
        errno.ELOOP,
    }
)
"""``OSError`` errnos that are about the path the user gave (rule 3)."""
_GENERIC: Final[frozenset[type[BaseException]]] = frozenset(
    {Exception, ValueError, TypeError, LookupError, KeyError, IndexError, OSError}
)


def _innermost(tb: TracebackType | None) -> TracebackType | None:
    while tb is not None and tb.tb_next is not None:
        tb = tb.tb_next
    return tb


def _frames(exc: BaseException) -> list[TracebackType]:
    """The traceback entries of ``exc``, innermost first."""
    entries = []
    tb = exc.__traceback__
    while tb is not None:
        entries.append(tb)
        tb = tb.tb_next
    return entries[::-1]


def _under(filename: str, dirs: tuple[str, ...]) -> bool:
    return any(filename == d or filename.startswith(d + "/") for d in dirs)


def is_library_file(filename: str) -> bool:
    """True for the standard library, installed packages and frozen or built-in code
    (``<frozen ...>``); thor-sim's own files are not a library even when installed."""
    if filename.startswith("<"):
        return True
    resolved = str(Path(filename).resolve())
    return _under(resolved, _LIBRARY_DIRS) and not _under(resolved, OWN_DIRS)


def is_own_file(filename: str) -> bool:
    """True for a source file of thor-sim's own packages."""
    return not filename.startswith("<") and _under(str(Path(filename).resolve()), OWN_DIRS)


def raised_by_statement(exc: BaseException) -> bool:
    """True when a ``raise`` statement in code that is not a library raised ``exc`` (the
    innermost traceback entry is a ``RAISE_VARARGS`` instruction outside every library)."""
    tb = _innermost(exc.__traceback__)
    if tb is None:
        return False
    code = tb.tb_frame.f_code
    if is_library_file(code.co_filename):
        return False
    return 0 <= tb.tb_lasti < len(code.co_code) and code.co_code[tb.tb_lasti] == _RAISE


def raised_in_user_code(exc: BaseException) -> bool:
    """True when the innermost traceback entry outside every library is in a file that is
    not thor-sim's own (a plugin's module): the user's code raised ``exc``, directly or
    through a library it called."""
    for tb in _frames(exc):
        filename = tb.tb_frame.f_code.co_filename
        if is_library_file(filename):
            continue
        return not is_own_file(filename)
    return False


def raised_where(exc: BaseException) -> str:
    """``file:line (function)`` of the innermost traceback entry outside every library
    (``''`` without a traceback)."""
    for tb in _frames(exc):
        code = tb.tb_frame.f_code
        if not is_library_file(code.co_filename):
            return f"{code.co_filename}:{tb.tb_lineno} ({code.co_name})"
    tb = _innermost(exc.__traceback__)
    if tb is None:
        return ""
    return f"{tb.tb_frame.f_code.co_filename}:{tb.tb_lineno} ({tb.tb_frame.f_code.co_name})"


def is_path_error(exc: BaseException) -> bool:
    """An ``OSError`` about a path (rule 3)."""
    return isinstance(exc, OSError) and (
        isinstance(
            exc, FileNotFoundError | NotADirectoryError | IsADirectoryError | PermissionError
        )
        or exc.errno in _PATH_ERRNOS
    )


def is_user_error(
    exc: BaseException,
    *,
    also: tuple[type[BaseException], ...] = (),
    lookup_and_type: bool = False,
    plugin: bool = False,
) -> bool:
    """Whether ``exc`` is the user's (exit code 2) rather than a bug, by the rule of this
    module. ``also``: more exception classes that are user errors here (generic ones such
    as ``ValueError`` itself still follow rule 2)."""
    if not isinstance(exc, Exception):
        return False
    if isinstance(exc, UserError):
        return True
    specific = tuple(t for t in also if t not in _GENERIC)
    if specific and isinstance(exc, specific):
        return True
    if is_path_error(exc) or isinstance(exc, UnicodeError | json.JSONDecodeError):
        return True
    if plugin and raised_in_user_code(exc):
        return True
    ruled: tuple[type[BaseException], ...] = (
        (ValueError, TypeError, LookupError) if lookup_and_type else (ValueError,)
    )
    return isinstance(exc, ruled) and raised_by_statement(exc)


def describe_exit(exc: BaseException) -> str:
    """``SystemExit(3) raised at FILE:LINE (function)`` for an exit or interrupt raised by
    code (not by a signal)."""
    if isinstance(exc, SystemExit):
        what = f"SystemExit({exc.code!r})"
    else:
        args = ", ".join(map(repr, exc.args))
        what = f"{type(exc).__name__}({args})" if args else type(exc).__name__
    where = raised_where(exc)
    return f"{what} raised at {where}" if where else f"{what} raised"
