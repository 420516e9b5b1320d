"""Scripted episodes: the shipped example specs replay bit-for-bit with pinned metrics."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import pytest
import yaml
from typer.testing import CliRunner

from envs.config import REWARD_TERMS
from thor_sim.cli.main import app

EXAMPLES = Path(__file__).resolve().parents[1] / "examples" / "episodes"
runner = CliRunner()

# Golden values of the shipped examples on the built-in warehouse (regenerate with
# `thor-sim episode run examples/episodes/NAME.yaml --json` after a deliberate change).
GOLDEN: dict[str, dict[str, object]] = {
    "crossing_goal_seeker": {
        "success": True,
        "collision": False,
        "n_collisions_human": 0,
        "n_collisions_static": 0,
        "n_collisions_robot_stationary": 0,
        "time_to_goal": 5.6000000000000005,
        "time_to_first_collision": None,
        "path_length": 6.302270164489833,
        "min_distance_to_human": 0.02052114982176001,
        "mean_min_distance": 0.9159580091156705,
        "intrusion_ratio_intimate": 0.2,
        "intrusion_ratio_personal": 0.6666666666666666,
        "n_near_misses": 1,
        "min_ttc": 0.5453493188833781,
        "mean_speed": 1.0503783607482906,
        "ade": 1.1688841729740034,
        "fde": 2.441661577186572,
        "action_acc": None,
        "action_f1": None,
        "n_forecasts": 15,
    },
    "crossing_predictive_oracle": {
        "success": True,
        "collision": False,
        "n_collisions_human": 0,
        "n_collisions_static": 0,
        "n_collisions_robot_stationary": 0,
        "time_to_goal": 19.6,
        "time_to_first_collision": None,
        "path_length": 16.32000000000023,
        "min_distance_to_human": 0.5900604109619008,
        "mean_min_distance": 1.6169234524171663,
        "intrusion_ratio_intimate": 0.0,
        "intrusion_ratio_personal": 0.32,
        "n_near_misses": 0,
        "min_ttc": 2.4538226872453137,
        "mean_speed": 0.8160000000000003,
        "ade": 0.0,
        "fde": 0.0,
        "action_acc": 1.0,
        "action_f1": 1.0,
        "n_forecasts": 216,
    },
    "scripted_actions": {
        "success": False,
        "collision": False,
        "n_collisions_human": 0,
        "n_collisions_static": 0,
        "n_collisions_robot_stationary": 0,
        "time_to_goal": None,
        "time_to_first_collision": None,
        "path_length": 7.920000000000112,
        "min_distance_to_human": 0.6508554338071391,
        "mean_min_distance": 2.8735547769357996,
        "intrusion_ratio_intimate": 0.0,
        "intrusion_ratio_personal": 0.14285714285714285,
        "n_near_misses": 0,
        "min_ttc": 0.44024500371337727,
        "mean_speed": 0.9428571428571427,
        "ade": 1.0051110696782348,
        "fde": 2.287530204618667,
        "action_acc": None,
        "action_f1": None,
        "n_forecasts": 51,
    },
}


# The return of each shipped example: the undiscounted total reward, the steps taken and,
# per reward term, the sum over the steps of its weighted value (regenerate like GOLDEN,
# from `envs.spec.run_spec` and `info["rewards"]`).
GOLDEN_RETURNS: dict[str, dict[str, object]] = {
    "crossing_goal_seeker": {
        "total_reward": 14.082410602203502,
        "n_steps": 14,
        "weighted": {
            "progress": 6.302270107329918,
            "goal": 10.0,
            "collision": 0.0,
            "discomfort": -1.2198595051264147,
            "predicted_collision": -0.9999999999999999,
        },
    },
    "crossing_predictive_oracle": {
        "total_reward": 14.715246550136385,
        "n_steps": 49,
        "weighted": {
            "progress": 6.321092689128757,
            "goal": 10.0,
            "collision": 0.0,
            "discomfort": -0.9058461389923705,
            "predicted_collision": -0.7,
        },
    },
    "scripted_actions": {
        "total_reward": 6.93058314837098,
        "n_steps": 20,
        "weighted": {
            "progress": 7.907375852342956,
            "goal": 0.0,
            "collision": 0.0,
            "discomfort": -0.1767927039719786,
            "predicted_collision": -0.7999999999999999,
        },
    },
}


def run_json(spec: Path) -> tuple[str, dict]:
    result = runner.invoke(app, ["episode", "run", str(spec), "--json"])
    assert result.exit_code == 0, result.output
    return result.stdout, json.loads(result.stdout)


@pytest.mark.parametrize("name", sorted(GOLDEN))
def test_example_matches_golden(name: str) -> None:
    _, metrics = run_json(EXAMPLES / f"{name}.yaml")
    for key, expected in GOLDEN[name].items():
        got = metrics[key]
        if isinstance(expected, float):
            assert got == pytest.approx(expected, rel=1e-9, abs=1e-12), key
        else:
            assert got == expected, key


def test_examples_all_pinned() -> None:
    assert sorted(p.stem for p in EXAMPLES.glob("*.yaml")) == sorted(GOLDEN)


def run_with_terms(name: str) -> tuple[float, int, dict[str, float]]:
    """The example's return and steps as ``envs.spec.run_spec`` reports them (with the
    policy resolved as ``thor-sim episode run`` does), and the per-term weighted sums of
    the same episode replayed with a step hook."""
    from agents.registry import get_policy
    from envs.rollout import action_list_actor, policy_actor, rollout
    from envs.spec import load_spec, run_spec
    from envs.warehouse_nav import WarehouseNavEnv

    spec = load_spec(EXAMPLES / f"{name}.yaml")

    def policy() -> object:
        if spec.policy is None:
            return None
        return get_policy(spec.policy, env_config=spec.env_config(), **spec.policy_params)

    result = run_spec(spec, policy=policy())
    sums = dict.fromkeys(REWARD_TERMS, 0.0)

    def on_step(step: int, obs: dict, reward: float, end: bool, cut: bool, info: dict) -> None:
        for term, value in info["rewards"]["weighted"].items():
            sums[term] += value

    env = WarehouseNavEnv(config=spec.env_config())
    try:
        obs, _ = env.reset(seed=spec.seed)
        if spec.actions is not None:
            act, n_max = action_list_actor(spec.actions), len(spec.actions)
        else:
            act, n_max = policy_actor(policy()), env.config.max_steps
        hooked = rollout(env, act, max_steps=n_max, on_step=on_step, reset_obs=obs)
    finally:
        env.close()
    assert (hooked.total_reward, hooked.n_steps) == (result.total_reward, result.n_steps)
    return result.total_reward, result.n_steps, sums


@pytest.mark.parametrize("name", sorted(GOLDEN_RETURNS))
def test_example_return_matches_golden(name: str) -> None:
    golden = GOLDEN_RETURNS[name]
    total, n_steps, sums = run_with_terms(name)
    assert n_steps == golden["n_steps"]
    assert total == pytest.approx(golden["total_reward"], rel=1e-9, abs=1e-12)
    assert sums == pytest.approx(golden["weighted"], rel=1e-9, abs=1e-12)
    assert sum(sums.values()) == pytest.approx(total, rel=1e-12)
    assert run_with_terms(name) == (total, n_steps, sums)  # run again: bit-identical


def test_returns_all_pinned() -> None:
    assert sorted(GOLDEN_RETURNS) == sorted(GOLDEN)


def test_same_spec_twice_gives_identical_bytes() -> None:
    spec = EXAMPLES / "scripted_actions.yaml"
    first, metrics = run_json(spec)
    second, _ = run_json(spec)
    assert first == second
    assert all(not isinstance(v, float) or math.isfinite(v) for v in metrics.values())


def test_render_writes_gif(tmp_path: Path) -> None:
    out = tmp_path / "episode.gif"
    result = runner.invoke(
        app, ["episode", "run", str(EXAMPLES / "scripted_actions.yaml"), "--render", str(out)]
    )
    assert result.exit_code == 0, result.output
    assert out.stat().st_size > 1000


BASE = yaml.safe_load((EXAMPLES / "scripted_actions.yaml").read_text())
NO_ACTIONS = {k: v for k, v in BASE.items() if k != "actions"}


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"predictor": "nope"}, "unknown predictor 'nope'"),
        ({"recording": "nope.csv"}, "unknown recording 'nope.csv'"),
        ({"robot_start": [0.0, 1.2, 0.0]}, "in collision with the layout"),
        ({"goal": [0.0, 1.2]}, "inside an obstacle"),
        ({"start_time": 9999.0}, "outside recording"),
        ({"start_time": 138.15}, "off its 0.4 s grid"),
        ({"actions": [[float("nan"), 0.0]]}, r"actions\[0\] must be finite"),
        ({"actions": [[1.0]]}, r"actions\[0\] must be two numbers"),
        ({"policy": "goal-seeker"}, "exactly one of 'policy' and 'actions'"),
        ({"duration": -1}, r"duration \(-1.0 s\) and time_limit \(20.0 s\) disagree"),
        ({"speed": 3}, "unknown field"),
        ({"env": {"robot_model": "tank"}}, "robot_model must be one of"),
    ],
)
def test_bad_specs_get_clear_errors(tmp_path: Path, change: dict, message: str) -> None:
    spec = tmp_path / "bad.yaml"
    spec.write_text(yaml.safe_dump({**BASE, **change}))
    result = runner.invoke(app, ["episode", "run", str(spec), "--json"])
    assert result.exit_code == 2
    assert str(spec) in result.stderr
    assert re.search(message, result.stderr), result.stderr


def test_unknown_policy_and_missing_field(tmp_path: Path) -> None:
    spec = tmp_path / "bad.yaml"
    spec.write_text(yaml.safe_dump({**NO_ACTIONS, "policy": {"name": "nope"}}))
    result = runner.invoke(app, ["episode", "run", str(spec)])
    assert result.exit_code == 2 and "unknown policy 'nope'" in result.stderr
    spec.write_text(yaml.safe_dump({k: v for k, v in BASE.items() if k != "goal"}))
    result = runner.invoke(app, ["episode", "run", str(spec)])
    assert result.exit_code == 2 and "missing required field(s) ['goal']" in result.stderr


def test_start_overlapping_a_person_is_refused(tmp_path: Path) -> None:
    from envs.sources import find_recording, get_recordings

    rec = find_recording(get_recordings(None), BASE["recording"])
    g = int(round(BASE["start_time"] / 0.4))
    row = int(rec.valid[:, g].argmax())
    x, y = rec.positions[row, g]
    spec = tmp_path / "bad.yaml"
    spec.write_text(yaml.safe_dump({**BASE, "robot_start": [float(x), float(y), 0.0]}))
    result = runner.invoke(app, ["episode", "run", str(spec)])
    assert result.exit_code == 2
    assert "overlaps a person" in result.stderr or "in collision" in result.stderr
