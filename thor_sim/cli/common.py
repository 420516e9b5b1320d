"""Helpers shared by the CLI command modules: JSON output and clean error exits."""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np
import typer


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


@contextmanager
def user_errors(*types: type[BaseException]) -> Iterator[None]:
    """Turn expected input errors into a one-line message on stderr and exit code 2."""
    from thor_sim.data.errors import DataError

    catch = (DataError, FileNotFoundError, *types)
    try:
        yield
    except catch as exc:  # noqa: B030 - tuple built above
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(code=2) from None


def command_with_errors(func: Callable[..., Any]) -> Callable[..., Any]:
    """Decorator form of :func:`user_errors`."""
    import functools

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        with user_errors():
            return func(*args, **kwargs)

    return wrapper
