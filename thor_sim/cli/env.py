"""`thor-sim episode` commands: run scripted episodes."""

from __future__ import annotations

from pathlib import Path

import typer

from thor_sim.cli.common import print_json, user_errors

app = typer.Typer(no_args_is_help=True)


@app.command("run")
def run(
    spec: Path = typer.Argument(..., help="Episode spec (YAML or JSON)."),
    json_out: bool = typer.Option(False, "--json", help="Print the episode metrics as JSON."),
    render: Path | None = typer.Option(None, "--render", help="Write FILE.gif or FILE.mp4."),
) -> None:
    """Run one scripted episode and print its metrics (identical specs give identical output)."""
    from envs.spec import SpecError, load_spec, run_spec

    with user_errors(SpecError, ValueError):
        episode = load_spec(spec)
        policy = None
        if episode.policy is not None:
            from agents.registry import get_policy

            try:
                policy = get_policy(
                    episode.policy, env_config=episode.env_config(), **episode.policy_params
                )
            except (KeyError, ValueError, TypeError) as exc:
                raise SpecError(f"{spec}: policy: {exc}") from None
        if render is not None and render.suffix.lower() not in (".gif", ".mp4"):
            raise SpecError(f"--render must end in .gif or .mp4, got {render.name!r}")
        result = run_spec(episode, policy=policy, render=render is not None)
        if render is not None:
            from thor_sim.world.render import write_animation

            write_animation(list(result.frames), render, fps=1.0 / episode.env_config().dt)
    if json_out:
        print_json(result.metrics)
        return
    from rich.console import Console
    from rich.table import Table

    from thor_sim.metrics.registry import headline_metrics

    table = Table(
        title=f"episode {spec.name}: {result.n_steps} steps, return {result.total_reward:.3f}"
    )
    table.add_column("metric")
    table.add_column("value", justify="right")
    for name in headline_metrics():  # every metric: --json
        value = result.metrics.get(name)
        table.add_row(name, f"{value:.3f}" if isinstance(value, float) else str(value))
    Console().print(table)
