"""Every sweep file under examples/sweeps (the commands of docs/results) parses and names
policies, predictors and references that exist."""

from __future__ import annotations

from pathlib import Path

import pytest

from agents.experiments.sweep.config import load_sweep
from agents.experiments.sweep.preflight import preflight

EXAMPLES = Path(__file__).resolve().parent.parent / "examples" / "sweeps"


@pytest.mark.parametrize("path", sorted(EXAMPLES.glob("*.yaml")), ids=lambda p: p.stem)
def test_example_sweep_passes_the_preflight(path):
    sweep = load_sweep(path)
    assert sweep.n_episodes >= 1
    preflight(sweep)  # resolves every predictor, policy and reference (raises on a bad one)
