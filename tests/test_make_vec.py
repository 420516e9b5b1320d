"""``gym.make_vec`` on ``ThorSim/WarehouseNav-v1``: the vector entry point gives the batched
vector env (equal to each env made by ``gym.make`` and stepped alone), the sync and async
modes still give Gymnasium's vector envs of ``gym.make`` envs with the metrics wrapper, and
``gym.make`` keeps that wrapper outside ``TimeLimit``."""

from __future__ import annotations

import hashlib
import json

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AsyncVectorEnv, SyncVectorEnv

import envs
from envs.episode_end import WRAPPER_SPEC, EpisodeMetricsAtEnd
from envs.vector_env import WarehouseNavVectorEnv, info_row

LIMIT = 6
"""max_episode_steps of these tests (2.4 s: every env truncates by it at least once)."""


def _digest(h: hashlib._Hash, obs: dict, reward: float, flags: tuple[bool, bool]) -> None:
    h.update(
        np.concatenate([np.asarray(obs[k], np.float64).ravel() for k in sorted(obs)]).tobytes()
    )
    h.update(np.float64(reward).tobytes())
    h.update(bytes([bool(flags[0]), bool(flags[1])]))


def _make_env_hashes(actions: np.ndarray, predictor: str) -> tuple[list[str], int]:
    """Each env from ``gym.make(..., max_episode_steps=LIMIT)`` alone (NEXT_STEP by hand)."""
    hashes, ends = [], 0
    for i in range(actions.shape[1]):
        env = gym.make(envs.ENV_ID, max_episode_steps=LIMIT, predictor=predictor)
        h = hashlib.sha256()
        obs, _ = env.reset(seed=7 + i)
        _digest(h, obs, 0.0, (False, False))
        ended = False
        for a in actions[:, i]:
            if ended:
                (obs, _), reward, term, trunc, ended = env.reset(), 0.0, False, False, False
            else:
                obs, reward, term, trunc, info = env.step(a)
                ended = term or trunc
                if ended:
                    ends += 1
                    h.update(json.dumps(info["episode_metrics"], sort_keys=True).encode())
            _digest(h, obs, reward, (term, trunc))
        hashes.append(h.hexdigest())
        env.close()
    return hashes, ends


@pytest.mark.parametrize("predictor", ["cvm", "tf-agent-action"])
def test_make_vec_on_the_main_id_is_the_batched_env_and_equals_gym_make(predictor: str) -> None:
    n_envs, n_steps = 3, 14
    actions = np.random.default_rng(2).uniform(-1, 1, (n_steps, n_envs, 2)).astype(np.float32)
    expected, ends = _make_env_hashes(actions, predictor)
    venv = gym.make_vec(
        envs.ENV_ID,
        num_envs=n_envs,
        vectorization_mode="vector_entry_point",
        max_episode_steps=LIMIT,
        predictor=predictor,
    )
    assert isinstance(venv, WarehouseNavVectorEnv)  # before: "has no vector entry point"
    hashes = [hashlib.sha256() for _ in range(n_envs)]
    obs, _ = venv.reset(seed=7)
    for i, h in enumerate(hashes):
        _digest(h, {k: v[i] for k, v in obs.items()}, 0.0, (False, False))
    got_ends = 0
    for a in actions:
        obs, rewards, terms, truncs, infos = venv.step(a)
        for i, h in enumerate(hashes):
            if terms[i] or truncs[i]:
                got_ends += 1
                metrics = info_row(infos, i)["episode_metrics"]
                h.update(json.dumps(metrics, sort_keys=True).encode())
            _digest(h, {k: v[i] for k, v in obs.items()}, rewards[i], (terms[i], truncs[i]))
    assert [h.hexdigest() for h in hashes] == expected
    assert got_ends == ends >= n_envs * 2  # 14 steps: two LIMIT-step episodes per env
    assert venv.n_predictor_calls == n_steps - ends // n_envs  # one call per step, none on resets
    venv.close()


def test_make_vec_defaults_to_the_vector_entry_point() -> None:
    venv = gym.make_vec(envs.ENV_ID, num_envs=2, predictor="cvm")
    assert isinstance(venv, WarehouseNavVectorEnv)
    assert venv.spec.kwargs["vectorization_mode"] == "vector_entry_point"
    venv.close()


def test_sync_make_vec_keeps_the_metrics_wrapper() -> None:
    venv = gym.make_vec(
        envs.ENV_ID, num_envs=2, vectorization_mode="sync", max_episode_steps=3, predictor="cvm"
    )
    assert isinstance(venv, SyncVectorEnv)
    assert all(isinstance(env, EpisodeMetricsAtEnd) for env in venv.envs)
    venv.reset(seed=1)
    for _ in range(3):
        _, _, terms, truncs, infos = venv.step(np.zeros((2, 2), np.float32))
    assert truncs.tolist() == [True, True] and not terms.any()
    assert infos["_episode_metrics"].tolist() == [True, True]
    assert infos["episode_metrics"]["success"].tolist() == [False, False]
    venv.close()


def test_async_make_vec_keeps_the_metrics_wrapper() -> None:
    venv = gym.make_vec(
        envs.ENV_ID, num_envs=1, vectorization_mode="async", max_episode_steps=2, predictor="none"
    )
    assert isinstance(venv, AsyncVectorEnv)
    venv.reset(seed=1)
    for _ in range(2):
        _, _, _, truncs, infos = venv.step(np.zeros((1, 2), np.float32))
    assert truncs.tolist() == [True]
    assert infos["_episode_metrics"].tolist() == [True]
    venv.close()


def test_gym_make_keeps_the_metrics_wrapper_outside_time_limit() -> None:
    spec = gym.spec(envs.ENV_ID)
    assert tuple(spec.additional_wrappers) == (WRAPPER_SPEC,)
    assert spec.additional_wrappers  # not empty, though make_vec's check counts none
    assert spec.vector_entry_point == envs.VECTOR_ENTRY_POINT
    env = gym.make(envs.ENV_ID, max_episode_steps=2, predictor="none")
    assert isinstance(env, EpisodeMetricsAtEnd)
    assert isinstance(env.env, gym.wrappers.TimeLimit)
    # the spec survives Gymnasium's JSON round trip with its wrapper
    assert gym.envs.registration.EnvSpec.from_json(spec.to_json()).additional_wrappers == (
        WRAPPER_SPEC,
    )
    with pytest.raises(gym.error.Error, match="with the wrappers argument"):
        gym.make_vec(envs.ENV_ID, vectorization_mode="vector_entry_point", wrappers=[lambda e: e])
