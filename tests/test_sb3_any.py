"""Any plain stable-baselines3 zip evaluates by path without policy.json: PPO (Dict and
flattened observations), A2C, SAC, TD3 trained here with plain SB3 code; the observation
handling comes from the zip's plain JSON (nothing is unpickled) and is checked against the
env; DQN (discrete actions) and mismatched spaces are refused naming the entry."""

from __future__ import annotations

import json
import pickle

import gymnasium as gym
import numpy as np
import pytest
from conftest import build_env
from typer.testing import CliRunner

from agents.episodes import rollout
from agents.policy_files.trained import PolicyFileError, TrainedPolicy
from agents.registry import get_policy
from thor_sim.cli.main import app

sb3 = pytest.importorskip("stable_baselines3")
runner = CliRunner()
SMALL = {"n_people": 2, "n_rays": 8, "predictor": "none", "time_limit": 4.0}


def _env(flat: bool = False, **config):
    env = build_env(**{**SMALL, **config})
    return gym.wrappers.FlattenObservation(env) if flat else env


_TRAINED: dict[tuple, object] = {}


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    """train(algo, flat, **config): a tiny model trained once per module with plain SB3."""

    def train(algo: str, flat: bool, **config):
        key = (algo, flat, tuple(sorted(config.items())))
        if key not in _TRAINED:
            _TRAINED[key] = _train(algo, flat, tmp_path_factory.mktemp(algo), **config)
        return _TRAINED[key]

    yield train
    _TRAINED.clear()


def _train(algo: str, flat: bool, tmp_path, **config):
    """A tiny model trained with plain SB3 code, saved as tmp_path/<name>/model.zip."""
    env = _env(flat, **config)
    policy = "MlpPolicy" if flat else "MultiInputPolicy"
    common = {"policy_kwargs": {"net_arch": [16]}, "seed": 0, "device": "cpu"}
    if algo == "ppo":
        model = sb3.PPO(policy, env, n_steps=64, batch_size=32, n_epochs=1, **common)
    elif algo == "a2c":
        model = sb3.A2C(policy, env, n_steps=8, **common)
    else:
        cls = {"sac": sb3.SAC, "td3": sb3.TD3}[algo]
        model = cls(policy, env, learning_starts=64, batch_size=16, buffer_size=300, **common)
    model.learn(128)
    out = tmp_path / f"{algo}-{'flat' if flat else 'dict'}"
    out.mkdir()
    model.save(out / "model.zip")
    assert not (out / "policy.json").exists()
    return out, cls_of(algo)


def cls_of(algo: str):
    return {"ppo": sb3.PPO, "a2c": sb3.A2C, "sac": sb3.SAC, "td3": sb3.TD3}[algo]


@pytest.mark.parametrize(
    ("algo", "flat"),
    [("ppo", False), ("ppo", True), ("a2c", False), ("sac", False), ("td3", True)],
)
def test_plain_sb3_zip_evaluates_by_path(algo, flat, models, monkeypatch):
    out, cls = models(algo, flat)
    reference = cls.load(out / "model.zip", device="cpu")  # SB3's own (unpickling) load
    env = _env()
    # the safe loader unpickles nothing: with pickle's loaders broken it still loads
    import cloudpickle

    def refuse(*args, **kwargs):
        raise AssertionError("unpickled")

    monkeypatch.setattr(cloudpickle, "loads", refuse)
    monkeypatch.setattr(pickle, "loads", refuse)
    policy = get_policy(out, env_config=env.config)
    monkeypatch.undo()
    assert isinstance(policy, TrainedPolicy) and not policy.trusted
    assert policy.dict_observation is (not flat)
    assert policy.metadata["algo"] == algo and policy.metadata["source"] == "sb3-zip"
    obs, _ = env.reset(seed=3)
    flatten = gym.wrappers.FlattenObservation(_env()).observation
    for _ in range(6):  # the same actions as SB3's own load, step by step
        ours, _ = policy.predict(obs, deterministic=True)
        theirs, _ = reference.predict(flatten(obs) if flat else obs, deterministic=True)
        np.testing.assert_array_equal(ours, theirs)
        obs, _, terminated, truncated, _ = env.step(ours)
        if terminated or truncated:
            break
    # batched observations (a leading env axis) too
    batch = {k: np.stack([v, v]) for k, v in obs.items()}
    assert policy.predict(batch, deterministic=True)[0].shape == (2, 2)
    metrics = rollout(_env(), policy, seed=1)
    assert metrics["episode_steps"] >= 1 and "collision" in metrics


def test_plain_dict_zip_evaluates_from_the_command_line(models):
    """`thor-sim policy evaluate --policy DIR` on a zip without policy.json (was: 'policy.json
    is missing')."""
    out, _ = models("ppo", False, n_people=8, n_rays=16)
    result = runner.invoke(
        app,
        [
            "policy",
            "eval",
            "--policy",
            str(out),
            "--episodes",
            "1",
            "--predictor",
            "none",
            "--env",
            "time_limit=2.0",
            "--json",
        ],
    )
    assert result.exit_code == 0, result.output + result.stderr
    assert json.loads(result.stdout)["n_episodes"] == 1


def test_mismatched_dict_entry_is_named(models):
    out, _ = models("ppo", False)
    with pytest.raises(
        PolicyFileError,
        match=r"observation entry 'ranges' has shape \(8,\) in the model but \(16,\) in this env",
    ):
        get_policy(out, env_config=_env(n_rays=16).config)
    with pytest.raises(
        PolicyFileError, match=r"observation entry 'ranges' high is 5.0 in the model but 7.0"
    ):
        get_policy(out, env_config=_env(ray_range=7.0).config)


def test_mismatched_flat_model_names_the_entry(models):
    out, _ = models("td3", True)
    with pytest.raises(
        PolicyFileError,
        match=r"high\[\d+\] is 5.0 in the model but 7.0 in this env \(observation entry 'ranges'",
    ):
        get_policy(out / "model.zip", env_config=_env(ray_range=7.0).config)
    with pytest.raises(PolicyFileError, match=r"flat Box of shape \(456,\).*\(896,\).*n_people=4"):
        get_policy(out / "model.zip", env_config=_env(n_people=4).config)


class _Discrete(gym.ActionWrapper):
    """Three commands: stop, forward, turn (a user's DQN setup)."""

    def __init__(self, env):
        super().__init__(env)
        self.action_space = gym.spaces.Discrete(3)

    def action(self, a):
        return np.array([[0, 0], [1, 0], [0.3, 1]][int(a)], dtype=np.float32)


def test_dqn_is_refused_with_a_clear_message(tmp_path):
    model = sb3.DQN(
        "MultiInputPolicy",
        _Discrete(_env()),
        learning_starts=1000,
        buffer_size=100,
        policy_kwargs={"net_arch": [8]},
        device="cpu",
    )
    model.learn(16)
    (tmp_path / "dqn").mkdir()
    model.save(tmp_path / "dqn" / "model.zip")
    with pytest.raises(
        PolicyFileError, match=r"action_space is Discrete\(3\).*no discretising wrapper"
    ):
        get_policy(tmp_path / "dqn", env_config=_env().config)


def test_trust_pickle_loads_a_plain_zip_with_sb3(models):
    out, _ = models("sac", False)
    env = _env()
    policy = get_policy(out, env_config=env.config, trust_pickle=True)
    assert policy.trusted and policy.dict_observation
    obs, _ = env.reset(seed=0)
    safe = get_policy(out, env_config=env.config)
    np.testing.assert_array_equal(
        policy.predict(obs, deterministic=True)[0], safe.predict(obs, deterministic=True)[0]
    )


def test_sweeps_check_a_plain_zip_against_their_env(models):
    """resolve_policy (sweeps, run_episode) loads a plain zip for the env it will drive,
    not for the default env (n_people=8, n_rays=16), and caches it per observation shape."""
    from agents.episodes import resolve_policy
    from envs.config import EnvConfig

    out, _ = models("ppo", False)
    small = EnvConfig(n_people=2, n_rays=8, predictor="none")
    policy = resolve_policy(str(out / "model.zip"), small)
    assert policy.dict_observation and resolve_policy(str(out / "model.zip"), small) is policy
    with pytest.raises(PolicyFileError, match="observation entry"):
        resolve_policy(str(out / "model.zip"), EnvConfig(predictor="none"))
