"""The outputs of a finished sweep run: ``summary.csv``, ``paired.csv``, ``by_action.csv``,
``report.md`` (with provenance), PNG plots and the episode GIF. Written from a :class:`agents.sweep.run.SweepResult`."""

from __future__ import annotations

import logging
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final

from agents.sweep.by_action import by_action, write_by_action_csv
from agents.sweep.config import SweepConfig
from agents.sweep.paired import Comparison, paired_comparisons, write_paired_csv
from agents.sweep.store import (
    BY_ACTION_FILE,
    ERROR_PLOT,
    FOREST_PLOT,
    GIF_FILE,
    GIF_ID_FILE,
    PAIRED_FILE,
    REPORT_FILE,
    SAFETY_PLOT,
    SUMMARY_FILE,
)
from agents.sweep.summary import write_summary_csv

if TYPE_CHECKING:
    from agents.sweep.run import SweepResult

logger = logging.getLogger(__name__)

MAIN_METRICS: Final[tuple[tuple[str, str], ...]] = (
    ("collision", "collision rate"),
    ("avoidable_collision", "avoidable collision rate"),
    ("min_distance_to_human", "min distance [m]"),
    ("intrusion_ratio_intimate", "intimate intrusion"),
    ("intrusion_ratio_personal", "personal intrusion"),
    ("success", "success rate"),
    ("time_to_goal", "time to goal [s]"),
    ("ade", "ADE [m]"),
    ("fde", "FDE [m]"),
    ("action_f1", "action F1"),
)
"""(metric, label) shown in report.md."""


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
    """Markdown table: one row per predictor × policy, the main metrics with 95% CIs."""
    with_variant = any("variant" in row for row in summary)
    header = ["predictor", "policy"] + (["variant"] if with_variant else []) + ["n"]
    header += [label for _, label in MAIN_METRICS]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for row in summary:
        cells = [row["predictor"], row["policy"]] + ([row["variant"]] if with_variant else [])
        cells.append(str(row["n_episodes"]))
        cells += [format_ci(row["metrics"].get(name)) for name, _ in MAIN_METRICS]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _bounds(agg: dict[str, Any]) -> tuple[float, float, float] | None:
    mean = agg.get("mean") if agg else None
    if mean is None:
        return None
    lo = agg.get("ci_low")
    hi = agg.get("ci_high")
    return (
        float(mean),
        float(mean - (lo if lo is not None else mean)),
        float((hi if hi is not None else mean) - mean),
    )


def _series(sweep: SweepConfig) -> list[str]:
    """Plot series: policy labels, ``policy/variant`` in sweeps with variants."""
    return [
        f"{pol.label}/{var}" if var else pol.label
        for pol in sweep.policies
        for var in sweep.variant_names
    ]


def _row(summary: list[dict[str, Any]], predictor: str, series: str) -> dict[str, Any]:
    """The summary row of a predictor and a plot series."""
    return next(
        r
        for r in summary
        if r["predictor"] == predictor
        and (f"{r['policy']}/{r['variant']}" if r.get("variant") else r["policy"]) == series
    )


def _cell_name(cell: tuple[str, str, str]) -> str:
    return "/".join(x for x in cell if x)


PAIRED_SHOWN: Final[tuple[tuple[str, str], ...]] = (
    ("collision", "collision"),
    ("avoidable_collision", "avoidable collision"),
    ("success", "success"),
    ("min_distance_to_human", "min distance [m]"),
    ("time_to_goal", "time to goal [s]"),
    ("ade", "ADE [m]"),
)
"""(metric, label) of the paired table and forest plot (paired.csv has all)."""


def _p(value: float | None) -> str:
    if value is None:
        return "–"
    return f"{value:.2g}" if value < 0.001 else f"{value:.3f}"


def paired_table(comparisons: list[Comparison]) -> str:
    """Markdown table of the paired comparisons of :data:`PAIRED_SHOWN`."""
    shown = dict(PAIRED_SHOWN)
    header = ["cell", "reference", "metric", "pairs", "mean difference [95% CI]", "n01 / n10",
              "McNemar p", "Holm p"]  # fmt: skip
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for c in comparisons:
        if c.metric not in shown:
            continue
        diff = "–"
        if c.mean_difference is not None:
            diff = f"{c.mean_difference:+.3f} [{c.ci_low:+.3f}, {c.ci_high:+.3f}]"
        disc = f"{c.n01} / {c.n10}" if c.n01 is not None else "–"
        cells = [_cell_name(c.cell), _cell_name(c.reference), shown[c.metric], str(c.n_pairs),
                 diff, disc, _p(c.p_value), _p(c.p_holm)]  # fmt: skip
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _pair_label(cell: tuple[str, str, str], reference: tuple[str, str, str]) -> str:
    """``cell − reference`` with the reference's parts that equal the cell's left out."""
    ref = [r for r, c in zip(reference, cell, strict=True) if r != c] or list(reference)
    return f"{_cell_name(cell)} − {'/'.join(x for x in ref if x)}"


def plot_forest(comparisons: list[Comparison], path: Path) -> None:
    """Forest plot: one panel per metric of :data:`PAIRED_SHOWN` (shared rows, one per
    cell − reference pair) with the mean paired difference, its 95% bootstrap interval
    (red when it excludes 0) and a line at 0."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pairs = list(dict.fromkeys((c.cell, c.reference) for c in comparisons))
    panels = [
        (label, {(c.cell, c.reference): c for c in comparisons if c.metric == m})
        for m, label in PAIRED_SHOWN
    ]
    panels = [p for p in panels if any(c.mean_difference is not None for c in p[1].values())]
    if not panels:
        panels = [("no paired comparison", {})]
    n = max(len(pairs), 1)
    fig, axes = plt.subplots(
        1,
        len(panels),
        figsize=(2.4 + 2.3 * len(panels), 1.2 + 0.3 * n),
        sharey=True,
        constrained_layout=True,
        squeeze=False,
    )
    y = list(range(len(pairs)))[::-1]
    for ax, (label, table) in zip(axes[0], panels, strict=True):
        for yi, pair in zip(y, pairs, strict=True):
            c = table.get(pair)
            if c is None or c.mean_difference is None:
                continue
            assert c.ci_low is not None and c.ci_high is not None
            significant = c.ci_low > 0 or c.ci_high < 0
            ax.errorbar(
                c.mean_difference,
                yi,
                xerr=[[c.mean_difference - c.ci_low], [c.ci_high - c.mean_difference]],
                fmt="o",
                ms=4,
                color="tab:red" if significant else "tab:blue",
                capsize=3,
            )
        ax.axvline(0.0, color="black", lw=0.8)
        ax.set_title(label, fontsize=9)
        ax.tick_params(axis="x", labelsize=7)
        ax.grid(axis="x", alpha=0.3)
    axes[0][0].set_yticks(y, [_pair_label(*p) for p in pairs], fontsize=8)
    axes[0][0].set_ylim(-0.7, n - 0.3)
    fig.supxlabel("paired difference (cell − reference), 95% bootstrap CI", fontsize=9)
    fig.suptitle("Paired differences to the reference (red: CI excludes 0)", fontsize=10)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def by_action_table(rows: list[dict[str, Any]]) -> str:
    """Markdown table of the action rows of ``by_action.csv``."""
    with_variant = any(r.get("variant") for r in rows)
    header = ["predictor", "policy"] + (["variant"] if with_variant else [])
    header += ["action", "forecasts", "ADE [m]", "FDE [m]", "collisions", "near misses",
               "min distance [m]", "episodes"]  # fmt: skip
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for r in rows:
        if r["group"] != "action":
            continue
        cells = [r["predictor"], r["policy"]] + ([r["variant"]] if with_variant else [])
        cells += [r["label"], str(r["n_forecasts"]), _fmt(r["ade"]), _fmt(r["fde"]),
                  str(r["n_collisions"]), str(r["n_near_misses"]), _fmt(r["min_distance"]),
                  str(r["n_episodes"])]  # fmt: skip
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


def plot_safety(sweep: SweepConfig, summary: list[dict[str, Any]], path: Path) -> None:
    """Bar chart per predictor: collision rate and personal-space intrusion per policy,
    95% CI error bars."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    policies = _series(sweep)
    x = np.arange(len(sweep.predictors))
    width = 0.8 / len(policies)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4), constrained_layout=True)
    for ax, (metric, label) in zip(
        axes,
        (
            ("collision", "collision rate"),
            ("intrusion_ratio_personal", "personal-space intrusion (fraction of time)"),
        ),
        strict=True,
    ):
        for j, pol in enumerate(policies):
            means, errs = [], [[], []]
            for pred in sweep.predictors:
                row = _row(summary, pred, pol)
                b = _bounds(row["metrics"].get(metric, {}))
                means.append(b[0] if b else np.nan)
                errs[0].append(b[1] if b else 0.0)
                errs[1].append(b[2] if b else 0.0)
            ax.bar(
                x + (j - (len(policies) - 1) / 2) * width,
                means,
                width,
                yerr=errs,
                capsize=3,
                label=pol,
            )
        ax.set_xticks(x, sweep.predictors, rotation=20)
        ax.set_ylabel(label)
        ax.set_xlabel("predictor")
        ax.set_ylim(bottom=0)
    axes[0].legend(title="policy", fontsize=8)
    fig.suptitle(f"Safety per predictor ({sweep.n_episodes} paired episodes, 95% CI)")
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_error_vs_collision(sweep: SweepConfig, summary: list[dict[str, Any]], path: Path) -> None:
    """Closed-loop ADE [m] (x) against collision rate (y), one point per predictor ×
    policy with 95% CI bars; predictors without trajectory forecasts are omitted."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4.5), constrained_layout=True)
    markers = "osD^vP*X"
    for j, pol in enumerate(_series(sweep)):
        for pred in sweep.predictors:
            row = _row(summary, pred, pol)
            ade = _bounds(row["metrics"].get("ade", {}))
            col = _bounds(row["metrics"].get("collision", {}))
            if ade is None or col is None:
                continue
            ax.errorbar(
                ade[0],
                col[0],
                xerr=[[ade[1]], [ade[2]]],
                yerr=[[col[1]], [col[2]]],
                fmt=markers[j % len(markers)],
                capsize=3,
                label=pol,
            )
            ax.annotate(
                pred, (ade[0], col[0]), textcoords="offset points", xytext=(4, 4), fontsize=8
            )
    handles, labels = ax.get_legend_handles_labels()
    unique = dict(zip(labels, handles, strict=True))
    if unique:
        ax.legend(unique.values(), unique.keys(), title="policy", fontsize=8)
    ax.set_xlabel("closed-loop ADE [m]")
    ax.set_ylabel("collision rate")
    ax.set_title("Forecast error vs collisions (95% CI)")
    fig.savefig(path, dpi=100)
    plt.close(fig)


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
    write_summary_csv(summary, out / SUMMARY_FILE)
    comparisons = paired_comparisons(sweep, result.records)
    write_paired_csv(comparisons, out / PAIRED_FILE)
    action_rows = by_action(sweep, result.records)
    write_by_action_csv(action_rows, out / BY_ACTION_FILE)
    if not full:
        result.files.update(files)
        return files
    files["report"] = str(out / REPORT_FILE)
    plot_safety(sweep, summary, out / SAFETY_PLOT)
    plot_error_vs_collision(sweep, summary, out / ERROR_PLOT)
    plot_forest(comparisons, out / FOREST_PLOT)
    files.update(
        safety_plot=str(out / SAFETY_PLOT),
        error_plot=str(out / ERROR_PLOT),
        forest_plot=str(out / FOREST_PLOT),
    )
    gif_line = "No episode animation was requested (`gif: false`)."
    if sweep.gif is not None:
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
        "## Paired comparisons",
        "",
        "Each cell against its reference on the same seeded episodes (pairs where both "
        "finished and the metric is defined; time to goal: both successful). Mean paired "
        "difference (cell − reference) with a 95% percentile bootstrap interval "
        "(10,000 resamples); binary metrics: discordant pairs n01 (reference no, cell yes) "
        "/ n10 and the exact McNemar p-value, Holm-adjusted over the sweep's "
        f"{sum(c.p_value is not None for c in comparisons)} tests. All metrics: `{PAIRED_FILE}`.",
        "",
        paired_table(comparisons) if comparisons else "No cell has a reference to compare with.",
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


def _write_gif(result: SweepResult) -> str:
    """Render the configured episode to episode.gif unless the GIF of that exact episode
    (same fingerprint) is already there; returns the report line."""
    from agents.evaluation import render_episode

    sweep, out = result.sweep, result.out
    g = sweep.gif
    assert g is not None
    entry = sweep.policy(g.policy)
    path, id_path = out / GIF_FILE, out / GIF_ID_FILE
    fingerprint = result.identity.fingerprint((g.predictor, g.policy, g.episode))["id"]
    what = f"`{g.policy}` with `{g.predictor}`, episode {g.episode} (seed {sweep.seed + g.episode})"
    done = f"![episode]({GIF_FILE})\n\nEpisode animation: {what}."
    if path.is_file() and id_path.is_file() and id_path.read_text().strip() == fingerprint:
        return done
    id_path.unlink(missing_ok=True)
    try:
        render_episode(
            {**sweep.env_overrides, "predictor": g.predictor},
            entry.spec,
            sweep.seed + g.episode,
            path,
            policy_params=dict(entry.params),
        )
    except Exception as exc:  # noqa: BLE001 - the report is still useful without the GIF
        logger.warning("could not render the episode GIF: %s: %s", type(exc).__name__, exc)
        path.unlink(missing_ok=True)
        return f"The episode animation could not be rendered ({type(exc).__name__}: {exc})."
    id_path.write_text(fingerprint + "\n")
    return done
