"""One typed config from the edge inward: a sweep's ``env`` and variants become
:class:`EnvConfig` objects when the file is parsed, tasks carry them to the workers as
they are, the preflight and the report read those same objects; episode specs pin one
config; built-in policies build themselves from it; the training commands take their
defaults from :class:`TrainConfig`."""

from __future__ import annotations

import pickle
import re
from dataclasses import MISSING, dataclass, fields
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import pytest
import yaml
from typer.main import get_command
from typer.testing import CliRunner

import agents.experiments.sweep.backends as backends_mod
from agents.experiments.report_people import human_model_of
from agents.experiments.sweep import SweepError, parse_sweep
from agents.experiments.sweep.backends import run_task
from agents.protocol import RobotLimits, ScriptedPolicy
from envs.config import EnvConfig
from envs.spec import parse_spec

SWEEP: dict[str, Any] = {
    "predictors": ["none", "cvm"],
    "policies": ["goal-seeker"],
    "n_episodes": 2,
    "seed": 3,
    "env": {"time_limit": 8.0, "human_model": "reactive"},
    "variants": {"base": {}, "fast": {"max_speed": 1.5, "human_model": "replay"}},
    "gif": False,
}


# --------------------------------------------------------------------------- sweeps
def test_parse_sweep_makes_the_env_configs_of_the_cells() -> None:
    cfg = parse_sweep(SWEEP)
    base = EnvConfig(time_limit=8.0, human_model="reactive", predictor="none")
    assert cfg.env == base
    assert cfg.env_for("base") == cfg.env and cfg.env_for("") is cfg.env
    assert cfg.env_for("fast") == EnvConfig(
        time_limit=8.0, human_model="replay", max_speed=1.5, predictor="none"
    )
    # the report reads the resolved configs
    assert [human_model_of(cfg, v) for v in cfg.variant_names] == ["reactive", "replay"]


def test_each_task_carries_its_cells_config_with_its_predictor() -> None:
    cfg = parse_sweep(SWEEP)
    tasks = cfg.tasks()
    assert len(tasks) == 8
    fast_cvm = next(t for t in tasks if t.key == ("cvm", "goal-seeker", 1, "fast"))
    assert fast_cvm.env == EnvConfig(
        time_limit=8.0, human_model="replay", max_speed=1.5, predictor="cvm"
    )
    assert fast_cvm.seed == 4
    # frozen and picklable as it is (process pool and Ray workers)
    again = pickle.loads(pickle.dumps(fast_cvm))
    assert again == fast_cvm and isinstance(again.env, EnvConfig)


def test_run_task_hands_the_tasks_config_object_to_the_episode(monkeypatch) -> None:
    seen: list[Any] = []

    def fake(env_config, policy_spec, seed, episode_options=None, *, policy_params=None):
        seen.append(env_config)
        return {"collision": False}

    monkeypatch.setattr(backends_mod, "run_episode", fake)
    task = parse_sweep(SWEEP).tasks()[5]
    record = run_task(task)
    assert record["status"] == "ok"
    assert seen == [task.env] and seen[0] is task.env  # not a dict parsed again


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"env": {"time_limt": 3}}, "s.yaml: env: unknown env config key(s) ['time_limt']"),
        ({"env": {"time_limit": -1}}, "s.yaml: env: time_limit must be a positive finite"),
        ({"env": {1: 2}}, "s.yaml: env: unknown env config key(s) ['1']"),
        (
            {"variants": {"fast": {"max_speed": "x"}}},
            "s.yaml: variants.fast: max_speed: expected a number, got 'x' (str)",
        ),
        (
            {"variants": {"fast": {"max_sped": 1}}},
            "s.yaml: variants.fast: unknown env config key(s) ['max_sped']",
        ),
    ],
)
def test_a_bad_env_is_refused_when_the_sweep_is_parsed(change, message) -> None:
    with pytest.raises(SweepError) as err:
        parse_sweep({**SWEEP, **change}, source="s.yaml")
    assert str(err.value).startswith(message), err.value


def test_the_preflight_builds_no_config_from_keywords(monkeypatch) -> None:
    from agents.experiments.sweep.preflight import preflight

    cfg = parse_sweep(
        {
            "predictors": ["none"],
            "policies": ["goal-seeker"],
            "n_episodes": 1,
            "env": {"time_limit": 2.0, "n_people": 2, "n_rays": 8},
            "variants": {"a": {}, "b": {"max_speed": 1.0}},
            "gif": False,
        }
    )
    built: list[dict[str, Any]] = []
    original = EnvConfig.from_kwargs.__func__  # type: ignore[attr-defined]

    def counting(cls, **kwargs):
        built.append(kwargs)
        return original(cls, **kwargs)

    monkeypatch.setattr(EnvConfig, "from_kwargs", classmethod(counting))
    identity = preflight(cfg)
    assert built == []  # it validates the sweep's own objects
    assert set(identity.variants) == {"a", "b"}
    assert identity.variants["a"] == identity.shared["env"] != identity.variants["b"]


# --------------------------------------------------------------------------- episode specs
SPEC: dict[str, Any] = {
    "recording": "r.csv",
    "start_time": 4.0,
    "time_limit": 2.0,
    "robot_start": [1, 2, 0.5],
    "goal": [3, 4],
    "predictor": "none",
    "actions": [[0.5, 0.0]],
    "env": {"max_speed": 1.0},
}


def test_an_episode_spec_pins_one_config() -> None:
    spec = parse_spec(SPEC, source="e.yaml")
    assert spec.config == EnvConfig(
        recording="r.csv",
        start_time=4.0,
        time_limit=2.0,
        robot_start=(1.0, 2.0, 0.5),
        goal=(3.0, 4.0),
        predictor="none",
        max_speed=1.0,
    )
    assert spec.env_config() is spec.config and spec.time_limit == 2.0
    old = parse_spec({**{k: v for k, v in SPEC.items() if k != "time_limit"}, "duration": 3.2})
    assert old.config.time_limit == 3.2


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"time_limit": 0}, "e.yaml: time_limit must be a positive finite number, got 0.0"),
        ({"env": {"robot_model": "tank"}}, "e.yaml: robot_model must be one of"),
        ({"env": {1: 2}}, "e.yaml: env: keys must be EnvConfig field names, got [1]"),
        ({"start_time": float("inf")}, "e.yaml: start_time must be finite, got inf"),
        (
            {"time_limit": float("nan"), "duration": float("nan")},
            "e.yaml: time_limit must be a positive finite number, got nan",
        ),
    ],
)
def test_a_bad_spec_config_is_refused_once_when_parsed(change, message) -> None:
    with pytest.raises(ValueError) as err:
        parse_spec({**SPEC, **change}, source="e.yaml")
    assert str(err.value).startswith(message), err.value


def test_a_bad_env_key_in_a_spec_names_the_file_once(tmp_path: Path) -> None:
    from thor_sim.cli.main import app

    examples = Path(__file__).parents[1] / "examples" / "episodes"
    base = yaml.safe_load((examples / "scripted_actions.yaml").read_text())
    spec = tmp_path / "bad.yaml"
    spec.write_text(yaml.safe_dump({**base, "env": {"robot_model": "tank"}}))
    result = CliRunner().invoke(app, ["episode", "run", str(spec)])
    assert result.exit_code == 2
    (line,) = [x for x in result.stderr.splitlines() if "robot_model" in x]
    assert line.count(str(spec)) == 1, line
    assert re.search(r"robot_model must be one of \['unicycle', 'holonomic'\]", line)


# --------------------------------------------------------------------------- policies
@dataclass(frozen=True)
class _RayCounter(ScriptedPolicy):
    """A policy that takes one more field from the env config than its limits."""

    ENV_FIELDS: ClassVar[frozenset[str]] = frozenset({"limits", "n_rays"})
    limits: RobotLimits = RobotLimits()
    n_rays: int = 0
    gain: float = 1.0

    @classmethod
    def from_env(cls, config: EnvConfig, **params: Any) -> _RayCounter:
        return cls(limits=RobotLimits.from_env_config(config), n_rays=config.n_rays, **params)

    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        return np.zeros(2)


def test_the_registry_lets_each_builtin_class_build_itself(monkeypatch) -> None:
    import agents.registry as registry

    monkeypatch.setitem(registry._POLICIES, "ray-counter", _RayCounter)
    config = EnvConfig(n_rays=9, max_speed=0.7)
    policy = registry.get_policy("ray-counter", env_config=config, gain=2.0)
    assert policy == _RayCounter(limits=RobotLimits.from_env_config(config), n_rays=9, gain=2.0)
    with pytest.raises(ValueError, match=r"unknown parameter\(s\) \['n_rays'\].*valid: \['gain'\]"):
        registry.get_policy("ray-counter", env_config=config, n_rays=3)


def test_builtin_policies_from_env_match_their_constructors() -> None:
    from agents.planners.mpc.planner import PredictiveMPC
    from agents.planners.sampler.planner import PredictiveSampler
    from agents.registry import get_policy

    config = EnvConfig(ray_range=7.5, max_speed=0.9, robot_model="holonomic")
    limits = RobotLimits.from_env_config(config)
    sampler = get_policy("predictive-sampler", env_config=config, discount=0.8)
    assert sampler == PredictiveSampler(limits=limits, ray_range=7.5, discount=0.8)
    mpc = get_policy("predictive-mpc", env_config=config, n_samples=8)
    assert isinstance(mpc, PredictiveMPC) and mpc.limits == limits and mpc.n_samples == 8
    assert mpc.layout is PredictiveMPC.from_env(config).layout  # the env's own (cached)


# --------------------------------------------------------------------------- training defaults
def _options(command: str) -> dict[str, Any]:
    from thor_sim.cli.policy import app

    group = get_command(app)
    return {p.name: p.default for p in group.commands[command].params}  # type: ignore[attr-defined]


def test_policy_train_takes_every_default_from_train_config() -> None:
    from agents.training.train import TrainConfig

    config_defaults = {f.name: f.default for f in fields(TrainConfig) if f.default is not MISSING}
    options = _options("train")
    # env and imitation are given as KEY=VALUE items (parsed into the dataclass's form)
    shared = sorted(set(options) & set(config_defaults) - {"env", "imitation"})
    assert shared == sorted(
        [
            "action_prior",
            "algo",
            "checkpoint_freq",
            "eval_episodes",
            "eval_freq",
            "extractor",
            "learning_rate",
            "log_std_init",
            "lr_schedule",
            "n_envs",
            "n_epochs",
            "n_steps",
            "n_workers",
            "predictor",
            "seed",
            "timesteps",
        ]
    )
    assert {k: options[k] for k in shared} == {k: config_defaults[k] for k in shared}
    assert TrainConfig.timesteps == 400_000  # the shipped recipe's budget


def test_the_other_training_commands_share_train_configs_defaults() -> None:
    from agents.experiments.forecast_compare import CompareConfig
    from agents.training.train import TrainConfig

    config_defaults = {f.name: f.default for f in fields(TrainConfig) if f.default is not MISSING}
    compare = _options("compare-forecasts")
    # compare-forecasts runs the 300k-step, constant-step-size setting on purpose; its
    # eval_seed is the comparison's episode set (CompareConfig's), not training's
    own = {"timesteps": 300_000, "lr_schedule": "constant"}
    shared = set(compare) & set(config_defaults) - {"eval_seed"}
    assert shared == {"timesteps", "seed", "n_envs", "n_workers", "action_prior", "lr_schedule"}
    assert {k: compare[k] for k in shared} == {**{k: config_defaults[k] for k in shared}, **own}
    cmp_defaults = {f.name: f.default for f in fields(CompareConfig)}
    assert (compare["episodes"], compare["eval_seed"], compare["workers"]) == (
        cmp_defaults["eval_episodes"],
        cmp_defaults["eval_seed"],
        cmp_defaults["workers"],
    )
    assert _options("defaults")["n_workers"] == config_defaults["n_workers"]
