"""The outputs of a finished sweep run: ``summary.csv``, ``report.md`` (with provenance),
PNG plots and the episode GIF. Written from a :class:`agents.sweep.run.SweepResult`."""

from __future__ import annotations

import logging
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final

from agents.sweep.config import SweepConfig
from agents.sweep.store import (
    ERROR_PLOT,
    GIF_FILE,
    GIF_ID_FILE,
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
    header = ["predictor", "policy", "n"] + [label for _, label in MAIN_METRICS]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for row in summary:
        cells = [row["predictor"], row["policy"], str(row["n_episodes"])]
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


def plot_safety(sweep: SweepConfig, summary: list[dict[str, Any]], path: Path) -> None:
    """Bar chart per predictor: collision rate and personal-space intrusion per policy,
    95% CI error bars."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    policies = [p.label for p in sweep.policies]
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
                row = next(r for r in summary if r["predictor"] == pred and r["policy"] == pol)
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
    for j, pol in enumerate(p.label for p in sweep.policies):
        for pred in sweep.predictors:
            row = next(r for r in summary if r["predictor"] == pred and r["policy"] == pol)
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
    files = {"summary": str(out / SUMMARY_FILE)}
    write_summary_csv(summary, out / SUMMARY_FILE)
    if not full:
        result.files.update(files)
        return files
    files["report"] = str(out / REPORT_FILE)
    plot_safety(sweep, summary, out / SAFETY_PLOT)
    plot_error_vs_collision(sweep, summary, out / ERROR_PLOT)
    files.update(safety_plot=str(out / SAFETY_PLOT), error_plot=str(out / ERROR_PLOT))
    gif_line = "No episode animation was requested (`gif: false`)."
    if sweep.gif is not None:
        gif_line = _write_gif(result)
        if (out / GIF_FILE).is_file():
            files["gif"] = str(out / GIF_FILE)
    errors = result.failures
    lines = [
        "# Evaluation sweep",
        "",
        f"Sweep `{sweep.source}`: predictors {', '.join(f'`{p}`' for p in sweep.predictors)} × "
        f"policies {', '.join(f'`{p.label}`' for p in sweep.policies)}, {sweep.n_episodes} paired "
        f"episodes each (episode i resets with seed {sweep.seed} + i).",
        "",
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
        gif_line,
        "",
        f"Full per-metric figures: `summary.csv`; per-episode records: `episodes.jsonl` "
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
