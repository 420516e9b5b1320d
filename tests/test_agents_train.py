"""SB3 training on the warehouse env: learning happens, same seed → identical results."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import torch
from policy_files import EASY_ENV, tiny_train_config

from agents.episodes import run_episode
from agents.registry import TrainedPolicy, get_policy
from agents.training.train import build_model, mean_reward_on_set, train_policy, training_vec_env
from agents.training.vec import make_vec_env


def test_training_improves_reward_on_fixed_episode_set(tmp_path):
    # A plain MLP policy (no goal prior: an untrained prior policy already drives like the
    # goal-seeker, near the best this tiny task allows; tests/test_prior_policy.py).
    cfg = tiny_train_config(
        tmp_path / "run",
        timesteps=4096,
        checkpoint_freq=2048,
        eval_freq=2048,
        eval_episodes=5,
        action_prior="none",
        log_std_init=0.0,
    )
    untrained = mean_reward_on_set(build_model(cfg, training_vec_env(cfg, seed=0)), cfg)
    result = train_policy(cfg)
    assert result.timesteps == 4096
    policy = get_policy(result.model_path.parent)
    assert isinstance(policy, TrainedPolicy)
    trained = mean_reward_on_set(policy, cfg)
    assert trained > untrained + 1.0, (untrained, trained)
    out = tmp_path / "run"
    assert (out / "logs" / "progress.csv").stat().st_size > 0
    assert sorted(p.name for p in (out / "checkpoints").iterdir()) == [
        "model_2048_steps.zip",
        "model_4096_steps.zip",
    ]
    assert np.load(out / "eval" / "evaluations.npz")["results"].shape == (2, 5)
    assert (out / "best" / "best_model.zip").is_file()
    best = get_policy(out / "best" / "best_model.zip")  # loads by path (best/policy.json)
    assert "timesteps" not in best.metadata and best.keys == policy.keys
    meta = json.loads((out / "policy.json").read_text())
    assert meta["algo"] == "ppo" and meta["env_config"]["predictor"] == "none"
    # What the safe loader needs, by name (nothing in policy.json is pickled).
    assert meta["format"] == 2 and meta["policy_class"] == "ActorCriticPolicy"
    kwargs = meta["policy_kwargs"]
    assert kwargs["net_arch"] == [64, 64] and meta["use_sde"] is False
    assert kwargs["features_extractor_class"] == "PeopleSetExtractor"  # the default recipe
    assert kwargs["features_extractor_kwargs"]["keys"] == meta["observation_keys"]
    # Training curves: one CSV row per finished training episode, and the PNG.
    curves = (out / "curves.csv").read_text().splitlines()
    assert curves[0] == "timesteps,episode_return,success,collision" and len(curves) > 10
    assert (out / "curves.png").stat().st_size > 0
    assert meta["observation_keys"] == sorted(meta["observation_keys"])
    # The trained policy runs through the same evaluation loop as scripted ones, by path,
    # on Dict observations (single and batched).
    metrics = run_episode({**EASY_ENV, "predictor": "none"}, str(out), seed=10_000)
    assert metrics["episode_steps"] >= 1
    from envs.warehouse_nav import WarehouseNavEnv

    obs, _ = WarehouseNavEnv(**EASY_ENV, predictor="none").reset(seed=1)
    single, _ = policy.predict(obs, deterministic=True)
    batch, _ = policy.predict({k: np.stack([v, v]) for k, v in obs.items()}, deterministic=True)
    assert single.shape == (2,) and batch.shape == (2, 2)
    np.testing.assert_allclose(batch[0], single, atol=1e-6)  # batched matmul rounding


def _cli_train(out, seed):
    """`thor-sim policy train` in a fresh process (one training run per process, as users do)."""
    cmd = [sys.executable, "-m", "thor_sim.cli.main", "policy", "train", "--out", str(out)]
    cmd += ["--predictor", "none", "--timesteps", "512", "--n-envs", "4", "--n-steps", "64"]
    cmd += ["--seed", str(seed), "--eval-freq", "256", "--eval-episodes", "2", "--json"]
    for key, value in EASY_ENV.items():
        cmd += ["--env", f"{key}={json.dumps(value)}"]
    done = subprocess.run(cmd, capture_output=True, text=True, check=True)
    return json.loads(done.stdout)


def test_same_seed_gives_identical_weights_and_eval(tmp_path):
    results = []
    for name, seed in (("a", 0), ("b", 0), ("c", 1)):
        report = _cli_train(tmp_path / name, seed)
        assert report["timesteps"] == 512
        policy = get_policy(tmp_path / name)
        params = [p.detach().clone() for p in policy.policy.parameters()]
        evals = np.load(tmp_path / name / "eval" / "evaluations.npz")["results"]
        results.append((params, evals, report["last_eval_reward"]))
    (pa, ea, ra), (pb, eb, rb), (pc, _, _) = results
    assert all(torch.equal(x, y) for x, y in zip(pa, pb, strict=True))
    np.testing.assert_array_equal(ea, eb)
    assert ra == rb
    assert not all(torch.equal(x, y) for x, y in zip(pa, pc, strict=True))


def test_update_threads_switch_around_the_update(tmp_path):
    """torch runs update_threads in the update and torch_threads while collecting; the
    weights are the same bit for bit either way (a small model on this machine)."""
    from agents.training.recipe import UpdateThreads

    seen = []
    callback = UpdateThreads(1, 2)
    callback._on_rollout_end()
    seen.append(torch.get_num_threads())
    callback._on_rollout_start()
    seen.append(torch.get_num_threads())
    assert seen == [2, 1]
    with pytest.raises(ValueError, match="UpdateThreads.update must be a positive integer"):
        UpdateThreads(1, 0)
    weights = []
    for threads in (1, 2):
        cfg = tiny_train_config(tmp_path / str(threads), timesteps=1024, update_threads=threads)
        train_policy(cfg)
        policy = get_policy(tmp_path / str(threads))
        weights.append([p.detach().clone() for p in policy.policy.parameters()])
    assert torch.get_num_threads() == 1  # training ends with the collection setting
    assert all(torch.equal(a, b) for a, b in zip(*weights, strict=True))


def test_trained_policy_rejects_mismatched_observation(tmp_path):
    cfg = tiny_train_config(tmp_path / "run", timesteps=256)
    train_policy(cfg)
    from envs.warehouse_nav import WarehouseNavEnv

    obs, _ = WarehouseNavEnv(n_people=3, n_rays=8, predictor="none").reset(seed=0)
    with pytest.raises(ValueError, match="expects"):
        get_policy(tmp_path / "run").predict(obs)


@pytest.mark.parametrize(
    ("kw", "message"),
    [
        ({"algo": "dqn"}, "algo"),
        ({"timesteps": 0}, "timesteps"),
        ({"gamma": 1.5}, "gamma"),
        ({"net_arch": ()}, "net_arch"),
        ({"env": {"predictor": "cvm"}}, "TrainConfig.predictor"),
        ({"env": {"bogus": 1}}, "unknown env config key"),
        ({"eval_freq": -1}, "eval_freq"),
        ({"extractor": "cnn"}, "extractor must be one of"),
        ({"n_workers": 0}, "n_workers"),
        ({"normalize_reward": 1}, "normalize_reward"),
        ({"update_threads": 0}, "update_threads"),
    ],
)
def test_train_config_errors(tmp_path, kw, message):
    with pytest.raises(ValueError, match=message):
        tiny_train_config(tmp_path, **{"timesteps": 10, **kw})


def test_sharded_vec_env_equals_in_process(tmp_path):
    """Two shards (one or both in a subprocess) step exactly like one in-process VecEnv."""
    env = {**EASY_ENV, "predictor": "cvm"}
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, size=(40, 4, 2)).astype(np.float32)
    runs = []
    for n_workers, in_process in ((1, True), (2, True), (2, False)):
        venv = make_vec_env(env, 4, seed=5, n_workers=n_workers, in_process=in_process)
        steps = [venv.reset()]
        for a in actions:
            obs, rew, done, infos = venv.step(a)
            steps += [obs, rew, done, np.array([i["goal_distance"] for i in infos])]
        venv.close()
        runs.append(steps)
    assert sum(int(d.sum()) for d in runs[0][3::4]) >= 1  # episodes ended and auto-reset
    for run in runs[1:]:  # shard 0 in this process, then every shard in a worker
        for x, y in zip(runs[0], run, strict=True):
            np.testing.assert_array_equal(x, y)


def test_sharded_in_process_must_be_a_bool():
    with pytest.raises(ValueError, match="in_process must be true or false, got 'no'"):
        make_vec_env({**EASY_ENV, "predictor": "cvm"}, 2, n_workers=2, in_process="no")


def test_flat_extractor_still_available(tmp_path):
    cfg = tiny_train_config(
        tmp_path / "flat", timesteps=256, extractor="flat", action_prior="none", log_std_init=0.0
    )
    result = train_policy(cfg)
    meta = json.loads((result.out / "policy.json").read_text())
    assert meta["policy_class"] == "ActorCriticPolicy"
    assert meta["policy_kwargs"] == {
        "net_arch": [64, 64],
        "optimizer_kwargs": {"eps": 1e-5, "fused": True},  # PPO's fused Adam
    }
    assert isinstance(get_policy(result.out), TrainedPolicy)


@pytest.mark.slow
def test_set_extractor_improves_on_untrained_policy(tmp_path):
    """The set extractor, cvm forecasts, 2 workers on a tiny task: the trained policy's
    mean return on a fixed episode set clearly beats the untrained one's."""
    # The plain MLP policy: the default goal prior starts at the goal-seeker, which this
    # tiny task's 20k steps do not improve on (measured 7.01 untrained, 5.59 trained).
    cfg = tiny_train_config(
        tmp_path / "run",
        predictor="cvm",
        timesteps=20_480,
        n_workers=2,
        action_prior="none",
        log_std_init=0.0,
    )
    untrained = mean_reward_on_set(build_model(cfg, training_vec_env(cfg, seed=0)), cfg)
    train_policy(cfg)
    trained = mean_reward_on_set(get_policy(tmp_path / "run"), cfg)
    assert trained > untrained + 1.0, (untrained, trained)


def _shipped_dir(tmp_path, key):
    """A trained tiny policy directory with shipped.json recording data hash ``key``."""
    out = tmp_path / "ppo-cvm"
    train_policy(tiny_train_config(out, timesteps=128, n_steps=32, batch_size=32))
    (out / "shipped.json").write_text(json.dumps({"data_hash": key}))
    return out


def test_shipped_policy_refuses_other_data_and_names_the_command(tmp_path, monkeypatch):
    from agents.policy_files import shipped

    monkeypatch.setattr(shipped, "SHIPPED_DIR", tmp_path)
    monkeypatch.setattr(shipped, "cache_dir", lambda name, key: tmp_path / "cache" / key / name)
    _shipped_dir(tmp_path, "aaaaaaaaaaaaaaaa")
    shipped.shipped_policy_dir.cache_clear()
    assert shipped.shipped_policy_dir("ppo-cvm", "aaaaaaaaaaaaaaaa") == tmp_path / "ppo-cvm"
    with pytest.raises(shipped.ShippedPolicyError) as err:
        shipped.shipped_policy_dir("ppo-cvm", "bbbbbbbbbbbbbbbb")
    message = str(err.value)
    assert "trained on built-in data aaaaaaaaaaaaaaaa" in message
    assert "now bbbbbbbbbbbbbbbb" in message and "`thor-sim policy defaults`" in message
    with pytest.raises(shipped.ShippedPolicyError, match="unknown shipped policy 'ppo-x'"):
        shipped.shipped_policy_dir("ppo-x", "aaaaaaaaaaaaaaaa")
    # A retrained copy in the cache for the new data is used instead.
    cached = tmp_path / "cache" / "bbbbbbbbbbbbbbbb" / "ppo-cvm"
    cached.parent.mkdir(parents=True)
    import shutil

    shutil.copytree(tmp_path / "ppo-cvm", cached)
    (cached / "shipped.json").write_text(json.dumps({"data_hash": "bbbbbbbbbbbbbbbb"}))
    assert shipped.shipped_policy_dir("ppo-cvm", "bbbbbbbbbbbbbbbb") == cached
    shipped.shipped_policy_dir.cache_clear()


def test_packaged_ppo_cvm_loads_by_name_for_the_builtin_data():
    from agents.policy_files.shipped import SHIPPED_DIR, builtin_data_key, recorded_key
    from agents.registry import available_policies, is_policy_path

    assert "ppo-cvm" in available_policies() and not is_policy_path("ppo-cvm")
    assert recorded_key(SHIPPED_DIR / "ppo-cvm") == builtin_data_key()
    policy = get_policy("ppo-cvm")
    assert isinstance(policy, TrainedPolicy) and not policy.trusted
    assert policy.metadata["env_config"]["predictor"] == "cvm"
    metrics = run_episode({"predictor": "cvm"}, "ppo-cvm", seed=20_000)
    assert metrics["episode_steps"] >= 1


@pytest.mark.parametrize(
    ("args", "phrase"),
    [
        (["policy", "defaults", "--names", "bogus"], "unknown shipped policy ['bogus']"),
        (
            ["policy", "compare-forecasts", "--out", "x", "--forecasts", "none,bogus"],
            "unknown predictor(s) ['bogus']",
        ),
        (["policy", "train", "--out", "x", "--extractor", "cnn"], "extractor must be one of"),
    ],
)
def test_policy_cli_user_errors_exit_2(tmp_path, monkeypatch, args, phrase):
    from typer.testing import CliRunner

    from thor_sim.cli.main import app

    monkeypatch.chdir(tmp_path)
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 2, result.output
    assert phrase in result.stderr and "Traceback" not in result.stderr


def test_linear_learning_rate_schedule(tmp_path):
    from agents.training.recipe import LinearSchedule

    assert LinearSchedule(3e-4)(1.0) == 3e-4 and LinearSchedule(3e-4)(0.25) == 3e-4 * 0.25
    cfg = tiny_train_config(tmp_path / "run", lr_schedule="linear", learning_rate=2e-3)
    model = build_model(cfg, training_vec_env(cfg, seed=0))
    assert model.lr_schedule(1.0) == 2e-3 and model.lr_schedule(0.0) == 0.0
    constant = tiny_train_config(tmp_path / "c", learning_rate=2e-3, lr_schedule="constant")
    assert build_model(constant, training_vec_env(constant, seed=0)).lr_schedule(0.0) == 2e-3
    with pytest.raises(ValueError, match="lr_schedule must be one of"):
        tiny_train_config(tmp_path, lr_schedule="cosine")
