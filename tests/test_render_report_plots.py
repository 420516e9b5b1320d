"""forecast_error_vs_collision.png: colour per predictor, marker per policy, one legend each."""

from __future__ import annotations

from pathlib import Path

import matplotlib.colors as mcolors
from PIL import Image

from agents.experiments.report_plots import (
    POLICY_MARKERS,
    PREDICTOR_COLORS,
    error_vs_collision_figure,
    plot_error_vs_collision,
)
from agents.experiments.sweep import parse_sweep

SWEEP = {
    "predictors": ["cvm", "oracle", "none"],
    "policies": ["goal-seeker", {"name": "predictive-sampler", "label": "ps"}],
    "n_episodes": 3,
    "seed": 1,
    "gif": False,
}


def agg(mean: float) -> dict[str, float]:
    return {"mean": mean, "ci_low": mean - 0.05, "ci_high": mean + 0.05}


def summary() -> list[dict]:
    rows = []
    for i, pred in enumerate(SWEEP["predictors"]):
        for j, pol in enumerate(["goal-seeker", "ps"]):
            metrics = {"collision": agg(0.1 * (i + j))}
            if pred != "none":  # no trajectory forecasts: no ADE, no point
                metrics["ade"] = agg(0.3 + 0.2 * i)
            rows.append({"predictor": pred, "policy": pol, "metrics": metrics})
    return rows


def test_colour_per_predictor_marker_per_policy() -> None:
    cfg = parse_sweep(SWEEP)
    fig = error_vs_collision_figure(cfg, summary())
    ax = fig.axes[0]
    points = [c.lines[0] for c in ax.containers]  # one errorbar container per point
    assert len(points) == 4  # 2 predictors with ADE x 2 policies
    seen = {(mcolors.to_hex(p.get_color()), p.get_marker()) for p in points}
    assert seen == {(PREDICTOR_COLORS[i], POLICY_MARKERS[j]) for i in range(2) for j in range(2)}
    by_predictor, by_policy = fig.legends
    assert by_predictor.get_title().get_text() == "predictor (colour)"
    assert [t.get_text() for t in by_predictor.get_texts()] == ["cvm", "oracle"]
    assert [mcolors.to_hex(h.get_color()) for h in by_predictor.legend_handles] == list(
        PREDICTOR_COLORS[:2]
    )
    assert by_policy.get_title().get_text() == "policy (marker)"
    assert [t.get_text() for t in by_policy.get_texts()] == ["goal-seeker", "ps"]
    assert [h.get_marker() for h in by_policy.legend_handles] == list(POLICY_MARKERS[:2])


def test_legends_are_inside_the_figure() -> None:
    """Both legends sit right of the axes and wholly inside the saved figure (the
    predictor legend used to be cut off by the figure's right edge)."""
    fig = error_vs_collision_figure(parse_sweep(SWEEP), summary())
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    axes_box = fig.axes[0].get_window_extent(renderer)
    assert len(fig.legends) == 2
    for legend in fig.legends:
        box = legend.get_window_extent(renderer)
        assert fig.bbox.x0 <= box.x0 and box.x1 <= fig.bbox.x1
        assert fig.bbox.y0 <= box.y0 and box.y1 <= fig.bbox.y1
        assert box.x0 >= axes_box.x1  # right of the plot, not over the points


def test_plot_is_written(tmp_path: Path) -> None:
    path = tmp_path / "forecast_error_vs_collision.png"
    plot_error_vs_collision(parse_sweep(SWEEP), summary(), path)
    with Image.open(path) as im:
        assert im.size == (640, 460)
