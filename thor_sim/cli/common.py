"""Helpers shared by the CLI command modules: JSON output and the exit-code contract.

Every ``thor-sim`` command exits with:

====  ==============================================================================
code  meaning
====  ==============================================================================
0     success (all episodes finished)
1     some episodes failed: the summary was written and the failures are listed; also
      (quietly, typer's convention) when stdout's reader went away (``thor-sim … | head``)
2     user error (bad config, name, parameter, data, ``--out``, lock held, fingerprint
      mismatch), found before any work; a one-line message, never a traceback
70    internal error (a bug): a short message and the path of a file holding the full
      traceback (under ``$TMPDIR/thor-sim-errors/``)
130   interrupted by SIGINT (143: SIGTERM); what finished is on disk, rerun to resume
====  ==============================================================================

Which exceptions are user errors is one rule (:mod:`thor_sim.errors`, applied by
:func:`user_errors` to everything a command lets escape):

* :class:`thor_sim.errors.UserError` and its subclasses (``SweepError``, ...), raised for
  bad input with a message naming the file, key or field and what was expected;
* a ``ValueError`` raised by a ``raise`` statement in thor-sim's code or a plugin's (the
  validators: ``DataError``, ``SpecError`` and plain ``ValueError`` messages). A
  ``ValueError`` or ``TypeError`` that Python itself, numpy or another library raised —
  even inside thor-sim's code — is a bug, never exit code 2;
* an ``OSError`` about a path: missing, not a directory, a directory, permission denied,
  a read-only file system, a full disk; a file's bytes that are not text or not JSON.

Anything else is internal (exit code 70, traceback in a file). SIGINT / SIGTERM while a
sweep runs are :class:`thor_sim.interrupt.Interrupted` (exit code 130 / 143).
"""

from __future__ import annotations

import json
import math
import os
import re
import signal
import sys
import tempfile
import time
import traceback
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Final, NoReturn

import click
import numpy as np
import typer
from typer.core import TyperGroup

from thor_sim.errors import UserError, is_user_error
from thor_sim.interrupt import Interrupted

EXIT_OK: Final[int] = 0
EXIT_FAILURES: Final[int] = 1
EXIT_USER_ERROR: Final[int] = 2
EXIT_INTERNAL_ERROR: Final[int] = 70

USER_ERRORS: Final[tuple[type[BaseException], ...]] = (
    UserError,
    ValueError,
    FileNotFoundError,
    NotADirectoryError,
    IsADirectoryError,
    PermissionError,
    OSError,
)
"""Exception types that can mean bad user input (exit code 2, message only); which
instances do is decided by :func:`thor_sim.errors.is_user_error` (see the module
docstring): a ``ValueError`` out of numpy or a generic ``OSError`` is internal."""


def _click_flow() -> tuple[type[BaseException], ...]:
    flow: list[type[BaseException]] = [
        typer.Exit,
        typer.Abort,
        click.exceptions.Exit,
        click.exceptions.Abort,
        click.ClickException,
    ]
    vendored = getattr(typer, "_click", None)  # typer >= 0.25 ships its own click
    vendored_exc = getattr(vendored, "ClickException", None)
    if isinstance(vendored_exc, type) and issubclass(vendored_exc, BaseException):
        flow.append(vendored_exc)
    return tuple(flow)


_CLICK_FLOW: Final[tuple[type[BaseException], ...]] = _click_flow()
"""Typer's and click's own control flow (typer.Exit is a RuntimeError; usage errors are
click exceptions): passed through untouched."""


def to_jsonable(value: Any) -> Any:
    """Convert numpy scalars/arrays and non-finite floats (→ None) into JSON-safe values."""
    if isinstance(value, dict):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [to_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return to_jsonable(value.tolist())
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        f = float(value)
        return f if math.isfinite(f) else None
    return value


def print_json(obj: Any) -> None:
    """Print one JSON object on stdout (sorted keys, so identical inputs give identical bytes)."""
    sys.stdout.write(json.dumps(to_jsonable(obj), sort_keys=True, allow_nan=False) + "\n")


def error_dir() -> Path:
    """Where internal-error tracebacks are written (``$TMPDIR/thor-sim-errors``)."""
    return Path(tempfile.gettempdir()) / "thor-sim-errors"


def write_traceback(exc: BaseException) -> Path:
    """Write ``exc``'s full traceback, the command line and the time to a new file in
    :func:`error_dir`; returns its path."""
    directory = error_dir()
    directory.mkdir(parents=True, exist_ok=True)
    stamp = time.strftime("%Y%m%dT%H%M%S", time.gmtime())
    fd, name = tempfile.mkstemp(prefix=f"{stamp}-{os.getpid()}-", suffix=".txt", dir=directory)
    with os.fdopen(fd, "w", encoding="utf-8") as fh:
        fh.write(f"command: {' '.join(sys.argv)}\n")
        fh.write(f"time (UTC): {stamp}\npython: {sys.version}\n\n")
        fh.write("".join(traceback.format_exception(type(exc), exc, exc.__traceback__)))
    return Path(name)


def internal_error(exc: BaseException) -> NoReturn:
    """Print a short message naming the traceback file and exit with code 70."""
    try:
        where = f"the full traceback is in {write_traceback(exc)}"
    except OSError as write_exc:
        where = f"the traceback could not be written ({write_exc})"
    typer.echo(
        f"internal error: {type(exc).__name__}: {exc}\n{where}; please report it with the "
        "command you ran",
        err=True,
    )
    raise typer.Exit(code=EXIT_INTERNAL_ERROR) from None


def user_error(message: str) -> NoReturn:
    """Print ``error: message`` on stderr and exit with code 2."""
    typer.echo(f"error: {message}", err=True)
    raise typer.Exit(code=EXIT_USER_ERROR) from None


@contextmanager
def user_errors(*types: type[BaseException]) -> Iterator[None]:
    """Inside: user errors (:func:`thor_sim.errors.is_user_error`; ``types`` adds
    exception classes that are user errors here — a generic ``ValueError`` still follows
    the rule) → one-line message and exit code 2; SIGINT / SIGTERM
    (:class:`~thor_sim.interrupt.Interrupted`, or a ``KeyboardInterrupt`` outside a sweep)
    → exit code 128 + signal; any other
    exception → :func:`internal_error` (exit code 70)."""
    try:
        yield
    except _CLICK_FLOW:
        raise
    except BrokenPipeError:
        raise  # stdout's reader went away (``| head``): typer stops quietly with exit 1
    except Interrupted as exc:
        typer.echo(f"{exc}", err=True)
        raise typer.Exit(code=128 + exc.signum) from None
    except KeyboardInterrupt:  # Ctrl-C in a command without a sweep's signal handler
        typer.echo("interrupted by SIGINT", err=True)
        raise typer.Exit(code=128 + int(signal.SIGINT)) from None
    except Exception as exc:  # noqa: BLE001 - the exit-code contract: everything else is internal
        if is_user_error(exc, also=types):
            user_error(str(exc))
        internal_error(exc)


def command_with_errors(func: Callable[..., Any]) -> Callable[..., Any]:
    """Decorator form of :func:`user_errors`."""
    import functools

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        with user_errors():
            return func(*args, **kwargs)

    return wrapper


def command_name(ctx: click.Context | None) -> str:
    """``thor-sim <group> <command>`` of a click context (the program name as installed,
    whatever ``argv[0]`` was)."""
    names: list[str] = []
    while ctx is not None and ctx.parent is not None:
        names.append(ctx.info_name or "")
        ctx = ctx.parent
    return " ".join(["thor-sim", *reversed(names)])


def usage_error(exc: click.UsageError) -> NoReturn:
    """A command-line usage error (unknown option, bad value, missing argument) in the one
    error style: ``error: <message> (see '<command> --help')`` on stderr, exit code 2."""
    # typer >= 0.2x words choice errors as validation errors ("Value error, 'x' is not …").
    message = " ".join(exc.format_message().split()).rstrip(".").replace(": Value error, ", ": ")
    extra = re.fullmatch(r"Got unexpected extra argument(?:s|\(s\))? \((.*)\)", message)
    if extra and extra.group(1).split()[0].lower() in {"true", "false", "yes", "no", "0", "1"}:
        message += "; a flag takes no value (write --json, not --json true)"
    typer.echo(f"error: {message} (see '{command_name(exc.ctx)} --help')", err=True)
    raise typer.Exit(code=EXIT_USER_ERROR) from None


def _no_args_help() -> tuple[type[BaseException], ...]:
    found = [
        cls
        for module in (
            click.exceptions,
            getattr(getattr(typer, "_click", None), "exceptions", None),
        )
        if module is not None
        for cls in [getattr(module, "NoArgsIsHelpError", None)]
        if isinstance(cls, type)
    ]
    return tuple(found)


_NO_ARGS_HELP: Final[tuple[type[BaseException], ...]] = _no_args_help()
"""``no_args_is_help`` shows the help through a usage error: left to typer."""


def _usage_errors() -> tuple[type[BaseException], ...]:
    found: list[type[BaseException]] = [click.UsageError]
    vendored = getattr(getattr(typer, "_click", None), "exceptions", None)
    cls = getattr(vendored, "UsageError", None)
    if isinstance(cls, type) and issubclass(cls, BaseException):
        found.append(cls)
    return tuple(found)


_USAGE_ERRORS: Final[tuple[type[BaseException], ...]] = _usage_errors()


def show_flags_as_flags(command: click.Command, ctx: click.Context) -> None:
    """Give every boolean flag of ``command`` and its subcommands (``--json``,
    ``--help``, …) an empty metavar, so help lists ``--json`` and not ``--json <bool>``
    (a flag takes no value: ``--json true`` is an error)."""
    params = list(command.params)
    help_option = command.get_help_option(ctx)
    if help_option is not None:
        params.append(help_option)
    for param in params:
        if getattr(param, "is_flag", False) and param.metavar is None:
            param.metavar = ""
    for sub in getattr(command, "commands", {}).values():
        show_flags_as_flags(sub, ctx)


class ExitCodeGroup(TyperGroup):
    """The top-level command group: applies the exit-code contract to anything a
    command lets escape (user errors → 2, everything else → 70) and prints usage errors
    in the same one-line style as user errors."""

    def make_context(
        self,
        info_name: str | None,
        args: list[str],
        parent: click.Context | None = None,
        **extra: Any,
    ) -> click.Context:
        show_flags_as_flags(self, click.Context(self))
        try:
            return super().make_context(info_name, args, parent=parent, **extra)
        except _NO_ARGS_HELP:
            raise
        except _USAGE_ERRORS as exc:
            usage_error(exc)  # type: ignore[arg-type]

    def invoke(self, ctx: click.Context) -> Any:
        try:
            with user_errors():
                return super().invoke(ctx)
        except _NO_ARGS_HELP:
            raise
        except _USAGE_ERRORS as exc:
            usage_error(exc)  # type: ignore[arg-type]
