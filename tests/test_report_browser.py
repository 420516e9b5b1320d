"""report.html opened from disk in a real headless Chromium (Debian's package, driven by
Playwright with ``executable_path``; ``.ci/run`` installs it): no console errors, one
summary row per cell, the viewer animates, two cells play side by side."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from tests.report_sweeps import check_in_browser, chromium_path, page_data, run_small_sweep

pytestmark = pytest.mark.skipif(
    chromium_path() is None, reason="needs Debian's chromium (.ci/run installs it)"
)


def test_the_small_sweep_report_works_in_chromium(tmp_path: Path) -> None:
    started = time.perf_counter()
    run_small_sweep(tmp_path / "out")
    path = tmp_path / "out" / "report.html"
    seen = check_in_browser(path, tmp_path / "report_viewer.png")
    assert seen["summary_rows"] == 2
    # The discordant pair of the sweep (episode 0: none collided, cvm did not) opened.
    assert seen["pair"] == ("cvm/predictive-mpc", "none/predictive-mpc", 0)
    assert (tmp_path / "report_viewer.png").stat().st_size > 10_000
    assert time.perf_counter() - started < 90


@pytest.mark.slow
def test_the_demo_sized_report_works_in_chromium(tmp_path: Path) -> None:
    """The demo's sweep (5 predictors x 3 policies x 100 episodes) and its report: at most
    25 MB, the same checks in the browser."""
    from agents.experiments.report import write_report
    from agents.experiments.sweep import parse_sweep, run_sweep
    from thor_sim.cli.demo import demo_sweep_path
    from thor_sim.yaml_io import read_yaml

    sweep = parse_sweep(read_yaml(demo_sweep_path()), source=str(demo_sweep_path()))
    result = run_sweep(sweep, tmp_path / "demo", workers=2, progress=False)
    write_report(result)
    path = tmp_path / "demo" / "report.html"
    assert path.stat().st_size <= 25_000_000
    data = page_data(path)
    assert len(data["cells"]) == 15 and len(data["traces"]) <= data["max_traces"]
    seen = check_in_browser(path, tmp_path / "demo_viewer.png")
    assert seen["summary_rows"] == 15
