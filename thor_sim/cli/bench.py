"""`thor-sim bench` commands: speed figures as JSON."""

from __future__ import annotations

import typer

from thor_sim.cli.common import print_json, user_errors

app = typer.Typer(no_args_is_help=True)


@app.command("env")
def env(
    steps: int = typer.Option(2000, "--steps", min=100, help="Env steps per predictor."),
    seed: int = typer.Option(0, "--seed", help="Reset seed and random actions of the run."),
    json_out: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Env steps per second per predictor vs the bare pymunk replay loop (one run)."""
    from envs.benchmark import run_env_benchmark

    with user_errors(ValueError):
        result = run_env_benchmark(n_steps=steps, seed=seed)
    if json_out:
        print_json(result)
        return
    from rich.console import Console
    from rich.table import Table

    table = Table(title=f"env steps/s ({result['recording']}, up to {result['n_people']} people)")
    table.add_column("predictor")
    table.add_column("steps/s", justify="right")
    table.add_column("÷ bare replay", justify="right")
    for name, value in result["steps_per_s"].items():
        table.add_row(name, f"{value:,.0f}", f"{result['ratio_to_bare'][name]:.2f}")
    table.add_row("bare replay", f"{result['bare_replay_steps_per_s']:,.0f}", "1.00")
    Console().print(table)
    Console().print(f"reset (cvm, every recording): {result['reset_ms_cvm']:.1f} ms")
    for name, rate in result["forecast_memo_hit_rate"].items():
        Console().print(
            f"{name}: {rate:.0%} of forecasts reused from earlier episodes (forecast memo)"
        )
