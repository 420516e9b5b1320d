"""`thor-sim demo`: the main job on the built-in warehouse."""

from __future__ import annotations

import typer


def demo() -> None:
    """Run the most complete pipeline that exists."""
    typer.echo("error: the demo is not wired yet", err=True)
    raise typer.Exit(code=2)
