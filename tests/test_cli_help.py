"""The command line's surface: every option has help text, boolean options are flags
(listed without a value type), and every usage error is one line in the style of the
user errors (``error: <message>``, exit code 2)."""

from __future__ import annotations

import click
import pytest
import typer
from typer.testing import CliRunner

from thor_sim.cli.common import command_name
from thor_sim.cli.main import app

ROOT = typer.main.get_command(app)


def commands(cmd: click.Command = ROOT, path: tuple[str, ...] = ()) -> list[tuple[str, ...]]:
    """The path of every leaf command."""
    subs = getattr(cmd, "commands", None)
    if not subs:
        return [path]
    return [p for name, sub in subs.items() for p in commands(sub, (*path, name))]


def leaf(path: tuple[str, ...]) -> click.Command:
    cmd = ROOT
    for name in path:
        cmd = cmd.commands[name]  # type: ignore[attr-defined]
    return cmd


ALL = commands()


def test_the_walk_finds_every_command() -> None:
    assert len(ALL) >= 15
    assert ("data", "stats") in ALL and ("evaluate",) in ALL and ("episode", "run") in ALL


@pytest.mark.parametrize("path", ALL, ids=" ".join)
def test_every_option_and_argument_has_help(path: tuple[str, ...]) -> None:
    cmd = leaf(path)
    assert (cmd.help or "").strip(), f"{path}: no command help"
    for param in cmd.params:
        assert (getattr(param, "help", None) or "").strip(), f"{path}: {param.name} has no help"


@pytest.mark.parametrize("path", ALL, ids=" ".join)
def test_booleans_are_flags_and_listed_without_a_type(path: tuple[str, ...]) -> None:
    cmd = leaf(path)
    for param in cmd.params:
        if "--json" in getattr(param, "opts", ()):
            assert param.is_flag, f"{path}: --json takes a value"  # type: ignore[attr-defined]
    result = CliRunner().invoke(app, [*path, "--help"], terminal_width=200)
    assert result.exit_code == 0, result.output
    assert "<bool>" not in result.output
    assert "--help" in result.output


def test_a_value_after_a_flag_is_a_one_line_error() -> None:
    result = CliRunner().invoke(app, ["predictors", "list", "--json", "true"])
    assert result.exit_code == 2
    assert result.stderr == (
        "error: Got unexpected extra argument(s) (true); a flag takes no value (write --json, "
        "not --json true) (see 'thor-sim predictors list --help')\n"
    )


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["data", "stats", "--bogus"], "No such option: --bogus"),
        (["episode", "run"], "Missing argument 'spec'"),
        (["nope"], "No such command 'nope'"),
        (["data", "render", "--out", "x.gif", "--fps", "0"], "Invalid value for '--fps': "),
        (
            ["data", "stats", "--format", "xml"],
            "Invalid value for '--format': 'xml' is not one of 'auto', 'act', 'lhmp', 'runs'",
        ),
    ],
)
def test_usage_errors_are_one_line(args: list[str], message: str) -> None:
    """One line: ``error: <click's message> (see '<command> --help')`` (click's wording of
    a range error differs between typer versions: only its start is pinned)."""
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 2
    command = "thor-sim" if args == ["nope"] else "thor-sim " + " ".join(args[:2])
    if args[0] == "episode":
        command = "thor-sim episode run"
    line = result.stderr
    assert line.count("\n") == 1 and line.startswith("error: " + message), line
    assert line.endswith(f" (see '{command} --help')\n"), line


def test_user_and_usage_errors_share_the_style(tmp_path) -> None:
    missing = tmp_path / "missing.csv"
    result = CliRunner().invoke(app, ["data", "stats", str(missing)])
    assert result.exit_code == 2
    lines = result.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and str(missing) in lines[0]


def test_command_name_drops_the_program_name() -> None:
    ctx = click.Context(ROOT, info_name="python -m thor_sim.cli.main")
    sub = click.Context(leaf(("data",)), info_name="data", parent=ctx)
    assert command_name(click.Context(leaf(("data", "stats")), info_name="stats", parent=sub)) == (
        "thor-sim data stats"
    )
    assert command_name(ctx) == "thor-sim"


def test_a_closed_stdout_pipe_ends_quietly():
    """``thor-sim ... | head -1``: the reader went away, so the command stops quietly
    (exit 1, typer's convention), without an 'internal error' report."""
    import subprocess
    import sys

    proc = subprocess.Popen(
        [sys.executable, "-m", "thor_sim.cli.main", "predictors", "list"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    proc.stdout.close()  # before the command writes anything
    stderr = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == 1
    assert stderr == ""
