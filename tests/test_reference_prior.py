"""Residual learning over a scripted planner (agents.models.planner_entry, ReferencePriorPolicy): the
observation carries the planner's action, an untrained policy drives exactly like the
planner, and a trained one loads by name and computes the entry itself at evaluation."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from policy_files import EASY_ENV, tiny_train_config

from agents.models.planner_entry import (
    REFERENCE_ENTRY,
    ReferenceActionWrapper,
    with_reference,
    with_reference_space,
)
from agents.models.prior_policy import ReferencePriorPolicy, reference_prior_kwargs
from agents.protocol import flatten_observation
from agents.registry import TrainedPolicy, get_policy
from agents.training.train import build_model, train_policy, training_vec_env
from agents.training.vec import make_vec_env
from envs.warehouse_nav import WarehouseNavEnv


def test_wrapper_adds_the_samplers_action():
    base = WarehouseNavEnv(**EASY_ENV, predictor="cvm")
    env = ReferenceActionWrapper(base, "predictive-sampler")
    sampler = get_policy("predictive-sampler", env_config=base.config)
    assert REFERENCE_ENTRY in env.observation_space.spaces
    obs, _ = env.reset(seed=4)
    for _ in range(15):
        want, _ = sampler.predict({k: v for k, v in obs.items() if k != REFERENCE_ENTRY})
        np.testing.assert_array_equal(obs[REFERENCE_ENTRY], want)
        assert env.observation_space.contains(obs)
        obs, _, terminated, truncated, _ = env.step(obs[REFERENCE_ENTRY])
        if terminated or truncated:
            break


def test_reference_refusals():
    base = WarehouseNavEnv(**EASY_ENV, predictor="none")
    with pytest.raises(ValueError, match="reference planner must be one of"):
        ReferenceActionWrapper(base, "goal-seeker")
    with pytest.raises(ValueError, match="already has"):
        with_reference_space(with_reference_space(base.observation_space))
    obs, _ = base.reset(seed=0)
    sampler = get_policy("predictive-sampler", env_config=base.config)
    with pytest.raises(ValueError, match="already has"):
        with_reference(with_reference(obs, sampler), sampler)
    with pytest.raises(ValueError, match="reference planner"):
        make_vec_env({**EASY_ENV, "predictor": "none"}, 1, reference="goal")


def test_vec_env_flattens_the_entry_in_the_space_order():
    venv = make_vec_env({**EASY_ENV, "predictor": "cvm"}, 2, seed=7, reference="predictive-sampler")
    ref = make_vec_env(
        {**EASY_ENV, "predictor": "cvm"}, 2, seed=7, reference="predictive-sampler", flatten=False
    )
    flat, structured = venv.reset(), ref.reset()
    keys = tuple(venv.envs[0].env.observation_space.spaces)
    assert REFERENCE_ENTRY in keys
    for _ in range(5):
        np.testing.assert_array_equal(flat, flatten_observation(structured, keys))
        action = structured[REFERENCE_ENTRY]
        flat, structured = venv.step(action)[0], ref.step(action)[0]
    venv.close()
    ref.close()


def test_vec_env_batched_reference_matches_wrapped_single_envs():
    """The vec env decides every env's reference in one batched planner call: the same
    observations as each env behind its own wrapper, through auto-resets."""
    n = 3
    venv = make_vec_env(
        {**EASY_ENV, "predictor": "cvm"}, n, seed=11, reference="predictive-sampler", flatten=False
    )
    singles = [
        ReferenceActionWrapper(WarehouseNavEnv(**EASY_ENV, predictor="cvm"), "predictive-sampler")
        for _ in range(n)
    ]
    obs = venv.reset()
    single = [env.reset(seed=11 + i)[0] for i, env in enumerate(singles)]
    rng = np.random.default_rng(2)
    resets = 0
    for _ in range(40):
        for i in range(n):
            for key in single[i]:
                np.testing.assert_array_equal(obs[key][i], single[i][key])
        actions = rng.uniform(-1, 1, size=(n, 2)).astype(np.float32)
        obs, _, dones, _ = venv.step(actions)
        for i, env in enumerate(singles):
            single[i], _, terminated, truncated, _ = env.step(actions[i])
            assert dones[i] == (terminated or truncated)
            if terminated or truncated:
                single[i], _ = env.reset()
                resets += 1
    assert resets > 0  # the auto-reset path was compared too
    venv.close()


def test_prior_index_points_at_the_reference():
    keys = ["a", REFERENCE_ENTRY, "b"]
    assert reference_prior_kwargs(keys, {"a": 3, REFERENCE_ENTRY: 2, "b": 5}) == {
        "reference_index": 3
    }
    with pytest.raises(ValueError, match="no 'reference'"):
        reference_prior_kwargs(["a"], {"a": 3})


def test_untrained_reference_policy_drives_like_the_sampler(tmp_path):
    cfg = tiny_train_config(tmp_path / "run", action_prior="predictive-sampler")
    venv = training_vec_env(cfg, seed=0)
    model = build_model(cfg, venv)
    assert isinstance(model.policy, ReferencePriorPolicy)
    with torch.no_grad():  # without the learned correction the mean IS the reference
        model.policy.action_net.weight.zero_()
        model.policy.action_net.bias.zero_()
    obs = venv.reset()
    i = model.policy.prior_kwargs["reference_index"]
    action, _ = model.predict(obs, deterministic=True)
    np.testing.assert_array_equal(action, obs[:, i : i + 2])
    venv.close()


@pytest.mark.parametrize(
    "prior", [{"reference_index": 10_000}, {"reference_index": True}, {"goal_index": 0}]
)
def test_bad_reference_prior_kwargs_are_refused(prior):
    from stable_baselines3 import PPO

    venv = make_vec_env({**EASY_ENV, "predictor": "none"}, 1, seed=0)
    with pytest.raises(ValueError, match="reference_index"):
        PPO(ReferencePriorPolicy, venv, policy_kwargs={"prior_kwargs": prior}, device="cpu")


def test_trained_reference_policy_loads_and_adds_the_entry(tmp_path):
    cfg = tiny_train_config(tmp_path / "run", timesteps=256, action_prior="predictive-sampler")
    result = train_policy(cfg)
    meta = json.loads((result.out / "policy.json").read_text())
    assert meta["policy_class"] == "ReferencePriorPolicy"
    assert meta["reference_planner"] == "predictive-sampler"
    assert REFERENCE_ENTRY in meta["observation_keys"]
    policy = get_policy(result.out)  # safe loader, by name
    assert isinstance(policy, TrainedPolicy) and not policy.trusted
    base = WarehouseNavEnv(**{**EASY_ENV, "predictor": cfg.predictor})
    obs, _ = base.reset(seed=3)  # the env's observation has no reference entry
    from stable_baselines3 import PPO

    trusted = PPO.load(result.model_path, device="cpu")
    sampler = get_policy("predictive-sampler", env_config=base.config)
    flat = flatten_observation(with_reference(obs, sampler), tuple(meta["observation_keys"]))
    np.testing.assert_array_equal(
        policy.predict(obs, deterministic=True)[0], trusted.predict(flat, deterministic=True)[0]
    )
    # a policy.json naming a planner that is not a reference planner is refused
    meta["reference_planner"] = "goal-seeker"
    (result.out / "policy.json").write_text(json.dumps(meta))
    from agents.policy_files.files import PolicyFileError

    with pytest.raises(PolicyFileError, match="reference_planner"):
        get_policy(result.out)


def _mpc_references(observations, config):
    """A fresh ``predictive-mpc``'s actions on each episode's observations in order
    (restarted at each episode's first)."""
    mpc = get_policy("predictive-mpc", env_config=config)
    out = []
    for episode in observations:
        for step, obs in enumerate(episode):
            plain = {k: v for k, v in obs.items() if k != REFERENCE_ENTRY}
            out.append(mpc.predict(plain, episode_start=np.array([step == 0]))[0])
    return out


def test_mpc_reference_restarts_at_every_reset():
    """The stateful planner's entry: the MPC deciding each observation of the episode in
    order, restarted (warm start, memory, generator) at every reset."""
    base = WarehouseNavEnv(**EASY_ENV, predictor="cvm")
    env = ReferenceActionWrapper(base, "predictive-mpc")
    assert env.stateful
    episodes, seen = [], []
    for seed in (4, 4, 9):  # the same episode twice: the second must not warm start
        obs, _ = env.reset(seed=seed)
        episode = [obs]
        for _ in range(12):
            obs, _, terminated, truncated, _ = env.step(obs[REFERENCE_ENTRY])
            if terminated or truncated:
                break
            episode.append(obs)
        episodes.append(episode)
        seen.extend(o[REFERENCE_ENTRY] for o in episode)
    want = _mpc_references(episodes, base.config)
    np.testing.assert_array_equal(np.array(seen), np.array(want))
    first, again = episodes[0], episodes[1]
    for a, b in zip(first, again, strict=False):  # same seed, same decisions
        np.testing.assert_array_equal(a[REFERENCE_ENTRY], b[REFERENCE_ENTRY])


def test_mpc_reference_plans_on_the_envs_own_layout():
    """A programmatic scene's layout, not the one the config names (the built-in lab)."""
    from conftest import build_env

    env = ReferenceActionWrapper(build_env(), "predictive-mpc")
    assert env.planner.layout is env.unwrapped.layout
    assert env.planner.layout.name == "room"


def test_trained_mpc_reference_policy_restarts_the_planner_per_episode(tmp_path):
    """A loaded residual-over-MPC policy recomputes the entry with its own MPC, restarted
    at ``episode_start``: the actions of SB3's model on the wrapper's observations."""
    from stable_baselines3 import PPO

    from envs.rollout import policy_actor

    cfg = tiny_train_config(tmp_path / "run", timesteps=128, action_prior="predictive-mpc")
    result = train_policy(cfg)
    meta = json.loads((result.out / "policy.json").read_text())
    assert meta["reference_planner"] == "predictive-mpc"
    policy = get_policy(result.out)
    trusted = PPO.load(result.model_path, device="cpu")
    keys = tuple(meta["observation_keys"])
    base = WarehouseNavEnv(**{**EASY_ENV, "predictor": cfg.predictor})
    wrapped = ReferenceActionWrapper(
        WarehouseNavEnv(**{**EASY_ENV, "predictor": cfg.predictor}), "predictive-mpc"
    )
    for seed in (5, 5, 8):
        act = policy_actor(policy)
        obs, _ = base.reset(seed=seed)
        ref, _ = wrapped.reset(seed=seed)
        for step in range(10):
            got = act(obs, step)
            want = trusted.predict(flatten_observation(ref, keys), deterministic=True)[0]
            np.testing.assert_array_equal(got, want)
            obs, _, terminated, truncated, _ = base.step(got)
            ref = wrapped.step(got)[0]
            if terminated or truncated:
                break
    batch = {k: np.stack([v, v]) for k, v in base.reset(seed=1)[0].items()}
    with pytest.raises(ValueError, match="one env at a time"):
        policy.predict(batch, deterministic=True)


def test_reference_prior_refuses_the_imitation_warm_start(tmp_path):
    with pytest.raises(ValueError, match="imitation warm start"):
        tiny_train_config(tmp_path, action_prior="predictive-sampler", imitation={"demo_envs": 1})


def test_reference_planner_is_the_registry_sampler():
    from agents.models.planner_entry import reference_planner
    from envs.config import EnvConfig

    config = EnvConfig(max_speed=0.9, ray_range=4.0, robot_model="holonomic")
    assert reference_planner("predictive-sampler", config) == get_policy(
        "predictive-sampler", env_config=config
    )


def test_build_model_refuses_a_vec_env_without_the_reference(tmp_path):
    cfg = tiny_train_config(tmp_path / "run", action_prior="predictive-sampler")
    plain = make_vec_env(cfg.env_config, 1, seed=0)  # no 'reference' entry
    with pytest.raises(ValueError, match="training_vec_env"):
        build_model(cfg, plain)
    plain.close()
