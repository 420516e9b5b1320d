"""`thor-sim data generate`."""

from __future__ import annotations

import typer


def generate() -> None:
    """Not implemented yet."""
    typer.echo("error: 'data generate' is not implemented yet", err=True)
    raise typer.Exit(code=2)
