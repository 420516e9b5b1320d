"""The batched core as a Gymnasium VectorEnv: the per-env WarehouseNavEnv path is the
reference, and the vector env gives identical observations, rewards and flags."""

from __future__ import annotations

import hashlib
import json

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import envs
from envs.config import EnvConfig
from envs.episode_checks import ResetNeeded
from envs.vector import BatchedCore
from envs.vector_env import WarehouseNavVectorEnv, info_row
from envs.warehouse_nav import WarehouseNavEnv
from predictors import get_predictor

SEED = 11


def _digest(h: hashlib._Hash, obs: dict, reward: float, term: bool, trunc: bool) -> None:
    flat = np.concatenate([np.asarray(obs[k], dtype=np.float64).ravel() for k in sorted(obs)])
    h.update(flat.tobytes())
    h.update(np.float64(reward).tobytes())
    h.update(bytes([term, trunc]))


def _actions(n_steps: int, n_envs: int) -> np.ndarray:
    rng = np.random.default_rng(5)
    return rng.uniform(-1.0, 1.0, size=(n_steps, n_envs, 2)).astype(np.float32)


def _per_env_hashes(config: EnvConfig, n_steps: int, n_envs: int) -> tuple[list[str], int]:
    """The reference: each env alone, ``NEXT_STEP`` autoreset done by hand."""
    actions = _actions(n_steps, n_envs)
    hashes, episodes = [], 0
    for i in range(n_envs):
        env = WarehouseNavEnv(config)
        h = hashlib.sha256()
        obs, _ = env.reset(seed=SEED + i)
        _digest(h, obs, 0.0, False, False)
        ended = False
        for t in range(n_steps):
            if ended:
                obs, _ = env.reset()
                reward, term, trunc, ended = 0.0, False, False, False
            else:
                obs, reward, term, trunc, info = env.step(actions[t, i])
                ended = term or trunc
                if ended:
                    episodes += 1
                    h.update(json.dumps(info["episode_metrics"], sort_keys=True).encode())
            _digest(h, obs, reward, term, trunc)
        hashes.append(h.hexdigest())
    return hashes, episodes


def _vector_hashes(config: EnvConfig, n_steps: int, n_envs: int) -> tuple[list[str], int]:
    actions = _actions(n_steps, n_envs)
    venv = WarehouseNavVectorEnv(n_envs, config)
    hs = [hashlib.sha256() for _ in range(n_envs)]
    obs, _ = venv.reset(seed=SEED)
    for i in range(n_envs):
        _digest(hs[i], {k: v[i] for k, v in obs.items()}, 0.0, False, False)
    for t in range(n_steps):
        obs, rewards, terms, truncs, infos = venv.step(actions[t])
        for i in range(n_envs):
            if terms[i] or truncs[i]:
                hs[i].update(
                    json.dumps(info_row(infos, i)["episode_metrics"], sort_keys=True).encode()
                )
            one = {k: v[i] for k, v in obs.items()}
            _digest(hs[i], one, float(rewards[i]), bool(terms[i]), bool(truncs[i]))
    assert venv.n_predictor_calls == n_steps  # one batched call per step
    return [h.hexdigest() for h in hs], 0


def _config(name: str, **kw: object) -> EnvConfig:
    return EnvConfig(predictor=get_predictor(name), **kw)  # type: ignore[arg-type]


@pytest.mark.parametrize("name", ["cvm", "tf-agent-action"])
def test_vector_env_equals_the_per_env_path(name: str) -> None:
    config = _config(name, time_limit=6.0)  # 15-step episodes: resets inside the run
    reference, episodes = _per_env_hashes(config, 60, 4)
    assert episodes >= 8
    assert _vector_hashes(config, 60, 4)[0] == reference


@pytest.mark.slow
@pytest.mark.parametrize("name", ["cvm", "tf-agent-action"])
def test_vector_env_equals_the_per_env_path_400_steps_8_envs(name: str) -> None:
    config = _config(name)
    reference, _ = _per_env_hashes(config, 400, 8)
    assert _vector_hashes(config, 400, 8)[0] == reference


def test_same_step_autoreset_gives_final_obs_and_the_reset_obs() -> None:
    config = _config("cvm", time_limit=1.2)  # 3 steps
    venv = WarehouseNavVectorEnv(2, config, autoreset_mode="SameStep")
    assert venv.metadata["autoreset_mode"] is AutoresetMode.SAME_STEP
    ref = [WarehouseNavEnv(config) for _ in range(2)]
    venv.reset(seed=[4, 9])
    for env, seed in zip(ref, [4, 9], strict=True):
        env.reset(seed=seed)
    action = np.array([[0.5, 0.1], [0.3, -0.2]], dtype=np.float32)
    for _ in range(3):
        obs, _, _, truncs, infos = venv.step(action)
        last = [env.step(a) for env, a in zip(ref, action, strict=True)]
    assert truncs.tolist() == [True, True]
    for i, env in enumerate(ref):
        final = info_row(infos, i)["final_obs"]
        assert all(np.array_equal(final[k], last[i][0][k]) for k in final)
        assert info_row(infos, i)["final_info"]["episode_metrics"] == last[i][4]["episode_metrics"]
        again, _ = env.reset()  # the same unseeded reset the vector env made
        assert all(np.array_equal(obs[k][i], again[k]) for k in again)


def test_disabled_autoreset_needs_a_masked_reset() -> None:
    config = _config("cvm", time_limit=0.8)  # 2 steps
    venv = WarehouseNavVectorEnv(2, config, autoreset_mode=AutoresetMode.DISABLED)
    venv.reset(seed=0)
    zero = np.zeros((2, 2), dtype=np.float32)
    venv.step(zero)
    _, _, _, truncs, _ = venv.step(zero)
    assert truncs.tolist() == [True, True]
    with pytest.raises(ResetNeeded, match="after the episode ended"):
        venv.step(zero)
    mask = np.array([False, True])
    obs, infos = venv.reset(seed=[None, 7], options={"reset_mask": mask})
    assert infos["_recording"].tolist() == [False, True]
    expected, _ = WarehouseNavEnv(config).reset(seed=7)
    assert all(np.array_equal(obs[k][1], expected[k]) for k in expected)
    with pytest.raises(ResetNeeded):  # env 0 still ended
        venv.step(zero)
    with pytest.raises(ValueError, match=r"reset_mask'\] must be a bool array of shape \(2,\)"):
        venv.reset(options={"reset_mask": np.array([1, 0])})


def test_max_episode_steps_ends_with_the_metrics_of_gym_make() -> None:
    venv = WarehouseNavVectorEnv(1, _config("cvm"), max_episode_steps=3)
    own = gym.make(envs.ENV_ID, config=_config("cvm"), max_episode_steps=3)
    venv.reset(seed=2)
    own.reset(seed=2)
    action = np.array([[0.4, 0.0]], dtype=np.float32)
    for _ in range(3):
        _, _, _, truncs, infos = venv.step(action)
        *_, own_trunc, info = own.step(action[0])
    assert truncs.tolist() == [own_trunc] == [True]
    assert info_row(infos, 0)["episode_metrics"] == info["episode_metrics"]
    with pytest.raises(ValueError, match="max_episode_steps must be a positive integer"):
        WarehouseNavVectorEnv(1, _config("cvm"), max_episode_steps=0)


def test_make_vec_returns_the_batched_vector_env() -> None:
    venv = gym.make_vec(
        envs.VECTOR_SPEC, num_envs=3, vectorization_mode="vector_entry_point", predictor="cvm"
    )
    assert isinstance(venv, WarehouseNavVectorEnv)
    assert venv.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP
    obs, _ = venv.reset(seed=1)
    assert obs["pose"].shape == (3, 3)
    assert venv.observation_space.contains(obs)
    venv.close()
    with pytest.raises(ValueError, match="autoreset_mode must be one of"):
        WarehouseNavVectorEnv(1, _config("cvm"), autoreset_mode="Later")


class _FailsOnSecond:
    """cvm, except that a batch whose first row is at x > 0 raises (env 1's people)."""

    def __init__(self, marker: float) -> None:
        self._inner = get_predictor("cvm")
        self._marker = marker
        self.needs_future = False

    def predict(self, batch):  # noqa: ANN001, ANN201 - the predictor protocol
        if np.any(np.isclose(batch.positions[..., -1, 0], self._marker)):
            raise RuntimeError("boom")
        return self._inner.predict(batch)

    def __getattr__(self, name: str):  # noqa: ANN204
        return getattr(self._inner, name)


def test_isolated_step_fails_only_the_env_whose_forecast_fails() -> None:
    base = _config("cvm")
    ref = [WarehouseNavEnv(base) for _ in range(2)]
    for i, env in enumerate(ref):
        env.reset(seed=20 + i)
    action = np.zeros(2, dtype=np.float32)
    expected0 = ref[0].step(action)
    ref[1].advance(action)
    batch1, _ = ref[1].forecast_inputs()
    assert batch1 is not None
    envs_ = [WarehouseNavEnv(base) for _ in range(2)]
    for i, env in enumerate(envs_):
        env.reset(seed=20 + i)
    core = BatchedCore(envs_)
    failing = _FailsOnSecond(float(batch1.positions[0, -1, 0]))
    core.bases[0].predictor = failing  # type: ignore[misc]
    out = core.step_slots({0: action, 1: action}, isolate=True)
    assert "predict raised RuntimeError: boom" in str(out[1])
    obs0 = out[0][0]  # type: ignore[index]
    assert all(np.array_equal(obs0[k], expected0[0][k]) for k in obs0)
    assert out[0][1] == expected0[1]  # type: ignore[index]


def test_stack_infos_is_gymnasiums_layout_with_whole_metrics() -> None:
    from envs.vector_env import stack_infos

    rows = [
        {"d": 1.5, "n": 2, "r": {"a": 0.5}, "episode_metrics": {"min_ttc": None}},
        None,
        {"d": 2.5, "n": 3, "r": {"a": -1.0}, "pose": (1.0, 2.0, 0.0)},
    ]
    infos = stack_infos(rows)
    assert infos["d"].tolist() == [1.5, 0.0, 2.5] and infos["d"].dtype == np.float64
    assert infos["_d"].tolist() == [True, False, True]
    assert infos["n"].tolist() == [2, 0, 3] and infos["n"].dtype == np.int64
    assert infos["r"]["a"].tolist() == [0.5, 0.0, -1.0]
    assert infos["_r"].tolist() == [True, False, True]
    assert infos["episode_metrics"].tolist() == [{"min_ttc": None}, None, None]
    assert infos["_episode_metrics"].tolist() == [True, False, False]
    assert infos["pose"].tolist() == [None, None, (1.0, 2.0, 0.0)]
    assert info_row(infos, 0) == rows[0]
    assert info_row(infos, 1) == {}
    same = stack_infos([{"d": 1.0, "n": 1}, {"d": 2.0, "n": 5}])  # the fast path
    assert same["d"].tolist() == [1.0, 2.0] and same["_n"].tolist() == [True, True]
