"""The batched core's and the vector env's fast paths against their plain forms: one
contract check of the batched forecast (a broken slice still raises the env's own error),
joined batches, observations batched in one copy, infos stacked in one pass."""

from __future__ import annotations

import copy
import dataclasses
import pickle
from typing import Any

import numpy as np
import pytest
from conftest import build_env

from envs.config import EnvConfig
from envs.vector import BatchedCore, JoinedBatch, concat_batches
from envs.vector_env import WarehouseNavVectorEnv, _stack_general, stack_infos
from envs.warehouse_nav import WarehouseNavEnv
from predictors import Forecast, ObservedBatch, get_predictor
from predictors.contract import ForecastContract, ForecastContractError

TINY = {"time_limit": 6.0, "n_people": 4, "n_rays": 8}


def _same(a: Any, b: Any, where: str = "infos") -> None:
    """``a`` and ``b`` equal in type, key order, dtype, shape and every value."""
    assert type(a) is type(b), where
    if isinstance(a, dict):
        assert list(a) == list(b), where
        for key in a:
            _same(a[key], b[key], f"{where}[{key!r}]")
    elif isinstance(a, np.ndarray):
        assert (a.dtype, a.shape) == (b.dtype, b.shape), where
        if a.dtype == object:
            assert all(_equal(x, y) for x, y in zip(a.tolist(), b.tolist(), strict=True)), where
        else:
            np.testing.assert_array_equal(a, b, err_msg=where)
    else:
        assert _equal(a, b), where


def _equal(x: Any, y: Any) -> bool:
    if isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
        return bool(np.array_equal(x, y))
    return type(x) is type(y) and x == y


def _env_infos() -> list[list[dict[str, Any] | None]]:
    """Infos of real steps: 3 envs stepped alone to their episode end, row sets of every
    step (step infos, the last with episode metrics) and resets mixed in."""
    envs = [WarehouseNavEnv(**{**TINY, "time_limit": 2.0}, predictor="cvm") for _ in range(3)]
    resets = [env.reset(seed=3 + i)[1] for i, env in enumerate(envs)]
    sets: list[list[dict[str, Any] | None]] = [resets]
    action = np.array([0.6, 0.1], dtype=np.float32)
    for _ in range(5):
        sets.append([env.step(action)[4] for env in envs])
    sets.append([resets[0], sets[-1][1], None])
    sets.append([sets[1][0], sets[-2][1], sets[2][2]])
    return sets


HAND_MADE: list[list[dict[str, Any] | None]] = [
    [{"a": 1.0, "b": 2}, {"a": 2.5, "b": 3}],  # one float and one int column
    [{"a": 1.0, "b": 2.0}, {"b": 4.0, "a": 3.0}],  # other key order: first row's order
    [{"a": 1.0}, {"a": 2}],  # float then int: the float column, the int widened
    [{"a": 1}, {"a": 2.7}],  # int then float: the int column (as key by key)
    [{"a": True}, {"a": False}],
    [{"a": np.float64(1.5)}, {"a": np.float64(2.0)}],
    [{"a": np.float32(1.5)}, {"a": 2.0}],
    [{"p": (1.0, 2.0)}, {"p": (3.0, 4.0)}],
    [{"s": "x", "n": None}, {"s": "yz", "n": None}],
    [{"v": np.arange(3.0)}, {"v": np.ones(3)}],
    [{"r": {"t": {"x": 1.0, "y": 2.0}, "w": {"x": 0.5, "y": 1.0}}, "d": 1.0}] * 3,
    [{"r": {"t": 1.0}}, {"r": {"t": 2.0, "u": 3.0}}],  # nested keys differ
    [{"episode_metrics": {"success": True, "min_ttc": None}}, {"episode_metrics": {}}],
    [{"a": 1.0}, {"a": 2.0, "b": 1}],  # other keys: key by key
    [{"a": 1.0}, None],
    [{}, {}],
    [{"a": 1.0}],
]


@pytest.mark.parametrize("index", range(len(HAND_MADE)))
def test_stack_infos_in_one_pass_equals_key_by_key(index: int) -> None:
    rows = HAND_MADE[index]
    _same(stack_infos(rows), _stack_general(rows))


def test_stack_infos_of_env_steps_equals_key_by_key() -> None:
    for rows in _env_infos():
        _same(stack_infos(rows), _stack_general(rows))
    rows = _env_infos()[1]  # the first steps
    infos = stack_infos(rows)
    assert list(infos) == ["rewards", "_rewards", "goal_distance", "_goal_distance"] + [
        "n_collisions",
        "_n_collisions",
        "robot_pose",
        "_robot_pose",
    ]
    terms = infos["rewards"]["terms"]
    assert terms["progress"].tolist() == [row["rewards"]["terms"]["progress"] for row in rows]
    assert infos["robot_pose"].dtype == object and infos["robot_pose"][2] == rows[2]["robot_pose"]
    infos["_goal_distance"][0] = False  # masks are separate arrays
    assert infos["_n_collisions"].tolist() == [True] * 3


def test_vector_observations_are_the_stack_of_the_envs_and_fresh() -> None:
    venv = WarehouseNavVectorEnv(3, EnvConfig.from_kwargs(**TINY, predictor="cvm"))
    obs, _ = venv.reset(seed=1)
    rng = np.random.default_rng(2)
    for _ in range(20):
        before = obs
        obs, *_ = venv.step(rng.uniform(-1, 1, (3, 2)).astype(np.float32))
        for key, value in obs.items():
            expected = np.stack([o[key] for o in venv._obs])
            assert value.dtype == np.float32 and value.flags.c_contiguous, key
            np.testing.assert_array_equal(value, expected)
            assert not np.shares_memory(value, before[key])  # fresh arrays every step
        obs["forecast"][:] = -7.0  # the caller's arrays: no env reads them
        assert not any(np.any(o["forecast"] == -7.0) for o in venv._obs)
    venv.close()


def test_joined_batch_joins_each_field_at_its_first_read() -> None:
    rng = np.random.default_rng(0)
    parts = []
    for b in (3, 1, 4):
        parts.append(
            ObservedBatch(
                positions=rng.normal(size=(b, 8, 2)),
                velocities=rng.normal(size=(b, 8, 2)),
                actions=rng.integers(0, 14, (b, 8)),
                agent_class=rng.integers(0, 7, b),
                dt=0.4,
                observed=rng.random((b, 8)) > 0.3,
            )
        )
    batch, offsets = concat_batches(parts)
    assert type(batch) is JoinedBatch and offsets.tolist() == [0, 3, 4, 8]
    forecast = get_predictor("cvm").predict(batch)  # reads the positions only
    assert forecast.positions.shape == (8, 12, 2)
    assert "velocities" not in vars(batch) and "actions" not in vars(batch)
    for field in dataclasses.fields(ObservedBatch):
        value = getattr(batch, field.name)
        if field.name == "dt":
            assert value == 0.4
        elif field.name.startswith("future"):
            assert value is None
        else:
            expected = np.concatenate([getattr(p, field.name) for p in parts])
            assert value.dtype == expected.dtype
            np.testing.assert_array_equal(value, expected)
    again, _ = concat_batches(parts)
    for other in (pickle.loads(pickle.dumps(again)), copy.deepcopy(again)):
        np.testing.assert_array_equal(other.observed, batch.observed)
    moved = dataclasses.replace(again, positions=again.positions + 1.0)
    np.testing.assert_array_equal(moved.actions, batch.actions)
    with pytest.raises(dataclasses.FrozenInstanceError):
        batch.actions = batch.actions  # type: ignore[misc]
    with pytest.raises(ValueError, match="different dt"):
        concat_batches([parts[0], dataclasses.replace(parts[1], dt=0.5)])


class _Float32Cvm:
    """cvm with float32 positions and uniform action probabilities (the contract widens
    both to float64)."""

    name = "cvm32"
    pred_len = 12
    predicts_trajectory = True
    predicts_actions = True
    needs_actions = needs_agent_class = needs_future = False

    def predict(self, batch: ObservedBatch) -> Forecast:
        positions = get_predictor("cvm").predict(batch).positions
        probs = np.full((len(positions), 12, 14), 1 / 14, dtype=np.float32)
        return Forecast(positions=positions.astype(np.float32), action_probs=probs)


def test_the_batched_forecast_is_checked_once_and_each_env_gets_its_slice(monkeypatch) -> None:
    predictor = _Float32Cvm()
    alone = [WarehouseNavEnv(**TINY, predictor=predictor) for _ in range(3)]
    batched = [WarehouseNavEnv(**TINY, predictor=predictor) for _ in range(3)]
    for i in range(3):
        alone[i].reset(seed=7 + i)
        batched[i].reset(seed=7 + i)
    core = BatchedCore(batched)
    calls: list[int] = []
    check = ForecastContract.check

    def counted(self: ForecastContract, forecast: Any, n_people: int) -> Forecast:
        calls.append(n_people)
        return check(self, forecast, n_people)

    monkeypatch.setattr(ForecastContract, "check", counted)
    rng = np.random.default_rng(3)
    for _ in range(8):
        actions = rng.uniform(-1, 1, (3, 2)).astype(np.float32)
        calls.clear()
        out = core.step(actions)
        asked = [env.forecast_guard._batch for env in batched]
        n_rows = sum(0 if b is None else len(b) for b in asked)
        assert calls == ([n_rows] if n_rows else [])  # the whole batch once, no slice
        for env, action, (obs, reward, term, trunc, _) in zip(alone, actions, out, strict=True):
            obs1, reward1, term1, trunc1, _ = env.step(action)
            assert all(np.array_equal(obs[k], obs1[k]) for k in obs)
            assert (reward, term, trunc) == (reward1, term1, trunc1)
    for env, env1 in zip(batched, alone, strict=True):
        assert env.recorder.n_forecasts_expected == env1.recorder.n_forecasts_expected > 0


class _NanFor:
    """cvm, except NaN positions for the people at x = ``marker`` (one env's people)."""

    name = "nan-for"
    pred_len = 12
    predicts_trajectory = True
    predicts_actions = False
    needs_actions = needs_agent_class = needs_future = False

    def __init__(self, marker: float) -> None:
        self.marker = marker

    def predict(self, batch: ObservedBatch) -> Forecast:
        positions = get_predictor("cvm").predict(batch).positions
        positions[np.isclose(batch.positions[:, -1, 0], self.marker)] = np.nan
        return Forecast(positions=positions)


def _two_envs(predictor: Any) -> list[WarehouseNavEnv]:
    envs = [build_env(predictor=predictor, recording=None) for _ in range(2)]
    for i, env in enumerate(envs):
        env.reset(seed=i, options={"start_time": 2.0 + 2.0 * i})
    return envs


def test_a_broken_slice_raises_the_error_its_env_raises_alone() -> None:
    probe = _two_envs("cvm")[1]
    action = np.zeros(2, dtype=np.float32)
    probe.advance(action)
    batch, _ = probe.forecast_inputs()
    assert batch is not None and len(batch) == 2
    marker = float(batch.positions[1, -1, 0])  # env 1's walking person
    alone = _two_envs(_NanFor(marker))[1]
    with pytest.raises(ForecastContractError) as own:
        alone.step(action)
    assert "positions of person 1 of 2 are not finite" in str(own.value)
    core = BatchedCore(_two_envs(_NanFor(marker)))
    with pytest.raises(ForecastContractError) as raised:
        core.step([action, action])
    assert str(raised.value) == str(own.value)
    envs = _two_envs(_NanFor(marker))
    reference = _two_envs("cvm")[0].step(action)
    out = BatchedCore(envs).step_slots({0: action, 1: action}, isolate=True)
    assert list(out) == [0, 1]
    assert str(out[1]) == str(own.value)
    obs0 = out[0][0]  # type: ignore[index]
    assert all(np.array_equal(obs0[k], reference[0][k]) for k in obs0)


def test_the_guard_accepts_only_the_forecast_it_was_given_for_one_check() -> None:
    env = build_env()
    env.reset(seed=0)
    guard = env.forecast_guard
    batch, rows = env.forecast_inputs()
    assert batch is not None
    good = guard.predict(env.predictor, batch)
    bad = Forecast(positions=np.full_like(good.positions, np.nan))
    guard.accept(bad)  # accepted as checked: the contract's rules are not run again
    assert guard.check(bad, rows, env.recorder) is bad
    with pytest.raises(ForecastContractError, match="are not finite"):
        guard.check(bad, rows, env.recorder)  # once only
    guard.accept(good)
    with pytest.raises(ForecastContractError, match="are not finite"):
        guard.check(bad, rows, env.recorder)  # another object: checked
    guard.accept(bad)
    env.forecast_inputs()  # a new request forgets it
    with pytest.raises(ForecastContractError, match="are not finite"):
        guard.check(bad, rows, env.recorder)
