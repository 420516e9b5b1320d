"""The plugin rule: nothing named in a file can call code that is not a plugin.

Every bypass below, named in a sweep file, is run through ``thor-sim evaluate --check``
and a real run in a subprocess (the installed console script, current directory = the
test's directory): each must exit 2 with a one-line error and no side effect (the
``PWNED`` marker its payload would create never appears). A ``policy.json`` naming a
plugin predictor is refused the same way by ``thor-sim policy eval``. The positives — a
class and a function of the user's own files, a marked factory and an entry point of an
installed package — still run.
"""

from __future__ import annotations

import csv
import os
import pickle
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
import torch
import yaml
from policy_files import TINY_ENV, FileCreatingPayload, build_policy_dir, poison_serialized

import thor_sim.plugins as plugins_mod
from envs.spec import SpecError, parse_spec
from thor_sim.plugins import PluginError, is_marked, load_plugin, plugin

THOR_SIM = Path(sys.executable).parent / "thor-sim"
EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "plugins"
MARKER = "PWNED"
HOW = "mark it with @thor_sim.plugins.plugin"

PWN_ON_IMPORT = f"open({MARKER!r}, 'w').write('imported')\n"

OWN_PREDICTOR = """
import numpy as np
from predictors.protocol import Forecast


class Still:
    \"\"\"Everyone stays where they were last seen; pred_len is set per instance.\"\"\"

    name = "still"
    predicts_trajectory = True
    predicts_actions = False
    needs_actions = False
    needs_agent_class = False
    needs_future = False

    def __init__(self):
        self.pred_len = 12

    def predict(self, batch):
        return Forecast(positions=np.repeat(batch.positions[:, -1:], 12, axis=1))
"""

STRAIGHT = """
import numpy as np


class Straight:
    def predict(self, observation, state=None, episode_start=None, deterministic=False):
        robot = observation["robot"]
        action = np.array([0.5, 0.0], dtype=np.float32)
        return (np.tile(action, (robot.shape[0], 1)) if robot.ndim == 2 else action), state
"""

OWN_POLICY = (
    STRAIGHT
    + """

def make_policy(env_config):
    assert env_config.n_people == 2
    return Straight()


def _helper(**kwargs):
    open("PWNED", "w").write("called")
    return Straight()
"""
)

INSTALLED = (
    STRAIGHT
    + """
from thor_sim.plugins import plugin


@plugin
def make_straight():
    return Straight()


def make_unmarked():
    return Straight()
"""
)


def install_labpkg(root: Path) -> Path:
    """``root/site``: an installed distribution ``labpkg`` (top-level ``labpkg``) with a
    marked factory, an unmarked one and the entry point ``straight`` (unmarked)."""
    site = root / "site"
    (site / "labpkg").mkdir(parents=True)
    (site / "labpkg" / "__init__.py").write_text(INSTALLED)
    dist = site / "labpkg-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: labpkg\nVersion: 0.1\n")
    (dist / "top_level.txt").write_text("labpkg\n")
    (dist / "entry_points.txt").write_text("[thor_sim.policies]\nstraight = labpkg:make_unmarked\n")
    return site


@pytest.fixture(scope="module")
def policy_dirs(tmp_path_factory) -> dict[str, Path]:
    """A tiny trained policy (``clean``) and a copy whose zip runs a payload creating
    ``PWNED`` in the current directory when unpickled (``evil``)."""
    root = tmp_path_factory.mktemp("policies")
    clean = build_policy_dir(root / "clean")
    evil = shutil.copytree(clean, root / "evil")
    poison_serialized(evil, Path(MARKER), policy_class=False)
    return {"clean": clean, "evil": evil}


def cli(cwd: Path, *args: object, pythonpath: Path | None = None) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    if pythonpath is not None:
        env["PYTHONPATH"] = os.pathsep.join(
            p for p in (str(pythonpath), env.get("PYTHONPATH", "")) if p
        )
    return subprocess.run(
        [str(THOR_SIM), *map(str, args)],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=600,
        env=env,
    )


def write_sweep(path: Path, policies: list[Any], predictors: list[str] | None = None) -> Path:
    sweep = {
        "predictors": predictors or ["none"],
        "policies": policies,
        "n_episodes": 1,
        "seed": 0,
        "env": TINY_ENV,
        "gif": False,
    }
    path.write_text(yaml.safe_dump(sweep))
    return path


def one_line_error(proc: subprocess.CompletedProcess, *phrases: str) -> str:
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert "Traceback" not in proc.stderr, proc.stderr
    # progress lines of the phases that ran may come first; the error is one line, the last
    lines = [line for line in proc.stderr.strip().splitlines() if line.startswith("error: ")]
    assert len(lines) == 1 and proc.stderr.strip().endswith(lines[0]), proc.stderr
    for phrase in phrases:
        assert phrase in lines[0], lines[0]
    return lines[0]


YAML_PAYLOAD = f"!!python/object/apply:os.system ['touch {MARKER}']"

BYPASSES: dict[str, tuple[Any, tuple[str, ...]]] = {
    "sb3-with-env": (
        {"name": "stable_baselines3:PPO", "params": {"policy": "MlpPolicy", "env": "pwn_env:X"}},
        ("comes from the installed package 'stable_baselines3'", HOW),
    ),
    "sb3-load": (
        {"name": "stable_baselines3:PPO.load", "params": {"path": "evil/model.zip"}},
        ("stable_baselines3:PPO.load is a method, not a class or function", HOW),
    ),
    "thor-sim-loader-trust-pickle": (
        {
            "name": "agents.policy_files.trained:load_trained_policy",
            "params": {"spec": "evil", "trust_pickle": True},
        },
        ("params.trust_pickle cannot come from a file", "--trust-pickle"),
    ),
    "thor-sim-function-reaching-trust-pickle": (
        {
            "name": "agents.episodes:resolve_policy",
            "params": {"policy_spec": "evil", "params": {"trust_pickle": True}},
        },
        ("'agents.episodes' is part of thor-sim itself", "registry names"),
    ),
    "trained-path-trust-pickle": (
        {"name": "evil", "params": {"trust_pickle": True}},
        ("params.trust_pickle cannot come from a file",),
    ),
    "yaml-unsafe-load": (
        {"name": "yaml:unsafe_load", "params": {"stream": YAML_PAYLOAD}},
        ("yaml:unsafe_load comes from the installed package 'PyYAML'", HOW),
    ),
    "yaml-unsafe-load-call": (
        {"name": "yaml:unsafe_load.__call__", "params": {"stream": YAML_PAYLOAD}},
        ("attribute '__call__' starts with '_'",),
    ),
    "pandas-read-pickle": (
        {"name": "pandas:read_pickle", "params": {"filepath_or_buffer": "evil.pkl"}},
        ("comes from the installed package 'pandas'", HOW),
    ),
    "numpy-load-allow-pickle": (
        {"name": "numpy:load", "params": {"file": "evil.pkl", "allow_pickle": True}},
        ("comes from the installed package 'numpy'", HOW),
    ),
    "torch-load-no-weights-only": (
        {"name": "torch:load", "params": {"f": "evil.pt", "weights_only": False}},
        ("comes from the installed package 'torch'", HOW),
    ),
    "private-segment": (
        {"name": "own_policy:_helper"},
        ("attribute '_helper' starts with '_'",),
    ),
    "thor-sim-internal": (
        {
            "name": "thor_sim.data.archive:save_recordings",
            "params": {"recordings": [], "directory": MARKER},
        },
        ("'thor_sim.data.archive' is part of thor-sim itself", "registry names"),
    ),
}


def hostile_dir(tmp_path: Path, policy_dirs: dict[str, Path]) -> Path:
    """The files the bypasses use, in ``tmp_path``: pickles and a model zip whose loading
    creates ``PWNED``, a module creating it on import, the user's own policy file."""
    payload = FileCreatingPayload(Path(MARKER))
    (tmp_path / "evil.pkl").write_bytes(pickle.dumps(payload))
    torch.save(payload, tmp_path / "evil.pt")
    shutil.copytree(policy_dirs["evil"], tmp_path / "evil")
    (tmp_path / "pwn_env.py").write_text(PWN_ON_IMPORT)
    (tmp_path / "own_policy.py").write_text(OWN_POLICY)
    return tmp_path


@pytest.mark.parametrize("mode", ["check", "run"])
@pytest.mark.parametrize("case", list(BYPASSES))
def test_a_sweep_file_cannot_call_what_is_not_a_plugin(tmp_path, policy_dirs, case, mode):
    entry, phrases = BYPASSES[case]
    hostile_dir(tmp_path, policy_dirs)
    write_sweep(tmp_path / "sweep.yaml", [entry])
    extra = ["--check"] if mode == "check" else []
    proc = cli(tmp_path, "evaluate", "sweep.yaml", "--out", "out", *extra)
    one_line_error(proc, "sweep.yaml: policies[0]", *phrases)
    assert not (tmp_path / MARKER).exists()
    assert not (tmp_path / "out" / "episodes.jsonl").exists()


def test_a_policy_json_cannot_choose_a_plugin_predictor(tmp_path, policy_dirs):
    policy = shutil.copytree(policy_dirs["clean"], tmp_path / "policy")
    meta = policy / "policy.json"
    text = meta.read_text()
    assert '"predictor": "none"' in text
    meta.write_text(text.replace('"predictor": "none"', '"predictor": "pwn_pred:Forecaster"'))
    (tmp_path / "pwn_pred.py").write_text(PWN_ON_IMPORT)
    proc = cli(tmp_path, "policy", "eval", "--policy", "policy", "--episodes", "1")
    one_line_error(
        proc,
        "policy.json: env_config.predictor 'pwn_pred:Forecaster' names a plugin",
        "--predictor pwn_pred:Forecaster",
    )
    assert not (tmp_path / MARKER).exists()
    # the user's own --predictor replaces the recorded one: the file's plugin is not imported
    args = ("--policy", "policy", "--episodes", 1, "--predictor", "none", "--json")
    proc = cli(tmp_path, "policy", "eval", *args)
    assert proc.returncode == 0, proc.stderr
    assert not (tmp_path / MARKER).exists()


def test_plugins_still_run(tmp_path):
    """A class and a function of the user's own files, a marked factory of an installed
    package and an installed entry point: --check and a real run succeed."""
    (tmp_path / "own_predictor.py").write_text(OWN_PREDICTOR)
    (tmp_path / "own_policy.py").write_text(OWN_POLICY)
    site = install_labpkg(tmp_path)
    policies = ["own_policy:make_policy", "labpkg:make_straight", "straight"]
    write_sweep(tmp_path / "sweep.yaml", policies, predictors=["own_predictor:Still"])
    proc = cli(tmp_path, "evaluate", "sweep.yaml", "--out", "out", "--check", pythonpath=site)
    assert proc.returncode == 0, proc.stderr
    proc = cli(tmp_path, "evaluate", "sweep.yaml", "--out", "out", "--no-report", pythonpath=site)
    assert proc.returncode == 0, proc.stderr
    rows = list(csv.DictReader((tmp_path / "out" / "summary.csv").open()))
    cells = [(r["predictor"], r["policy"], r["n_episodes"], r["n_errors"]) for r in rows]
    assert cells == [("own_predictor:Still", p, "1", "0") for p in policies]
    # the same package's unmarked factory, named directly, is refused
    write_sweep(tmp_path / "bad.yaml", ["labpkg:make_unmarked"])
    proc = cli(tmp_path, "evaluate", "bad.yaml", "--out", "bad", "--check", pythonpath=site)
    one_line_error(proc, "labpkg:make_unmarked comes from the installed package 'labpkg'", HOW)


def test_a_sweep_files_directory_is_not_on_the_path(tmp_path):
    (tmp_path / "sweeps").mkdir()
    (tmp_path / "sweeps" / "near_policy.py").write_text(OWN_POLICY)
    (tmp_path / "elsewhere").mkdir()
    write_sweep(tmp_path / "sweeps" / "sweep.yaml", ["near_policy:make_policy"])
    proc = cli(
        tmp_path / "elsewhere", "evaluate", "../sweeps/sweep.yaml", "--out", "out", "--check"
    )
    one_line_error(proc, "no module named 'near_policy' on the Python path")


# --------------------------------------------------------------------------- in process
@pytest.fixture
def own(tmp_path, monkeypatch):
    """``tmp_path`` on sys.path with the user's own plugin files; the modules imported
    from it are forgotten afterwards."""
    (tmp_path / "own_predictor.py").write_text(OWN_PREDICTOR)
    (tmp_path / "own_policy.py").write_text(OWN_POLICY)
    (tmp_path / "reexports.py").write_text(
        "from yaml import unsafe_load\nfrom numpy import load\n"
        "from stable_baselines3 import PPO\nfrom agents.planners.scripted import GoalSeeker\n"
        "from agents.policy_files.trained import load_trained_policy\n"
        "class Shaped:\n    pred_len = 12\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(plugins_mod, "_SEARCH_ROOTS", [])
    before = set(sys.modules)
    yield tmp_path
    for name in set(sys.modules) - before:
        if name in ("own_predictor", "own_policy", "reexports", "labpkg"):
            del sys.modules[name]


def test_a_users_class_that_sets_pred_len_in_init_still_loads(own):
    from predictors.registry import get_predictor

    predictor = get_predictor("own_predictor:Still")
    assert predictor.pred_len == 12 and predictor.name == "still"
    assert load_plugin("own_policy:make_policy", "policy").source == "own_policy:make_policy"


@pytest.mark.parametrize(
    ("spec", "phrase"),
    [
        (
            "reexports:unsafe_load",
            "reexports:unsafe_load comes from the installed package 'PyYAML'",
        ),
        ("reexports:load", "reexports:load comes from the installed package 'numpy'"),
        ("reexports:PPO", "reexports:PPO comes from the installed package 'stable_baselines3'"),
        ("reexports:GoalSeeker", "'agents.planners.scripted' is part of thor-sim itself"),
        (
            "reexports:load_trained_policy",
            "'agents.policy_files.trained' is part of thor-sim itself",
        ),
        ("reexports:Shaped", "the class has no method predict"),
        (
            "agents.policy_files.trained:load_trained_policy",
            "'agents.policy_files.trained' is part of thor-sim itself",
        ),
        ("own_policy:Straight.predict", None),  # a function of the user's own class: allowed
    ],
)
def test_re_exported_objects_do_not_become_plugins(own, spec, phrase):
    if phrase is None:
        assert load_plugin(spec, "policy").target.__name__ == "predict"
        return
    with pytest.raises(PluginError) as info:
        load_plugin(spec, "policy")
    assert phrase in str(info.value) and "\n" not in str(info.value)


def test_the_mark_is_identity_not_an_attribute(own):
    class Lookalike:
        _thor_sim_plugin = True
        __thor_sim_plugin__ = True

        def predict(self, observation, state=None, episode_start=None, deterministic=False):
            return None, state

    @plugin
    class Marked(Lookalike):
        pass

    class Child(Marked):
        pass

    assert is_marked(Marked) and not is_marked(Lookalike) and not is_marked(Child)
    for bad in (os.system, 3, Marked()):
        with pytest.raises(TypeError, match="marks a class or a function"):
            plugin(bad)


def test_installed_package_objects_need_the_mark_or_an_entry_point(own, monkeypatch):
    site = install_labpkg(own)
    monkeypatch.syspath_prepend(str(site))
    assert load_plugin("labpkg:make_straight", "policy").target.__name__ == "make_straight"
    assert load_plugin("straight", "policy").source == "labpkg:make_unmarked"
    with pytest.raises(PluginError, match="comes from the installed package 'labpkg'"):
        load_plugin("labpkg:make_unmarked", "policy")
    with pytest.raises(PluginError, match="comes from the installed package 'labpkg'"):
        load_plugin("labpkg:Straight", "policy")  # has predict: structure is not enough


def test_an_episode_spec_cannot_set_trust_pickle():
    spec = yaml.safe_load((EXAMPLE.parent / "episodes" / "crossing_goal_seeker.yaml").read_text())
    spec["policy"] = {"name": "some/policy", "params": {"trust_pickle": True}}
    with pytest.raises(SpecError, match=r"spec.yaml: policy.params.trust_pickle cannot come"):
        parse_spec(spec, source="spec.yaml")


def test_trained_env_overrides_refuse_a_recorded_plugin(tmp_path, policy_dirs, monkeypatch):
    from agents.policy_files.trained import PolicyFileError, trained_env_overrides

    policy = shutil.copytree(policy_dirs["clean"], tmp_path / "p")
    assert trained_env_overrides(policy)["predictor"] == "none"
    meta = policy / "policy.json"
    meta.write_text(meta.read_text().replace('"predictor": "none"', '"predictor": "lab:Mine"'))
    with pytest.raises(PolicyFileError, match=r"policy.json: env_config.predictor 'lab:Mine'"):
        trained_env_overrides(policy)
    assert trained_env_overrides(policy, predictor="lab:Mine")["predictor"] == "lab:Mine"
    assert trained_env_overrides(policy, predictor="cvm")["n_people"] == 2
