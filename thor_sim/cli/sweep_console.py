"""The console view of a finished sweep (``thor-sim evaluate``, ``thor-sim demo``): the
summary table laid out to fit the terminal, the plain verdicts and what was written.

A number is never cut: the first layout of :data:`LAYOUTS` that fits the width is used —
``wide`` (one ``mean [low, high]`` column per metric), ``stacked`` (the interval under
its mean), ``compact`` (collision, success and min distance only, stacked; names may
wrap) — else ``list`` (one block of lines per cell). Verdict lines wrap between words,
never inside an interval.
"""

from __future__ import annotations

import io
import os
import re
import sys
import textwrap
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Final

from rich.cells import cell_len
from rich.console import Console
from rich.table import Table
from rich.text import Text

SHOWN: Final[tuple[tuple[str, str], ...]] = (
    ("collision", "collision rate"),
    ("avoidable_collision", "avoidable"),
    ("min_distance_to_human", "min dist [m]"),
    ("intrusion_ratio_personal", "personal intr."),
    ("success", "success"),
    ("ade", "ADE [m]"),
)
"""(metric, column label) of the summary table."""
COMPACT: Final[tuple[str, ...]] = ("collision", "success", "min_distance_to_human")
"""The metrics of the ``compact`` layout (the verdict's)."""
LAYOUTS: Final[tuple[str, ...]] = ("wide", "stacked", "compact", "list")
OFF_TERMINAL_WIDTH: Final[int] = 200
"""Width off a terminal (logs, pipes) when ``COLUMNS`` is not set: wide enough for the
``wide`` layout of a few cells with short names."""
MAX_VERDICTS: Final[int] = 20
"""Verdict lines printed (all are in report.md and paired.csv)."""
_FIGURE = re.compile(r"(?:\S+ )?\[[^\[\]]*\](?: m(?=[;),]|$))?|(?:Holm )?p [=<] [^\s,;)]+")
"""``mean [low, high]`` (and a unit), ``Holm p = 2e-4``: wrapped as one word."""
_GLUE = "\x00"  # a space inside a figure while wrapping: same length, no break


def console_width() -> int:
    """The width to lay out for: ``COLUMNS`` when set, else the terminal's, else
    :data:`OFF_TERMINAL_WIDTH`."""
    columns = os.environ.get("COLUMNS", "")
    if columns.isdigit() and int(columns) > 0:
        return int(columns)
    if sys.stdout.isatty():
        return Console().width
    return OFF_TERMINAL_WIDTH


def _ci(agg: dict[str, Any] | None, stacked: bool) -> str:
    from agents.experiments.report import format_ci

    text = format_ci(agg)
    return text.replace(" [", "\n[", 1) if stacked else text


def _table(result: Any, title: str, layout: str) -> Table:
    from agents.experiments.sweep.provenance_check import marked

    with_variant = any("variant" in row for row in result.summary)
    shown = SHOWN if layout != "compact" else tuple(s for s in SHOWN if s[0] in COMPACT)
    table = Table(title=Text(title))
    if layout == "compact":
        names = [Text("cell")]
    else:
        names = [Text("predictor"), Text("policy")] + ([Text("variant")] if with_variant else [])
    for name in names:
        table.add_column(name, overflow="fold", no_wrap=layout != "compact")
    for label in ("n", "failed", *(label for _, label in shown)):
        table.add_column(Text(label), no_wrap=True)
    for row in result.summary:
        parts = [row["predictor"], row["policy"], *([row["variant"]] if with_variant else [])]
        parts[-1] = marked(row, parts[-1])
        cells = [" / ".join(p for p in parts if p)] if layout == "compact" else parts
        table.add_row(
            *(Text(c) for c in cells),
            Text(str(row["n_episodes"])),
            Text(str(row["n_errors"])),
            *(Text(_ci(row["metrics"].get(m), layout != "wide")) for m, _ in shown),
        )
    return table


def _render(table: Table, width: int) -> str:
    buffer = io.StringIO()
    Console(file=buffer, width=width, color_system=None, force_terminal=False).print(table)
    return buffer.getvalue()


def _numbers_whole(text: str, result: Any, layout: str) -> bool:
    """Every metric cell of the layout appears whole in ``text`` (each of its lines)."""
    if "…" in text:
        return False
    shown = SHOWN if layout != "compact" else tuple(s for s in SHOWN if s[0] in COMPACT)
    lines = text.splitlines()
    for row in result.summary:
        for metric, _ in shown:
            for part in _ci(row["metrics"].get(metric), True).splitlines():
                if not any(part in line for line in lines):
                    return False
    return True


def choose_layout(result: Any, title: str, width: int) -> str:
    """The first of :data:`LAYOUTS` whose table fits ``width`` columns: its natural width
    (``wide``, ``stacked``), or every number whole with names wrapped (``compact``)."""
    for layout in LAYOUTS[:2]:
        natural = _render(_table(result, title, layout), 10_000)
        if max(cell_len(line.rstrip()) for line in natural.splitlines()) <= width:
            return layout
    if _numbers_whole(_render(_table(result, title, "compact"), width), result, "compact"):
        return "compact"
    return "list"


def list_lines(result: Any, title: str, width: int) -> list[str]:
    """The ``list`` layout: the title, then per cell a line of names and counts and one
    line per metric."""
    from agents.experiments.sweep.provenance_check import marked

    label_width = max(len(label) for _, label in SHOWN)
    lines = textwrap.wrap(title, width=max(width, 20))
    for row in result.summary:
        parts = [row["predictor"], row["policy"], row.get("variant", "")]
        lines += textwrap.wrap(
            f"{marked(row, ' / '.join(p for p in parts if p))}: {row['n_episodes']} episodes, "
            f"{row['n_errors']} failed",
            width=max(width, 20),
            subsequent_indent="    ",
            break_long_words=False,
            break_on_hyphens=False,
        )
        lines += [
            f"  {label:<{label_width}}  {_ci(row['metrics'].get(m), False)}" for m, label in SHOWN
        ]
    return lines


def wrap_keeping_intervals(text: str, width: int, indent: str = "  ") -> list[str]:
    """``text`` wrapped to ``width`` between words, never inside a ``mean [low, high]``
    figure; continuation lines indented twice ``indent``."""
    glued = _FIGURE.sub(lambda m: m.group(0).replace(" ", _GLUE), text)
    wrapped = textwrap.wrap(
        glued,
        width=max(width, 20),
        initial_indent=indent,
        subsequent_indent=indent * 2,
        break_long_words=False,
        break_on_hyphens=False,
    )
    return [line.replace(_GLUE, " ") for line in wrapped]


def verdict_lines(result: Any, width: int) -> list[str]:
    """The verdicts of the sweep's ``paired.csv`` (written by the report), wrapped."""
    from agents.experiments.sweep.verdict import read_verdicts

    path = result.files.get("paired")
    if not path or not Path(path).is_file():
        return []
    found = read_verdicts(Path(path))
    if not found:
        return []
    lines = textwrap.wrap(
        "Verdicts (collision decides: safer / worse at Holm-adjusted McNemar p < 0.05; "
        "success and min distance beside it; the rule is in report.md):",
        width=max(width, 20),
    )
    for v in found[:MAX_VERDICTS]:
        lines += wrap_keeping_intervals(v["verdict_text"], width)
    if len(found) > MAX_VERDICTS:
        lines.append(f"  ... and {len(found) - MAX_VERDICTS} more in report.md and paired.csv")
    return lines


def print_summary(result: Any, *, title: str, width: int | None = None) -> None:
    """Print the summary table (the layout that fits, :func:`choose_layout`) and the
    verdicts on stdout (and the in-sample legend when a cell is marked)."""
    from agents.experiments.sweep.provenance_check import IN_SAMPLE_LEGEND, any_in_sample

    width = console_width() if width is None else width
    layout = choose_layout(result, title, width)
    if layout == "list":
        lines = list_lines(result, title, width)
        sys.stdout.write("\n".join(lines) + "\n")
    else:
        Console(width=width).print(_table(result, title, layout))
        if layout == "compact":
            hidden = ", ".join(label for m, label in SHOWN if m not in COMPACT)
            sys.stdout.write(f"({hidden}: not shown at this width; all in summary.csv)\n")
    if any_in_sample(result.summary):
        sys.stdout.write("\n".join(textwrap.wrap(IN_SAMPLE_LEGEND, width=max(width, 20))) + "\n")
    verdicts = verdict_lines(result, width)
    if verdicts:
        sys.stdout.write("\n" + "\n".join(verdicts) + "\n")
    sys.stdout.flush()


def written_lines(result: Any, width: int | None = None) -> list[str]:
    """What the sweep wrote (names inside ``result.out``) and how to open the report,
    wrapped between names to ``width`` (default :func:`console_width`)."""
    width = console_width() if width is None else width
    out = Path(result.out)
    names: Sequence[str] = [
        p.name if p.parent == out else str(p) for p in (Path(f) for f in result.files.values())
    ]
    report = result.files.get("report")
    if report:
        last = f"open the report:{_GLUE}{report}"
    else:
        last = "no report.md (--no-report); the figures are in summary.csv and paired.csv"
    lines = []
    for text in (f"wrote{_GLUE}{out}{os.sep}: {', '.join(names)}", last):
        lines += textwrap.wrap(
            text,
            width=max(width, 20),
            subsequent_indent="  ",
            break_long_words=False,
            break_on_hyphens=False,
        )
    return [line.replace(_GLUE, " ") for line in lines]
