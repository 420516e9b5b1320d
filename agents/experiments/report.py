"""The outputs of a finished sweep run: ``summary.csv``, ``paired.csv``, ``by_action.csv``,
``report.md`` (with provenance), PNG plots and the episode GIF. Written from a :class:`agents.experiments.sweep.run.SweepResult`."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any, Final

from agents.experiments.report_metrics import is_builtin_metric, main_metrics, paired_shown
from agents.experiments.report_people import people_lines
from agents.experiments.report_plots import (
    _cell_name,
    _write_gif,
    plot_error_vs_collision,
    plot_forest,
    plot_safety,
)
from agents.experiments.sweep.by_action import by_action, write_by_action_csv
from agents.experiments.sweep.cells import Cell
from agents.experiments.sweep.paired import Comparison, paired_comparisons, write_paired_csv
from agents.experiments.sweep.provenance_check import (
    IN_SAMPLE_LEGEND,
    CellSample,
    any_in_sample,
    marked,
    pair_columns,
)
from agents.experiments.sweep.store import (
    BY_ACTION_FILE,
    ERROR_PLOT,
    FOREST_PLOT,
    GIF_FILE,
    PAIRED_FILE,
    REPORT_FILE,
    SAFETY_PLOT,
    SUMMARY_FILE,
)
from agents.experiments.sweep.summary import write_summary_csv
from agents.experiments.sweep.verdict import Verdict, verdict_columns, verdicts
from thor_sim.progress import phase

if TYPE_CHECKING:
    from agents.experiments.sweep.run import SweepResult


def _fmt(value: Any, digits: int = 2) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "–"
    return f"{value:.{digits}f}"


def format_ci(agg: dict[str, Any] | None, digits: int = 2) -> str:
    """``mean [ci_low, ci_high]`` (``–`` for undefined parts)."""
    if not agg or agg.get("mean") is None:
        return "–"
    if agg.get("ci_low") is None:
        return _fmt(agg["mean"], digits)
    return f"{_fmt(agg['mean'], digits)} [{_fmt(agg['ci_low'], digits)}, {_fmt(agg['ci_high'], digits)}]"


def summary_table(summary: list[dict[str, Any]]) -> str:
    """Markdown table: one row per predictor × policy, the main metrics with 95% CIs (an
    in-sample cell marked, with the legend under the table)."""
    with_variant = any("variant" in row for row in summary)
    header = ["predictor", "policy"] + (["variant"] if with_variant else []) + ["n"]
    main = main_metrics()
    header += [label for _, label in main]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for row in summary:
        cells = [row["predictor"], row["policy"]] + ([row["variant"]] if with_variant else [])
        cells[-1] = marked(row, cells[-1])
        cells.append(str(row["n_episodes"]))
        cells += [format_ci(row["metrics"].get(name)) for name, _ in main]
        lines.append("| " + " | ".join(cells) + " |")
    if any_in_sample(summary):
        lines += ["", IN_SAMPLE_LEGEND + "."]
    return "\n".join(lines)


_RUN_KEYS: Final[frozenset[str]] = frozenset({"episode_return", "episode_steps"})
"""Keys the episode runner adds to the metrics (agents.episodes)."""


def registered_metric_names(summary: list[dict[str, Any]]) -> list[str]:
    """Scalar metrics of the summary registered outside thor-sim (``register_metric`` in
    the user's code or a plugin module) and not headline ones (those are in the main
    table), in first-seen order."""
    from agents.experiments.sweep.summary import metric_names
    from thor_sim.metrics.registry import METRICS, headline_metrics

    builtin = {name for name, fn in METRICS.items() if is_builtin_metric(fn)}
    skip = builtin | set(headline_metrics()) | _RUN_KEYS
    return [n for n in metric_names(summary) if n not in skip]


def registered_metrics_lines(summary: list[dict[str, Any]]) -> list[str]:
    """The ``## Registered metrics`` section of report.md (empty without such metrics)."""
    names = registered_metric_names(summary)
    if not names:
        return []
    with_variant = any("variant" in row for row in summary)
    header = ["predictor", "policy"] + (["variant"] if with_variant else []) + names
    lines = [
        "## Registered metrics",
        "",
        "Metrics registered with `thor_sim.metrics.register_metric` (the user's code or a "
        "plugin module): mean and 95% CI per predictor × policy (n episodes where defined in "
        "`summary.csv`).",
        "",
        "| " + " | ".join(header) + " |",
        "|" + "---|" * len(header),
    ]
    for row in summary:
        cells = [row["predictor"], row["policy"]] + ([row["variant"]] if with_variant else [])
        cells += [format_ci(row["metrics"].get(name), 3) for name in names]
        lines.append("| " + " | ".join(cells) + " |")
    return [*lines, ""]


def _p(value: float | None) -> str:
    if value is None:
        return "–"
    return f"{value:.2g}" if value < 0.001 else f"{value:.3f}"


def paired_table(
    comparisons: list[Comparison], samples: Mapping[Cell, CellSample] | None = None
) -> str:
    """Markdown table of the paired comparisons of :func:`paired_shown` (with the cells'
    ``samples``: an in-sample pair's cell marked)."""
    shown = dict(paired_shown())
    header = [
        "cell",
        "reference",
        "metric",
        "pairs",
        "mean difference [95% CI]",
        "n01 / n10",
        "McNemar p",
        "Holm p",
    ]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for c in comparisons:
        if c.metric not in shown:
            continue
        diff = "–"
        if c.mean_difference is not None:
            diff = f"{c.mean_difference:+.3f} [{c.ci_low:+.3f}, {c.ci_high:+.3f}]"
        disc = f"{c.n01} / {c.n10}" if c.n01 is not None else "–"
        pair = pair_columns((samples or {}).get(c.cell), (samples or {}).get(c.reference))
        cells = [
            marked(pair, _cell_name(c.cell)),
            _cell_name(c.reference),
            shown[c.metric],
            str(c.n_pairs),
            diff,
            disc,
            _p(c.p_value),
            _p(c.p_holm),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


VERDICT_RULE: Final[str] = (
    "Verdicts (collision decides; success and min distance beside it): **safer** / "
    "**worse** when the Holm-adjusted McNemar p < 0.05 (direction from the mean "
    "difference); **nominally safer / worse, not after Holm** when only the unadjusted "
    "p < 0.05; otherwise **inconclusive**, with the unadjusted p and the paired episodes a "
    "McNemar test would need for p < 0.05 (unadjusted α) at 80 % power if the discordant "
    "rates stayed as observed."
)


def verdict_lines(found: list[Verdict]) -> list[str]:
    """The verdicts of report.md's paired section: the rule, then one bullet per
    comparison (empty without comparisons)."""
    if not found:
        return []
    bullets = [f"- {v.name}: **{v.label}** — {v.detail}" for v in found]
    return [VERDICT_RULE, "", *bullets, ""]


def by_action_table(rows: list[dict[str, Any]]) -> str:
    """Markdown table of the action rows of ``by_action.csv``."""
    with_variant = any(r.get("variant") for r in rows)
    header = ["predictor", "policy"] + (["variant"] if with_variant else [])
    header += [
        "action",
        "forecasts",
        "ADE [m]",
        "FDE [m]",
        "collisions",
        "near misses",
        "min distance [m]",
        "episodes",
    ]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for r in rows:
        if r["group"] != "action":
            continue
        cells = [r["predictor"], r["policy"]] + ([r["variant"]] if with_variant else [])
        cells += [
            r["label"],
            str(r["n_forecasts"]),
            _fmt(r["ade"]),
            _fmt(r["fde"]),
            str(r["n_collisions"]),
            str(r["n_near_misses"]),
            _fmt(r["min_distance"]),
            str(r["n_episodes"]),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def avoidable_lines(summary: list[dict[str, Any]]) -> list[str]:
    """One line per cell: the share of its colliding episodes that were avoidable."""
    out = []
    for row in summary:
        col = row["metrics"].get("collision", {})
        avo = row["metrics"].get("avoidable_collision", {})
        if not col.get("n") or avo.get("mean") is None or not col.get("mean"):
            continue
        n_col = round(col["mean"] * col["n"])
        n_avo = round(avo["mean"] * avo["n"])
        name = "/".join(x for x in (row["predictor"], row["policy"], row.get("variant")) if x)
        out.append(
            f"- {name}: {n_avo} of {n_col} colliding episodes had an avoidable contact "
            f"({n_avo / n_col:.0%})"
        )
    return out


def write_report(result: SweepResult, *, full: bool = True) -> dict[str, str]:
    """Write ``summary.csv`` and, when ``full``, report.md, the two plots and (when
    configured) the GIF into ``result.out``; returns every written path by name (also
    merged into ``result.files``)."""
    sweep, out, summary = result.sweep, result.out, result.summary
    files = {
        "summary": str(out / SUMMARY_FILE),
        "paired": str(out / PAIRED_FILE),
        "by_action": str(out / BY_ACTION_FILE),
    }
    statistics = phase("statistics", total=3)  # progress: thor_sim.progress
    write_summary_csv(summary, out / SUMMARY_FILE)
    statistics.advance()
    comparisons = paired_comparisons(sweep, result.records)
    found = verdicts(comparisons)
    samples = result.identity.samples
    write_paired_csv(comparisons, out / PAIRED_FILE, verdict_columns(found), samples)
    statistics.advance()
    action_rows = by_action(sweep, result.records)
    write_by_action_csv(action_rows, out / BY_ACTION_FILE)
    statistics.advance()
    statistics.done()
    if not full:
        result.files.update(files)
        return files
    files["report"] = str(out / REPORT_FILE)
    plots = phase("plots", total=3)
    plot_safety(sweep, summary, out / SAFETY_PLOT)
    plots.advance()
    plot_error_vs_collision(sweep, summary, out / ERROR_PLOT)
    plots.advance()
    plot_forest(comparisons, out / FOREST_PLOT)
    plots.advance()
    plots.done()
    files.update(
        safety_plot=str(out / SAFETY_PLOT),
        error_plot=str(out / ERROR_PLOT),
        forest_plot=str(out / FOREST_PLOT),
    )
    gif_line = "No episode animation was requested (`gif: false`)."
    if sweep.gif is not None:
        with phase("gif"):
            gif_line = _write_gif(result)
        if (out / GIF_FILE).is_file():
            files["gif"] = str(out / GIF_FILE)
    errors = result.failures
    variants_line = []
    if sweep.variants:
        variants_line = [
            "Variants (env overrides on top of `env`): "
            + "; ".join(f"`{n}` {dict(o) or '(none)'}" for n, o in sweep.variants)
            + ".",
            "",
        ]
    lines = [
        "# Evaluation sweep",
        "",
        f"Sweep `{sweep.source}`: predictors {', '.join(f'`{p}`' for p in sweep.predictors)} × "
        f"policies {', '.join(f'`{p.label}`' for p in sweep.policies)}, {sweep.n_episodes} paired "
        f"episodes each (episode i resets with seed {sweep.seed} + i).",
        "",
        *variants_line,
        "Mean and 95% confidence interval per predictor × policy (rates: Wilson interval; "
        "other metrics: Student-t). Distances are surface to surface; intrusion ratios are "
        "fractions of the episode time inside the intimate (< 0.45 m) or personal (< 1.2 m) "
        "zone; ADE/FDE and action F1 are scored in the closed loop.",
        "",
        summary_table(summary),
        "",
        f"![safety per predictor]({SAFETY_PLOT})",
        "",
        f"![forecast error vs collision rate]({ERROR_PLOT})",
        "",
        *registered_metrics_lines(summary),
        "## Collision attribution",
        "",
        "Each contact is classified at its first instant: static (shelf or wall); robot into "
        "person (robot faster than 0.1 m/s with a velocity component towards the person); "
        "person into robot (otherwise, e.g. a replayed person walking into a standing "
        "robot, which the robot cannot avoid under replay). An episode's collision is "
        "avoidable when it has a static or robot-into-person contact.",
        "",
        *(avoidable_lines(summary) or ["No collisions."]),
        "",
        *people_lines(sweep, summary, result.records),
        "## Paired comparisons",
        "",
        "Each cell against its reference on the same seeded episodes (pairs where both "
        "finished and the metric is defined; time to goal: both successful). Mean paired "
        "difference (cell − reference) with a 95% percentile bootstrap interval "
        "(10,000 resamples); binary metrics: discordant pairs n01 (reference no, cell yes) "
        "/ n10 and the exact McNemar p-value, Holm-adjusted over the sweep's "
        f"{sum(c.p_value is not None for c in comparisons)} tests. All metrics: `{PAIRED_FILE}`.",
        "",
        *verdict_lines(found),
        paired_table(comparisons, samples)
        if comparisons
        else "No cell has a reference to compare with.",
        "",
        f"![paired differences]({FOREST_PLOT})",
        "",
        "## By action",
        "",
        "Per action of the people: closed-loop ADE/FDE over all realised forecasts (weighted "
        "by forecasts, not by episode), contacts and near misses by the action of the person "
        "involved, and the smallest surface distance to people doing it. Agent classes: "
        f"`{BY_ACTION_FILE}`.",
        "",
        by_action_table(action_rows) if action_rows else "No labelled people were seen.",
        "",
        gif_line,
        "",
        f"Full per-metric figures: `summary.csv` (with the n behind each mean); per-episode records: `episodes.jsonl` "
        f"({len(result.records)} records of this sweep, {len(errors)} failed).",
        "",
        *provenance_lines(result),
    ]
    if errors:
        lines += ["", "## Failed episodes", ""]
        lines += [
            f"- {r['predictor']} / {r['policy']} / episode {r['episode']}: {r.get('error')}"
            for r in errors
        ]
    (out / REPORT_FILE).write_text("\n".join(lines) + "\n", encoding="utf-8")
    if sweep.html:  # report.html: agents.experiments.report_html (its traces are a progress phase)
        from agents.experiments.report_html import write_html_report

        html = write_html_report(out, records=result.records, check=False)
        files["html"] = str(html.path)
    result.files.update(files)
    return files


def provenance_lines(result: SweepResult) -> list[str]:
    """The ``## Provenance`` section of report.md."""
    p = result.provenance
    lines = [
        "## Provenance",
        "",
        f"- fingerprint: `{p.fingerprint}` (every record in `episodes.jsonl` carries its own; "
        "a rerun reuses only records whose fingerprint matches)",
    ]
    lines += [f"- {name} digest: `{value}`" for name, value in sorted(p.components.items())]
    lines += [
        f"- predictor digests: {', '.join(f'`{k}` `{v}`' for k, v in result.identity.predictors.items())}",
        f"- policy digests: {', '.join(f'`{k}` `{v}`' for k, v in result.identity.policies.items())}",
        f"- git commit: `{p.git}`",
        "- versions: " + ", ".join(f"{k} {v}" for k, v in p.versions.items()),
        f"- command: `{p.command}`",
        f"- this run: {result.n_run} episodes run, {result.n_skipped} reused from earlier runs",
    ]
    return lines
