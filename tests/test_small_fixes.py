"""Small silent failures, each refused or reported in one line naming the file and key:
duplicate YAML keys, YAML syntax and encoding errors, samples outside the walls, a pinned
episode running past its recording, an unreachable fixed goal, paths inside config files,
mirrored paired comparisons, and the env's argument checks."""

from __future__ import annotations

import logging
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml
from conftest import build_standing_person
from typer.testing import CliRunner

from agents.experiments.sweep import SweepError, load_sweep, parse_sweep
from agents.experiments.sweep.paired import holm, mcnemar_exact, paired_comparisons
from agents.planners.mpc.planner import PredictiveMPC
from envs.episode_checks import ResetNeeded
from envs.spec import SpecError, load_spec, run_spec
from envs.warehouse_nav import WarehouseNavEnv
from thor_sim.cli.main import app
from thor_sim.cli.policy import parse_env_overrides
from thor_sim.data.errors import DataError
from thor_sim.data.loaders import load_recordings
from thor_sim.data.model import Recording
from thor_sim.world.layout import Layout, Obstacle, default_layout
from thor_sim.world.layout_io import load_layout
from thor_sim.world.occupancy import warn_obstacle_overlap
from thor_sim.yaml_io import YamlError, parse_yaml

REPO = Path(__file__).resolve().parents[1]
EXAMPLES = REPO / "examples" / "episodes"
runner = CliRunner()


# --------------------------------------------------------------------------- YAML
def test_duplicate_key_refused_in_a_sweep(tmp_path: Path) -> None:
    path = tmp_path / "sweep.yaml"
    path.write_text("predictors: [none]\npolicies: [goal-seeker]\nn_episodes: 2\nn_episodes: 3\n")
    with pytest.raises(SweepError) as info:
        load_sweep(path)  # ran 3 episodes before
    assert str(info.value) == (
        f"{path}: invalid YAML: duplicate key 'n_episodes' at line 4 (first at line 3; YAML "
        "would keep only the last one)"
    )


def test_duplicate_key_refused_in_a_map_yaml(tmp_path: Path) -> None:
    (tmp_path / "m.pgm").write_bytes(b"P5\n6 4\n255\n" + bytes([254]) * 24)
    path = tmp_path / "map.yaml"
    path.write_text("image: m.pgm\nresolution: 0.5\norigin: [0, 0, 0]\nresolution: 30\n")
    with pytest.raises(DataError) as info:
        load_layout(path)  # a 180 m room before
    assert str(info.value) == (
        f"{path}: cannot parse layout: duplicate key 'resolution' at line 4 (first at line 2; "
        "YAML would keep only the last one)"
    )


def test_duplicate_key_refused_in_nested_layout_and_json(tmp_path: Path) -> None:
    path = tmp_path / "lab.yaml"
    path.write_text(
        "walls: [0, 0, 10, 10]\nobstacles:\n"
        "  - {name: a, kind: shelf, polygon: [[1, 1], [2, 1], [2, 2]], kind: table}\n"
    )
    with pytest.raises(DataError, match="duplicate key 'kind' at line 3 \\(first at line 3;"):
        load_layout(path)
    path = tmp_path / "lab.json"
    path.write_text('{"walls": [0, 0, 10, 10], "walls": [0, 0, 99, 99]}')
    with pytest.raises(DataError) as info:
        load_layout(path)
    assert str(info.value) == f"{path}: cannot parse layout: duplicate key 'walls'"


def test_duplicate_key_refused_in_an_episode_spec_and_on_the_command_line(tmp_path: Path) -> None:
    text = (EXAMPLES / "scripted_actions.yaml").read_text()
    path = tmp_path / "spec.yaml"
    path.write_text(text + "seed: 4\nseed: 5\n")
    with pytest.raises(SpecError, match=r"not valid YAML: duplicate key 'seed' at line \d+"):
        load_spec(path)
    with pytest.raises(ValueError, match="duplicate key 'progress' at line 1"):
        parse_env_overrides(["reward={progress: 1, progress: 2}"])


def test_merge_keys_may_be_overridden() -> None:
    doc = parse_yaml("base: &b {x: 1, y: 2}\ncell: {<<: *b, x: 3}\n", "f.yaml")
    assert doc == {"base": {"x": 1, "y": 2}, "cell": {"x": 3, "y": 2}}


def test_yaml_syntax_errors_are_one_line(tmp_path: Path) -> None:
    path = tmp_path / "sweep.yaml"
    path.write_text("predictors: [none,\npolicies: [goal-seeker]\nn_episodes: 2\n")
    with pytest.raises(SweepError) as info:
        load_sweep(path)  # seven lines before
    assert str(info.value) == (
        f"{path}: invalid YAML: did not find expected ',' or ']' (while parsing a flow "
        "sequence) at line 3, column 1"
    )
    path.write_text("a: b: c\n")
    with pytest.raises(YamlError) as err:
        parse_yaml(path.read_text(), str(path))
    assert str(err.value) == (
        f"{path}: mapping values are not allowed in this context at line 1, column 5"
    )


def test_non_utf8_yaml_names_the_file(tmp_path: Path) -> None:
    spec = tmp_path / "spec.yaml"
    spec.write_bytes(b"recording: caf\xe9\n")
    with pytest.raises(SpecError) as info:
        load_spec(spec)  # a UnicodeDecodeError without the file name before
    assert str(info.value) == f"{spec}: not a UTF-8 text file (byte 0xe9 at offset 14)"
    layout = tmp_path / "lab.yaml"
    layout.write_bytes(b"walls: [0, 0, 10, 10]\nname: caf\xe9\n")
    with pytest.raises(DataError) as err:
        load_layout(layout)
    assert str(err.value) == (
        f"{layout}: cannot read layout: not a UTF-8 text file (byte 0xe9 at offset 31)"
    )


def test_no_yaml_safe_load_left_in_the_library() -> None:
    offenders = []
    for folder in ("thor_sim", "envs", "agents", "predictors"):
        for path in (REPO / folder).rglob("*.py"):
            text = path.read_text(encoding="utf-8")
            if "yaml.safe_load(" in text or "yaml.load(" in text.replace(
                "yaml.load(text, Loader=UniqueKeyLoader)", ""
            ):
                offenders.append(str(path.relative_to(REPO)))
    assert offenders == []


# --------------------------------------------------------------------------- scenes
def _person(at: tuple[float, float], n: int = 130) -> Recording:
    """One person standing at ``at`` for ``n`` 0.4 s samples (recording ``run``)."""
    return build_standing_person(at, n, name="run")


def test_samples_outside_the_walls_are_warned(caplog: pytest.LogCaptureFixture) -> None:
    layout = Layout("room", (0.0, 0.0, 10.0, 10.0), (), ())
    rec = _person((10.5, 5.0), n=5)  # 0.5 m beyond the east wall: no message before
    with caplog.at_level(logging.WARNING):
        warn_obstacle_overlap([rec], layout)
    assert [r.getMessage() for r in caplog.records] == [
        "5 of 5 logged samples (100.0 %) lie outside the walls of layout 'room'; first: "
        "recording 'run', agent 'Helmet_1' at t = 0 s, (10.5, 5) m"
    ]


def _wall_room() -> Layout:
    """0..10 m square split by a wall from wall to wall at x 4.9..5.1."""
    wall = np.array([[4.9, 0.0], [5.1, 0.0], [5.1, 10.0], [4.9, 10.0]])
    return Layout("split", (0.0, 0.0, 10.0, 10.0), (Obstacle("wall", "wall", wall),), ())


def test_unreachable_fixed_goal_refused_when_the_env_is_built() -> None:
    with pytest.raises(ValueError) as info:
        WarehouseNavEnv(
            scene_layout=_wall_room(),
            scene_recordings=[_person((8.0, 8.0))],
            predictor="none",
            robot_start=(2.0, 5.0, 0.0),
            goal=(8.0, 5.0),
        )
    assert str(info.value) == (
        "goal [8, 5] cannot be reached from robot_start [2, 5] in layout 'split': no path "
        "keeps the robot (robot_radius 0.3 m) clear of the walls and obstacles between them, "
        "so every episode would time out; move robot_start or goal"
    )
    env = WarehouseNavEnv(  # the same side of the wall: fine
        scene_layout=_wall_room(),
        scene_recordings=[_person((8.0, 8.0))],
        predictor="none",
        robot_start=(2.0, 5.0, 0.0),
        goal=(2.0, 8.0),
    )
    env.close()


def test_pinned_episode_past_the_end_of_its_recording(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    # the shipped example pinned 16 s before the end of its 0.4 s recording, 20 s long
    base = yaml.safe_load((EXAMPLES / "scripted_actions.yaml").read_text())
    env = WarehouseNavEnv(predictor="none")
    rec = next(r for r in env.recordings if r.name == base["recording"])
    end = float(rec.times[-1])
    start = round(end - 7.6, 6)
    spec = tmp_path / "late.yaml"
    spec.write_text(yaml.safe_dump({**base, "start_time": start, "time_limit": 16.0}))
    with pytest.raises(SpecError) as info:
        run_spec(load_spec(spec))  # ran 7.6 s and reported a timeout before
    assert str(info.value) == (
        f"{spec}: start_time {start:g} s + time_limit 16 s = {start + 16:g} s runs past the end "
        f"of recording {rec.name!r} ({end:g} s): the episode would stop after 7.6 s and count "
        f"as a timeout; start at most at {end - 16:g} s or shorten time_limit to 7.6 s"
    )
    env = WarehouseNavEnv(predictor="none", time_limit=16.0)
    with caplog.at_level(logging.WARNING, logger="envs.episode_checks"):
        env.reset(seed=0, options={"recording": rec.name, "start_time": start})
    assert [r.getMessage() for r in caplog.records if r.name == "envs.episode_checks"] == [
        str(info.value).removeprefix(f"{spec}: ")
    ]


# --------------------------------------------------------------------------- paths
def _data_dir(tmp_path: Path) -> Path:
    src = REPO / "tests" / "fixtures" / "runs"
    data = tmp_path / "study" / "recordings"
    data.mkdir(parents=True)
    for f in src.iterdir():
        (data / f.name).write_bytes(f.read_bytes())
    return data


def test_sweep_paths_are_relative_to_the_sweep_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    data = _data_dir(tmp_path)
    sweep = tmp_path / "study" / "sweep.yaml"
    sweep.write_text(
        "predictors: [none]\npolicies: [goal-seeker]\nn_episodes: 1\n"
        "env: {data: recordings, layout: auto}\n"
    )
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    path_before = list(sys.path)
    with caplog.at_level(logging.WARNING):
        cfg = load_sweep(sweep)
    assert (cfg.env.data, cfg.env.layout) == (str(data), "auto")
    assert caplog.records == []
    assert sys.path == path_before and str(sweep.parent) not in sys.path
    # the old behaviour: a path that exists only relative to the current directory
    monkeypatch.chdir(tmp_path / "study")
    moved = tmp_path / "other.yaml"
    moved.write_text(sweep.read_text())
    with caplog.at_level(logging.WARNING):
        cfg = load_sweep(moved)
    assert cfg.env.data == "recordings"
    assert [r.getMessage() for r in caplog.records] == [
        f"{moved}: env.data 'recordings' is resolved against the current directory; paths in "
        f"a config file are relative to the file (looked for {tmp_path / 'recordings'}). "
        f"Relying on the current directory is deprecated: write the path relative to "
        f"{tmp_path}, or absolute"
    ]


def test_spec_paths_are_relative_to_the_spec_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    (tmp_path / "maps").mkdir()
    lab = tmp_path / "maps" / "lab.yaml"
    lab.write_text("walls: [-9.5, -4, 9.5, 4]\n")
    base = yaml.safe_load((EXAMPLES / "scripted_actions.yaml").read_text())
    spec = tmp_path / "maps" / "spec.yaml"
    spec.write_text(yaml.safe_dump({**base, "layout": "lab.yaml"}))
    monkeypatch.chdir(REPO)
    assert load_spec(spec).config.layout == str(lab)
    spec.write_text(yaml.safe_dump({**base, "layout": "thor_magni"}))  # a name stays a name
    assert load_spec(spec).config.layout == "thor_magni"


def test_data_errors_are_blamed_on_env_data(tmp_path: Path) -> None:
    bad = tmp_path / "bad.csv"
    bad.write_text("Time,x,y\n0,1,2\n")
    sweep = tmp_path / "sweep.yaml"
    sweep.write_text(
        "predictors: [none]\npolicies: [predictive-mpc]\nn_episodes: 1\nenv: {data: bad.csv}\n"
    )
    result = runner.invoke(app, ["evaluate", str(sweep), "--out", str(tmp_path / "o"), "--check"])
    assert result.exit_code == 2
    # was "policies[0] 'predictive-mpc': bad.csv, ...": the policy read the data first
    # the preflight's progress line may come first; the error is one line, the last
    (error,) = [line for line in result.stderr.splitlines() if line.startswith("error: ")]
    assert result.stderr.strip().endswith(error)
    assert error.startswith(
        f"error: {sweep}: env.data '{bad}': {bad}: cannot tell the format from the header "
        "['Time', 'x', 'y']"
    ), result.stderr


# --------------------------------------------------------------------------- paired
def _rec(pred: str, episode: int, collision: bool) -> dict:
    return {
        "predictor": pred,
        "policy": "goal-seeker",
        "episode": episode,
        "status": "ok",
        "metrics": {"collision": collision},
    }


def test_each_unordered_pair_compared_once_and_holm_over_the_rows_reported() -> None:
    cfg = parse_sweep(
        {
            "predictors": ["none", "cvm", "oracle"],
            "policies": ["goal-seeker"],
            "n_episodes": 6,
            "reference": ["none", "cvm"],
        }
    )
    g = "goal-seeker"
    assert cfg.comparison_pairs() == [
        (("cvm", g, ""), ("none", g, "")),  # kept; its mirror none-vs-cvm is dropped
        (("oracle", g, ""), ("none", g, "")),
        (("oracle", g, ""), ("cvm", g, "")),
    ]
    collide = {"none": [1, 1, 1, 1, 0, 0], "cvm": [1, 0, 0, 0, 0, 0], "oracle": [0] * 6}
    records = [_rec(p, i, bool(v)) for p, row in collide.items() for i, v in enumerate(row)]
    out = paired_comparisons(cfg, records, metrics=("collision",))
    assert [(c.cell[0], c.reference[0]) for c in out] == [
        ("cvm", "none"),
        ("oracle", "none"),
        ("oracle", "cvm"),
    ]
    # discordant pairs (n01, n10): cvm vs none (0, 3), oracle vs none (0, 4), oracle vs cvm (0, 1)
    p = [mcnemar_exact(0, 3), mcnemar_exact(0, 4), mcnemar_exact(0, 1)]
    assert [c.p_value for c in out] == p
    assert [c.p_holm for c in out] == holm(p)  # a family of 3, not 4
    assert [c.p_holm for c in out] == [0.5, 0.375, 1.0]  # 2 x 0.25, 3 x 0.125, 1


# --------------------------------------------------------------------------- messages
def test_huge_value_gives_a_short_error_line(tmp_path: Path) -> None:
    lines = (REPO / "tests" / "fixtures" / "act_tiny.csv").read_text().splitlines()
    column = lines[0].split(",").index("ag_id")
    row = lines[2].split(",")
    row[column] = "H" * 5_000_000
    lines[2] = ",".join(row)
    bad = tmp_path / "big.csv"
    bad.write_text("\n".join(lines) + "\n")
    result = runner.invoke(app, ["data", "recordings", str(bad)])
    assert result.exit_code == 2
    assert result.stderr.count("\n") == 1 and len(result.stderr) < 500, len(result.stderr)
    assert "(5000003 characters)" in result.stderr and str(bad) in result.stderr


def test_far_metre_data_is_not_called_millimetres(tmp_path: Path) -> None:
    # a walker 1 km from the origin, in metres (the message said "looks like millimetres")
    rows = ["Time,frame_id,x,y,z,ag_id,data_label"]
    rows += [
        f"{0.4 * k:.1f},{40 * k},{1000 + 0.4 * k:.1f},2.0,1.7,Helmet_1,Visitors-Alone"
        for k in range(12)
    ]
    path = tmp_path / "THOR-Magni_120522_SC3A_R1.csv"
    path.write_text("\n".join(rows) + "\n")
    with pytest.raises(DataError) as info:
        load_recordings(path)
    assert str(info.value) == (
        f"{path}, line 2, column 'x': coordinate 1000 is beyond ±100 m: positions must be "
        "metres with |x|, |y| <= 100 (a file in millimetres: divide x, y, z by 1000; a larger "
        "site: move its origin into the recorded area)"
    )


def test_mpc_seed_error_names_seed() -> None:
    with pytest.raises(ValueError) as info:
        PredictiveMPC(layout=default_layout(), seed=-1)
    assert str(info.value) == "PredictiveMPC.seed must be an integer >= 0, got -1"


def test_env_arguments_give_clear_errors() -> None:
    env = gym.make("ThorSim/WarehouseNav-v1", predictor="none").unwrapped
    with pytest.raises(ResetNeeded) as info:
        env.step(np.zeros(2))  # AttributeError (exit 70) before
    assert isinstance(info.value, ValueError)  # a user error
    assert str(info.value) == "step() called before reset(): call reset() first"
    with pytest.raises(ValueError) as err:
        env.reset(seed=0, options=["recording", "x"])
    assert str(err.value) == (
        "reset(options=...) must be a mapping with keys among ['goal', 'recording', "
        "'robot_start', 'start_time'] (or None), got list ['recording', 'x']"
    )
    env.reset(seed=0)
    with pytest.raises(ValueError) as err:
        env.step({"speed": 1.0, "turn": 0.0})  # a raw TypeError before
    assert str(err.value) == (
        "action must be two numbers (an array of shape (2,)), got dict {'speed': 1.0, 'turn': 0.0}"
    )
    env.close()


def test_documented_limits_are_the_module_values() -> None:
    from thor_sim import limits

    doc = (REPO / "docs" / "formats-maps.md").read_text().replace(",", "")
    for name in (
        "MAX_MAP_PIXELS",
        "MIN_MAP_RESOLUTION",
        "MAX_LAYOUT_SIDE",
        "MAX_LAYOUT_AREA",
        "MAX_OBSTACLES",
        "MAX_POLYGON_VERTICES",
        "MAX_STATIONS",
    ):
        value = getattr(limits, name)
        text = str(value) if isinstance(value, int) else f"{value:g}"
        assert f"| `{name}` | {text} |" in doc, name
