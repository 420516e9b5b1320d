"""``recording:`` as a name, a glob pattern or a list: episodes are drawn only from the
selected recordings (each of them drawn), one name gives the episodes it always gave,
bad selections are refused in one line, and every episode (env info, sweep record)
names its recording."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import build_box_room, build_standing_person

from envs.config import EnvConfig
from envs.warehouse_nav import WarehouseNavEnv
from thor_sim.data.errors import DataError
from thor_sim.data.model import Recording

NAMES = ("Scenario_5#1", "Scenario_5#2", "Scenario_5#3", "Scenario_5#4", "sc23-a", "sc23-b")
BASE: dict[str, Any] = {"predictor": "none", "time_limit": 8.0, "min_route_length": 4.0}


def scene(names: tuple[str, ...] = NAMES) -> list[Recording]:
    """One standing person per recording (24 s each), at a different spot of the box room."""
    return [
        build_standing_person((1.0 + (i % 8), 1.0 + 0.5 * (i % 5)), n=60, name=name)
        for i, name in enumerate(names)
    ]


def make(recording: Any = None, recordings: list[Recording] | None = None) -> WarehouseNavEnv:
    return WarehouseNavEnv(
        scene_layout=build_box_room(),
        scene_recordings=recordings if recordings is not None else scene(),
        recording=recording,
        **BASE,
    )


def draws(env: WarehouseNavEnv, seeds: range) -> list[tuple[str, float, tuple[float, ...]]]:
    """(recording, start time, robot pose) of the reset with each seed."""
    out = []
    for seed in seeds:
        _, info = env.reset(seed=seed)
        out.append((info["recording"], info["start_time"], info["robot_pose"]))
    return out


def digest(rows: list[tuple[str, float, tuple[float, ...]]]) -> str:
    h = hashlib.sha256()
    for name, t0, pose in rows:
        h.update(name.encode())
        h.update(np.asarray([t0, *pose], dtype=np.float64).tobytes())
    return h.hexdigest()[:16]


@pytest.mark.parametrize(
    ("selection", "expected"),
    [
        (["Scenario_5#2", "sc23-b"], {"Scenario_5#2", "sc23-b"}),
        ("Scenario_5#*", {"Scenario_5#1", "Scenario_5#2", "Scenario_5#3", "Scenario_5#4"}),
        ("sc23-?", {"sc23-a", "sc23-b"}),
        (
            ["sc23-*", "Scenario_5#[34]", "sc23-a"],
            {"sc23-a", "sc23-b", "Scenario_5#3", "Scenario_5#4"},
        ),
    ],
    ids=["list", "pattern", "one-character", "patterns-and-name"],
)
def test_a_selection_draws_exactly_its_recordings(selection: Any, expected: set[str]) -> None:
    env = make(selection)
    assert [r.name for r in env.sampler.candidates] == [n for n in NAMES if n in expected]
    drawn = [name for name, _, _ in draws(env, range(200))]
    assert set(drawn) == expected  # only these, and every one of them
    counts = [drawn.count(n) for n in expected]
    assert min(counts) >= 200 / len(expected) / 2  # uniform: none starved
    assert draws(make(selection), range(20)) == draws(env, range(20))  # deterministic


# Digests of (recording, start, pose) for seeds 0..39 made by the code before selections
# existed (recording None and recording "Scenario_5#3" on this scene).
OLD_ALL = "9e4504ec50e4cbd4"
OLD_ONE = "4f0f88710a084b19"


def test_default_and_one_name_give_the_episodes_they_gave_before() -> None:
    assert digest(draws(make(None), range(40))) == OLD_ALL
    one = draws(make("Scenario_5#3"), range(40))
    assert digest(one) == OLD_ONE
    assert {name for name, _, _ in one} == {"Scenario_5#3"}
    # The same recording selected as a one-entry list or a pattern matching it alone: the
    # same episodes (a selection of one recording draws nothing).
    assert draws(make(["Scenario_5#3"]), range(40)) == one
    assert draws(make("Scenario_5#[3]"), range(40)) == one
    # A pattern matching every recording is the default, bit for bit.
    assert digest(draws(make("*"), range(40))) == OLD_ALL


def test_reset_options_take_a_selection_too() -> None:
    env = make()
    picked = {env.reset(seed=s, options={"recording": "sc23-*"})[1]["recording"] for s in range(60)}
    assert picked == {"sc23-a", "sc23-b"}
    assert env.reset(seed=1, options={"recording": ["sc23-a"]})[1]["recording"] == "sc23-a"
    with pytest.raises(DataError, match=r"^recording: pattern 'x\*' matches no recording"):
        env.reset(seed=0, options={"recording": "x*"})


def test_the_config_holds_a_hashable_tuple_and_a_name_as_it_is() -> None:
    config = EnvConfig(recording=["Scenario_5#1", "sc23-*"])
    assert config.recording == ("Scenario_5#1", "sc23-*")
    assert hash(config) == hash(EnvConfig(recording=("Scenario_5#1", "sc23-*")))
    assert EnvConfig(recording="Scenario_5#1").to_dict()["recording"] == "Scenario_5#1"
    assert json.dumps(config.to_dict()["recording"]) == '["Scenario_5#1", "sc23-*"]'
    assert EnvConfig.check_override("recording", ["a", "b"]) == ("a", "b")


@pytest.mark.parametrize(
    ("selection", "message"),
    [
        (
            12,
            r"^recording: expected a string, got 12 \(int\): a recording name, a pattern or a list of them$",
        ),
        (
            ["a", 3],
            r"^recording\[1\]: expected a string, got 3 \(int\): a recording name or pattern$",
        ),
        (
            [],
            r"^recording: expected a recording name, a pattern or a non-empty list of them, got an empty list",
        ),
        (["a", "b", "a"], r"^recording: 'a' is listed twice in \['a', 'b', 'a'\]$"),
        ("", r"^recording: expected a recording name or pattern, got ''$"),
        ({"name": "a"}, r"^recording: expected a string, got \{'name': 'a'\} \(dict\)"),
    ],
)
def test_bad_types_are_refused_in_one_line(selection: Any, message: str) -> None:
    with pytest.raises(ValueError, match=message) as caught:
        EnvConfig(recording=selection)
    assert "\n" not in str(caught.value)


AVAILABLE = "available: ['Scenario_5#1', 'Scenario_5#2', 'Scenario_5#3', 'Scenario_5#4', 'sc23-a', 'sc23-b']"


@pytest.mark.parametrize(
    ("selection", "message"),
    [
        ("Scenario_5#9", f"recording: unknown recording 'Scenario_5#9'; {AVAILABLE}"),
        ("sc24-*", f"recording: pattern 'sc24-*' matches no recording; {AVAILABLE}"),
        (
            ["sc23-a", "Scenario_6#*"],
            f"recording[1]: pattern 'Scenario_6#*' matches no recording; {AVAILABLE}",
        ),
        (["sc23-a", "sc23-c"], f"recording[1]: unknown recording 'sc23-c'; {AVAILABLE}"),
        (
            "sc23-a,sc23-b",
            f"recording: unknown recording 'sc23-a,sc23-b' (a list is written [a, b]); {AVAILABLE}",
        ),
        ("SC23-*", f"recording: pattern 'SC23-*' matches no recording; {AVAILABLE}"),  # case counts
    ],
)
def test_names_not_present_are_refused_naming_the_available_ones(
    selection: Any, message: str
) -> None:
    with pytest.raises(DataError) as caught:
        make(selection)
    assert str(caught.value) == message


def test_a_long_list_of_available_recordings_is_cut() -> None:
    names = tuple(f"run_{i:02d}" for i in range(25))
    with pytest.raises(DataError) as caught:
        make("nope", scene(names))
    shown = [f"run_{i:02d}" for i in range(20)] + ["..."]
    assert (
        str(caught.value) == f"recording: unknown recording 'nope'; available: {shown} (25 in all)"
    )


def test_episode_metrics_name_the_recording_and_summaries_skip_it() -> None:
    from thor_sim.metrics import aggregate
    from thor_sim.metrics.registry import register_metric

    env = make(["sc23-b"])
    env.reset(seed=3)
    done, info = False, {}
    while not done:
        _, _, terminated, truncated, info = env.step(np.zeros(2, dtype=np.float32))
        done = terminated or truncated
    metrics = info["episode_metrics"]
    assert metrics["recording"] == "sc23-b"
    summary = aggregate([metrics, {**metrics, "recording": "sc23-a"}])
    assert "recording" not in summary and summary["success"]["n"] == 2
    with pytest.raises(ValueError, match="metric name 'recording' is taken by an episode label"):
        register_metric("recording")(lambda log: 0.0)


def test_cli_env_override_takes_a_yaml_list() -> None:
    from thor_sim.cli.policy import parse_env_overrides

    got = parse_env_overrides(["recording=[Scenario_5#1, 'sc23-*']"])
    assert got == {"recording": ("Scenario_5#1", "sc23-*")}
    assert parse_env_overrides(["recording=Scenario_5#4"]) == {"recording": "Scenario_5#4"}
    with pytest.raises(ValueError, match=r"^--env recording=\[\]: recording: expected a recording"):
        parse_env_overrides(["recording=[]"])


def _write_runs(root: Path) -> None:
    """Four 30 s runs (run_1.csv .. run_4.csv, format D) of three walkers in a 10 m x 6 m room."""
    root.mkdir(parents=True)
    for r in range(1, 5):
        rows = []
        for p in range(3):
            for k in range(75):
                t = 0.4 * k
                phase = (0.9 * t + 2.0 * p + r) % 16.0
                x = -4.0 + (phase if phase < 8 else 16 - phase)
                rows.append(f"{t:.6g},p{p},{x:.6g},{-2.0 + 1.8 * p:.6g}")
        (root / f"run_{r}.csv").write_text("time,id,x,y\n" + "\n".join(rows) + "\n", "utf-8")


def test_a_sweep_on_two_runs_records_only_those_runs(tmp_path: Path) -> None:
    from agents.experiments.sweep.config import load_sweep
    from agents.experiments.sweep.run import run_sweep

    _write_runs(tmp_path / "runs")
    sweep_file = tmp_path / "sweep.yaml"
    sweep_file.write_text(
        "predictors: [cvm]\npolicies: [goal-seeker]\nn_episodes: 10\ngif: false\nhtml: false\n"
        "env: {data: runs, layout: auto, time_limit: 6.0, min_route_length: 3.0,\n"
        "      recording: [run_2.csv, run_4.csv]}\n"
        "variants: {two: {}, three: {recording: 'run_3*'}}\n",
        encoding="utf-8",
    )
    sweep = load_sweep(sweep_file)
    assert sweep.env.recording == ("run_2.csv", "run_4.csv")
    result = run_sweep(sweep, tmp_path / "out", progress=False)
    lines = (tmp_path / "out" / "episodes.jsonl").read_text(encoding="utf-8").splitlines()
    records = [json.loads(line) for line in lines]
    assert len(records) == 20 and {r["status"] for r in records} == {"ok"}
    drawn = {
        v: {r["metrics"]["recording"] for r in records if r["variant"] == v}
        for v in ("two", "three")
    }
    assert drawn == {"two": {"run_2.csv", "run_4.csv"}, "three": {"run_3.csv"}}
    assert all("recording" not in row["metrics"] for row in result.summary)
    assert [row["n_episodes"] for row in result.summary] == [10, 10]
    again = run_sweep(load_sweep(sweep_file), tmp_path / "out", progress=False)  # resumes
    assert (again.n_run, again.n_skipped) == (0, 20)


def test_a_sweep_naming_a_missing_run_is_refused(tmp_path: Path) -> None:
    from agents.experiments.sweep.cells import SweepError
    from agents.experiments.sweep.config import load_sweep
    from agents.experiments.sweep.run import check_sweep

    _write_runs(tmp_path / "runs")
    sweep_file = tmp_path / "sweep.yaml"
    sweep_file.write_text(
        "predictors: [cvm]\npolicies: [goal-seeker]\nn_episodes: 2\ngif: false\nhtml: false\n"
        "env: {data: runs, layout: auto, recording: [run_2.csv, 'run_9*']}\n",
        encoding="utf-8",
    )
    with pytest.raises((SweepError, DataError)) as caught:
        check_sweep(load_sweep(sweep_file))
    text = str(caught.value)
    assert "\n" not in text
    assert "recording[1]: pattern 'run_9*' matches no recording; available: ['run_1.csv'" in text


def test_a_variant_naming_a_missing_run_is_refused(tmp_path: Path) -> None:
    from agents.experiments.sweep.cells import SweepError
    from agents.experiments.sweep.config import load_sweep
    from agents.experiments.sweep.run import check_sweep

    _write_runs(tmp_path / "runs")
    sweep_file = tmp_path / "sweep.yaml"
    sweep_file.write_text(
        "predictors: [cvm]\npolicies: [goal-seeker]\nn_episodes: 2\ngif: false\nhtml: false\n"
        "env: {data: runs, layout: auto}\nvariants: {all: {}, nine: {recording: run_9.csv}}\n",
        encoding="utf-8",
    )
    with pytest.raises(SweepError) as caught:
        check_sweep(load_sweep(sweep_file))
    assert str(caught.value) == (
        f"{sweep_file}: variants.nine: recording: unknown recording 'run_9.csv'; available: "
        "['run_1.csv', 'run_2.csv', 'run_3.csv', 'run_4.csv']"
    )


def test_an_episode_spec_takes_a_pattern_selecting_one_recording(tmp_path: Path) -> None:
    from envs.spec import SpecError, parse_spec, run_spec

    _write_runs(tmp_path / "runs")
    raw = {
        "data": str(tmp_path / "runs"),
        "layout": "auto",
        "recording": "run_3*",
        "start_time": 4.0,
        "time_limit": 4.0,
        "robot_start": [-4.0, 0.0, 0.0],
        "goal": [4.0, 0.0],
        "predictor": "none",
        "actions": [[0.0, 0.0]] * 3,
    }
    result = run_spec(parse_spec(raw, "spec.yaml"))
    assert result.metrics["recording"] == "run_3.csv"
    with pytest.raises(SpecError) as caught:
        run_spec(parse_spec({**raw, "recording": "run_*"}, "spec.yaml"))
    assert str(caught.value) == (
        "spec.yaml: recording: an episode spec pins one recording; 'run_*' selects 4: "
        "['run_1.csv', 'run_2.csv', 'run_3.csv', 'run_4.csv']"
    )


def test_replaying_a_record_written_before_the_label_is_no_difference() -> None:
    from agents.experiments.episode_trace import metric_differences

    now = {"success": True, "recording": "run_2.csv"}
    assert metric_differences(now, {"metrics": {"success": True}}) == []
    assert metric_differences(now, {"metrics": {"success": True, "recording": "run_4.csv"}}) == [
        "recording: 'run_4.csv' → 'run_2.csv'"
    ]
    assert metric_differences(now, {"metrics": {"success": False}}) == ["success: False → True"]


def test_gym_make_takes_a_list_of_built_in_recordings() -> None:
    import gymnasium as gym

    import envs  # noqa: F401 - registers the env
    from envs.sources import get_recordings

    first, second = (r.name for r in get_recordings(None)[:2])
    env = gym.make("ThorSim/WarehouseNav-v1", predictor="none", recording=[second, first])
    try:
        drawn = {env.reset(seed=s)[1]["recording"] for s in range(40)}
    finally:
        env.close()
    assert drawn == {first, second}
