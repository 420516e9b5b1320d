"""The figures of a sweep report: the safety bar chart, forecast error vs collision rate,
the forest plot of paired differences (matplotlib, Agg backend) and the episode GIF.
Used by :func:`agents.experiments.report.write_report`."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final

from agents.experiments.report_metrics import paired_shown
from agents.experiments.sweep.config import SweepConfig
from agents.experiments.sweep.paired import Comparison
from agents.experiments.sweep.store import GIF_FILE, GIF_ID_FILE
from thor_sim.world.render_style import wrap_label

if TYPE_CHECKING:
    from agents.experiments.sweep.run import SweepResult

logger = logging.getLogger(__name__)


def _bounds(agg: dict[str, Any]) -> tuple[float, float, float] | None:
    """(mean, error below, error above) of an aggregate; the errors are never negative
    (matplotlib refuses a negative error bar; an interval that does not bracket its mean
    by rounding gives 0)."""
    mean = agg.get("mean") if agg else None
    if mean is None:
        return None
    lo = agg.get("ci_low")
    hi = agg.get("ci_high")
    return (
        float(mean),
        max(0.0, float(mean - (lo if lo is not None else mean))),
        max(0.0, float((hi if hi is not None else mean) - mean)),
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


def _pair_label(cell: tuple[str, str, str], reference: tuple[str, str, str]) -> str:
    """``cell − reference`` with the reference's parts that equal the cell's left out."""
    ref = [r for r, c in zip(reference, cell, strict=True) if r != c] or list(reference)
    return f"{_cell_name(cell)} − {'/'.join(x for x in ref if x)}"


def plot_forest(comparisons: list[Comparison], path: Path) -> None:
    """Forest plot: one panel per metric of :func:`paired_shown` (shared rows, one per
    cell − reference pair) with the mean paired difference, its 95% bootstrap interval
    (red when it excludes 0) and a line at 0."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pairs = list(dict.fromkeys((c.cell, c.reference) for c in comparisons))
    panels = [
        (label, {(c.cell, c.reference): c for c in comparisons if c.metric == m})
        for m, label in paired_shown()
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
                xerr=[
                    [max(0.0, c.mean_difference - c.ci_low)],
                    [max(0.0, c.ci_high - c.mean_difference)],
                ],
                fmt="o",
                ms=4,
                color="tab:red" if significant else "tab:blue",
                capsize=3,
            )
        ax.axvline(0.0, color="black", lw=0.8)
        ax.set_title(label, fontsize=9)
        ax.tick_params(axis="x", labelsize=7)
        ax.grid(axis="x", alpha=0.3)
    axes[0][0].set_yticks(y, [wrap_label(_pair_label(*p), 40) for p in pairs], fontsize=8)
    axes[0][0].set_ylim(-0.7, n - 0.3)
    fig.supxlabel("paired difference (cell − reference), 95% bootstrap CI", fontsize=9)
    fig.suptitle("Paired differences to the reference (red: CI excludes 0)", fontsize=10)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_safety(sweep: SweepConfig, summary: list[dict[str, Any]], path: Path) -> None:
    """Bar chart per predictor: collision rate and personal-space intrusion per policy,
    95% CI error bars (:func:`safety_figure`)."""
    import matplotlib.pyplot as plt

    fig = safety_figure(sweep, summary)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def safety_figure(sweep: SweepConfig, summary: list[dict[str, Any]]) -> Any:
    """The figure of :func:`plot_safety`; long predictor and policy names wrapped
    (:func:`~thor_sim.world.render_style.wrap_label`)."""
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
            ("intrusion_ratio_personal", "personal-space intrusion\n(fraction of time)"),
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
                label=wrap_label(pol),
            )
        ax.set_xticks(x, [wrap_label(p, 24) for p in sweep.predictors], rotation=20)
        ax.set_ylabel(label)
        ax.set_xlabel("predictor")
        ax.set_ylim(bottom=0)
    # One legend for both panels, outside them (inside, it covered the first group's bars).
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, title="policy", fontsize=8, loc="outside right upper")
    fig.suptitle(f"Safety per predictor ({sweep.n_episodes} paired episodes, 95% CI)")
    return fig


PREDICTOR_COLORS: Final[tuple[str, ...]] = (
    "#1f77b4",
    "#ff7f0e",
    "#2ca02c",
    "#d62728",
    "#9467bd",
    "#8c564b",
    "#e377c2",
    "#7f7f7f",
    "#bcbd22",
    "#17becf",
)
"""Colour of the i-th predictor of a sweep (cycling) in forecast_error_vs_collision.png."""
POLICY_MARKERS: Final[str] = "osD^vP*Xhp"
"""Marker of the i-th policy series (cycling)."""


def error_vs_collision_figure(sweep: SweepConfig, summary: list[dict[str, Any]]) -> Any:
    """The figure of :func:`plot_error_vs_collision`: colour per predictor
    (:data:`PREDICTOR_COLORS`), marker per policy series (:data:`POLICY_MARKERS`), one
    figure legend of each, right of the axes (only the entries that have a point)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    fig, ax = plt.subplots(figsize=(6.4, 4.6), constrained_layout=True)
    shown_preds: dict[str, str] = {}
    shown_pols: dict[str, str] = {}
    for j, pol in enumerate(_series(sweep)):
        marker = POLICY_MARKERS[j % len(POLICY_MARKERS)]
        for i, pred in enumerate(sweep.predictors):
            color = PREDICTOR_COLORS[i % len(PREDICTOR_COLORS)]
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
                fmt=marker,
                color=color,
                markeredgecolor="black",
                markeredgewidth=0.5,
                ecolor=color,
                capsize=3,
                alpha=0.9,
            )
            shown_preds[pred], shown_pols[pol] = color, marker
    if shown_preds:
        # Figure legends placed "outside": the layout engine makes room for them.
        fig.legend(
            [Line2D([], [], color=c, lw=2.5) for c in shown_preds.values()],
            [wrap_label(p) for p in shown_preds],
            title="predictor (colour)",
            fontsize=8,
            title_fontsize=8,
            loc="outside right upper",
        )
        fig.legend(
            [
                Line2D(
                    [],
                    [],
                    marker=m,
                    color="white",
                    markerfacecolor="#bbbbbb",
                    markeredgecolor="black",
                    markersize=7,
                    linestyle="none",
                )
                for m in shown_pols.values()
            ],
            [wrap_label(p) for p in shown_pols],
            title="policy (marker)",
            fontsize=8,
            title_fontsize=8,
            loc="outside right lower",
        )
    ax.set_xlabel("closed-loop ADE [m]")
    ax.set_ylabel("collision rate")
    ax.set_title("Forecast error vs collisions (95% CI)")
    return fig


def plot_error_vs_collision(sweep: SweepConfig, summary: list[dict[str, Any]], path: Path) -> None:
    """Closed-loop ADE [m] (x) against collision rate (y), one point per predictor ×
    policy with 95% CI bars, coloured by predictor with one marker per policy;
    predictors without trajectory forecasts are omitted."""
    import matplotlib.pyplot as plt

    fig = error_vs_collision_figure(sweep, summary)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _write_gif(result: SweepResult) -> str:
    """Render the configured episode to episode.gif unless the GIF of that exact episode
    (same fingerprint) is already there; returns the report line."""
    from agents.episodes import render_episode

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
            sweep.cell_env(g.predictor),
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
