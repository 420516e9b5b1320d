"""Reactive people (``human_model: reactive``) on hand-built scenes, and the human metrics."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from conftest import build_box_room, build_env, build_standing_person

from envs.config import EnvConfig
from envs.warehouse_nav import WarehouseNavEnv
from thor_sim.data.model import Recording
from thor_sim.data.vocab import ACTION_INDEX, ACTIONS
from thor_sim.metrics import EpisodeLog, compute_episode_metrics
from thor_sim.world.layout import Layout, Obstacle
from thor_sim.world.people import LogPeople
from thor_sim.world.social_force import SocialForceParams

DT = 0.4
PERSON_RADIUS = 0.27


def walkers(paths: list[np.ndarray], name: str = "walk") -> Recording:
    """People following ``paths`` (each (T, 2) [m] on the 0.4 s grid), all tracked."""
    n = len(paths[0])
    positions = np.stack(paths).astype(np.float64)
    p = len(paths)
    return Recording(
        name=name,
        scenario="s",
        source="<test>",
        times=np.round(DT * np.arange(n), 10),
        ag_ids=tuple(f"Helmet_{i + 1}" for i in range(p)),
        agent_class=np.zeros(p, dtype=np.int64),
        positions=positions,
        valid=np.ones((p, n), dtype=bool),
        actions=np.full((p, n), ACTION_INDEX["WalkBox"], dtype=np.int64),
    )


def line(start: tuple[float, float], velocity: tuple[float, float], n: int) -> np.ndarray:
    """(n, 2) positions from ``start`` at constant ``velocity`` [m/s]."""
    return np.asarray(start) + np.outer(DT * np.arange(n), velocity)


def head_on_scene() -> Recording:
    """Person 0 walks -x at 1 m/s along y = 5 from x = 9.5 for 8 s, then stands at
    (1.5, 5) (a stopped robot stands at (5, 5) in its way); person 1 walks +x along
    y = 0.8, far from the robot."""
    n = 60
    walk = line((9.5, 5.0), (-1.0, 0.0), 21)
    p0 = np.vstack([walk, np.repeat(walk[-1:], n - 21, axis=0)])
    p1 = line((0.8, 0.8), (0.3, 0.0), n)
    return walkers([p0, p1], "head_on")


def make(rec: Recording, layout: Layout | None = None, **config: Any) -> WarehouseNavEnv:
    return WarehouseNavEnv(
        scene_layout=layout if layout is not None else build_box_room(obstacles=()),
        scene_recordings=[rec],
        **{"predictor": "cvm", "time_limit": 22.0, "start_time": 0.0, **config},
    )


def run(env: WarehouseNavEnv, action: tuple[float, float] = (0.0, 0.0), seed: int = 0):
    """One episode with a constant action; returns (metrics, EpisodeLog, step observations)."""
    obs, _ = env.reset(seed=seed)
    steps = []
    done = False
    while not done:
        obs, _, terminated, truncated, info = env.step(np.asarray(action, dtype=np.float32))
        steps.append(obs)
        done = terminated or truncated
    log = env.episode_log(success=False, timeout=not terminated)
    return info["episode_metrics"], log, steps


STOPPED_ROBOT = {"robot_start": (5.0, 5.0, 0.0), "goal": (9.5, 9.5)}


def test_head_on_person_goes_around_a_stopped_robot_and_returns_to_the_log() -> None:
    replay_metrics, _, _ = run(make(head_on_scene(), human_model="replay", **STOPPED_ROBOT))
    assert replay_metrics["collision"] is True  # the scene is a collision when replayed

    env = make(head_on_scene(), human_model="reactive", **STOPPED_ROBOT)
    metrics, log, _ = run(env)
    assert metrics["collision"] is False
    assert env.n_contacts == 0
    assert metrics["min_distance_to_human"] > 0.0
    crowd = env._world.people
    logged = env.index.positions
    off = np.hypot(*(crowd.pos[0, :55] - logged[0, :55]).T)
    assert off.max() > 0.3  # really went around
    # Back on the log, bit for bit, well before the end, and standing there.
    assert not crowd.deviating[0]
    back = int(np.flatnonzero(off > 0)[-1]) + 1
    assert back < 50
    np.testing.assert_array_equal(crowd.pos[0, back:55], logged[0, back:55])
    # Rejoining is smooth: no step of the simulated path is faster than 2 m/s.
    steps = np.hypot(*np.diff(crowd.pos[0, :55], axis=0).T) / DT
    assert steps.max() <= SocialForceParams().max_speed + 1e-9
    # The person far from the robot follows the log exactly.
    np.testing.assert_array_equal(crowd.pos[1], logged[1])
    # The episode log holds the simulated positions (what the metrics score against).
    n = log.n_steps
    np.testing.assert_array_equal(log.people_positions[:, 0], crowd.pos[0, :n])
    np.testing.assert_array_equal(log.people_logged_positions[:, 0], logged[0, :n])
    assert metrics["human_deviation"] > 0.0
    assert metrics["max_human_deviation"] == pytest.approx(off[:n].max())
    assert metrics["n_people_disturbed"] == 1


def test_forecast_history_and_observation_use_the_simulated_positions() -> None:
    env = make(head_on_scene(), human_model="reactive", **STOPPED_ROBOT)
    env.reset(seed=0)
    crowd = env._world.people
    for _ in range(16):
        env.step(np.zeros(2, dtype=np.float32))
        g = env.grid_index
        if g >= 8 and crowd.changed[0, g - 3 : g + 1].all():
            break
    else:
        pytest.fail("the person never deviated")
    batch, rows = env.forecast_inputs()
    i = rows.tolist().index(0)
    np.testing.assert_array_equal(batch.positions[i], crowd.pos[0, g - 7 : g + 1])
    np.testing.assert_allclose(
        batch.velocities[i, 1:], np.diff(crowd.pos[0, g - 7 : g + 1], axis=0) / DT, atol=1e-12
    )
    obs = env._observe(None, np.zeros(0, dtype=np.int64))
    # The robot faces +x at its start: the person's robot-frame offset is the world one.
    people = obs["people_position"].reshape(-1, 2)
    expected = crowd.pos[0, g] - env.robot.position
    c, s = np.cos(env.robot.heading), np.sin(env.robot.heading)
    rotated = np.array([expected @ [c, s], expected @ [-s, c]], dtype=np.float32)
    assert np.any(np.all(np.isclose(people, rotated, atol=1e-5), axis=1))


def test_replay_is_unchanged_and_has_zero_deviation() -> None:
    env = build_env(goal=(4.0, -3.0), robot_start=(-4.0, -4.0, 0.0))
    assert env.config.human_model == "replay"
    metrics, log, _ = run(env, action=(1.0, 0.0))
    assert isinstance(env._world.people, LogPeople)
    assert log.people_logged_positions is None
    assert metrics["human_deviation"] == 0.0
    assert metrics["max_human_deviation"] == 0.0
    assert metrics["n_people_disturbed"] == 0
    assert metrics["human_slowdown"] is None


def doorway_layout() -> Layout:
    """Two shelves across the 0..10 room at y 4.4..5.6 leaving a 1.2 m door at x 4.4..5.6."""
    left = np.array([[0.0, 4.4], [4.4, 4.4], [4.4, 5.6], [0.0, 5.6]])
    right = np.array([[5.6, 4.4], [10.0, 4.4], [10.0, 5.6], [5.6, 5.6]])
    return build_box_room(
        obstacles=(Obstacle("left", "shelf", left), Obstacle("right", "shelf", right))
    )


def test_person_in_a_doorway_does_not_pass_through_a_shelf() -> None:
    layout = doorway_layout()
    # Walks +y through the door centre; the robot stands just past the door, off-centre.
    walk = line((5.0, 1.0), (0.0, 1.0), 20)  # to (5, 8.6), then standing there
    rec = walkers([np.vstack([walk, np.repeat(walk[-1:], 20, axis=0)])], "door")
    env = make(rec, layout, human_model="reactive", robot_start=(5.35, 6.3, 0.0))
    metrics, _, _ = run(env)
    crowd = env._world.people
    assert metrics["max_human_deviation"] > 0.05  # the robot made the person deviate
    clearance = layout.clearance(crowd.pos[0, : env.grid_index + 1])
    assert clearance.min() >= PERSON_RADIUS - 1e-9


def test_stopped_person_stays_unless_the_robot_forces_them() -> None:
    # A robot driving past at 1.2 m/s, 1.2 m from the person's centre: they stay put.
    still = build_standing_person((5.0, 5.0), n=40)
    env = make(still, human_model="reactive", robot_start=(1.0, 6.2, 0.0), goal=(9.5, 6.2))
    metrics, _, _ = run(env, action=(1.0, 0.0))
    assert metrics["human_deviation"] == 0.0
    np.testing.assert_array_equal(env._world.people.pos, env.index.positions)
    # A robot driving straight at them: they step aside.
    env = make(still, human_model="reactive", robot_start=(1.0, 5.0, 0.0), goal=(9.5, 5.0))
    metrics, _, _ = run(env, action=(1.0, 0.0))
    assert metrics["max_human_deviation"] > 0.3


def test_reactive_is_deterministic() -> None:
    a = make(head_on_scene(), human_model="reactive", **STOPPED_ROBOT)
    b = make(head_on_scene(), human_model="reactive", **STOPPED_ROBOT)
    ma, la, oa = run(a)
    mb, lb, ob = run(b)
    assert ma == mb
    np.testing.assert_array_equal(la.people_positions, lb.people_positions)
    for x, y in zip(oa, ob, strict=True):
        for k in x:
            np.testing.assert_array_equal(x[k], y[k])
    # A reset replays the episode identically in the same env.
    mc, lc, _ = run(a)
    assert mc == ma
    np.testing.assert_array_equal(lc.people_positions, la.people_positions)


def tiny_log(logged: np.ndarray | None) -> EpisodeLog:
    """T = 3 states, P = 2 people (person 1 invisible at state 2)."""
    sim = np.array(
        [
            [[0.0, 0.0], [5.0, 5.0]],
            [[0.4, 0.3], [5.0, 5.4]],
            [[0.8, 0.0], [np.nan, np.nan]],
        ]
    )
    return EpisodeLog(
        dt=0.4,
        times=np.arange(3) * 0.4,
        robot_positions=np.zeros((3, 2)),
        robot_velocities=np.zeros((3, 2)),
        robot_radius=0.3,
        goal=np.array([9.0, 9.0]),
        goal_radius=0.4,
        people_positions=sim,
        people_velocities=np.zeros((3, 2, 2)),
        people_radius=0.27,
        people_actions=np.array([[0, 1], [0, 1], [0, 1]]),
        people_agent_class=np.zeros(2, dtype=np.int64),
        collisions=(),
        success=False,
        timeout=True,
        people_logged_positions=logged,
    )


def test_human_metrics_hand_computed() -> None:
    logged = np.array(
        [
            [[0.0, 0.0], [5.0, 5.0]],
            [[0.4, 0.0], [5.0, 5.2]],
            [[0.8, 0.0], [np.nan, np.nan]],
        ]
    )
    m = compute_episode_metrics(tiny_log(logged))
    # Deviations: person 0: 0, 0.3, 0; person 1: 0, 0.2 (5 visible samples).
    assert m["human_deviation"] == pytest.approx(0.5 / 5)
    assert m["max_human_deviation"] == pytest.approx(0.3)
    assert m["n_people_disturbed"] == 0  # 0.3 is not more than 0.3
    # Deviating steps: person 0 steps 0→1 (logged 1.0 m/s, simulated 1.25 m/s: no drop) and
    # 1→2 (same); person 1 step 0→1 (logged 0.5 m/s, simulated 1.0 m/s): drops all 0.
    assert m["human_slowdown"] == pytest.approx(0.0)
    by = m["human_deviation_by_action"]
    assert by == {
        ACTIONS[0]: {"n": 3, "deviation": pytest.approx(0.1), "disturbed": 0},
        ACTIONS[1]: {"n": 2, "deviation": pytest.approx(0.1), "disturbed": 0},
    }
    # A slower simulated step: person 0 simulated stays at 0.4 from state 1 to 2.
    slow = tiny_log(logged).people_positions.copy()
    slow[2, 0] = [0.4, 0.3]
    log = tiny_log(logged)
    object.__setattr__(log, "people_positions", slow)
    m = compute_episode_metrics(log, names=["human_slowdown", "n_people_disturbed"])
    # Person 0: step 0→1 drop max(0, 1.0 - 1.25) = 0; step 1→2 logged 1.0, simulated 0:
    # drop 1.0; person 1 step 0→1: 0. Mean over 3 deviating steps.
    assert m["human_slowdown"] == pytest.approx(1.0 / 3)
    assert m["n_people_disturbed"] == 1  # person 0 is 0.5 m off at state 2


def test_human_metrics_without_logged_positions_are_zero() -> None:
    m = compute_episode_metrics(tiny_log(None))
    assert m["human_deviation"] == 0.0
    assert m["max_human_deviation"] == 0.0
    assert m["n_people_disturbed"] == 0
    assert m["human_slowdown"] is None


def test_logged_positions_must_match_visibility() -> None:
    bad = np.zeros((3, 2, 2))
    with pytest.raises(ValueError, match="people_logged_positions must be finite exactly"):
        tiny_log(bad)


@pytest.mark.parametrize(
    ("value", "phrase"),
    [("bogus", "human_model must be one of ['replay', 'reactive']"), (1, "expected a string")],
)
def test_human_model_is_validated(value: Any, phrase: str) -> None:
    with pytest.raises(ValueError, match=None) as err:
        EnvConfig(human_model=value)
    assert phrase in str(err.value)
    with pytest.raises(ValueError) as err:
        EnvConfig.check_override("human_model", value)
    assert phrase in str(err.value)
    assert EnvConfig.check_override("human_model", "reactive") == "reactive"


def record(pred: str, episode: int, variant: str, **metrics: Any) -> dict[str, Any]:
    return {
        "predictor": pred,
        "policy": "goal-seeker",
        "episode": episode,
        "status": "ok",
        "variant": variant,
        "metrics": metrics,
    }


def test_report_pairs_replay_and_reactive_collisions() -> None:
    from agents.experiments.report_people import people_lines, replay_vs_reactive
    from agents.experiments.sweep import parse_sweep
    from agents.experiments.sweep.summary import summarise_records

    cfg = parse_sweep(
        {
            "predictors": ["none"],
            "policies": ["goal-seeker"],
            "n_episodes": 4,
            "variants": {"logged": {}, "react": {"human_model": "reactive"}},
        }
    )
    replay = [(True, 1), (True, 0), (False, 0), (True, 0)]  # (collision, person→robot)
    reactive = [False, True, True, False]
    records = [
        record(
            "none", i, "logged", collision=c, n_collisions_person_into_robot=f, human_deviation=0.0
        )
        for i, (c, f) in enumerate(replay)
    ] + [
        record("none", i, "react", collision=c, human_deviation=0.1 * i)
        for i, c in enumerate(reactive)
    ]
    (row,) = replay_vs_reactive(cfg, records)
    assert row == {
        "predictor": "none",
        "policy": "goal-seeker",
        "replay": "logged",
        "reactive": "react",
        "n_pairs": 4,
        "collisions_replay": 3,
        "collisions_reactive": 2,
        "n01": 1,
        "n10": 2,
        "p_value": 1.0,
        "person_into_robot_replay": 1,
    }
    lines = people_lines(cfg, summarise_records(cfg, records), records)
    assert "## People" in lines
    assert "| none | goal-seeker | 4 | 3 | 2 | 1 / 2 | 1 | 1 |" in lines
    assert "| none | goal-seeker | react | 0.150 [0.000, 0.355] | – |" in "\n".join(lines)
    plain = parse_sweep({"predictors": ["none"], "policies": ["goal-seeker"], "n_episodes": 4})
    assert people_lines(plain, [], []) == []


def test_by_action_carries_human_deviation() -> None:
    from agents.experiments.sweep.by_action import cell_by_label

    m1 = {"human_deviation_by_action": {"Walk": {"n": 3, "deviation": 0.2, "disturbed": 1}}}
    m2 = {"human_deviation_by_action": {"Walk": {"n": 1, "deviation": 0.6, "disturbed": 0}}}
    (walk,) = [r for r in cell_by_label([m1, m2]) if r["label"] == "Walk"]
    assert walk["human_deviation"] == pytest.approx((3 * 0.2 + 0.6) / 4)
    assert walk["n_people_disturbed"] == 1


def test_bad_human_model_in_a_sweep_is_a_user_error(tmp_path) -> None:
    import yaml
    from typer.testing import CliRunner

    from thor_sim.cli.main import app

    sweep = {
        "predictors": ["none"],
        "policies": ["goal-seeker"],
        "n_episodes": 1,
        "gif": False,
        "variants": {"replay": {}, "people": {"human_model": "reactiv"}},
    }
    path = tmp_path / "sweep.yaml"
    path.write_text(yaml.safe_dump(sweep))
    out = tmp_path / "out"
    result = CliRunner().invoke(app, ["evaluate", str(path), "--out", str(out), "--check"])
    assert "Traceback" not in result.output
    assert result.exit_code == 2, result.output
    assert "human_model must be one of ['replay', 'reactive'], got 'reactiv'" in result.output
