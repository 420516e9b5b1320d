"""The episode report's fast paths give exactly what their plain forms give: the compiled
forecast scores (against ``forecast_scores_numpy``), the replay log's human-deviation
metrics (against the general path on a log whose logged positions are its own), min TTC
(against its einsum form), the robot states recorded as floats, on random logs and on
whole env episodes."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from envs.config import EnvConfig
from envs.warehouse_nav import WarehouseNavEnv
from thor_sim.data.vocab import ACTIONS, AGENT_CLASSES, NO_ACTION
from thor_sim.metrics import EpisodeLog, ForecastLog, compute_episode_metrics
from thor_sim.metrics import prediction as prediction_metrics
from thor_sim.metrics.episode import per_log_cache
from thor_sim.metrics.prediction import forecast_scores, forecast_scores_numpy
from thor_sim.metrics.safety import _dot2, min_ttc, visible

H = 12


def _random_log(
    rng: np.random.Generator, *, probs: bool, filled: bool, ties: bool, horizon: int = H
) -> EpisodeLog:
    """A log of T states, P people (some invisible at times), F forecasts made at any
    state (targets past the episode's end too), optionally with action probabilities
    (with ties) and gap-filled samples."""
    t, p = int(rng.integers(1, 30)), int(rng.integers(1, 6))
    people = rng.uniform(-5, 5, (t, p, 2))
    people[rng.random((t, p)) < 0.2] = np.nan
    actions = rng.integers(NO_ACTION, len(ACTIONS), (t, p))
    f = int(rng.integers(0, 40))
    positions = people.reshape(-1, 2)[rng.integers(0, t * p, (f, horizon))]
    positions = positions + rng.normal(0, 1, (f, horizon, 2)) * np.exp(
        rng.uniform(-20, 5, (f, 1, 1))
    )
    positions = np.nan_to_num(positions, nan=1.5)  # forecasts are finite
    action_probs = None
    if probs:
        action_probs = rng.dirichlet(np.ones(len(ACTIONS)), (f, horizon))
        if ties:  # two equal maxima: the first wins
            action_probs[..., :] = 0.0
            action_probs[..., 3] = action_probs[..., 9] = 0.5
    forecasts = ForecastLog(
        step=rng.integers(0, t, f),
        person=rng.integers(0, p, f),
        positions=positions,
        action_probs=action_probs,
    )
    velocities = rng.normal(0, 1, (t, p, 2))
    velocities[rng.random((t, p)) < 0.1] = np.nan
    return EpisodeLog(
        dt=0.4,
        times=np.arange(t) * 0.4,
        robot_positions=rng.uniform(-5, 5, (t, 2)),
        robot_velocities=rng.normal(0, 1, (t, 2)),
        robot_radius=0.3,
        goal=np.array([9.0, 9.0]),
        goal_radius=0.5,
        people_positions=people,
        people_velocities=velocities,
        people_radius=0.27,
        people_actions=actions,
        people_agent_class=rng.integers(0, len(AGENT_CLASSES), p),
        collisions=(),
        success=False,
        timeout=True,
        forecasts=forecasts,
        people_interpolated=(rng.random((t, p)) < 0.15) if filled else None,
    )


def _assert_scores_equal(log: EpisodeLog) -> None:
    got, ref = forecast_scores(log), forecast_scores_numpy(log)
    assert got is not None and ref is not None
    assert got.realised.dtype == ref.realised.dtype
    assert np.array_equal(got.realised, ref.realised)
    assert np.array_equal(got.true_actions, ref.true_actions)
    assert got.true_actions.dtype == ref.true_actions.dtype
    if ref.predicted_actions is None:
        assert got.predicted_actions is None
    else:
        assert got.predicted_actions is not None
        assert np.array_equal(got.predicted_actions, ref.predicted_actions)
    for name in ("ade", "fde"):
        a, b = getattr(got, name), getattr(ref, name)
        assert np.array_equal(a, b, equal_nan=True), name
        assert a[ref.realised].tobytes() == b[ref.realised].tobytes(), name


@pytest.mark.parametrize("seed", range(40))
def test_compiled_forecast_scores_equal_the_numpy_form(seed: int) -> None:
    rng = np.random.default_rng(seed)
    log = _random_log(rng, probs=seed % 2 == 0, filled=seed % 3 == 0, ties=seed % 4 == 0)
    _assert_scores_equal(log)
    if log.forecasts is not None and log.forecasts.n_forecasts:  # a strided positions view
        fc = log.forecasts
        wide = np.zeros((fc.n_forecasts, H, 4))
        wide[..., ::2] = fc.positions
        strided = ForecastLog(fc.step, fc.person, wide[..., ::2], fc.action_probs)
        assert not strided.positions.flags.c_contiguous
        _assert_scores_equal(EpisodeLog(**{**vars(log), "forecasts": strided}))


def _hand_log(positions: np.ndarray) -> EpisodeLog:
    """Two states, one person at (0, 0) then (3, 4); two forecasts of horizon 1 at
    ``positions`` (2, 1, 2), made at states 0 and 1, with tied action probabilities."""
    probs = np.zeros((2, 1, len(ACTIONS)))
    probs[:, 0, [2, 5]] = 0.5
    return EpisodeLog(
        dt=0.4,
        times=np.array([0.0, 0.4]),
        robot_positions=np.zeros((2, 2)),
        robot_velocities=np.zeros((2, 2)),
        robot_radius=0.3,
        goal=np.array([9.0, 9.0]),
        goal_radius=0.5,
        people_positions=np.array([[[0.0, 0.0]], [[3.0, 4.0]]]),
        people_velocities=np.zeros((2, 1, 2)),
        people_radius=0.27,
        people_actions=np.array([[1], [4]]),
        people_agent_class=np.array([0]),
        collisions=(),
        success=False,
        timeout=True,
        forecasts=ForecastLog(
            step=np.array([0, 1]),
            person=np.array([0, 0]),
            positions=positions,
            action_probs=probs,
        ),
    )


@pytest.mark.parametrize("horizon", [1, 2, 7, 8, 9, 15, 16, 17, 40, 128, 131])
def test_compiled_forecast_scores_of_any_horizon(horizon: int) -> None:
    """Other horizons than the env's 12: the mean errors summed in numpy's order (its
    pairwise blocks up to 128 steps; longer ones by numpy itself)."""
    for seed in range(4):
        rng = np.random.default_rng(1000 + seed)
        log = _random_log(rng, probs=seed % 2 == 0, filled=seed == 1, ties=False, horizon=horizon)
        _assert_scores_equal(log)


def test_forecast_scores_by_hand() -> None:
    """The forecast made at state 0 at (0, 0) errs by 5 m; the one made at state 1 is not
    realised (its target is past the end: the last state stands in); the argmax of tied
    probabilities is the first."""
    scores = forecast_scores(_hand_log(np.zeros((2, 1, 2))))
    assert scores is not None
    assert scores.realised.tolist() == [True, False]
    assert scores.ade.tolist() == [5.0, 5.0] and scores.fde.tolist() == [5.0, 5.0]
    assert scores.true_actions.tolist() == [[4], [-1]]
    assert scores.predicted_actions is not None
    assert scores.predicted_actions.tolist() == [[2], [2]]


def test_forecast_scores_overflow_takes_the_numpy_hypot() -> None:
    """A forecast 1e200 m off: dx² + dy² overflows, the error is np.hypot's finite one."""
    positions = np.zeros((2, 1, 2))
    positions[0] = 1e200
    log = _hand_log(positions)
    scores = forecast_scores(log)
    assert scores is not None and scores.realised[0]
    assert scores.ade[0] == np.hypot(1e200 - 3.0, 1e200 - 4.0)
    assert math.isfinite(scores.ade[0]) and scores.ade[1] == 5.0
    _assert_scores_equal(log)


def _min_ttc_einsum(log: EpisodeLog) -> float | None:
    """``min_ttc`` in the form it had with np.einsum (the reference)."""
    velocities = log.people_velocities
    seen = visible(log) & np.isfinite(velocities[..., 0]) & np.isfinite(velocities[..., 1])
    if not seen.any():
        return None
    cells = np.flatnonzero(seen)
    rel_pos = (log.people_positions - log.robot_positions[:, None, :]).reshape(-1, 2).take(cells, 0)
    rel_vel = (velocities - log.robot_velocities[:, None, :]).reshape(-1, 2).take(cells, 0)
    combined = log.robot_radius + log.people_radius
    gap = np.einsum("ij,ij->i", rel_pos, rel_pos) - combined**2
    closing = np.einsum("ij,ij->i", rel_pos, rel_vel)
    speed_sq = np.einsum("ij,ij->i", rel_vel, rel_vel)
    disc = closing**2 - speed_sq * gap
    hits = (gap > 0) & (closing < 0) & (disc >= 0)
    ttc = np.full(len(gap), np.inf)
    ttc[gap <= 0] = 0.0
    ttc[hits] = (-closing[hits] - np.sqrt(disc[hits])) / speed_sq[hits]
    best = float(ttc.min())
    return best if np.isfinite(best) else None


def test_dot2_sums_as_einsum() -> None:
    rng = np.random.default_rng(0)
    a = rng.normal(0, 1, (5000, 2)) * np.exp(rng.uniform(-300, 300, (5000, 2)))
    b = rng.normal(0, 1, (5000, 2)) * np.exp(rng.uniform(-300, 300, (5000, 2)))
    a[::7], b[::11] = 0.0, -0.0
    a[::13] = -0.0
    for x, y in ((a, b), (a, a), (b, b), (a, -a)):
        with np.errstate(over="ignore", invalid="ignore"):
            assert _dot2(x, y).tobytes() == np.einsum("ij,ij->i", x, y).tobytes()
    assert _dot2(np.array([[-0.0, -0.0]]), np.array([[0.0, 0.0]])).tobytes() == (
        np.array([0.0]).tobytes()
    )  # -0 + -0 summed from +0.0 is +0.0, as einsum gives


@pytest.mark.parametrize("seed", range(20))
def test_min_ttc_equals_its_einsum_form(seed: int) -> None:
    log = _random_log(np.random.default_rng(seed), probs=False, filled=False, ties=False)
    assert min_ttc(log) == _min_ttc_einsum(log)


def _episode_logs() -> list[EpisodeLog]:
    """Logs of whole episodes of the built-in data (cvm, oracle with actions)."""
    logs = []
    for predictor in ("cvm", "oracle"):
        env = WarehouseNavEnv(
            config=EnvConfig.from_kwargs(predictor=predictor, terminate_on_collision=False)
        )
        rng = np.random.default_rng(7)
        for seed in (11, 12):
            env.reset(seed=seed)
            done = False
            while not done:
                _, _, term, trunc, _ = env.step(rng.uniform(-1, 1, 2).astype(np.float32))
                done = term or trunc
            logs.append(env.episode_log(success=False, timeout=True))
    return logs


def test_episode_reports_equal_their_plain_forms(monkeypatch: pytest.MonkeyPatch) -> None:
    """Whole env episodes: the report with the numpy forecast scores is the same JSON, a
    replay log and the same log with its own positions as the logged ones give the same
    report (the general human-deviation path), min TTC equals its einsum form."""
    for log in _episode_logs():
        assert log.forecasts is not None and log.forecasts.n_forecasts > 100
        assert log.people_logged_positions is None
        report = json.dumps(compute_episode_metrics(log), sort_keys=True)
        _assert_scores_equal(log)
        assert min_ttc(log) == _min_ttc_einsum(log)
        logged = EpisodeLog(
            **{**vars(log), "people_logged_positions": np.array(log.people_positions)}
        )
        assert json.dumps(compute_episode_metrics(logged), sort_keys=True) == report
        with monkeypatch.context() as patch:
            patch.setattr(
                prediction_metrics,
                "forecast_scores",
                per_log_cache(prediction_metrics.forecast_scores_numpy),
            )
            fresh = EpisodeLog(**vars(log))
            assert json.dumps(compute_episode_metrics(fresh), sort_keys=True) == report


def test_recorded_robot_states_are_the_steps_values() -> None:
    """The recorder keeps the robot states as floats: the same values as the robot's state
    after each step, as (T, 2) arrays."""
    env = WarehouseNavEnv(config=EnvConfig.from_kwargs(predictor="cvm"))
    env.reset(seed=3)
    positions, velocities = [env.robot.position.copy()], [np.zeros(2)]
    for action in ((1.0, 0.2), (0.5, -1.0), (1.0, 0.0)):
        env.step(np.array(action, dtype=np.float32))
        positions.append(env.robot.position.copy())
        velocities.append(env.robot.velocity.copy())
    recorder = env.recorder
    assert recorder.positions.tobytes() == np.array(positions).tobytes()
    assert recorder.velocities.tobytes() == np.array(velocities).tobytes()
    log = env.episode_log(success=False, timeout=True)
    assert log.robot_positions.tobytes() == np.array(positions).tobytes()
    assert log.robot_velocities.tobytes() == np.array(velocities).tobytes()


def _jsonable_before(value, name):
    """The report's JSON conversion as it was (one isinstance chain, labels formatted
    for every nested value): the reference of the fast paths."""
    if value is None or isinstance(value, bool | np.bool_):
        return None if value is None else bool(value)
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        f = float(value)
        return f if math.isfinite(f) else None
    if isinstance(value, dict):
        return {str(k): _jsonable_before(v, f"{name}[{k!r}]") for k, v in value.items()}
    raise ValueError(
        f"metric {name!r} returned {type(value).__name__}; expected bool, int, float, None or dict"
    )


def test_report_values_convert_as_before() -> None:
    from thor_sim.metrics.registry import _jsonable

    values = [
        None,
        True,
        np.bool_(False),
        3,
        np.int64(-2),
        2.5,
        -0.0,
        math.nan,
        math.inf,
        np.float32(0.1),
        np.float64(math.nan),
        {"a": {"n": np.int32(4), "x": math.inf}, 7: 1.5},
    ]
    for value in values:
        got, want = _jsonable(value, "m"), _jsonable_before(value, "m")
        assert json.dumps(got) == json.dumps(want)
        assert type(got) is type(want)
    for bad in ([1], {"a": {"b": "text"}}):
        with pytest.raises(ValueError) as got_error:
            _jsonable(bad, "m")
        with pytest.raises(ValueError) as want_error:
            _jsonable_before(bad, "m")
        assert str(got_error.value) == str(want_error.value)
