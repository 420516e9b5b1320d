"""Metric registry, compute_episode_metrics output contract and aggregate()."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from thor_sim.data.vocab import ACTIONS
from thor_sim.metrics import (
    METRICS,
    CollisionEvent,
    EpisodeLog,
    ForecastLog,
    aggregate,
    compute_episode_metrics,
    register_metric,
    unregister_metric,
)

REQUIRED = {
    "ade",
    "fde",
    "action_acc",
    "action_f1",
    "n_forecasts",
    "n_forecasts_total",
    "prediction_by_agent_class",
    "prediction_by_action",
    "success",
    "collision",
    "n_collisions_human",
    "n_collisions_static",
    "time_to_first_collision",
    "timeout",
    "time_to_goal",
    "path_length",
    "path_efficiency",
    "min_distance_to_human",
    "mean_min_distance",
    "intrusion_ratio_intimate",
    "intrusion_ratio_personal",
    "n_near_misses",
    "min_ttc",
    "mean_speed",
    "jerk",
    "min_distance_by_action",
    "min_distance_by_agent_class",
    "n_collisions_robot_stationary",
}


def random_log(seed: int, *, n_steps: int = 30, n_people: int = 4, n_forecasts: int = 60):
    """A random but valid episode (people partly invisible, collisions, forecasts)."""
    rng = np.random.default_rng(seed)
    people = rng.uniform(-3, 3, (n_steps, n_people, 2))
    people[rng.random((n_steps, n_people)) < 0.2] = np.nan
    horizon = 12
    return EpisodeLog(
        dt=0.4,
        times=0.4 * np.arange(n_steps),
        robot_positions=np.cumsum(rng.normal(0, 0.1, (n_steps, 2)), axis=0),
        robot_velocities=rng.normal(0, 0.5, (n_steps, 2)),
        robot_radius=0.3,
        goal=np.array([8.0, 0.0]),
        goal_radius=0.5,
        people_positions=people,
        people_velocities=np.where(np.isnan(people), np.nan, rng.normal(0, 1, people.shape)),
        people_radius=0.25,
        people_actions=rng.integers(-1, len(ACTIONS), (n_steps, n_people)),
        people_agent_class=rng.integers(0, 7, n_people),
        collisions=(
            CollisionEvent(3, 1.1, "human", 1, 0.0),
            CollisionEvent(5, 1.9, "static", -1, 0.3),
        ),
        success=False,
        timeout=True,
        forecasts=ForecastLog(
            step=rng.integers(0, n_steps, n_forecasts),
            person=rng.integers(0, n_people, n_forecasts),
            positions=rng.uniform(-3, 3, (n_forecasts, horizon, 2)),
            action_probs=rng.dirichlet(np.ones(len(ACTIONS)), (n_forecasts, horizon)),
        ),
    )


@pytest.fixture
def scratch_metric():
    """Names registered by a test, unregistered afterwards."""
    names: list[str] = []
    yield names
    for name in names:
        if name in METRICS:
            unregister_metric(name)


def test_all_required_metrics_are_registered_and_json_safe() -> None:
    result = compute_episode_metrics(random_log(0))
    assert set(result) >= REQUIRED
    assert list(result) == list(METRICS)
    text = json.dumps(result, allow_nan=False, sort_keys=True)
    assert json.loads(text) == result
    for name, value in result.items():
        assert value is None or isinstance(value, bool | int | float | dict), name
    assert isinstance(result["n_near_misses"], int)
    assert isinstance(result["collision"], bool)
    assert result["n_collisions_robot_stationary"] == 1


def test_single_state_episode_without_people_or_forecasts() -> None:
    empty = ForecastLog(
        step=np.zeros(0, int),
        person=np.zeros(0, int),
        positions=np.zeros((0, 12, 2)),
        action_probs=np.zeros((0, 12, len(ACTIONS))),
    )
    log = EpisodeLog(
        dt=0.4,
        times=[0.0],
        robot_positions=[[0.0, 0.0]],
        robot_velocities=[[0.0, 0.0]],
        robot_radius=0.3,
        goal=[1.0, 1.0],
        goal_radius=0.2,
        people_positions=np.zeros((1, 0, 2)),
        people_velocities=np.zeros((1, 0, 2)),
        people_radius=0.25,
        people_actions=np.zeros((1, 0), int),
        people_agent_class=np.zeros(0, int),
        collisions=(),
        success=False,
        timeout=False,
        forecasts=empty,
    )
    result = compute_episode_metrics(log)
    assert {k: v for k, v in result.items() if v is not None} == {
        "success": False,
        "timeout": False,
        "path_length": 0.0,
        "mean_speed": 0.0,
        "n_forecasts_total": 0,
        "n_forecasts": 0,
        "prediction_by_agent_class": {},
        "prediction_by_action": {},
        "collision": False,
        "n_collisions_human": 0,
        "n_collisions_static": 0,
        "n_collisions_robot_stationary": 0,
        "intrusion_ratio_intimate": 0.0,
        "intrusion_ratio_personal": 0.0,
        "n_near_misses": 0,
        "min_distance_by_action": {},
        "min_distance_by_agent_class": {},
        "collisions_by_action": {},
        "near_misses_by_action": {},
        "n_collisions_robot_into_person": 0,
        "n_collisions_person_into_robot": 0,
        "n_collisions_unattributed": 0,
        "avoidable_collision": False,
        "n_people_present": 0,
        "empty_episode": True,
        "human_deviation": 0.0,
        "max_human_deviation": 0.0,
        "n_people_disturbed": 0,
        "human_deviation_by_action": {},
    }


def test_deterministic_and_per_log() -> None:
    first = json.dumps(compute_episode_metrics(random_log(1)), sort_keys=True)
    again = json.dumps(compute_episode_metrics(random_log(1)), sort_keys=True)
    other = json.dumps(compute_episode_metrics(random_log(2)), sort_keys=True)
    assert first == again
    assert first != other


def test_register_custom_metric_with_parameters(scratch_metric) -> None:
    @register_metric("steps_recorded")
    def steps_recorded(log: EpisodeLog) -> int:
        return log.n_steps

    @register_metric("stationary_threshold_echo")
    def echo(log: EpisodeLog, *, stationary_speed: float = 0.05, other: float = 2.0) -> float:
        return stationary_speed * other

    scratch_metric += ["steps_recorded", "stationary_threshold_echo"]
    log = random_log(0)
    result = compute_episode_metrics(log, stationary_speed=0.25)
    assert result["steps_recorded"] == 30
    assert result["stationary_threshold_echo"] == 0.5
    assert METRICS["stationary_threshold_echo"](log) == 0.1
    assert compute_episode_metrics(log, names=["steps_recorded", "ade"]).keys() == {
        "steps_recorded",
        "ade",
    }
    with pytest.raises(ValueError, match="already registered"):
        register_metric("steps_recorded")
    register_metric("steps_recorded", overwrite=True)(lambda log: -1)
    assert compute_episode_metrics(log, names=["steps_recorded"]) == {"steps_recorded": -1}


def test_metric_values_are_sanitised(scratch_metric) -> None:
    register_metric("nan_value")(lambda log: np.float64("nan"))
    register_metric("numpy_breakdown")(lambda log: {"a": np.int64(3), "b": {"c": np.inf}})
    register_metric("bad_value")(lambda log: "text")
    scratch_metric += ["nan_value", "numpy_breakdown", "bad_value"]
    log = random_log(0)
    assert compute_episode_metrics(log, names=["nan_value", "numpy_breakdown"]) == {
        "nan_value": None,
        "numpy_breakdown": {"a": 3, "b": {"c": None}},
    }
    with pytest.raises(ValueError, match="'bad_value' returned str"):
        compute_episode_metrics(log, names=["bad_value"])


def test_registry_errors() -> None:
    with pytest.raises(ValueError, match="non-empty string"):
        register_metric("")
    with pytest.raises(ValueError, match="exactly one log argument"):
        register_metric("two_args")(lambda log, other: 0)
    with pytest.raises(ValueError, match="exactly one log argument"):
        register_metric("no_args")(lambda: 0)
    assert "two_args" not in METRICS
    with pytest.raises(ValueError, match="is not registered"):
        unregister_metric("never_registered")
    with pytest.raises(TypeError):
        METRICS["x"] = lambda log: 0  # type: ignore[index]


def test_compute_errors() -> None:
    log = random_log(0)
    with pytest.raises(ValueError, match="unknown metrics"):
        compute_episode_metrics(log, names=["ade", "nope"])
    with pytest.raises(ValueError, match="stationary_speed"):
        compute_episode_metrics(log, stationary_speed=-1.0)
    with pytest.raises(ValueError, match="near_miss_distance"):
        compute_episode_metrics(log, near_miss_distance=0.0)
    with pytest.raises(ValueError, match="needs an EpisodeLog"):
        compute_episode_metrics({"dt": 0.4})  # type: ignore[arg-type]


# ---------------------------------------------------------------- aggregate
T_975_DF3 = 3.182446305284263  # Student-t 97.5 % quantile, 3 degrees of freedom
Z_975 = 1.959963984540054  # standard normal 97.5 % quantile


def test_aggregate_continuous_t_interval() -> None:
    dicts = [{"ade": 1.0}, {"ade": 2.0}, {"ade": None}, {"ade": 3.0}, {"ade": 4.0}, {}]
    half = T_975_DF3 * math.sqrt(5.0 / 3.0) / 2.0  # sample std sqrt(5/3), sqrt(n) = 2
    result = aggregate(dicts)["ade"]
    assert result["n"] == 4
    assert result["mean"] == pytest.approx(2.5)
    assert result["ci_low"] == pytest.approx(2.5 - half)
    assert result["ci_high"] == pytest.approx(2.5 + half)


def test_aggregate_boolean_wilson_interval() -> None:
    # 3 of 4: Wilson 95 % interval (0.300642, 0.954413); 0 of 5: (0, 0.434482).
    result = aggregate([{"success": s, "collision": False} for s in (True, True, False, True)])
    assert result["success"]["mean"] == 0.75
    assert result["success"]["ci_low"] == pytest.approx(0.300642, abs=1e-6)
    assert result["success"]["ci_high"] == pytest.approx(0.954413, abs=1e-6)
    assert result["collision"]["mean"] == 0.0
    assert result["collision"]["ci_low"] == pytest.approx(0.0, abs=1e-12)
    # 0 of n: the upper bound reduces to z² / (n + z²), z = 1.959964.
    assert result["collision"]["ci_high"] == pytest.approx(Z_975**2 / (4 + Z_975**2))
    zero_of_five = aggregate([{"collision": False}] * 5)["collision"]
    assert zero_of_five["ci_high"] == pytest.approx(0.434482, abs=1e-6)


def test_aggregate_small_and_constant_samples() -> None:
    result = aggregate(
        [
            {"time_to_goal": None, "jerk": 1.5, "n_collisions_human": 2, "by": {"Walk": 1.0}},
            {"time_to_goal": None, "n_collisions_human": 2, "by": {}},
        ]
    )
    assert result["time_to_goal"] == {"mean": None, "ci_low": None, "ci_high": None, "n": 0}
    assert result["jerk"] == {"mean": 1.5, "ci_low": None, "ci_high": None, "n": 1}
    assert result["n_collisions_human"] == {"mean": 2.0, "ci_low": 2.0, "ci_high": 2.0, "n": 2}
    assert "by" not in result
    assert aggregate([]) == {}


def test_aggregate_real_episode_dicts_is_json_safe() -> None:
    result = aggregate([compute_episode_metrics(random_log(seed)) for seed in range(3)])
    assert result["n_forecasts"]["n"] == 3
    assert result["time_to_goal"]["n"] == 0  # no episode succeeded
    assert "prediction_by_action" not in result
    json.dumps(result, allow_nan=False)


@pytest.mark.parametrize(
    ("dicts", "message"),
    [
        ([{"x": True}, {"x": 1.0}], "mixes booleans and numbers"),
        ([{"x": {"a": 1}}, {"x": 1.0}], "mixes breakdown dicts and scalars"),
        ([{"x": "fast"}], "non-numeric value 'fast'"),
        ([{"x": math.inf}], "infinite values"),
        ([[1.0]], r"metric_dicts\[0\] is list"),
    ],
)
def test_aggregate_errors(dicts, message) -> None:
    with pytest.raises(ValueError, match=message):
        aggregate(dicts)


def test_aggregate_confidence_level() -> None:
    with pytest.raises(ValueError, match="confidence must lie in"):
        aggregate([{"x": 1.0}], confidence=1.0)
    wide = aggregate([{"x": 1.0}, {"x": 3.0}], confidence=0.99)["x"]
    narrow = aggregate([{"x": 1.0}, {"x": 3.0}], confidence=0.5)["x"]
    # n = 2, std sqrt(2): half width = t_q(1) · sqrt(2) / sqrt(2) = t_q(1); t_0.75(1) = 1.
    assert narrow["ci_low"] == pytest.approx(1.0)
    assert narrow["ci_high"] == pytest.approx(3.0)
    assert wide["ci_high"] - wide["ci_low"] > narrow["ci_high"] - narrow["ci_low"]


def test_aggregate_clips_intervals_of_bounded_metrics() -> None:
    from thor_sim.metrics import aggregate
    from thor_sim.metrics.aggregate import t_interval

    values = [0.0, 0.0, 0.0, 0.3]
    raw = t_interval(np.array(values))
    assert raw is not None and raw[0] < 0  # the plain t-interval dips below 0
    out = aggregate([{"intrusion_ratio_personal": v, "mean_min_distance": v} for v in values])
    assert out["intrusion_ratio_personal"]["ci_low"] == 0.0
    assert out["intrusion_ratio_personal"]["ci_high"] == pytest.approx(raw[1])
    assert out["mean_min_distance"]["ci_low"] == pytest.approx(raw[0])  # unbounded: unclipped


def test_people_present_and_empty_episode_by_hand() -> None:
    """Three people over three states: person 0 visible at state 1 only, person 1 never,
    person 2 at every state -> 2 present, not empty; all NaN -> 0 present, empty."""
    nan = np.nan
    positions = np.array(
        [
            [[nan, nan], [nan, nan], [1.0, 1.0]],
            [[2.0, 0.0], [nan, nan], [1.0, 1.4]],
            [[nan, nan], [nan, nan], [1.0, 1.8]],
        ]
    )
    log = EpisodeLog(
        dt=0.4,
        times=[0.0, 0.4, 0.8],
        robot_positions=[[0.0, 0.0]] * 3,
        robot_velocities=[[0.0, 0.0]] * 3,
        robot_radius=0.3,
        goal=[5.0, 5.0],
        goal_radius=0.2,
        people_positions=positions,
        people_velocities=np.zeros((3, 3, 2)),
        people_radius=0.25,
        people_actions=np.zeros((3, 3), int),
        people_agent_class=np.zeros(3, int),
        collisions=(),
        success=False,
        timeout=True,
    )
    names = ["n_people_present", "empty_episode"]
    assert compute_episode_metrics(log, names=names) == {
        "n_people_present": 2,
        "empty_episode": False,
    }
    hidden = dataclasses.replace(log, people_positions=np.full((3, 3, 2), np.nan))
    assert compute_episode_metrics(hidden, names=names) == {
        "n_people_present": 0,
        "empty_episode": True,
    }
