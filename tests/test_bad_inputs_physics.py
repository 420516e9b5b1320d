"""Bad-input corpus (issue 9): malformed env configs, episode specs and ``--env``
overrides are refused with exit code 2, a message naming key, value and expected type,
and no traceback."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
import yaml
from typer.testing import CliRunner

from thor_sim.cli.main import app

EXAMPLES = Path(__file__).resolve().parents[1] / "examples" / "episodes"
BASE = yaml.safe_load((EXAMPLES / "scripted_actions.yaml").read_text())
runner = CliRunner()


def assert_refused(args: list[str], message: str) -> str:
    result = runner.invoke(app, args)
    assert result.exit_code == 2, (result.exit_code, result.output)
    assert "Traceback" not in result.output
    assert re.search(message, result.stderr), result.stderr
    return result.stderr


SPEC_CASES = [
    # finding 8: coercion
    (
        {"env": {"terminate_on_collision": "false"}},
        r"terminate_on_collision: expected true or false, got 'false' \(str\)",
    ),
    ({"goal": "12"}, r"goal: expected a list of 2 numbers \[x \(m\), y \(m\)\], got '12' \(str\)"),
    ({"env": {"n_people": True}}, r"n_people: expected an integer, got True \(bool\)"),
    ({"env": {"physics_substeps": 4.0}}, r"physics_substeps: expected an integer, got 4.0"),
    ({"start_time": "138.0"}, r"start_time: expected a number, got '138.0' \(str\)"),
    ({"seed": True}, r"seed: expected an integer, got True \(bool\)"),
    ({"seed": 1.5}, r"seed: expected an integer, got 1.5 \(float\)"),
    ({"robot_start": [4.25, 2.47]}, r"robot_start: expected a list of 3 numbers .*got 2 values"),
    ({"goal": [-6.6, "1.7"]}, r"goal\[1\]: expected a number .*got '1.7' \(str\)"),
    ({"recording": 12}, r"recording: expected a string, got 12 \(int\)"),
    ({"env": {"reward": {"progress": "2"}}}, r"reward.progress: expected a number, got '2'"),
    ({"actions": [[True, 0.0]]}, r"actions\[0\] must be two numbers"),
    # finding 4: dt must be the data's step
    ({"env": {"dt": 0.1}}, r"dt = 0.1 s does not match the step of recording .*\(0.4 s\)"),
    # finding 5: a robot too fast for any sensible number of substeps
    ({"env": {"max_speed": 1000.0}}, r"max_speed = 1000.0 m/s .* needs 1334 physics substeps"),
]


@pytest.mark.parametrize(("change", "message"), SPEC_CASES)
def test_bad_episode_spec(tmp_path: Path, change: dict, message: str) -> None:
    spec = tmp_path / "bad.yaml"
    spec.write_text(yaml.safe_dump({**BASE, **change}))
    stderr = assert_refused(["episode", "run", str(spec), "--json"], message)
    assert str(spec) in stderr


ENV_CASES = [
    ("goal=12", r"--env goal=12: goal: expected a list of 2 numbers"),
    ("terminate_on_collision=maybe", r"expected true or false, got 'maybe' \(str\)"),
    ("n_people=true", r"n_people: expected an integer, got True \(bool\)"),
    ("goal=[1,", r"--env goal=\[1,: VALUE is not a YAML value"),
    ("speed=3", r"unknown env config key 'speed'"),
    ("dt=0.1", r"dt = 0.1 s does not match the step of recording"),
]


@pytest.mark.parametrize(("item", "message"), ENV_CASES)
def test_bad_env_override(item: str, message: str) -> None:
    args = ["policy", "eval", "--policy", "goal-seeker", "--episodes", "1", "--env", item]
    assert_refused(args, message)


def test_fast_robot_is_handled(tmp_path: Path) -> None:
    # 16 m/s with 4 requested substeps: the env raises the substeps to 22 and the robot
    # stays inside the lab (v0 drove through the east wall).
    spec = tmp_path / "fast.yaml"
    spec.write_text(yaml.safe_dump({**BASE, "env": {"max_speed": 16.0, "physics_substeps": 4}}))
    result = runner.invoke(app, ["episode", "run", str(spec), "--json"])
    assert result.exit_code == 0, result.output
