"""The demo sweep: predictors x {goal-seeker, predictive-mpc, ppo-cvm}, paired on 100 seeds."""

from __future__ import annotations

import yaml

from agents.experiments.sweep import parse_sweep
from agents.experiments.sweep.preflight import preflight
from thor_sim.cli.demo import demo_sweep_path


def test_demo_sweep_is_mpc_and_the_goal_seeker_sanity_row() -> None:
    raw = yaml.safe_load(demo_sweep_path().read_text())
    assert raw["policies"] == ["goal-seeker", "predictive-mpc", "ppo-cvm"]
    assert raw["predictors"] == ["none", "cvm", "tf-agent-action", "mtl-agent-action", "oracle"]
    assert raw["n_episodes"] == 100 and raw["seed"] == 0
    assert raw["gif"]["policy"] in raw["policies"]
    assert "reference" not in raw  # default: `none` with the same policy


def test_demo_sweep_resolves_before_any_episode() -> None:
    raw = yaml.safe_load(demo_sweep_path().read_text())
    raw["n_episodes"] = 1
    sweep = parse_sweep(raw, source=str(demo_sweep_path()))
    identity = preflight(sweep)  # loads every predictor and policy (predictive-mpc: the lab layout)
    assert identity is not None
    # the shipped policy's model files are part of its records' fingerprint
    (ppo,) = [d for d in identity.descriptions["policy"].values() if d["spec"] == "ppo-cvm"]
    assert set(ppo["files_sha256"]) == {"model.zip", "policy.json"}
