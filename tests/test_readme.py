"""The README is a front page that stays true: short, no process history, and every
command and snippet of its example and quickstarts runs (small episode counts through
the CLI's own `--n-episodes` override), its tables match the code and the results page."""

from __future__ import annotations

import contextlib
import io
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
THOR_SIM = Path(sys.executable).with_name("thor-sim")


def text() -> str:
    return README.read_text(encoding="utf-8")


def section(title: str) -> str:
    """The body of the `## title` section (up to the next `## `)."""
    match = re.search(rf"^## {re.escape(title)}\n(.*?)(?=^## |\Z)", text(), flags=re.M | re.S)
    assert match, f"README has no section '## {title}'"
    return match.group(1)


def blocks(body: str, lang: str) -> list[str]:
    """The fenced blocks of a language ('' = no language) in a section, dedented."""
    found: list[tuple[str, list[str]]] = []
    indent, current = "", None
    for line in body.splitlines():
        fence = re.fullmatch(r"( *)```(\w*)", line)
        if current is None and fence:
            indent, current = fence.group(1), []
            found.append((fence.group(2), current))
        elif current is not None and line == f"{indent}```":
            current = None
        elif current is not None:
            current.append(line[len(indent) :])
    return ["\n".join(code) for kind, code in found if kind == lang]


def commands(block: str) -> list[list[str]]:
    """The shell lines of a block (comments after `#` dropped)."""
    return [shlex.split(line, comments=True) for line in block.splitlines() if line.strip()]


def run_thor_sim(argv: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
    assert argv[0] == "thor-sim", argv
    return subprocess.run(
        [str(THOR_SIM), *argv[1:]],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=600,
        env={"COLUMNS": "200", "PATH": str(THOR_SIM.parent), "HOME": str(Path.home())},
    )


# --- shape -----------------------------------------------------------------------------


def test_readme_is_a_front_page() -> None:
    lines = text().splitlines()
    assert len(lines) <= 250
    for title in (
        "Install and run",
        "In Python",
        "Quickstart: evaluate your own predictor",
        "Quickstart: your own recordings",
        "What the demo shows",
        "Commands",
        "Documentation",
        "Exit codes",
        "Citation and data",
    ):
        section(title)
    assert text().count("![") == 1  # one figure


def test_no_history_test_counts_or_timings() -> None:
    body = text()
    assert not re.search(r"\b(this|last|previous) round\b", body, flags=re.I)
    assert not re.search(r"\b\d[\d,]* tests\b", body)  # a test count
    assert not re.search(r"\b\d+ min\b|\btook\b|\bin about \d", body)  # a machine timing


TEST_COUNT = re.compile(r"(?<!'s )\b\d[\d,]* (?:tests|passed)\b")
"""A test-suite count ("1077 tests", "12 passed"); "the sweep's 36 tests" (Holm over a
sweep's statistical tests) is a result, not a count of the suite."""


def test_no_test_count_in_readme_or_docs() -> None:
    pages = [README, ROOT / "CHANGELOG.md", *sorted((ROOT / "docs").rglob("*.md"))]
    hits = [
        f"{p.relative_to(ROOT)}:{i}"
        for p in pages
        for i, line in enumerate(p.read_text(encoding="utf-8").splitlines(), 1)
        if TEST_COUNT.search(line)
    ]
    assert hits == []


def test_the_history_check_can_fail() -> None:
    assert re.search(r"\b(this|last|previous) round\b", "as measured last round", flags=re.I)
    assert re.search(r"\b\d[\d,]* tests\b", "make test  # 1077 tests in about 3 min")
    assert TEST_COUNT.search("the suite: 1,077 tests") and TEST_COUNT.search("12 passed")
    assert not TEST_COUNT.search("Holm over the sweep's 36 tests")


def test_links_resolve() -> None:
    """Every relative link points at a file of the repo (and a heading of it)."""
    links = re.findall(r"\]\(([^)#\s]+)(#[^)\s]+)?\)", text())
    assert len(links) > 20
    for target, anchor in links:
        path = ROOT / target
        assert path.is_file(), target
        if anchor:
            headings = re.findall(r"^#+ (.*)$", path.read_text(encoding="utf-8"), flags=re.M)
            slugs = {
                re.sub(r"[\s]+", "-", re.sub(r"[^\w\s-]", "", h).strip().lower()) for h in headings
            }
            assert anchor[1:] in slugs, f"{target}{anchor}"


# --- the Python example ---------------------------------------------------------------


def test_python_example_runs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    (code,) = blocks(section("In Python"), "python")
    assert len(code.splitlines()) <= 16
    monkeypatch.chdir(tmp_path)
    out = io.StringIO()
    namespace: dict[str, object] = {"__name__": "readme_example"}
    with contextlib.redirect_stdout(out):
        exec(compile(code, "README.md: In Python", "exec"), namespace)
    collision, min_distance = out.getvalue().split()
    metrics = namespace["info"]["episode_metrics"]  # type: ignore[index]
    assert collision == str(metrics["collision"]) and collision in {"True", "False"}
    assert float(min_distance) == metrics["min_distance_to_human"]


# --- quickstart 1: your own predictor --------------------------------------------------


@pytest.fixture
def plugins_dir(tmp_path: Path) -> Path:
    """A copy of examples/plugins (the quickstart runs from there)."""
    return Path(shutil.copytree(ROOT / "examples" / "plugins", tmp_path / "examples" / "plugins"))


def test_predictor_quickstart_shows_the_example_file() -> None:
    body = section("Quickstart: evaluate your own predictor")
    (shown,) = blocks(body, "yaml")
    shipped = yaml.safe_load((ROOT / "examples" / "plugins" / "vs_cvm.yaml").read_text())
    assert yaml.safe_load(shown) == shipped
    assert shipped["reference"] == "cvm"


def test_docs_quickstart_shows_the_same_commands() -> None:
    """docs/own-predictor.md's quickstart runs the commands tested below."""
    page = (ROOT / "docs" / "own-predictor.md").read_text(encoding="utf-8")
    quickstart = page.split("## Quickstart", 1)[1].split("\n## ", 1)[0]
    (shown,) = blocks(quickstart, "")
    (readme,) = blocks(section("Quickstart: evaluate your own predictor"), "")
    assert commands(shown) == commands(readme)


def test_predictor_quickstart_commands_run(plugins_dir: Path, tmp_path: Path) -> None:
    body = section("Quickstart: evaluate your own predictor")
    (block,) = blocks(body, "")
    (cd, evaluate) = commands(block)
    assert cd == ["cd", "examples/plugins"]
    cwd = tmp_path / cd[1]
    assert cwd == plugins_dir
    (check,) = re.findall(r"`(thor-sim predictors check\s+[^`]+)`", body)
    result = run_thor_sim(shlex.split(check), cwd)
    assert result.returncode == 0, result.stderr
    assert "forecast contract ok" in result.stdout

    out = tmp_path / "my-predictor"
    argv = [str(out) if a == "/tmp/my-predictor" else a for a in evaluate]
    assert argv != evaluate  # the README's --out, moved into the test's directory
    result = run_thor_sim([*argv, "--n-episodes", "3"], cwd)
    assert result.returncode == 0, result.stderr
    assert "Verdicts" in result.stdout
    assert "lab_predictor:DampedVelocity vs cvm, predictive-mpc:" in " ".join(result.stdout.split())
    import pandas as pd

    paired = pd.read_csv(out / "paired.csv")
    assert set(paired["reference_predictor"]) == {"cvm"}
    assert set(paired["predictor"]) == {"lab_predictor:DampedVelocity"}
    from agents.experiments.sweep.verdict import LABELS

    (verdict,) = set(paired["verdict"])  # one verdict per comparison, on each of its rows
    assert verdict in LABELS
    assert "verdict" in (out / "report.md").read_text(encoding="utf-8").lower()


# --- quickstart 2: your own recordings -------------------------------------------------


def test_recordings_quickstart_commands_run(tmp_path: Path) -> None:
    body = section("Quickstart: your own recordings")
    map_yaml, sweep_yaml = blocks(body, "yaml")
    check_block, evaluate_block = blocks(body, "")
    # The user's files: LHMP-challenge runs (format B) and a ROS map of their room.
    shutil.copy(ROOT / "tests" / "fixtures" / "lhmp_runs.csv", tmp_path / "my_tracks.csv")
    room = yaml.safe_load(map_yaml)
    width, height = int(20 / room["resolution"]), int(12 / room["resolution"])  # 20 × 12 m
    pixels = np.full((height, width), 254, dtype=np.uint8)
    pixels[10:14, 18:22] = 0  # a 2 m × 2 m obstacle near the middle
    (tmp_path / room["image"]).write_bytes(b"P5\n%d %d\n255\n" % (width, height) + pixels.tobytes())
    (tmp_path / "my_map.yaml").write_text(map_yaml, encoding="utf-8")
    sweep_name = re.search(r"in `(\w+\.yaml)`", body).group(1)  # type: ignore[union-attr]
    (tmp_path / sweep_name).write_text(sweep_yaml, encoding="utf-8")
    sweep = yaml.safe_load(sweep_yaml)
    assert sweep["env"]["data"] == "my_tracks.csv" and sweep["env"]["layout"] == "my_map.yaml"

    ((*check,),) = commands(check_block)
    result = run_thor_sim(check, tmp_path)
    assert result.returncode == 0, result.stderr
    assert "people at once" in result.stdout

    ((*evaluate,),) = commands(evaluate_block)
    assert evaluate[:3] == ["thor-sim", "evaluate", sweep_name]
    result = run_thor_sim([*evaluate, "--n-episodes", "2"], tmp_path)
    assert result.returncode == 0, result.stderr
    out = tmp_path / evaluate[evaluate.index("--out") + 1]
    import pandas as pd

    summary = pd.read_csv(out / "summary.csv")
    assert sorted(summary["predictor"]) == ["cvm", "none"]
    assert set(summary["n_episodes"]) == {2}


# --- tables ----------------------------------------------------------------------------


def test_demo_table_matches_the_results_page() -> None:
    """Every demo row's collision and success interval is the one of docs/results."""
    rows = re.findall(
        r"^\| (\w[\w-]*) \([^)]*\) \| ([^|]+) \| ([^|]+) \|",
        section("What the demo shows"),
        flags=re.M,
    )
    assert [r[0] for r in rows] == ["none", "cvm", "tf-agent-action", "oracle"]
    results = (ROOT / "docs" / "results" / "index.md").read_text(encoding="utf-8")
    for predictor, collision, success in rows:
        row = f"| {predictor} | predictive-mpc | {collision.strip()} | "
        (line,) = [line for line in results.splitlines() if line.startswith(row)]
        assert f"| {success.strip()} |" in line, predictor
    assert "thor-sim demo" in section("What the demo shows")


def test_commands_table_lists_every_command() -> None:
    """The table names every leaf command of the CLI, and nothing that is not one."""
    import typer

    from thor_sim.cli.main import app

    def leaves(command, prefix: str) -> set[str]:
        subs = getattr(command, "commands", None)
        if not subs:
            return {prefix}
        return set().union(*(leaves(c, f"{prefix} {n}") for n, c in subs.items()))

    cli = leaves(typer.main.get_command(app), "thor-sim")
    shown: set[str] = set()
    for cell in re.findall(r"^\| `(thor-sim [^|]+)` \|", section("Commands"), flags=re.M):
        words = [w for w in cell.replace("`", "").split() if re.fullmatch(r"[a-z][a-z-]*", w)]
        if "/" in cell:  # `thor-sim predictors train` / `eval` / `cv`
            head = words[:2]
            shown.update(" ".join([*head, w]) for w in words[2:])
        else:
            shown.add(" ".join(w for w in words[:3] if w in {*" ".join(cli).split()}))
    assert shown == cli


def test_exit_code_table_matches_the_cli() -> None:
    from thor_sim.cli import common

    codes = {int(v) for k, v in vars(common).items() if k.startswith("EXIT_")} | {130, 143}
    shown: set[int] = set()
    for cell in re.findall(r"^\| ([\d /]+) \|", section("Exit codes"), flags=re.M):
        shown.update(int(c) for c in cell.split("/"))
    assert shown == codes


def test_train_config_docstring_names_the_default_action_prior() -> None:
    """The recipe's reference planner is the MPC; the docstring says so (it once named the
    sampler, the previous default)."""
    from agents.policy_files.shipped import DEFAULT_ACTION_PRIOR
    from agents.training.train import TrainConfig

    assert DEFAULT_ACTION_PRIOR == "predictive-mpc" == TrainConfig.action_prior
    doc = " ".join((TrainConfig.__doc__ or "").split())
    assert f"action_prior: ``{DEFAULT_ACTION_PRIOR}`` (default" in doc
