"""A small real sweep with one discordant pair, for the report.html tests, and a headless
Chromium (Debian's ``chromium``, driven by Playwright; nothing downloaded)."""

from __future__ import annotations

import contextlib
import json
import re
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

SMALL_SWEEP: dict[str, Any] = {
    "predictors": ["none", "cvm"],
    "policies": ["predictive-mpc"],
    "n_episodes": 2,
    "seed": 6,  # episode 0 (seed 6): none collides, cvm does not; episode 1 concordant
    "env": {"time_limit": 8.0, "terminate_on_collision": True},
    "gif": False,
}
CHROMIUM_ARGS = [
    "--no-sandbox",  # root in CI containers
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--no-first-run",
]


def run_small_sweep(out: Path, **changes: Any) -> Any:
    """Run :data:`SMALL_SWEEP` (with ``changes``) into ``out`` and write its report."""
    from agents.experiments.report import write_report
    from agents.experiments.sweep import parse_sweep, run_sweep

    sweep = parse_sweep({**SMALL_SWEEP, **changes}, source=str(out.parent / "small.yaml"))
    result = run_sweep(sweep, out, progress=False)
    write_report(result)
    return result


def page_data(path: Path) -> dict[str, Any]:
    """The JSON a report.html embeds."""
    text = path.read_text(encoding="utf-8")
    found = re.search(
        r'<script id="report-data" type="application/json">(.*?)</script>', text, re.S
    )
    assert found is not None, f"{path}: no report data"
    return json.loads(found.group(1).replace("<\\/", "</"))


def chromium_path() -> str | None:
    """Debian's chromium (``.ci/run`` installs it), or None."""
    return shutil.which("chromium") or shutil.which("chromium-browser")


@contextlib.contextmanager
def browser_page(width: int = 1500, height: int = 1000) -> Iterator[tuple[Any, list[str]]]:
    """(page, errors): a headless Chromium page with a temporary profile; ``errors``
    collects console errors, page errors and any request that is not to a file."""
    from playwright.sync_api import sync_playwright

    errors: list[str] = []
    with tempfile.TemporaryDirectory() as profile, sync_playwright() as pw:
        context = pw.chromium.launch_persistent_context(
            profile,
            executable_path=chromium_path(),
            headless=True,
            args=CHROMIUM_ARGS,
            viewport={"width": width, "height": height},
        )
        try:
            page = context.new_page()
            page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            page.on("pageerror", lambda e: errors.append(f"page error: {e}"))
            page.on(
                "request",
                lambda r: (
                    None
                    if r.url.startswith(("file:", "data:", "blob:"))
                    else errors.append(f"network request: {r.url}")
                ),
            )
            yield page, errors
        finally:
            context.close()


def _canvas(page: Any, pane: str) -> str:
    return page.evaluate(f"document.querySelector('#{pane} canvas').toDataURL()")


def check_in_browser(path: Path, screenshot: Path) -> dict[str, Any]:
    """Open ``path`` from disk and check what a reader needs; returns what was seen.

    No console error or network request; the summary table has one row per cell; an
    episode chosen in the viewer draws differently at its first and last time; a
    discordant pair (else any two cells) opens in two panes; ``screenshot`` is saved."""
    data = page_data(path)
    traces = data["traces"]
    seen: dict[str, Any] = {}
    with browser_page() as (page, errors):
        page.goto(path.resolve().as_uri())
        page.wait_for_selector("#summary tr")
        seen["summary_rows"] = page.locator("#summary tr").count() - 1  # minus the header
        assert seen["summary_rows"] == len(data["cells"])
        # The forest plot's hover names the pairs, n01 / n10 and p of each comparison.
        forest = page.evaluate(
            "(() => { const t = document.getElementById('forest').data[0];"
            " return [t.hovertemplate, t.customdata, t.y]; })()"
        )
        rows = [r for r in data["paired"] if r["metric"] == "collision"]
        assert "n01 / n10 = %{customdata[1]}" in forest[0] and "McNemar p" in forest[0]
        assert forest[2] == [f"{r['cell']} vs {r['reference']}" for r in rows]
        assert [c[:2] for c in forest[1]] == [
            [r["n_pairs"], f"{r['n01']:.0f} / {r['n10']:.0f}"] for r in rows
        ]
        key = max(traces, key=lambda k: traces[k]["n"])  # the longest embedded episode
        cell, episode = (int(x) for x in key.split(":"))
        page.select_option("#cell-a", str(cell))
        page.select_option("#episode", str(episode))
        page.locator("#slider").fill("0")
        start = _canvas(page, "pane-a")
        page.locator("#slider").fill(str(traces[key]["n"] - 1))
        end = _canvas(page, "pane-a")
        assert start != end, "the canvas did not change between the first and last time"
        assert page.locator("#pane-b").is_hidden()
        pair = next(
            (
                (d["cell"], d["reference"], ep)
                for d in data["discordant"]
                for ep, _ in d["episodes"]
                if f"{_index(data, d['cell'])}:{ep}" in traces
                and f"{_index(data, d['reference'])}:{ep}" in traces
            ),
            None,
        )
        if pair is not None:  # the pair's comparison, unfolded, then its episode's button
            block = page.locator("#discordant details").filter(
                has=page.get_by_text(f"{pair[0]} vs {pair[1]}:", exact=False)
            )
            if block.get_attribute("open") is None:
                block.locator("summary").click()
            block.locator("button").filter(has_text=f"episode {pair[2]}:").first.click()
        else:  # pick the second pane by hand
            pair = (data["cells"][0]["label"], data["cells"][1]["label"], episode)
            page.select_option("#cell-a", "0")
            page.select_option("#cell-b", "1")
        seen["pair"] = pair
        for pane, label in (("pane-a", pair[0]), ("pane-b", pair[1])):
            assert page.locator(f"#{pane}").is_visible()
            box = page.locator(f"#{pane} canvas").bounding_box()
            assert box is not None and box["width"] > 200 and box["height"] > 80
            caption = page.locator(f"#{pane} figcaption").inner_text()
            assert caption.startswith(f"{label} · episode {pair[2]} "), caption
        page.locator("#slider").fill("1")
        assert page.locator("#clock").inner_text() == f"t = {data['traces'][key]['dt']:.1f} s"
        page.locator("#viewer-section").screenshot(path=str(screenshot))
        assert not errors, errors
    seen["errors"] = errors
    return seen


def _index(data: dict[str, Any], label: str) -> int:
    return [c["label"] for c in data["cells"]].index(label)
