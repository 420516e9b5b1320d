"""The ``thor-sim`` command line: wires every package together; nothing imports it.

Each command group lives in its own module and imports heavy libraries (torch, pymunk)
lazily inside the command, so ``thor-sim --help`` stays fast. Every command follows the
exit-code contract of :mod:`thor_sim.cli.common` (0 ok, 1 some episodes failed, 2 user
error, 70 internal error); :class:`~thor_sim.cli.common.ExitCodeGroup` applies it to
anything a command lets escape.
"""

from __future__ import annotations

import typer

from thor_sim.cli import bench, data, demo, env, episode, evaluate, policy, predictors, report
from thor_sim.cli.common import ExitCodeGroup

app = typer.Typer(
    name="thor-sim",
    help="Simulation-in-the-loop evaluation of human motion prediction around mobile robots.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    cls=ExitCodeGroup,
)
app.add_typer(data.app, name="data", help="Load, validate, generate and render recordings.")
app.add_typer(predictors.app, name="predictors", help="Trajectory and action predictors.")
env.app.command(name="replay", help="Re-simulate one episode of a sweep's run directory.")(
    episode.replay
)
app.add_typer(env.app, name="episode", help="Run scripted episodes in the warehouse.")
app.add_typer(policy.app, name="policy", help="Train and evaluate robot policies.")
app.add_typer(bench.app, name="bench", help="Speed benchmarks (JSON with --json).")
app.command(name="evaluate", help="Run a predictors x policies evaluation sweep.")(
    evaluate.evaluate
)
app.command(name="demo", help="The main job on the built-in warehouse.")(demo.demo)
app.command(name="report", help="Write report.html for a sweep's run directory.")(report.report)


def main() -> None:
    """Console-script entry point."""
    app()


if __name__ == "__main__":
    main()
