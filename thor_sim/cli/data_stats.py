"""`thor-sim data stats`."""

from __future__ import annotations

import typer


def stats() -> None:
    """Not implemented yet."""
    typer.echo("error: 'data stats' is not implemented yet", err=True)
    raise typer.Exit(code=2)
