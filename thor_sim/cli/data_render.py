"""`thor-sim data render`."""

from __future__ import annotations

import typer


def render() -> None:
    """Not implemented yet."""
    typer.echo("error: 'data render' is not implemented yet", err=True)
    raise typer.Exit(code=2)
