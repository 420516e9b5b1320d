"""``report.html``: one self-contained page (no network; Plotly inlined) with the sweep's
tables and charts, an episode table and a canvas episode viewer that plays any two cells
of the same seed side by side, and the discordant pairs of every comparison.

Written from the run directory (``summary.csv``, ``paired.csv``, ``episodes.jsonl``,
``sweep.json``), by every sweep's report step and by ``thor-sim report RUN_DIR``. The
episodes it embeds (:func:`agents.experiments.report_html_data.choose_traces`: the discordant pairs
first, then the same episodes of every cell; at most
:data:`~agents.experiments.report_html_data.MAX_TRACES` of them and
:data:`~agents.experiments.report_html_data.MAX_TRACE_BYTES` bytes) are re-simulated from the
recorded configuration (:mod:`agents.experiments.episode_trace`), a progress phase ``traces``. When
the code, data or checkpoints changed since the sweep ran, the page is written without
traces and says why.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import os
import re
from collections.abc import Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any, Final

from agents.experiments.episode_trace import encode_trace, metric_differences, trace_task
from agents.experiments.report_html_data import (
    EPISODE_COLUMNS,
    MAX_TRACE_BYTES,
    MAX_TRACES,
    choose_traces,
    comparison_pairs,
    discordant_pairs,
    episode_table,
    paired_rows,
    read_csv,
    summary_rows,
)
from agents.experiments.report_metrics import main_metrics, paired_shown
from agents.experiments.sweep.cells import SweepError
from agents.experiments.sweep.identity import digest
from agents.experiments.sweep.rundir import (
    RunDir,
    cell_label,
    cell_of,
    load_run,
    task_of,
    unchanged_reason,
)
from agents.experiments.sweep.store import SUMMARY_FILE
from thor_sim.data.vocab import ACTIONS
from thor_sim.errors import describe_exit, is_user_error
from thor_sim.interrupt import raise_if_interrupted
from thor_sim.progress import phase

logger = logging.getLogger(__name__)

HTML_FILE: Final[str] = "report.html"
ASSETS: Final[str] = "report_assets"
"""Package data directory of the page's template, script and style."""


@dataclass(frozen=True)
class HtmlReport:
    """What :func:`write_html_report` wrote: the page, its size [bytes], the embedded
    traces and, when there are none or fewer than chosen, why."""

    path: Path
    n_bytes: int
    n_traces: int
    note: str | None


def _asset(name: str) -> str:
    return (resources.files("agents.experiments") / ASSETS / name).read_text(encoding="utf-8")


def plotly_js() -> str:
    """The minified Plotly bundle the ``plotly`` package ships (inlined in the page)."""
    return (resources.files("plotly") / "package_data" / "plotly.min.js").read_text(
        encoding="utf-8"
    )


def _script_safe(text: str) -> str:
    """Text that cannot close the ``<script>`` element it is put in."""
    return text.replace("</", "<\\/")


def _ordered_cells(run: RunDir, summary: list[dict[str, Any]]) -> list[tuple[str, str, str]]:
    """The run's cells in summary.csv order (sweep order), then any others."""
    cells = run.cells()
    by_label = {cell_label(c): c for c in cells}
    ordered = [by_label[r["cell"]] for r in summary if r["cell"] in by_label]
    return ordered + [c for c in cells if c not in ordered]


def _of_summary(run: RunDir) -> RunDir:
    """``run`` with only the records of the cells and episodes summary.csv counts (a run
    directory keeps records of cells or episodes a later, smaller sweep left out)."""
    counts = {cell_label(cell_of(r)): 0 for r in run.records}
    for row in read_csv(run.out / SUMMARY_FILE):
        cell = tuple(
            "" if row.get(k) is None else str(row[k]) for k in ("predictor", "policy", "variant")
        )
        counts[cell_label(cell)] = int(row["n_episodes"] or 0)  # type: ignore[arg-type]
    kept = [r for r in run.records if int(r["episode"]) < counts[cell_label(cell_of(r))]]
    return dataclasses.replace(run, records=tuple(kept))


def _traces(
    run: RunDir, cells: list[tuple[str, str, str]], chosen: list[tuple[Any, int]]
) -> tuple[dict[str, Any], dict[str, Any], str | None]:
    """Re-simulate ``chosen`` (a progress phase): traces by ``"<cell index>:<episode>"``,
    layouts by id, and a note when the byte cap or a mismatch cut or flagged some."""
    index = {c: i for i, c in enumerate(cells)}
    traces: dict[str, Any] = {}
    layouts: dict[str, Any] = {}
    total, notes, mismatched, failed = 0, [], 0, 0
    with phase("traces", total=len(chosen)) as progress:
        for cell, episode in chosen:
            record = run.record(cell, episode)
            try:
                trace = trace_task(task_of(run, record))
            except (Exception, SystemExit, KeyboardInterrupt) as exc:
                raise_if_interrupted()  # a real SIGINT / SIGTERM stops the report
                if isinstance(exc, Exception) and not is_user_error(exc, plugin=True):
                    raise  # a bug
                # Plugin code that raised or exited this time: the page is written without it.
                failed += 1
                logger.warning(
                    "%s episode %d could not be re-simulated: %s",
                    cell_label(cell),
                    episode,
                    describe_exit(exc) if not isinstance(exc, Exception) else exc,
                )
                progress.advance()
                continue
            differences = metric_differences(trace.metrics, record)
            if differences:
                mismatched += 1
                log = logger.warning if mismatched <= 3 else logger.debug  # a few in full
                log(
                    "%s episode %d re-ran with other metrics: %s",
                    cell_label(cell),
                    episode,
                    "; ".join(differences[:3]),
                )
            layout_id = digest(trace.layout)
            layouts.setdefault(layout_id, trace.layout)
            encoded = encode_trace(trace, layout_id)
            encoded["identical"] = not differences
            size = len(json.dumps(encoded, separators=(",", ":")))
            if total + size > MAX_TRACE_BYTES:
                notes.append(
                    f"{len(chosen) - len(traces)} chosen episodes were left out: the "
                    f"embedded traces are capped at {MAX_TRACE_BYTES / 1e6:g} MB"
                )
                break
            total += size
            traces[f"{index[cell]}:{episode}"] = encoded
            progress.advance()
    if failed:
        notes.append(f"{failed} chosen episode(s) could not be re-simulated (see the log)")
    if mismatched:
        notes.append(
            f"{mismatched} re-simulated episode(s) gave metrics different from their "
            "records (marked in the viewer; see the log)"
        )
    return traces, layouts, "; ".join(notes) or None


def write_html_report(
    out: str | Path,
    *,
    traces: bool = True,
    check: bool = True,
    cap: int = MAX_TRACES,
    title: str | None = None,
    records: Sequence[dict[str, Any]] | None = None,
) -> HtmlReport:
    """Write ``OUT/report.html`` from the run directory ``out``.

    Args:
        traces: re-simulate and embed episodes (False: tables and charts only).
        check: refuse traces when the configuration changed since the sweep ran
            (:func:`agents.experiments.sweep.rundir.check_unchanged`; the sweep's own report step,
            which has just checked every record, passes False).
        cap: at most this many traces.
        title: the page title (default: the sweep file's name).
        records: the sweep's records (default: those of ``episodes.jsonl`` that belong
            to the cells and episodes of ``summary.csv``, the last report's sweep).
    """
    run = load_run(out)
    if not (run.out / SUMMARY_FILE).is_file():
        raise SweepError(
            f"{run.out}: no {SUMMARY_FILE}; the sweep has not written its report yet (rerun "
            "thor-sim evaluate with the same --out to finish it)"
        )
    if records is not None:
        run = dataclasses.replace(run, records=tuple(records))
    else:
        run = _of_summary(run)
    summary_metrics = main_metrics()  # as report.md's main table
    summary = summary_rows(run, summary_metrics)
    cells = _ordered_cells(run, summary)
    paired = paired_rows(run)
    pairs = comparison_pairs(paired, cells)
    discordant = discordant_pairs(run, pairs)
    chosen = choose_traces(run, cells, discordant, cap) if traces else []
    note: str | None = None if traces else "episode traces were not requested"
    embedded: dict[str, Any] = {}
    layouts: dict[str, Any] = {}
    if chosen and check:
        reason = unchanged_reason(run, [run.record(c, e) for c, e in chosen])
        if reason is not None:
            note = f"No episode traces: {reason}."
            chosen = []
    if chosen:
        from envs.in_sample import checked_by_caller

        with checked_by_caller():  # the sweep's cells carry their in-sample marks
            embedded, layouts, note = _traces(run, cells, chosen)
    n_total = len(run.records)
    data = {
        "title": title or Path(run.sweep_source).name or str(run.out),
        "sweep": run.sweep_source,
        "out": str(run.out),
        "note": note,
        "cells": [
            {"label": cell_label(c), "predictor": c[0], "policy": c[1], "variant": c[2]}
            for c in cells
        ],
        "summary_metrics": [list(m) for m in summary_metrics],
        "paired_metrics": [list(m) for m in paired_shown()],
        "summary": summary,
        "paired": paired,
        "discordant": discordant,
        "episode_columns": [list(m) for m in EPISODE_COLUMNS],
        "episodes": episode_table(run, cells),
        "n_episodes": n_total,
        "traces": embedded,
        "layouts": layouts,
        "actions": list(ACTIONS),
        "max_traces": cap,
    }
    parts = {
        "{{TITLE}}": _escape(str(data["title"])),
        "/*STYLE*/": _asset("report.css"),
        "/*PLOTLY*/": _script_safe(plotly_js()),
        "/*DATA*/": _script_safe(json.dumps(data, separators=(",", ":"))),
        "/*SCRIPT*/": _script_safe(_asset("report.js")),
    }
    # One pass over the template only: nothing inserted is searched again.
    page = re.sub(
        r"\{\{TITLE\}\}|/\*(?:STYLE|PLOTLY|DATA|SCRIPT)\*/",
        lambda m: parts[m.group(0)],
        _asset("report.html"),
    )
    path = run.out / HTML_FILE
    tmp = path.with_name(f".{HTML_FILE}.{os.getpid()}.tmp")
    try:
        tmp.write_text(page, encoding="utf-8")
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    n_bytes = path.stat().st_size
    logger.info("wrote %s (%d bytes, %d traces)", path, n_bytes, len(embedded))
    return HtmlReport(path=path, n_bytes=n_bytes, n_traces=len(embedded), note=note)


def _escape(text: str) -> str:
    return text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")
