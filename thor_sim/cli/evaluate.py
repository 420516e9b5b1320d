"""`thor-sim evaluate`: predictors x policies sweeps."""

from __future__ import annotations

import typer


def evaluate(sweep: str = typer.Argument(..., help="Sweep YAML file.")) -> None:
    """Run an evaluation sweep (not implemented yet)."""
    typer.echo("error: evaluation sweeps are not implemented yet", err=True)
    raise typer.Exit(code=2)
