"""The residual goal prior (agents.models.prior_policy): an untrained policy drives like the
goal-seeker, plain SB3 code can use it, and the safe loader rebuilds it by name."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from policy_files import EASY_ENV, tiny_train_config

from agents.models.prior_policy import GoalPriorPolicy, goal_prior, goal_prior_kwargs
from agents.protocol import RobotLimits, flatten_observation, goal_command
from agents.registry import TrainedPolicy, get_policy
from agents.training.train import build_model, train_policy, training_vec_env
from agents.training.vec import make_vec_env
from envs.config import EnvConfig


@pytest.mark.parametrize("robot_model", ["unicycle", "holonomic"])
def test_goal_prior_is_the_goal_seekers_command(robot_model):
    env = EnvConfig(robot_model=robot_model, n_people=2, n_rays=8)
    prior = goal_prior_kwargs(env)
    limits = RobotLimits(robot_model=robot_model)
    rng = np.random.default_rng(0)
    goals = np.concatenate([rng.uniform(-6, 6, (64, 2)), [[0.3, 0.0], [0.0, 0.0], [-2, 0]]])
    dim = sum(int(np.prod(s.shape)) for s in env_space(env).values())
    obs = np.zeros((len(goals), dim), dtype=np.float32)
    obs[:, prior["goal_index"] : prior["goal_index"] + 2] = goals
    got = goal_prior(torch.as_tensor(obs), prior).numpy()
    want = np.stack([goal_command(g.astype(np.float32), limits, 2.0, 0.8) for g in goals])
    np.testing.assert_allclose(got, want, atol=1e-6)


def env_space(env: EnvConfig):
    from agents.policy_files.spaces import observation_dict_space

    return observation_dict_space(env).spaces


def test_goal_index_points_at_the_goal_in_the_flat_observation():
    from envs.warehouse_nav import WarehouseNavEnv

    env = WarehouseNavEnv(**EASY_ENV, predictor="none")
    obs, _ = env.reset(seed=1)
    keys = tuple(sorted(obs))
    flat = flatten_observation(obs, keys)
    i = goal_prior_kwargs(env.config, keys)["goal_index"]
    np.testing.assert_array_equal(flat[i : i + 2], obs["robot"][:2])
    with pytest.raises(ValueError, match="must name every"):
        goal_prior_kwargs(env.config, keys[:-1])


def test_untrained_prior_policy_acts_like_the_goal_seeker(tmp_path):
    cfg = tiny_train_config(tmp_path / "run", action_prior="goal", log_std_init=-1.0)
    venv = training_vec_env(cfg, seed=0)
    model = build_model(cfg, venv)
    policy = model.policy
    assert isinstance(policy, GoalPriorPolicy)
    assert float(policy.log_std.detach().mean()) == -1.0
    with torch.no_grad():  # without the learned correction the mean IS the prior
        policy.action_net.weight.zero_()
        policy.action_net.bias.zero_()
    obs = venv.reset()
    action, _ = model.predict(obs, deterministic=True)
    limits = RobotLimits()
    keys = sorted(env_space(cfg.env_config))
    robot = obs[:, _offset(cfg.env_config, keys) :][:, :2]
    want = np.stack([goal_command(g, limits, 2.0, 0.8) for g in robot])
    np.testing.assert_allclose(action, np.clip(want, -1, 1), atol=1e-6)
    venv.close()


def _offset(env: EnvConfig, keys: list[str]) -> int:
    return goal_prior_kwargs(env, keys)["goal_index"]


def test_prior_policy_trains_saves_and_loads_without_unpickling(tmp_path):
    cfg = tiny_train_config(tmp_path / "run", timesteps=256, action_prior="goal", log_std_init=-1.0)
    result = train_policy(cfg)
    meta = json.loads((result.out / "policy.json").read_text())
    assert meta["policy_class"] == "GoalPriorPolicy"
    assert meta["policy_kwargs"]["log_std_init"] == -1.0
    assert meta["policy_kwargs"]["prior_kwargs"] == goal_prior_kwargs(
        cfg.env_config, meta["observation_keys"]
    )
    policy = get_policy(result.out)  # the safe loader: built by name from plain JSON
    assert isinstance(policy, TrainedPolicy) and not policy.trusted
    assert isinstance(policy.policy, GoalPriorPolicy)
    from envs.warehouse_nav import WarehouseNavEnv

    obs, _ = WarehouseNavEnv(**EASY_ENV, predictor="none").reset(seed=3)
    from stable_baselines3 import PPO

    trusted = PPO.load(result.model_path, device="cpu")  # SB3's own load agrees
    flat = flatten_observation(obs, tuple(meta["observation_keys"]))
    np.testing.assert_allclose(
        policy.predict(obs, deterministic=True)[0],
        trusted.predict(flat, deterministic=True)[0],
        atol=1e-6,
    )


@pytest.mark.parametrize(
    ("kw", "message"),
    [({"action_prior": "mpc"}, "action_prior"), ({"log_std_init": 3.0}, "log_std_init")],
)
def test_prior_config_errors(tmp_path, kw, message):
    with pytest.raises(ValueError, match=message):
        tiny_train_config(tmp_path, timesteps=10, **kw)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"robot_model": "holonomc"}, "robot_model"),
        ({"goal_index": 10_000}, "goal_index"),
        ({"goal_index": 1.5}, "goal_index"),
        ({"turn_scale": float("nan")}, "turn_scale"),
        ({"turn_scale": 0.0}, "turn_scale"),
        ({"slowdown_distance": -1.0}, "slowdown_distance"),
        ({"extra": 1}, "exactly the keys"),
    ],
)
def test_bad_prior_kwargs_are_refused(change, message):
    from agents.models.prior_policy import check_prior_kwargs

    env = EnvConfig(**EASY_ENV)
    prior = {**goal_prior_kwargs(env), **change}
    with pytest.raises(ValueError, match=message):
        check_prior_kwargs(prior, 1776)
    check_prior_kwargs(goal_prior_kwargs(env), 1776)  # the real one passes


def test_a_zip_with_tampered_prior_kwargs_is_refused_on_loading(tmp_path):
    result = train_policy(tiny_train_config(tmp_path / "run", timesteps=256))
    path = result.out / "policy.json"
    meta = json.loads(path.read_text())
    meta["policy_kwargs"]["prior_kwargs"]["robot_model"] = "holonomc"
    path.write_text(json.dumps(meta))
    from agents.policy_files.files import PolicyFileError

    with pytest.raises(PolicyFileError, match="differ from"):  # zip and policy.json disagree
        get_policy(result.out)


def test_policy_with_bad_prior_kwargs_is_not_built():
    from stable_baselines3 import PPO

    venv = make_vec_env({**EASY_ENV, "predictor": "none"}, 1, seed=0)
    prior = {**goal_prior_kwargs(EnvConfig(**EASY_ENV)), "robot_model": "holonomc"}
    with pytest.raises(ValueError, match="robot_model"):
        PPO(GoalPriorPolicy, venv, policy_kwargs={"prior_kwargs": prior}, device="cpu")


@pytest.mark.parametrize("prior", ["goal", "predictive-sampler"])
def test_fast_forward_equals_the_module_path(tmp_path, prior):
    """forward (the per-step call of PPO's rollouts) gives the module path's actions,
    values and log-probabilities bit for bit, drawing the same noise; so does _predict
    (SB3's predict: evaluation) against ActorCriticPolicy's."""
    from stable_baselines3.common.policies import ActorCriticPolicy

    cfg = tiny_train_config(tmp_path, predictor="cvm", action_prior=prior, log_std_init=-0.5)
    venv = training_vec_env(cfg, seed=3)
    model = build_model(cfg, venv)
    policy = model.policy
    with torch.no_grad():  # an untrained policy's correction is near 0: perturb the weights
        for p in policy.parameters():
            p.add_(0.05 * torch.randn_like(p))
    obs = venv.reset()
    rng = np.random.default_rng(0)
    for _ in range(6):
        x = torch.as_tensor(obs)
        for deterministic in (False, True):
            torch.manual_seed(11)
            fast = policy(x, deterministic=deterministic)
            torch.manual_seed(11)
            slow = policy._module_forward(x, deterministic)
            for a, b in zip(fast, slow, strict=True):
                assert a.shape == b.shape
                assert torch.equal(a, b)
            torch.manual_seed(12)
            fast_predict = policy._predict(x, deterministic)
            torch.manual_seed(12)
            slow_predict = ActorCriticPolicy._predict(policy, x, deterministic)
            assert torch.equal(fast_predict, slow_predict)
        obs = venv.step(rng.uniform(-1, 1, (venv.num_envs, 2)).astype(np.float32))[0]
    venv.close()
