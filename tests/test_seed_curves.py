"""Training curves over seeds: the mean curve on a common step grid, strict reading of
curves.csv, and a legible PNG of two sources × two seeds."""

from __future__ import annotations

import numpy as np
import pytest

from agents.training.curves import write_curves
from agents.training.seed_curves import mean_curve, read_curves, write_seed_curves


def test_mean_curve_interpolates_inside_the_shared_steps():
    a = {"timesteps": np.array([0.0, 10.0, 20.0]), "success": np.array([0.0, 1.0, 1.0])}
    b = {"timesteps": np.array([5.0, 15.0, 30.0]), "success": np.array([0.0, 0.0, 1.0])}
    steps, mean = mean_curve([a, b], "success", points=3)
    assert steps.tolist() == [5.0, 12.5, 20.0]  # from the latest start to the earliest end
    # a: 0.5, 1, 1; b: 0, 0, 1/3 (15 → 30 rises 0 → 1)
    assert mean == pytest.approx([0.25, 0.5, 2 / 3])
    c = {"timesteps": np.array([40.0, 50.0]), "success": np.array([0.0, 1.0])}
    assert mean_curve([a, c], "success") is None  # no steps in common


def test_read_curves_names_the_file_and_row(tmp_path):
    path = tmp_path / "curves.csv"
    path.write_text("timesteps,episode_return,success,collision\n10,1.5,1.0,0.0\n20,x,0,1\n")
    with pytest.raises(ValueError, match=r"curves.csv, row 3: expected 4 numbers"):
        read_curves(path)
    path.write_text("steps,return\n")
    with pytest.raises(ValueError, match="expected the header timesteps,episode_return"):
        read_curves(path)


def test_seed_curves_png(tmp_path):
    rng = np.random.default_rng(0)
    runs: dict[str, dict[int, object]] = {}
    for source in ("none", "cvm"):
        for seed in (1, 2):
            run = tmp_path / source / f"seed-{seed}"
            run.mkdir(parents=True)
            rows = [
                (10 * i, float(rng.normal()), float(rng.random() < 0.5), float(rng.random() < 0.3))
                for i in range(1, 300)
            ]
            write_curves(rows, run)
            runs.setdefault(source, {})[seed] = run / "curves.csv"
    assert read_curves(runs["cvm"][2])[0][0] == 10
    png = write_seed_curves(runs, tmp_path / "curves.png")
    assert png == tmp_path / "curves.png" and png.stat().st_size > 10_000
    missing = write_seed_curves({"none": {9: tmp_path / "nope.csv"}}, tmp_path / "x.png")
    assert missing is None and not (tmp_path / "x.png").exists()
