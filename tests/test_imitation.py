"""Imitation warm start (agents/training/imitation.py): demonstrations, behaviour cloning, hooks."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from policy_files import EASY_ENV, tiny_train_config

from agents.training.demonstrations import collect_demonstrations, discounted
from agents.training.imitation import ImitationConfig, behaviour_clone, warm_start
from agents.training.train import TrainConfig, build_model, training_vec_env

TINY_IMITATION = {
    "demo_steps": 160,
    "demo_envs": 2,
    "demo_workers": 1,
    "epochs": 30,
    "dagger_rounds": 0,
}


def _collect(cfg, keys, **kw):
    imi = cfg.imitation
    args = {
        "expert": imi.expert,
        "steps": imi.demo_steps,
        "n_envs": imi.demo_envs,
        "seed": 0,
        "gamma": cfg.gamma,
        "workers": imi.demo_workers,
        **kw,
    }
    return collect_demonstrations(cfg.env_config, keys, **args)


# The cloning is measured against an untrained plain MLP policy (the default goal prior
# would start the "untrained" policy at the goal-seeker, close to the expert already).
PLAIN = {"action_prior": "none", "log_std_init": 0.0}


def _setup(tmp_path, **imitation):
    cfg = tiny_train_config(
        tmp_path / "run", timesteps=256, imitation={**TINY_IMITATION, **imitation}, **PLAIN
    )
    keys = list(cfg.observation_space().spaces)
    model = build_model(cfg, training_vec_env(cfg, seed=0), keys)
    return cfg, keys, model


def test_discounted_returns_exact():
    assert discounted([1.0, 0.0, 2.0], 0.5).tolist() == [1.5, 1.0, 2.0]
    assert discounted([], 0.9).tolist() == []


def test_cloning_fits_the_expert_better_than_untrained(tmp_path):
    cfg, keys, model = _setup(tmp_path)
    demos = _collect(cfg, keys)
    assert len(demos) >= 160
    assert demos.observations.shape == (len(demos.actions), model.observation_space.shape[0])
    assert np.abs(demos.actions).max() <= 1.0
    # every episode is whole: its last step's return is that step's reward, >0 steps
    assert set(np.unique(demos.episode)) == set(range(demos.n_episodes))
    result = behaviour_clone(model.policy, demos, cfg.imitation, seed=0)
    assert result.train_steps + result.validation_steps == len(demos.actions)
    assert result.action_mse_after < 0.5 * result.action_mse_before
    assert result.nll_after < result.nll_before
    assert result.value_mse_after < result.value_mse_before
    assert model.policy.log_std.detach().numpy().tolist() == [-1.0, -1.0]
    # the deterministic action now matches the expert's on the demonstrations
    with torch.no_grad():
        mean = model.policy.get_distribution(torch.as_tensor(demos.observations))
        err = (mean.distribution.mean.clamp(-1, 1).numpy() - demos.actions) ** 2
    assert float(err.mean()) == pytest.approx(
        (
            result.action_mse_after * result.train_steps
            + result.validation_mse_after * result.validation_steps
        )
        / len(demos.actions),
        rel=1e-4,
    )


def test_same_seed_same_demonstrations_and_weights(tmp_path):
    runs = []
    for i in range(2):
        cfg, keys, model = _setup(tmp_path / str(i), epochs=3)
        demos = _collect(cfg, keys)
        behaviour_clone(model.policy, demos, cfg.imitation, seed=0)
        runs.append((demos, [p.detach().numpy().copy() for p in model.policy.parameters()]))
    (d0, w0), (d1, w1) = runs
    assert np.array_equal(d0.observations, d1.observations)
    assert np.array_equal(d0.actions, d1.actions)
    assert all(np.array_equal(a, b) for a, b in zip(w0, w1, strict=True))


@pytest.mark.parametrize(
    ("kw", "message"),
    [
        ({"expert": "bogus"}, "imitation.expert must be one of"),
        ({"demo_steps": 0}, "imitation.demo_steps must be a positive integer"),
        ({"demo_steps": 4, "demo_envs": 8}, r"imitation.demo_steps \(4\) must be >= demo_envs"),
        ({"dagger_steps": 4, "demo_envs": 8}, r"imitation.dagger_steps \(4\) must be >= demo"),
        ({"dagger_rounds": -1}, "imitation.dagger_rounds must be an integer >= 0"),
        ({"epochs": 1.5}, "imitation.epochs must be a positive integer"),
        ({"demo_seed": -1}, "imitation.demo_seed must be an integer >= 0 or null"),
        ({"log_std": 3.0}, r"imitation.log_std must be a number in \[-5, 2\]"),
        ({"learning_rate": 0}, "imitation.learning_rate must be a number > 0"),
        ({"validation_fraction": 1.0}, r"imitation.validation_fraction must be a number in"),
        ({"value_pretrain": "yes"}, "imitation.value_pretrain must be true or false"),
    ],
)
def test_imitation_config_errors(kw, message):
    with pytest.raises(ValueError, match=message):
        ImitationConfig(**kw)


def test_train_config_imitation_errors(tmp_path):
    with pytest.raises(ValueError, match=r"unknown imitation key\(s\) \['bogus'\]"):
        TrainConfig(out=tmp_path, imitation={"bogus": 1})
    with pytest.raises(ValueError, match="imitation must be a mapping"):
        TrainConfig(out=tmp_path, imitation=5)
    with pytest.raises(ValueError, match="needs normalize_reward false"):
        TrainConfig(out=tmp_path, imitation={}, normalize_reward=True, action_prior="goal")
    cfg = TrainConfig(out=tmp_path, imitation={"epochs": 3}, action_prior="goal")
    assert cfg.imitation == ImitationConfig(epochs=3)


@pytest.mark.parametrize(
    ("args", "phrase"),
    [
        (["--imitation", "epochs=3"], "--imitation needs --imitation-steps"),
        (["--imitation-steps", "100", "--imitation", "bogus=1"], "unknown imitation key"),
        (["--imitation-steps", "100", "--imitation", "epochs"], "--imitation expects KEY=VALUE"),
        (["--imitation-steps", "100", "--imitation", "log_std=x"], "imitation.log_std must be"),
    ],
)
def test_policy_train_imitation_user_errors_exit_2(tmp_path, monkeypatch, args, phrase):
    from typer.testing import CliRunner

    from thor_sim.cli.main import app

    monkeypatch.chdir(tmp_path)
    result = CliRunner().invoke(app, ["policy", "train", "--out", "x", *args])
    assert result.exit_code == 2, result.output
    assert phrase in result.stderr and "Traceback" not in result.stderr


@pytest.mark.slow
def test_warm_started_training_run(tmp_path):
    """The whole pipeline: demonstrations in 2 worker processes (same as in-process),
    cloning, PPO; the cloned policy scores better than an untrained one."""
    from agents.registry import get_policy
    from agents.training.train import mean_reward_on_set, train_policy

    cfg, keys, model = _setup(tmp_path, demo_steps=400, epochs=20)
    one = _collect(cfg, keys)
    two = _collect(cfg, keys, workers=2)
    assert np.array_equal(one.actions, two.actions)
    untrained = mean_reward_on_set(model, cfg)
    run = tiny_train_config(
        tmp_path / "full",
        timesteps=512,
        env=EASY_ENV,
        **PLAIN,
        imitation={**TINY_IMITATION, "demo_steps": 400, "epochs": 20},
    )
    result = train_policy(run)
    record = json.loads((run.out / "imitation.json").read_text())
    assert record["rounds"][0]["demonstrations"]["steps"] >= 400
    cloning = record["rounds"][0]["cloning"]
    assert cloning["action_mse_after"] < cloning["action_mse_before"]
    cloned = mean_reward_on_set(get_policy(run.out / "warm_start"), run)
    assert cloned > untrained
    assert result.timesteps == 512


def test_dagger_round_labels_the_clones_states(tmp_path):
    """A DAgger round: the clone drives, the expert labels; the set grows by that round."""
    cfg, keys, model = _setup(tmp_path, demo_steps=80, dagger_rounds=1, dagger_steps=80, epochs=5)
    from agents.training.train import run_metadata, save_trained_policy

    def snapshot(path):
        save_trained_policy(model, path, run_metadata(model, cfg, keys))

    record = warm_start(
        model,
        cfg.env_config,
        keys,
        cfg.imitation,
        seed=0,
        gamma=0.99,
        snapshot=snapshot,
        snapshot_dir=tmp_path / "snap",
    )
    first, second = (r["demonstrations"]["steps"] for r in record["rounds"])
    assert first >= 80 and second >= 80 and record["steps"] == first + second
    assert (tmp_path / "snap" / "model.zip").is_file()
    with pytest.raises(ValueError, match="DAgger rounds need snapshot"):
        warm_start(model, cfg.env_config, keys, cfg.imitation, seed=0, gamma=0.99)


def test_policy_train_imitation_options_parse():
    from thor_sim.cli.policy import parse_imitation

    assert parse_imitation(0, None) is None
    assert parse_imitation(12000, ["dagger_rounds=2", "log_std=-0.5", "demo_seed=1000"]) == {
        "demo_steps": 12000,
        "dagger_rounds": 2,
        "log_std": -0.5,
        "demo_seed": 1000,
    }
    with pytest.raises(ValueError, match="set the demonstration steps with --imitation-steps"):
        parse_imitation(100, ["demo_steps=5"])
