"""Safe trained-policy loading: no code from the files runs, SB3-identical actions."""

from __future__ import annotations

import base64
import json
import pickle
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml
from policy_files import (
    TINY_ENV,
    build_policy_dir,
    copy_policy,
    edit_data,
    payload_b64,
    poison_serialized,
    poison_weights,
)
from typer.testing import CliRunner

from agents.policy_files.trained import (
    PolicyFileError,
    TrainedPolicy,
    action_space,
    load_trained_policy,
    observation_dict_space,
    pickled_global,
    trust_pickle_from_env,
)
from agents.registry import get_policy
from envs.config import EnvConfig
from envs.warehouse_nav import WarehouseNavEnv
from thor_sim.cli.main import app

runner = CliRunner()
EXAMPLE_SPEC = Path(__file__).resolve().parents[1] / "examples" / "episodes"


@pytest.fixture(scope="module")
def ppo_dir(tmp_path_factory) -> Path:
    return build_policy_dir(tmp_path_factory.mktemp("ppo") / "run")


@pytest.fixture(scope="module")
def a2c_dir(tmp_path_factory) -> Path:
    return build_policy_dir(tmp_path_factory.mktemp("a2c") / "run", algo="a2c")


def _observations(n: int = 4) -> dict[str, np.ndarray]:
    """A batch of n real env observations (n resets of the tiny env)."""
    env = WarehouseNavEnv(**TINY_ENV, predictor="none")
    obs = [env.reset(seed=s)[0] for s in range(n)]
    return {k: np.stack([o[k] for o in obs]) for k in obs[0]}


def _sb3_load(policy_dir: Path, algo: str):
    from stable_baselines3 import A2C, PPO

    return {"ppo": PPO, "a2c": A2C}[algo].load(policy_dir / "model.zip", device="cpu")


@pytest.mark.parametrize("algo", ["ppo", "a2c"])
def test_safe_load_gives_bit_identical_actions_to_sb3_load(algo, ppo_dir, a2c_dir):
    policy_dir = {"ppo": ppo_dir, "a2c": a2c_dir}[algo]
    safe = load_trained_policy(policy_dir)
    assert isinstance(safe, TrainedPolicy) and not safe.trusted
    reference = _sb3_load(policy_dir, algo)
    batch = _observations()
    flat = np.concatenate([batch[k].reshape(4, -1) for k in safe.keys], axis=1).astype(np.float32)
    for deterministic in (True, False):
        torch.manual_seed(7)
        ours, _ = safe.predict(batch, deterministic=deterministic)
        torch.manual_seed(7)
        theirs, _ = reference.predict(flat, deterministic=deterministic)
        assert ours.shape == (4, 2)
        np.testing.assert_array_equal(ours, theirs)
    single, _ = safe.predict({k: v[0] for k, v in batch.items()}, deterministic=True)
    np.testing.assert_array_equal(single, reference.predict(flat[0], deterministic=True)[0])
    for a, b in zip(
        safe.policy.state_dict().values(), reference.policy.state_dict().values(), strict=True
    ):
        assert torch.equal(a, b)


def test_activation_by_name_round_trips(tmp_path):
    policy_dir = build_policy_dir(tmp_path / "relu", policy_kwargs={"activation_fn": torch.nn.ReLU})
    meta = json.loads((policy_dir / "policy.json").read_text())
    assert meta["policy_kwargs"] == {"net_arch": [8, 8], "activation_fn": "ReLU"}
    assert meta["policy_class"] == "ActorCriticPolicy" and meta["format"] == 2
    safe = load_trained_policy(policy_dir)
    assert safe.policy.activation_fn is torch.nn.ReLU
    batch = _observations(2)
    flat = np.concatenate([batch[k].reshape(2, -1) for k in safe.keys], axis=1)
    np.testing.assert_array_equal(
        safe.predict(batch, deterministic=True)[0],
        _sb3_load(policy_dir, "ppo").predict(flat, deterministic=True)[0],
    )


def test_loading_leaves_global_torch_rng_alone(ppo_dir):
    torch.manual_seed(3)
    expected = torch.rand(3)
    torch.manual_seed(3)
    load_trained_policy(ppo_dir)
    assert torch.equal(torch.rand(3), expected)


def test_observation_space_matches_the_env():
    for kw in (TINY_ENV, {"n_people": 5, "n_rays": 12, "ray_range": 7.0}):
        env = WarehouseNavEnv(**kw, predictor="none")
        ours = observation_dict_space(EnvConfig.from_kwargs(**kw))
        assert ours == env.observation_space
        assert list(ours.spaces) == list(env.observation_space.spaces)
        assert action_space() == env.action_space


def test_format1_policy_json_loads_from_zip_plain_json(ppo_dir, tmp_path):
    """policy.json written before the loader needed policy_class/kwargs still loads."""
    old = copy_policy(ppo_dir, tmp_path / "old")
    meta = json.loads((old / "policy.json").read_text())
    for key in ("format", "policy_class", "policy_kwargs", "use_sde"):
        del meta[key]
    (old / "policy.json").write_text(json.dumps(meta))
    batch = _observations(2)
    np.testing.assert_array_equal(
        load_trained_policy(old).predict(batch, deterministic=True)[0],
        load_trained_policy(ppo_dir).predict(batch, deterministic=True)[0],
    )


def test_policy_json_and_zip_must_agree(ppo_dir, tmp_path):
    bad = copy_policy(ppo_dir, tmp_path / "bad")
    meta = json.loads((bad / "policy.json").read_text())
    meta["policy_kwargs"] = {"net_arch": [16, 16]}
    (bad / "policy.json").write_text(json.dumps(meta))
    with pytest.raises(PolicyFileError, match=r"policy_kwargs .*net_arch: \[8, 8\].* differ"):
        load_trained_policy(bad)


def test_env_config_mismatch_names_the_entry(ppo_dir):
    config = EnvConfig.from_kwargs(**{**TINY_ENV, "n_people": 3})
    with pytest.raises(PolicyFileError, match=r"entry 'forecast' has shape \(48,\) .* \(72,\)"):
        load_trained_policy(ppo_dir, env_config=config)
    config = EnvConfig.from_kwargs(**{**TINY_ENV, "ray_range": 8.0})
    with pytest.raises(PolicyFileError, match=r"entry 'ranges' high is 5.0 .* but 8.0"):
        load_trained_policy(ppo_dir, env_config=config)
    # Keys irrelevant to the observation (predictor, time limit) are fine.
    config = EnvConfig.from_kwargs(**{**TINY_ENV, "time_limit": 20.0, "predictor": "cvm"})
    # with pose (3,) and people_interpolated (2,)
    assert load_trained_policy(ppo_dir, env_config=config).obs_dim == 456


def test_pickled_global_reads_references_only(tmp_path):
    ref = base64.b64encode(pickle.dumps(torch.nn.ReLU)).decode()
    assert pickled_global(ref) == "torch.nn.modules.activation.ReLU"
    assert pickled_global(payload_b64(tmp_path / "marker")) is None
    assert pickled_global(base64.b64encode(pickle.dumps({"a": 1})).decode()) is None
    assert pickled_global("not base64 !") is None
    assert pickled_global(base64.b64encode(b"\x80\x05garbage").decode()) is None
    assert not (tmp_path / "marker").exists()


def test_allow_list_checks_the_module_of_qualified_names(ppo_dir, tmp_path):
    bad = copy_policy(ppo_dir, tmp_path / "bad")

    def edit(data):  # a class called ReLU from some other module
        data["policy_kwargs"] = {
            ":type:": "<class 'dict'>",
            ":serialized:": "",
            "net_arch": [8, 8],
            "activation_fn": "<class 'evil.ReLU'>",
        }

    edit_data(bad, edit)
    with pytest.raises(PolicyFileError, match=r"activation 'evil.ReLU' is not on the .*allow-list"):
        load_trained_policy(bad)


# --------------------------------------------------------------------------- hostile files
@pytest.fixture()
def hostile(ppo_dir, tmp_path):
    """(hostile policy dirs, marker): 'quiet' has the payload in every pickled entry but
    policy_class (its plain JSON is valid), 'loud' in policy_class too, 'weights' as
    policy.pth. Loading any of them with SB3's load would create ``marker``."""
    marker = tmp_path / "code_ran"
    quiet = copy_policy(ppo_dir, tmp_path / "quiet")
    poison_serialized(quiet, marker, policy_class=False)
    loud = copy_policy(ppo_dir, tmp_path / "loud")
    poison_serialized(loud, marker, policy_class=True)
    weights = copy_policy(ppo_dir, tmp_path / "weights")
    poison_weights(weights, marker)
    return {"quiet": quiet, "loud": loud, "weights": weights}, marker


def test_hostile_zips_run_no_code_in_policy_eval(hostile):
    dirs, marker = hostile
    result = runner.invoke(
        app, ["policy", "eval", "--policy", str(dirs["quiet"]), "--episodes", "1", "--json"]
    )
    assert result.exit_code == 0, result.output
    assert json.loads(result.stdout)["n_episodes"] == 1
    for name, phrase in (("loud", "pickled by value"), ("weights", "not a tensors-only")):
        result = runner.invoke(app, ["policy", "eval", "--policy", str(dirs[name])])
        assert result.exit_code == 2, result.output
        assert phrase in result.stderr and "Traceback" not in result.output
    assert not marker.exists()


def test_hostile_zips_run_no_code_in_a_sweep(hostile, tmp_path):
    dirs, marker = hostile
    sweep = tmp_path / "sweep.yaml"
    sweep.write_text(
        yaml.safe_dump(
            {
                "predictors": ["none"],
                "policies": [str(dirs["quiet"])],
                "n_episodes": 1,
                "seed": 0,
                "env": TINY_ENV,
                "gif": False,
            }
        )
    )
    result = runner.invoke(app, ["evaluate", str(sweep), "--out", str(tmp_path / "ok"), "--json"])
    assert result.exit_code == 0, result.output
    records = [json.loads(x) for x in (tmp_path / "ok" / "episodes.jsonl").read_text().splitlines()]
    assert len(records) == 1 and not records[0].get("error")
    for name in ("loud", "weights"):
        sweep.write_text(sweep.read_text().replace(str(dirs["quiet"]), str(dirs[name])))
        dirs["quiet"] = dirs[name]
        runner.invoke(app, ["evaluate", str(sweep), "--out", str(tmp_path / name), "--json"])
    assert not marker.exists()


def test_hostile_zips_run_no_code_in_episode_run(hostile, tmp_path):
    dirs, marker = hostile
    base = yaml.safe_load((EXAMPLE_SPEC / "crossing_goal_seeker.yaml").read_text())
    base.update(time_limit=4.0, predictor="none", env={"n_people": 2, "n_rays": 8})
    for name, code in (("quiet", 0), ("loud", 2), ("weights", 2)):
        spec = tmp_path / f"{name}.yaml"
        spec.write_text(yaml.safe_dump({**base, "policy": {"name": str(dirs[name])}}))
        result = runner.invoke(app, ["episode", "run", str(spec), "--json"])
        assert result.exit_code == code, result.output
        if code == 2:
            assert "Traceback" not in result.output and str(dirs[name]) in result.stderr
    assert not marker.exists()


def test_trust_pickle_opt_in_uses_sb3_load(ppo_dir, hostile, monkeypatch):
    monkeypatch.delenv("THOR_SIM_TRUST_PICKLE", raising=False)
    assert trust_pickle_from_env() is False
    trusted = load_trained_policy(ppo_dir, trust_pickle=True)
    assert trusted.trusted
    batch = _observations(2)
    np.testing.assert_array_equal(
        trusted.predict(batch, deterministic=True)[0],
        load_trained_policy(ppo_dir).predict(batch, deterministic=True)[0],
    )
    monkeypatch.setenv("THOR_SIM_TRUST_PICKLE", "1")
    assert get_policy(ppo_dir).trusted
    monkeypatch.setenv("THOR_SIM_TRUST_PICKLE", "0")
    assert not get_policy(ppo_dir).trusted
    monkeypatch.setenv("THOR_SIM_TRUST_PICKLE", "maybe")
    with pytest.raises(ValueError, match="THOR_SIM_TRUST_PICKLE must be 1 or 0"):
        get_policy(ppo_dir)
    # The opt-in really does unpickle: the hostile file's code runs (which is why it is off).
    dirs, marker = hostile
    monkeypatch.delenv("THOR_SIM_TRUST_PICKLE")
    with pytest.raises(PolicyFileError):
        load_trained_policy(dirs["quiet"], trust_pickle=True)
    assert marker.exists()


def test_policy_eval_trust_pickle_flag(ppo_dir, monkeypatch):
    monkeypatch.delenv("THOR_SIM_TRUST_PICKLE", raising=False)
    args = ["policy", "eval", "--policy", str(ppo_dir), "--episodes", "1", "--json"]
    safe = runner.invoke(app, args)
    trusted = runner.invoke(app, [*args, "--trust-pickle"])
    assert safe.exit_code == 0 and trusted.exit_code == 0, (safe.output, trusted.output)
    assert json.loads(safe.stdout)["summary"] == json.loads(trusted.stdout)["summary"]


def test_policy_reading_fewer_entries_than_the_env_loads_and_acts_the_same(tmp_path):
    """A policy trained before the observation gained an entry (here: without ``pose``)
    still loads: it reads its own entries, in its own order, and acts as SB3 does on them."""
    import gymnasium as gym
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv

    from agents.training.train import TrainConfig, run_metadata, save_trained_policy

    keys = [k for k in WarehouseNavEnv(**TINY_ENV).observation_space.spaces if k != "pose"]

    def make() -> gym.Env:
        env = gym.wrappers.FilterObservation(WarehouseNavEnv(**TINY_ENV), keys)
        return gym.wrappers.FlattenObservation(env)

    venv = DummyVecEnv([make])
    model = PPO(
        "MlpPolicy",
        venv,
        n_steps=16,
        batch_size=16,
        seed=0,
        device="cpu",
        policy_kwargs={"net_arch": [8, 8]},
    )
    cfg = TrainConfig(
        out=tmp_path, predictor="none", env=TINY_ENV, extractor="flat", action_prior="none"
    )
    save_trained_policy(model, tmp_path, run_metadata(model, cfg, keys))
    policy = load_trained_policy(tmp_path, env_config=EnvConfig.from_kwargs(**TINY_ENV))
    assert policy.keys == tuple(keys) and "pose" not in policy.keys
    obs = _observations(3)
    flat = np.concatenate([obs[k].reshape(3, -1) for k in keys], axis=1)
    expected, _ = model.predict(flat, deterministic=True)
    got, _ = policy.predict(obs, deterministic=True)
    np.testing.assert_array_equal(got, expected)
    venv.close()
