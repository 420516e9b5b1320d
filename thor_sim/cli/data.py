"""`thor-sim data` commands: stats, recordings, generate, render (one module each)."""

from __future__ import annotations

import typer

from thor_sim.cli import data_generate, data_recordings, data_render, data_stats

app = typer.Typer(no_args_is_help=True)
app.command(name="stats")(data_stats.stats)
app.command(name="recordings")(data_recordings.recordings)
app.command(name="generate")(data_generate.generate)
app.command(name="render")(data_render.render)
