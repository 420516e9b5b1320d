"""BatchedForecastVecEnv: one predictor call per step, identical to stepping envs alone."""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium.wrappers import FlattenObservation

from agents.training.vec import BatchedForecastVecEnv, concat_batches, make_vec_env, split_forecast
from envs.warehouse_nav import WarehouseNavEnv
from predictors import Forecast, ObservedBatch

TINY = {"time_limit": 6.0, "n_people": 4, "n_rays": 8}


def _batch(b: int, future: bool = False, dt: float = 0.4) -> ObservedBatch:
    pos = np.arange(b * 8 * 2, dtype=float).reshape(b, 8, 2)
    return ObservedBatch(
        positions=pos,
        velocities=pos * 0.1,
        actions=np.zeros((b, 8), dtype=np.int64),
        agent_class=np.arange(b),
        dt=dt,
        future_positions=np.zeros((b, 12, 2)) if future else None,
        future_actions=np.zeros((b, 12), dtype=np.int64) if future else None,
    )


def test_concat_and_split_roundtrip():
    a, b = _batch(2), _batch(3)
    batch, offsets = concat_batches([a, b])
    assert len(batch) == 5 and offsets.tolist() == [0, 2, 5]
    np.testing.assert_array_equal(batch.positions[2:], b.positions)
    fc = Forecast(positions=np.arange(5 * 12 * 2, dtype=float).reshape(5, 12, 2), action_probs=None)
    parts = split_forecast(fc, offsets)
    assert [len(p.positions) for p in parts] == [2, 3]
    np.testing.assert_array_equal(parts[1].positions, fc.positions[2:])
    assert parts[0].action_probs is None


def test_concat_errors():
    with pytest.raises(ValueError, match="at least one"):
        concat_batches([])
    with pytest.raises(ValueError, match="different dt"):
        concat_batches([_batch(1), _batch(1, dt=0.5)])
    with pytest.raises(ValueError, match="logged future"):
        concat_batches([_batch(1, future=True), _batch(1)])


def test_rejects_foreign_envs_and_wrappers():
    import gymnasium as gym

    with pytest.raises(ValueError, match="WarehouseNavEnv"):
        BatchedForecastVecEnv([lambda: gym.make("CartPole-v1").unwrapped])
    with pytest.raises(ValueError, match="only observation wrappers"):
        BatchedForecastVecEnv([lambda: gym.wrappers.ClipReward(WarehouseNavEnv(**TINY), -1, 1)])
    with pytest.raises(ValueError, match="n_envs"):
        make_vec_env(TINY, 0)


def test_vec_env_matches_single_envs_and_batches_predictor():
    n, steps = 3, 20
    venv = make_vec_env({**TINY, "predictor": "cvm"}, n, seed=5)
    singles = [FlattenObservation(WarehouseNavEnv(**TINY, predictor="cvm")) for _ in range(n)]
    obs = venv.reset()
    single_obs = [env.reset(seed=5 + i)[0] for i, env in enumerate(singles)]
    np.testing.assert_array_equal(obs, np.stack(single_obs))
    rng = np.random.default_rng(0)
    for _ in range(steps):
        actions = rng.uniform(-1, 1, size=(n, 2)).astype(np.float32)
        obs, rewards, dones, infos = venv.step(actions)
        for i, env in enumerate(singles):
            o, r, term, trunc, info = env.step(actions[i])
            assert rewards[i] == np.float32(r)
            assert dones[i] == (term or trunc)
            if term or trunc:
                np.testing.assert_array_equal(infos[i]["terminal_observation"], o)
                assert infos[i]["TimeLimit.truncated"] == (trunc and not term)
                assert "episode_metrics" in infos[i]
                o, _ = env.reset()
            np.testing.assert_array_equal(obs[i], o)
    assert 0 < venv.n_predictor_calls <= steps


@pytest.mark.parametrize("n_workers", [1, 2])
def test_training_envs_report_the_outcome_only(n_workers: int) -> None:
    """episode_report=False: the same episodes; at each end only success, timeout and
    collision, equal to the full report's."""
    config = {**TINY, "predictor": "cvm"}
    lean = make_vec_env(config, 2, seed=7, n_workers=n_workers, episode_report=False)
    full = make_vec_env(config, 2, seed=7)
    lean.reset(), full.reset()
    rng = np.random.default_rng(1)
    ends = 0
    for _ in range(60):
        actions = rng.uniform(-1, 1, size=(2, 2)).astype(np.float32)
        obs_l, rew_l, done_l, info_l = lean.step(actions)
        obs_f, rew_f, done_f, info_f = full.step(actions)
        np.testing.assert_array_equal(obs_l, obs_f)
        np.testing.assert_array_equal(rew_l, rew_f)
        for i in np.flatnonzero(done_f):
            short, report = info_l[i]["episode_metrics"], info_f[i]["episode_metrics"]
            assert set(short) == {"success", "timeout", "collision"}
            for key in short:
                assert short[key] == report[key], key
            ends += 1
    lean.close()
    assert ends >= 2


def test_episode_report_must_be_a_bool():
    with pytest.raises(ValueError, match="episode_report must be true or false"):
        make_vec_env({**TINY, "predictor": "cvm"}, 1, episode_report="no")


def test_episode_seed_schedule_restarts_on_reset():
    venv = make_vec_env(TINY, 1, episode_seeds=[3, 4])
    first = venv.reset()
    np.testing.assert_array_equal(
        first[0], FlattenObservation(WarehouseNavEnv(**TINY)).reset(seed=3)[0]
    )
    seen = []
    for _ in range(100):
        obs, _, dones, _ = venv.step(np.zeros((1, 2), np.float32))
        if dones[0]:
            seen.append(obs[0])
        if len(seen) == 2:
            break
    np.testing.assert_array_equal(
        seen[0], FlattenObservation(WarehouseNavEnv(**TINY)).reset(seed=4)[0]
    )
    np.testing.assert_array_equal(seen[1], first[0])  # cycles back to seed 3
    np.testing.assert_array_equal(venv.reset(), first)
    with pytest.raises(ValueError, match="exactly one env"):
        make_vec_env(TINY, 2, episode_seeds=[1])


def _run(env, first_seed, resets):
    """Observations of ``resets`` episodes of 3 steps each: a seeded first reset, then
    ``resets`` calls ``reset(**kwargs)`` from the list (kwargs or None = unseeded)."""
    obs, info = env.reset(seed=first_seed)
    out = [(obs, info)]
    for kwargs in resets:
        for _ in range(3):
            env.step(np.array([0.5, 0.1], np.float32))
        if kwargs == "prepare":
            env.prepare_reset()
            continue
        out.append(env.reset(**(kwargs or {})))
    return out


def _assert_same(a, b):
    assert len(a) == len(b)
    for (obs_a, info_a), (obs_b, info_b) in zip(a, b, strict=True):
        assert info_a == info_b
        for key in obs_a:
            np.testing.assert_array_equal(obs_a[key], obs_b[key])


def test_prepared_reset_draws_what_reset_would():
    """prepare_reset draws the next unseeded reset's episode ahead: unseeded resets give
    the same episodes with or without it; a seeded reset or one with options (which puts
    the generator back) is unaffected, and so is every reset after it."""
    goal = {"options": {"goal": (0.0, 0.0)}}
    plain = [None, None, goal, None, {"seed": 9}, None]
    ahead = ["prepare", None, "prepare", None, "prepare", "prepare", goal, "prepare", None]
    ahead += ["prepare", {"seed": 9}, "prepare", None]
    env_a, env_b = WarehouseNavEnv(**TINY), WarehouseNavEnv(**TINY)
    _assert_same(_run(env_a, 2, plain), _run(env_b, 2, ahead))
    fresh = WarehouseNavEnv(**TINY)
    assert fresh.prepare_reset() is False  # before the first reset: nothing to draw from
    fresh.reset(seed=1)
    assert fresh.prepare_reset() is True
    assert fresh.prepare_reset() is False  # one draw waits already


def test_prepared_reset_keeps_a_failed_draw(monkeypatch):
    """A draw that fails ahead fails the reset it stands for, after the same draws."""
    env_a, env_b = WarehouseNavEnv(**TINY), WarehouseNavEnv(**TINY)
    env_a.reset(seed=4)
    env_b.reset(seed=4)
    real = env_b.sampler.sample
    calls = []

    def failing_once(rng, options):
        calls.append(1)
        if len(calls) == 1:
            rng.uniform()  # consumes draws, as a failed route search does
            raise ValueError("could not sample a collision-free robot start")
        return real(rng, options)

    monkeypatch.setattr(env_b.sampler, "sample", failing_once)
    env_b.prepare_reset()
    with pytest.raises(ValueError, match="could not sample"):
        env_b.reset()
    env_a.np_random.uniform()  # the same consumption without the failure
    obs_a, _ = env_a.reset()
    obs_b, _ = env_b.reset()
    for key in obs_a:
        np.testing.assert_array_equal(obs_a[key], obs_b[key])


def test_vec_env_prepares_resets_until_told_to_stop():
    venv = make_vec_env(TINY, 3, seed=1)
    venv.reset()
    polls = iter([False, True])
    assert venv.prepare_resets(stop=lambda: next(polls)) == 1  # stopped before the second
    assert venv.prepare_resets(stop=lambda: False) == 2  # the first is already drawn
    assert venv.prepare_resets(stop=lambda: False) == 0
    scheduled = make_vec_env(TINY, 1, episode_seeds=[3])
    scheduled.reset()
    assert scheduled.prepare_resets(stop=lambda: False) == 0  # seeded resets: nothing ahead


def test_prepare_resets_builds_the_mpc_fields_of_the_next_episodes():
    """With the MPC as reference planner, prepare_resets also builds the planning fields
    to each prepared goal (cached: the episode's first decision finds them), stopping
    between the draw and the fields when told to; stepping with prepares in between gives
    the same observations and rewards as without."""
    from thor_sim.world import fields

    venv = make_vec_env(TINY, 2, seed=1, reference="predictive-mpc")
    venv.reset()
    fields._GOALS.clear()  # noqa: SLF001 - the cache under test
    polls = iter([False, True])
    assert venv.prepare_resets(stop=lambda: next(polls)) == 1  # env 0 drawn, fields not yet
    assert len(fields._GOALS) == 0  # noqa: SLF001
    assert venv.prepare_resets(stop=lambda: False) == 1  # env 0's fields, env 1 drawn + fields
    goals = [base.prepared_goal for base in venv._bases]  # noqa: SLF001
    assert all(g is not None and g.shape == (2,) for g in goals)
    cached = dict(fields._GOALS)  # noqa: SLF001
    assert 1 <= len(cached) <= 2
    layout = venv._bases[0].layout  # noqa: SLF001
    for goal in goals:
        assert any(fields.planning_fields(layout, goal) is f for f in cached.values())
    assert venv.prepare_resets(stop=lambda: False) == 0
    assert len(fields._GOALS) == len(cached)  # noqa: SLF001 - nothing built twice

    plain = make_vec_env(TINY, 2, seed=3, reference="predictive-mpc")
    ahead = make_vec_env(TINY, 2, seed=3, reference="predictive-mpc")
    obs_p, obs_a = plain.reset(), ahead.reset()
    rng = np.random.default_rng(0)
    resets = 0
    for _ in range(40):
        actions = rng.uniform(-1, 1, size=(2, 2)).astype(np.float32)
        fields._GOALS.clear()  # noqa: SLF001 - each env builds its own, or finds them ahead
        ahead.prepare_resets(stop=lambda: False)
        plain.step_async(actions)
        ahead.step_async(actions)
        (obs_p, rew_p, done_p, _), (obs_a, rew_a, done_a, _) = plain.step_wait(), ahead.step_wait()
        np.testing.assert_array_equal(obs_p, obs_a)
        np.testing.assert_array_equal(rew_p, rew_a)
        np.testing.assert_array_equal(done_p, done_a)
        resets += int(done_p.sum())
    assert resets >= 2  # the comparison crossed episode boundaries
