"""The forecast memo (predictors.forecast_memo): a learned predictor's forecasts with the
memo are the same bits as without it, rows are found only when every input bit is
equal, the counts are exact, a full memo starts again empty, and the env benchmark
starts every pass with an empty memo."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from envs.benchmark import env_steps_per_s
from envs.config import EnvConfig
from envs.warehouse_nav import WarehouseNavEnv
from predictors import memo_kernels
from predictors.checkpoint import load_predictor
from predictors.forecast_memo import ForecastMemo
from predictors.learned import TransformerPredictor
from predictors.protocol import Forecast, ObservedBatch
from predictors.registry import SHIPPED_DIR
from thor_sim.data.errors import DataError


def _predictor(name: str = "tf-agent-action") -> TransformerPredictor:
    return load_predictor(SHIPPED_DIR / f"{name}.pt")  # type: ignore[return-value]


def _batch(p: TransformerPredictor, b: int, seed: int) -> ObservedBatch:
    rng = np.random.default_rng(seed)
    positions = np.cumsum(rng.normal(0, 0.3, (b, p.obs_len, 2)), axis=1) + 5.0
    velocities = np.diff(positions, axis=1, prepend=positions[:, :1]) / p.dt
    actions = np.array(p.vocabulary.global_actions())
    classes = np.flatnonzero(np.array(p.vocabulary.class_lookup()) >= 0)
    return ObservedBatch(
        observed=np.ones((b, p.obs_len), bool),
        positions=positions,
        velocities=velocities,
        actions=rng.choice(actions, (b, p.obs_len)).astype(np.int64),
        agent_class=rng.choice(classes, b).astype(np.int64),
        dt=p.dt,
    )


def _rows(batch: ObservedBatch, rows: list[int]) -> ObservedBatch:
    r = np.asarray(rows)
    return ObservedBatch(
        observed=batch.observed[r],
        positions=batch.positions[r],
        velocities=batch.velocities[r],
        actions=batch.actions[r],
        agent_class=batch.agent_class[r],
        dt=batch.dt,
    )


def _same(a: Forecast, b: Forecast) -> bool:
    probs = (a.action_probs is None and b.action_probs is None) or np.array_equal(
        a.action_probs, b.action_probs
    )
    return np.array_equal(a.positions, b.positions, equal_nan=True) and probs


@pytest.mark.parametrize("name", ["tf-agent-action", "mtl-agent-action", "act", "tf"])
def test_forecasts_with_the_memo_are_the_same_bits_and_the_counts_are_exact(name: str) -> None:
    with_memo, without = _predictor(name), _predictor(name)
    without.memo = None
    batch = _batch(with_memo, 12, seed=1)
    first = _rows(batch, [0, 1, 2, 3, 4])
    assert _same(with_memo.predict(first), without.predict(first))
    assert (with_memo.memo.stats.hits, with_memo.memo.stats.misses) == (0, 5)
    # 3 rows seen (in another order, at other positions) and 4 new ones
    mixed = _rows(batch, [7, 3, 0, 8, 4, 9, 10])
    assert _same(with_memo.predict(mixed), without.predict(mixed))
    assert (with_memo.memo.stats.hits, with_memo.memo.stats.misses) == (3, 9)
    assert len(with_memo.memo) == 9
    assert _same(with_memo.predict(batch), without.predict(batch))  # 9 seen, 3 new
    assert (with_memo.memo.stats.hits, with_memo.memo.stats.misses) == (12, 12)
    assert with_memo.memo.stats.hit_rate == 0.5


def test_a_row_differing_in_one_bit_is_computed_not_found() -> None:
    p = _predictor()
    batch = _batch(p, 1, seed=2)
    p.predict(batch)
    positions = batch.positions.copy()
    positions[0, 3, 1] = np.nextafter(positions[0, 3, 1], np.inf)  # one ulp
    nudged = ObservedBatch(
        observed=batch.observed,
        positions=positions,
        velocities=batch.velocities,
        actions=batch.actions,
        agent_class=batch.agent_class,
        dt=batch.dt,
    )
    p.predict(nudged)
    assert (p.memo.stats.hits, p.memo.stats.misses) == (0, 2)
    p.predict(nudged)
    assert p.memo.stats.hits == 1


def test_a_hash_collision_is_a_miss() -> None:
    keys = np.zeros((4, 3), np.uint64)
    slots = np.full(8, -1, np.int64)
    hashes = np.zeros(8, np.uint64)
    keys[0] = (1, 2, 3)
    h = np.uint64(5)
    slots[5], hashes[5] = 0, h
    same = np.array([[1, 2, 3]], np.uint64)
    other = np.array([[1, 2, 4]], np.uint64)
    assert memo_kernels.find(same, 0, h, keys, slots, hashes) == (0, 5)
    # the same hash, another key: not found; the probe stops at the next empty slot
    assert memo_kernels.find(other, 0, h, keys, slots, hashes) == (-1, 6)


def test_a_full_memo_starts_again_empty_and_stays_exact() -> None:
    p, ref = _predictor(), _predictor()
    ref.memo = None
    p.memo = ForecastMemo(p.memo.obs_len, p.memo.pred_len, p.memo.n_logits, capacity=4)
    batch = _batch(p, 6, seed=3)
    assert _same(p.predict(_rows(batch, [0, 1, 2, 3])), ref.predict(_rows(batch, [0, 1, 2, 3])))
    assert len(p.memo) == 4
    assert _same(p.predict(_rows(batch, [4, 0])), ref.predict(_rows(batch, [4, 0])))
    assert len(p.memo) == 1  # row 0 was found (copied first), then row 4 refilled it
    assert (p.memo.stats.hits, p.memo.stats.misses) == (1, 5)
    assert _same(p.predict(_rows(batch, [0, 4])), ref.predict(_rows(batch, [0, 4])))
    assert (p.memo.stats.hits, p.memo.stats.misses) == (2, 6)


def test_the_same_row_twice_in_a_batch_is_stored_once() -> None:
    p, ref = _predictor(), _predictor()
    ref.memo = None
    batch = _rows(_batch(p, 3, seed=4), [1, 1, 2])
    assert _same(p.predict(batch), ref.predict(batch))
    assert len(p.memo) == 2


def test_inputs_of_other_dtypes_and_bad_rows_bypass_the_memo() -> None:
    p, ref = _predictor(), _predictor()
    ref.memo = None
    batch = _batch(p, 3, seed=5)
    as_int32 = ObservedBatch(
        observed=batch.observed,
        positions=batch.positions,
        velocities=batch.velocities,
        actions=batch.actions.astype(np.int32),
        agent_class=batch.agent_class,
        dt=batch.dt,
    )
    assert _same(p.predict(as_int32), ref.predict(as_int32))
    assert len(p.memo) == 0 and p.memo.stats.misses == 0
    p.predict(_rows(batch, [0]))
    bad_actions = batch.actions.copy()
    bad_actions[2, 4] = 99  # outside every vocabulary
    bad = ObservedBatch(
        observed=batch.observed,
        positions=batch.positions,
        velocities=batch.velocities,
        actions=bad_actions,
        agent_class=batch.agent_class,
        dt=batch.dt,
    )
    with pytest.raises(DataError) as with_memo:
        p.predict(bad)
    with pytest.raises(DataError) as without:
        ref.predict(bad)
    assert str(with_memo.value) == str(without.value)
    assert len(p.memo) == 1  # nothing of the refused batch was kept


def test_a_pickled_memo_is_empty_with_the_same_sizes() -> None:
    p = _predictor()
    p.predict(_batch(p, 4, seed=6))
    copy = pickle.loads(pickle.dumps(p.memo))
    assert len(p.memo) == 4 and len(copy) == 0
    assert (copy.obs_len, copy.pred_len, copy.n_logits, copy.capacity) == (
        p.memo.obs_len,
        p.memo.pred_len,
        p.memo.n_logits,
        p.memo.capacity,
    )


def test_env_episodes_are_the_same_bits_with_and_without_the_memo() -> None:
    """The same seeded episode twice: the second finds every forecast of the first."""
    cfg = EnvConfig.from_kwargs(predictor="tf-agent-action", time_limit=8.0)
    envs = WarehouseNavEnv(config=cfg), WarehouseNavEnv(config=cfg)
    envs[1].predictor.memo = None
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (20, 2)).astype(np.float32)
    memo = envs[0].predictor.memo
    for episode in range(2):
        obs = [env.reset(seed=7)[0] for env in envs]
        for a in actions:
            assert all(np.array_equal(obs[0][k], obs[1][k]) for k in obs[0])
            steps = [env.step(a) for env in envs]
            obs = [s[0] for s in steps]
            if steps[0][2] or steps[0][3]:
                break
        if episode == 0:
            seen = memo.stats.misses
            assert memo.stats.hits == 0 and seen > 0
    assert (memo.stats.hits, memo.stats.misses) == (seen, seen)


def test_every_benchmark_pass_starts_with_an_empty_memo() -> None:
    """A clock that makes the second pass the best: its hit rate is that of a first pass."""
    durations = iter([0.0, 10.0, 10.0, 11.0])  # pass 1 takes 10 s, pass 2 takes 1 s

    def clock() -> float:
        return next(durations)

    one_pass = env_steps_per_s("tf-agent-action", n_steps=100, repeats=1)[2]
    two_passes = env_steps_per_s("tf-agent-action", n_steps=100, repeats=2, clock=clock)[2]
    assert one_pass is not None and 0.0 <= one_pass < 0.9
    assert two_passes == one_pass
    assert env_steps_per_s("cvm", n_steps=100, repeats=1)[2] is None


@pytest.mark.parametrize(
    ("field", "value"), [("actions", 99), ("actions", -2), ("agent_class", -1)]
)
def test_an_index_that_is_no_global_action_or_class_is_a_data_error(field: str, value: int) -> None:
    """Before: 99 raised an IndexError and a class of -1 silently read the last class."""
    for memo in (True, False):
        p = _predictor()
        if not memo:
            p.memo = None
        batch = _batch(p, 2, seed=8)
        bad = getattr(batch, field).copy()
        bad[(1, 3) if field == "actions" else 1] = value
        parts = {f: getattr(batch, f) for f in ("observed", "positions", "velocities")}
        parts.update({"actions": batch.actions, "agent_class": batch.agent_class, field: bad})
        with pytest.raises(DataError, match=rf"indices \[{value}\] are not global"):
            p.predict(ObservedBatch(**parts, dt=batch.dt))
