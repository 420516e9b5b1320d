"""The forecast contract where a forecast meets an env: a corpus of wrong predictors, each
refused with a one-line error naming the predictor (or counted and warned about), the
built-in predictors passing, the observation builder guarded, the observed mask and the
coverage metric."""

from __future__ import annotations

import logging

import numpy as np
import pytest
from bad_predictors import BAD, IMPLAUSIBLE, Wrong
from conftest import build_env, room_layout, two_people_recording

from agents.training.vec import make_vec_env
from envs.forecast_inputs import forecast_inputs
from envs.observation import ObservationSchema, RobotObservation
from envs.warehouse_nav import WarehouseNavEnv
from predictors import Forecast, ObservedBatch, get_predictor
from predictors.contract import (
    ForecastContract,
    ForecastContractError,
    check_forecast,
    count_implausible,
)
from thor_sim.data.model import Recording
from thor_sim.world.index import recording_index
from thor_sim.world.layout import default_layout
from thor_sim.world.people import LogPeople

TINY = {"time_limit": 4.0, "n_people": 4, "n_rays": 8}
AT_BUILD = {"declared_8", "declared_20"}


def _one_line_naming(exc: BaseException, name: str = "wrong") -> str:
    message = str(exc)
    assert "\n" not in message, message
    assert f"predictor {name!r}" in message, message
    return message


@pytest.mark.parametrize("case", sorted(BAD))
def test_each_wrong_predictor_is_refused_in_the_env(case):
    """Before the contract these ran with exit 0 (horizons strided into other people's
    slots or corrupted the heap, None ran as 'none', NaN/negative probabilities were
    scored) or failed deep inside (AttributeError, numba TypingError)."""
    with pytest.raises(ForecastContractError) as info:
        env = WarehouseNavEnv(**TINY, predictor=BAD[case]())
        assert case not in AT_BUILD, "a declared pred_len != 12 is refused at build"
        env.reset(seed=0)
        for _ in range(3):
            env.step(np.zeros(2))
    message = _one_line_naming(info.value)
    expected = {
        "horizon_8": "must have shape (8, 12, 2), got (8, 8, 2)",
        "horizon_5000": "got (8, 5000, 2)",
        "horizon_20_with_probs": "got (8, 20, 2)",
        "declared_8": "declares pred_len = 8, but the env forecasts 12 steps",
        "float16": "must be float32 or float64, got float16",
        "int_positions": "got int64",
        "all_nan": "not finite",
        "nan_for_fast_people": "not finite",
        "negative_probs": "must be >= 0, got -5",
        "probs_sum_2": "sum to 2: each row must sum to 1 (within 0.001) or be all zero",
        "actions_without_probs": "declares predicts_actions = True but returned no action_probs",
        "probs_without_actions": "returned action_probs but declares predicts_actions = False",
        "returns_none": "predict returned None, expected a predictors.protocol.Forecast",
        "bare_ndarray": "predict returned an ndarray float64 (8, 12, 2)",
        "returns_list": "predict returned list",
        "list_positions": "Forecast.positions must be a numpy array, got list",
        "one_person_short": "for a batch of 8 people, got (7, 12, 2)",
        "raises": "predict raised RuntimeError: model exploded",
    }
    if case in expected:
        assert expected[case] in message


def test_cvm_with_another_horizon_is_refused_when_the_env_is_built():
    with pytest.raises(ForecastContractError, match=r"predictor 'cvm' declares pred_len = 20"):
        WarehouseNavEnv(**TINY, predictor=get_predictor("cvm", pred_len=20))
    with pytest.raises(ForecastContractError, match="pred_len = 8"):
        make_vec_env({**TINY, "predictor": get_predictor("cvm", pred_len=8)}, 2)


class _GoodThenBad:
    """cvm for the first ``good`` calls, then the wrong predictor ``bad``."""

    def __init__(self, bad: Wrong, good: int) -> None:
        self.bad, self.good, self.calls = bad, good, 0
        for a in ("name", "pred_len", "predicts_trajectory", "predicts_actions"):
            setattr(self, a, getattr(bad, a))
        self.needs_actions = self.needs_agent_class = self.needs_future = False
        self.cvm = get_predictor("cvm")

    def predict(self, batch: ObservedBatch):
        self.calls += 1
        if self.calls <= self.good:
            out = self.cvm.predict(batch)
            if self.predicts_actions:
                probs = np.full((len(batch), 12, 14), 1 / 14)
                return Forecast(positions=out.positions, action_probs=probs)
            if not self.predicts_trajectory:
                return Forecast(positions=np.full_like(out.positions, np.nan))
            return out
        return self.bad.predict(batch)


@pytest.mark.parametrize("case", sorted(set(BAD) - AT_BUILD))
def test_each_wrong_predictor_is_refused_in_the_batched_vec_env(case):
    """The batched path (one call for all envs, split by env) checks the rows before
    splitting and each env's slice in its finish_step: the same one-line errors."""
    bad = BAD[case]()
    predictor = _GoodThenBad(bad, good=2)  # the two envs' resets call it one by one
    venv = make_vec_env({**TINY, "predictor": predictor}, 2, seed=0, flatten=False)
    venv.reset()
    with pytest.raises(ForecastContractError) as info:
        venv.step(np.zeros((2, 2)))
    assert predictor.calls == 3  # the failing call was the batched one
    _one_line_naming(info.value)


@pytest.mark.parametrize("case", sorted(IMPLAUSIBLE))
def test_absurd_forecasts_are_counted_and_warned_never_refused(case, caplog):
    """1e200 m showed ADE '-' (overflow → None) and x1000 went unnoticed: now they run,
    are counted in n_forecasts_implausible (every forecast), warned about once naming
    the predictor, and the error is reported as the huge number it is."""
    import envs.forecast_inputs as fi

    fi._WARNED.discard("wrong")
    env = WarehouseNavEnv(**{**TINY, "time_limit": 8.0}, predictor=IMPLAUSIBLE[case]())
    with caplog.at_level(logging.WARNING, logger="envs.forecast_inputs"):
        env.reset(seed=0)
        done = False
        while not done:
            _, _, terminated, truncated, info = env.step(np.zeros(2))
            done = terminated or truncated
    metrics = info["episode_metrics"]
    assert metrics["n_forecasts_implausible"] == metrics["n_forecasts_expected"] > 0
    assert metrics["forecast_coverage"] == 1.0
    assert metrics["ade"] is not None and metrics["ade"] > (1e199 if case == "huge_1e200" else 1e3)
    warnings = [r.getMessage() for r in caplog.records if "predictor 'wrong'" in r.getMessage()]
    assert len(warnings) == 1 and "n_forecasts_implausible" in warnings[0]
    assert "clips forecast positions to +-50 m" in warnings[0]


def test_builtin_predictors_pass_on_every_step_of_the_builtin_data():
    """cvm, oracle and none satisfy the contract at every grid step of every built-in
    recording, with no forecast counted implausible."""
    from envs.sources import get_recordings

    room = default_layout().bounds
    for spec in ("cvm", "oracle", "none"):
        predictor = get_predictor(spec)
        contract = ForecastContract.of(predictor)
        n = implausible = 0
        for rec in get_recordings(None):
            index = LogPeople(recording_index(rec))
            for g in range(rec.n_steps):
                batch, _ = forecast_inputs(index, g, 1, predictor.needs_future)
                if batch is None:
                    continue
                checked = contract.check(predictor.predict(batch), len(batch))
                n += len(batch)
                if contract.predicts_trajectory:
                    last = batch.positions[:, -1]
                    implausible += count_implausible(checked.positions, last, rec.dt, room)
        assert n > 10_000 and implausible == 0, spec


def _jump_recording() -> Recording:
    """One person walking +x at 1 m/s for 40 steps whose track jumps 50 m at step 20."""
    t = np.round(0.4 * np.arange(40), 6)
    positions = np.zeros((1, 40, 2))
    positions[0, :, 0] = t + np.where(np.arange(40) >= 20, 50.0, 0.0)
    return Recording(
        name="jump",
        scenario="s",
        source="<test>",
        times=t,
        ag_ids=("Helmet_1",),
        agent_class=np.array([0]),
        positions=positions,
        valid=np.ones((1, 40), dtype=bool),
        actions=np.zeros((1, 40), dtype=np.int64),
    )


def test_cvm_and_oracle_pass_a_50_m_tracking_jump_and_it_is_counted():
    """Never refused; cvm extrapolates the 50.4 m step once (g = 20), the oracle's future
    holds the jump at the 12 steps g = 8..19: exactly those are counted."""
    rec = _jump_recording()
    index = LogPeople(recording_index(rec))
    room = (-1.0, -5.0, 70.0, 5.0)
    for spec, expected in (("cvm", [20]), ("oracle", list(range(8, 20)))):
        predictor = get_predictor(spec)
        contract = ForecastContract.of(predictor)
        counted = []
        for g in range(rec.n_steps):
            batch, _ = forecast_inputs(index, g, 2, predictor.needs_future)
            if batch is None:
                continue
            checked = contract.check(predictor.predict(batch), len(batch))
            if count_implausible(checked.positions, batch.positions[:, -1], 0.4, room):
                counted.append(g)
        assert counted == expected, spec


def test_check_forecast_rules_by_hand():
    pos = np.zeros((2, 12, 2))
    probs = np.zeros((2, 12, 14))
    probs[0, :, 3] = 1.0  # person 1: all-zero rows, "no label" (the oracle's untracked steps)
    out = check_forecast(Forecast(pos, probs), 2, 12, 14, True, "p")
    assert out.positions is pos and out.action_probs is probs  # float64: no copy
    widened = check_forecast(Forecast(pos.astype(np.float32)), 2, 12, 14, False, "p")
    assert widened.positions.dtype == np.float64
    near = probs.copy()
    near[0, :, 3] = 1.0 - 0.9e-3  # within the tolerance
    check_forecast(Forecast(pos, near), 2, 12, 14, True, "p")
    near[0, 0, 3] = 1.0 - 1.1e-3
    with pytest.raises(ForecastContractError, match=r"person 0 at step 1 sum to 0.9989"):
        check_forecast(Forecast(pos, near), 2, 12, 14, True, "p")
    nan = np.full((2, 12, 2), np.nan)
    check_forecast(Forecast(nan), 2, 12, 14, False, "none", predicts_trajectory=False)
    with pytest.raises(ForecastContractError, match="person 1 of 2 are not finite"):
        check_forecast(Forecast(np.concatenate([pos[:1], nan[:1]])), 2, 12, 14, False, "p")


def test_count_implausible_by_hand():
    room = (0.0, 0.0, 10.0, 10.0)
    last = np.array([[5.0, 5.0], [5.0, 5.0], [5.0, 5.0]])
    steps = np.arange(1, 13)[None, :, None] * np.ones((3, 1, 2))
    pos = last[:, None] + steps * np.array([[[0.4]], [[0.0]], [[0.0]]])  # person 0 1.41 m/s
    pos[1, 5] = [5.0 + 8.1, 5.0]  # 8.1 m in 0.4 s: 20.25 m/s
    pos[2] = [31.0, 5.0]  # 31 m from the 10 m wall but a first step of 26 m too
    assert count_implausible(pos, last, 0.4, room) == 2
    far = np.full((1, 12, 2), 5.0)
    far[0, :, 0] = 30.0 + np.arange(12) * 0.1  # 20..21.1 m outside, slow
    assert count_implausible(far, far[:, 0], 0.4, room) == 1
    far[0, :, 0] = 29.0 + np.arange(12) * 0.05  # within 20 m of the wall
    assert count_implausible(far, far[:, 0], 0.4, room) == 0


def test_observation_builder_refuses_shapes_it_would_write_out_of_bounds_with():
    """The compiled builder strides forecast slots by the forecast's horizon: (F, 20, 2)
    wrote into forecast_mask/forecast_action_probs and beyond. Its wrapper refuses."""
    obs = RobotObservation(ObservationSchema(4, 8, 5.0))
    rec = two_people_recording()
    tables = recording_index(rec).grid
    robot = (np.zeros(2), 0.0, np.zeros(2), 0.0)
    rows = np.array([0, 1])
    for positions, probs in (
        (np.zeros((2, 20, 2)), None),
        (np.zeros((2, 5000, 2)), None),
        (np.zeros((2, 12, 2)), np.zeros((2, 20, 14))),
        (np.zeros((1, 12, 2)), None),
        (np.zeros((2, 12, 2), np.float32), None),
    ):
        fc = Forecast.__new__(Forecast)  # bypass Forecast's own checks: a raw caller
        object.__setattr__(fc, "positions", positions)
        object.__setattr__(fc, "action_probs", probs)
        with pytest.raises(ValueError, match="observation builder: expected forecast"):
            obs.observe(tables, rec.actions, 10, robot, np.ones(2), fc, rows, np.ones(8))


def test_observed_mask_marks_padding_and_batches_concatenate_it():
    """At grid step 5 person 0 (tracked from step 0) has 6 real steps, person 1 (tracked
    from step 2) 4 real steps after 4 padded copies of its first position."""
    index = LogPeople(recording_index(two_people_recording()))
    batch, rows = forecast_inputs(index, 5, 1, False)
    assert rows.tolist() == [0, 1]
    assert batch.observed[0].tolist() == [False] * 2 + [True] * 6
    assert batch.observed[1].tolist() == [False] * 4 + [True] * 4
    np.testing.assert_array_equal(batch.positions[1, :4], np.repeat(batch.positions[1, 4:5], 4, 0))
    assert not batch.observed.flags.writeable
    plain = ObservedBatch(
        batch.positions, batch.velocities, batch.actions, batch.agent_class, dt=batch.dt
    )
    assert plain.observed.shape == (2, 8) and plain.observed.all()
    with pytest.raises(ValueError, match=r"observed must be a bool array \(2, 8\)"):
        ObservedBatch(
            batch.positions,
            batch.velocities,
            batch.actions,
            batch.agent_class,
            observed=np.ones((2, 7), bool),
        )
    from agents.training.vec import concat_batches

    joined, _ = concat_batches([batch, plain])
    assert joined.observed[:, :4].tolist() == [
        [False, False, True, True],
        [False] * 4,
        [True] * 4,
        [True] * 4,
    ]


def test_forecast_coverage_is_an_episode_metric():
    """Expected = people asked about per state, delivered = finite forecasts logged."""
    for spec, coverage in (("cvm", 1.0), ("none", 0.0)):
        env = build_env(predictor=spec, time_limit=2.0)
        env.reset(seed=0)
        for _ in range(4):
            env.step(np.zeros(2))
        metrics = env.end_episode()
        # two people, person 1 tracked from grid step 2 on: 5 states x 2 people at most
        assert 0 < metrics["n_forecasts_expected"] <= 10
        assert metrics["forecast_coverage"] == coverage
        assert metrics["n_forecasts_total"] == coverage * metrics["n_forecasts_expected"]
        assert metrics["n_forecasts_implausible"] == 0
    assert room_layout().bounds == (-5.0, -5.0, 5.0, 5.0)


def _log(forecast_x: float, n_forecasts: int, expected: int | None):
    """13 states, one person standing at the origin, ``n_forecasts`` forecasts made at
    state 0 of that person at (forecast_x, 0) for all 12 steps."""
    from thor_sim.metrics import EpisodeLog, ForecastLog

    n = 13
    return EpisodeLog(
        dt=0.4,
        times=0.4 * np.arange(n),
        robot_positions=np.full((n, 2), 3.0),
        robot_velocities=np.zeros((n, 2)),
        robot_radius=0.3,
        goal=np.array([4.0, 3.0]),
        goal_radius=0.2,
        people_positions=np.zeros((n, 1, 2)),
        people_velocities=np.zeros((n, 1, 2)),
        people_radius=0.25,
        people_actions=np.zeros((n, 1), dtype=np.int64),
        people_agent_class=np.zeros(1, dtype=np.int64),
        collisions=(),
        success=False,
        timeout=True,
        forecasts=ForecastLog(
            step=np.zeros(n_forecasts, dtype=np.int64),
            person=np.zeros(n_forecasts, dtype=np.int64),
            positions=np.tile([forecast_x, 0.0], (n_forecasts, 12, 1)),
        ),
        n_forecasts_expected=expected,
        n_forecasts_implausible=None if expected is None else 0,
    )


def test_ade_of_an_overflowing_forecast_is_the_huge_error_not_missing():
    """1e200 m: x² overflows, ADE was inf → reported as None ('-'); now 1e200 exactly."""
    from thor_sim.metrics import compute_episode_metrics

    metrics = compute_episode_metrics(_log(1e200, 1, 1))
    assert metrics["ade"] == pytest.approx(1e200, rel=1e-12) and metrics["fde"] == 1e200
    assert compute_episode_metrics(_log(3.0, 1, 1))["ade"] == 3.0  # the plain path


def test_coverage_metrics_by_hand():
    from thor_sim.metrics import compute_episode_metrics

    metrics = compute_episode_metrics(_log(1.0, 3, 4))
    assert metrics["n_forecasts_expected"] == 4 and metrics["forecast_coverage"] == 0.75
    assert metrics["n_forecasts_implausible"] == 0
    unknown = compute_episode_metrics(_log(1.0, 3, None))
    assert unknown["forecast_coverage"] is None and unknown["n_forecasts_expected"] is None
