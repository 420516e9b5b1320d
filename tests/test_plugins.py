"""Plugins: ``module:Class`` / ``module:function`` predictors and policies from the user's
path and entry points of installed packages, in sweeps (2 workers, Ray), episode specs and
``gymnasium.make``; their source joins the fingerprint; registered metrics reach
``summary.csv`` and ``report.md``; bad plugins are user errors naming the spec."""

from __future__ import annotations

import csv
import json
import shutil
import sys
from pathlib import Path

import gymnasium as gym
import pytest
import yaml
from conftest import room_layout, two_people_recording
from typer.testing import CliRunner

import envs
import thor_sim.plugins as plugins_mod
from agents.episodes import _cached_predictor
from agents.registry import get_policy, is_policy_path
from envs.config import EnvConfig
from predictors.registry import get_predictor
from thor_sim.cli.main import app
from thor_sim.metrics.registry import METRICS, unregister_metric
from thor_sim.plugins import PluginError

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "plugins"
PLUGIN_MODULES = ("lab_predictor", "lab_policy", "bad_plugins")
runner = CliRunner()


@pytest.fixture
def lab(tmp_path, monkeypatch):
    """A copy of examples/plugins as the current directory; afterwards the plugin modules,
    their metrics, sys.path entries and cached predictors are gone again."""
    for name in ("lab_predictor.py", "lab_policy.py", "sweep.yaml"):
        shutil.copy(EXAMPLE / name, tmp_path / name)
    (tmp_path / "bad_plugins.py").write_text(BAD_PLUGINS)
    metrics_before = set(METRICS)
    path_before = list(sys.path)
    monkeypatch.setattr(plugins_mod, "_SEARCH_ROOTS", [])
    monkeypatch.chdir(tmp_path)
    yield tmp_path
    for name in set(METRICS) - metrics_before:
        unregister_metric(name)
    for name in PLUGIN_MODULES:
        sys.modules.pop(name, None)
    sys.path[:] = path_before
    _cached_predictor.cache_clear()


BAD_PLUGINS = '''
import numpy as np


class NoHorizon:
    name = "no-horizon"
    predicts_trajectory = True

    def predict(self, batch):
        raise AssertionError("never called")


class Silent:
    """No predict method."""


def needs_speed(speed):
    return Silent()


NOT_CALLABLE = 3
'''


def evaluate(*args: object):
    return runner.invoke(app, ["evaluate", *map(str, args)])


def test_example_plugins_run_in_a_sweep_with_two_workers(lab):
    out = lab / "out"
    result = evaluate("sweep.yaml", "--out", out, "--workers", 2)
    assert result.exit_code == 0, result.output + result.stderr
    rows = list(csv.DictReader((out / "summary.csv").open()))
    cells = [(r["predictor"], r["policy"], r["n_episodes"], r["n_errors"]) for r in rows]
    assert cells == [
        ("cvm", "goal-seeker", "2", "0"),
        ("cvm", "cautious", "2", "0"),
        ("lab_predictor:DampedVelocity", "goal-seeker", "2", "0"),
        ("lab_predictor:DampedVelocity", "cautious", "2", "0"),
    ]
    # the metric registered by the plugin module reaches every cell, also those whose
    # worker never imported the predictor plugin (cvm / goal-seeker)
    assert all(r["final_goal_distance_n"] == "2" and r["final_goal_distance_mean"] for r in rows)
    records = [json.loads(line) for line in (out / "episodes.jsonl").read_text().splitlines()]
    assert len(records) == 8 and all("final_goal_distance" in r["metrics"] for r in records)
    report = (out / "report.md").read_text()
    assert "## Registered metrics" in report
    assert "| predictor | policy | final_goal_distance |" in report
    # the plugin's forecasts are scored like any predictor's
    assert all(r["ade_mean"] for r in rows)

    # editing the plugin changes its fingerprint: the resumed sweep refuses the records
    source = lab / "lab_predictor.py"
    source.write_text(source.read_text().replace("damping: float = 0.9", "damping: float = 0.8"))
    again = evaluate("sweep.yaml", "--out", out, "--workers", 2)
    assert again.exit_code == 2, again.output
    assert "holds records of another configuration" in again.stderr
    assert "predictor 'lab_predictor:DampedVelocity'" in again.stderr


def test_plugins_in_gym_make_and_episode_specs(lab):
    env = gym.make(
        envs.ENV_ID,
        predictor="lab_predictor:DampedVelocity",
        scene_layout=room_layout(),
        scene_recordings=[two_people_recording()],
        time_limit=2.0,
    )
    obs, _ = env.reset(seed=1)
    assert env.unwrapped.predictor.name == "damped-velocity"
    policy = get_policy("lab_policy:make_cautious", env_config=env.unwrapped.config)
    assert policy.n_people == env.unwrapped.config.n_people
    action, _ = policy.predict(obs, deterministic=True)
    assert action.shape == (2,)
    spec = {
        **yaml.safe_load(
            (Path(__file__).parents[1] / "examples/episodes/crossing_goal_seeker.yaml").read_text()
        ),
        "predictor": "lab_predictor:DampedVelocity",
        "policy": {"name": "lab_policy:make_cautious", "params": {"caution_distance": 3.0}},
        "time_limit": 8.0,
    }
    (lab / "spec.yaml").write_text(yaml.safe_dump(spec))
    result = runner.invoke(app, ["episode", "run", "spec.yaml", "--json"])
    assert result.exit_code == 0, result.output + result.stderr
    metrics = json.loads(result.stdout)
    assert metrics["final_goal_distance"] > 0 and metrics["n_forecasts"] > 0


def test_factory_keywords_and_protocol(lab):
    predictor = get_predictor("lab_predictor:DampedVelocity", damping=0.5)
    assert predictor.damping == 0.5
    assert not is_policy_path("lab_policy:make_cautious")
    policy = get_policy(
        "lab_policy:CautiousSeeker", n_people=3, caution_distance=1.0, turn_gain=1.0
    )
    assert policy.n_people == 3


@pytest.mark.parametrize(
    ("spec", "phrases"),
    [
        ("nosuch_plugin_mod:Thing", ["no module named 'nosuch_plugin_mod'"]),
        ("lab_predictor:Missing", ["module 'lab_predictor'", "has no attribute 'Missing'"]),
        ("bad_plugins:NOT_CALLABLE", ["is a int, expected a class or a factory function"]),
        (
            "bad_plugins:NoHorizon",
            ["does not satisfy the Predictor protocol", "no attribute 'pred_len'"],
        ),
        ("bad_plugins:needs_speed", ["calling bad_plugins:needs_speed with [] failed"]),
    ],
)
def test_bad_predictor_plugins_are_user_errors(lab, spec, phrases):
    data = yaml.safe_load((lab / "sweep.yaml").read_text())
    data["predictors"] = ["cvm", spec]
    (lab / "bad.yaml").write_text(yaml.safe_dump(data))
    result = evaluate("bad.yaml", "--out", lab / "out")
    assert result.exit_code == 2, result.output
    assert f"predictors[1] {spec!r}" in result.stderr
    for phrase in phrases:
        assert phrase in result.stderr, result.stderr
    assert not (lab / "out" / "episodes.jsonl").exists()


@pytest.mark.parametrize(
    ("entry", "phrases"),
    [
        ("bad_plugins:Silent", ["does not satisfy the Policy protocol", "no method predict"]),
        (
            {"name": "lab_policy:make_cautious", "params": {"speed": 1}},
            ["calling lab_policy:make_cautious with ['env_config', 'speed'] failed"],
        ),
        ({"name": "lab_policy:make_cautious", "params": {"caution_distance": -1}}, ["> 0 m"]),
    ],
)
def test_bad_policy_plugins_are_user_errors(lab, entry, phrases):
    data = yaml.safe_load((lab / "sweep.yaml").read_text())
    data["policies"] = ["goal-seeker", entry]
    (lab / "bad.yaml").write_text(yaml.safe_dump(data))
    result = evaluate("bad.yaml", "--out", lab / "out")
    assert result.exit_code == 2, result.output
    assert "policies[1]" in result.stderr
    for phrase in phrases:
        assert phrase in result.stderr, result.stderr


def test_entry_points_of_installed_packages(lab, monkeypatch):
    site = lab / "site"
    dist = site / "lab_plugins-1.2.dist-info"
    dist.mkdir(parents=True)
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: lab-plugins\nVersion: 1.2\n")
    (dist / "entry_points.txt").write_text(
        "[thor_sim.predictors]\ndamped = lab_predictor:DampedVelocity\n\n"
        "[thor_sim.policies]\ncautious = lab_policy:make_cautious\n"
    )
    monkeypatch.syspath_prepend(str(site))
    assert plugins_mod.entry_point_names("predictor") == ["damped"]
    assert get_predictor("damped").name == "damped-velocity"
    policy = get_policy("cautious", env_config=EnvConfig(n_people=2))
    assert policy.n_people == 2
    desc = plugins_mod.plugin_source_sha256("damped", "predictor")
    assert desc["source"] == "lab_predictor:DampedVelocity"
    assert desc["distribution"] == "lab-plugins==1.2"
    with pytest.raises(PluginError, match="no installed package declares it"):
        plugins_mod.load_plugin("dampd", "predictor")
    with pytest.raises(ValueError, match="unknown predictor 'dampd'"):
        get_predictor("dampd")


def test_plugin_fingerprint_follows_the_source(lab):
    first = plugins_mod.plugin_source_sha256("lab_policy:make_cautious", "policy")
    again = plugins_mod.plugin_source_sha256("lab_policy:make_cautious", "policy")
    assert first == again and len(first["sha256"]) == 64
    (lab / "lab_policy.py").write_text((lab / "lab_policy.py").read_text() + "\n# edited\n")
    assert plugins_mod.plugin_source_sha256("lab_policy:make_cautious", "policy") != first


@pytest.mark.slow  # a local Ray start: ~45 s
def test_plugins_in_ray_workers(lab):
    pytest.importorskip("ray")
    data = yaml.safe_load((lab / "sweep.yaml").read_text())
    data.update(predictors=["lab_predictor:DampedVelocity"], n_episodes=1)
    data["policies"] = [data["policies"][1]]
    (lab / "one.yaml").write_text(yaml.safe_dump(data))
    out = lab / "out"
    result = evaluate("one.yaml", "--out", out, "--backend", "ray", "--workers", 1)
    assert result.exit_code == 0, result.output + result.stderr
    (record,) = [json.loads(x) for x in (out / "episodes.jsonl").read_text().splitlines()]
    assert record["status"] == "ok" and "final_goal_distance" in record["metrics"]
