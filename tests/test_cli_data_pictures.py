"""`thor-sim data stats --plot` and `thor-sim data render --heatmap`: the values behind
the pictures (hand-computed on the act_tiny fixture and a standing person), the files and
the bad-input errors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from conftest import build_box_room, build_standing_person
from PIL import Image
from typer.testing import CliRunner

from thor_sim.cli.main import app
from thor_sim.data.loaders import load_tracklets
from thor_sim.data.plots import stats_figure
from thor_sim.data.stats import action_speeds, compute_stats
from thor_sim.world.heatmap import occupancy
from thor_sim.world.layout import layout_path

ACT = Path(__file__).parent / "fixtures" / "act_tiny.csv"


def test_action_speeds_are_the_samples_of_compute_stats() -> None:
    tracklets = load_tracklets(ACT)
    speeds = action_speeds(tracklets)
    assert list(speeds) == ["Walk", "WalkBox", "DrawCard"]  # ACTIONS order
    np.testing.assert_allclose(np.sort(speeds["Walk"]), [0.5] * 10 + [1.0] * 9)
    np.testing.assert_allclose(speeds["WalkBox"], [1.0] * 10)
    np.testing.assert_allclose(speeds["DrawCard"], [0.0] * 9, atol=1e-12)
    stats = compute_stats(tracklets)
    for name, samples in speeds.items():
        assert stats["actions"][name]["speed_mean"] == pytest.approx(samples.mean())
        assert stats["actions"][name]["speed_std"] == pytest.approx(samples.std())


def test_stats_figure_panels() -> None:
    fig = stats_figure(load_tracklets(ACT), title="act_tiny.csv")
    speed_ax, class_ax, action_ax = fig.axes
    labels = [t.get_text() for t in speed_ax.get_xticklabels()]
    assert labels == ["Walk\n(n=19)", "WalkBox\n(n=10)", "DrawCard\n(n=9)"]
    means = speed_ax.lines[-1].get_ydata()  # the mean markers
    np.testing.assert_allclose(means, [(9 * 1.0 + 10 * 0.5) / 19, 1.0, 0.0], atol=1e-12)
    assert {t.get_text() for t in class_ax.get_yticklabels()} == {"Carrier-Box", "Visitors-Group"}
    assert [p.get_width() for p in class_ax.patches] == [1, 1]
    widths = {
        t.get_text(): p.get_width()
        for t, p in zip(action_ax.get_yticklabels(), action_ax.patches, strict=True)
    }
    assert widths == {"Walk": 2, "WalkBox": 1, "DrawCard": 1}


def test_cli_stats_plot(tmp_path: Path) -> None:
    out = tmp_path / "stats.png"
    result = CliRunner().invoke(app, ["data", "stats", str(ACT), "--plot", str(out), "--json"])
    assert result.exit_code == 0, result.output
    assert json.loads(result.stdout)["plot"] == str(out)
    with Image.open(out) as im:
        assert im.size == (1300, 800)
    bad = CliRunner().invoke(app, ["data", "stats", str(ACT), "--plot", str(tmp_path / "s.jpg")])
    assert bad.exit_code == 2
    assert bad.stderr.strip() == "error: --plot must end in .png, got 's.jpg'"
    assert not (tmp_path / "s.jpg").exists()


def test_occupancy_counts_person_seconds_per_cell() -> None:
    layout = build_box_room()
    person = build_standing_person((1.1, 2.3), n=11)  # 11 samples, 0.4 s apart
    occ = occupancy(layout, person, cell=0.5)
    assert occ.seconds.shape == (20, 20)
    assert occ.n_samples == 11 and occ.n_outside == 0
    assert occ.seconds[4, 2] == pytest.approx(11 * 0.4)  # row y 2.0..2.5, column x 1.0..1.5
    assert occ.seconds.sum() == pytest.approx(4.4)
    window = occupancy(layout, person, cell=0.5, start=1.0, duration=2.0)  # t = 1.2 … 2.8 s
    assert (window.start, window.end, window.n_samples) == (1.0, 3.0, 5)
    assert window.extent == (0.0, 10.0, 0.0, 10.0)
    outside = build_standing_person((12.0, 2.0))
    assert occupancy(layout, outside).n_outside == 11
    with pytest.raises(ValueError, match="heatmap cell must be > 0 m"):
        occupancy(layout, person, cell=0.0)
    with pytest.raises(ValueError, match="start 9.0 s is outside recording 'still'"):
        occupancy(layout, person, start=9.0)


def test_cli_render_heatmap(tmp_path: Path) -> None:
    out = tmp_path / "heat.png"
    args = ["data", "render", str(ACT), "--layout", str(layout_path()), "--heatmap"]
    result = CliRunner().invoke(app, [*args, "--out", str(out), "--width", "640", "--json"])
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout)
    # act_tiny: two 20-step tracklets of one recording, 0.4 s apart, all inside the layout.
    assert summary["n_samples"] == 40 and summary["n_outside"] == 0
    assert summary["start_s"] == 0.0 and summary["end_s"] == pytest.approx(15.6)
    with Image.open(out) as im:
        assert im.size == tuple(summary["size"]) and im.size[0] == 640
    gif = CliRunner().invoke(app, [*args, "--out", str(tmp_path / "heat.gif")])
    assert gif.exit_code == 2
    assert gif.stderr.strip() == "error: --out of --heatmap must end in .png, got 'heat.gif'"
