"""Helpers for trained-policy tests: a tiny real SB3 policy and crafted variants of its zip."""

from __future__ import annotations

import base64
import io
import json
import pickle
import shutil
import zipfile
from pathlib import Path
from typing import Any

import torch

# A small, fast env: 2 people, 8 rays, 8 s episodes on one recording, no predictor.
TINY_ENV: dict[str, Any] = {
    "time_limit": 8.0,
    "n_people": 2,
    "n_rays": 8,
    "data": "builtin:train",  # run 1 is a training run (builtin:eval holds runs 4-6)
    "recording": "THOR-Magni_SYN_SC2_R1.csv",
    "min_route_length": 4.0,
}


# A tiny, easy task: TINY_ENV with a progress-dominated reward (training tests).
EASY_ENV: dict[str, Any] = {
    **TINY_ENV,
    "reward": {"discomfort": 0.0, "predicted_collision": 0.0, "collision": -1.0, "goal": 1.0},
}


def tiny_train_config(out: Path, **kw: Any) -> Any:
    """A :class:`agents.training.train.TrainConfig` small enough for tests (4 in-process envs,
    64-step rollouts, :data:`EASY_ENV`, no checkpoints or evaluations); ``kw`` overrides."""
    from agents.training.train import TrainConfig

    base: dict[str, Any] = dict(
        out=out,
        predictor="none",
        n_envs=4,
        n_workers=1,
        n_steps=64,
        batch_size=64,
        n_epochs=10,
        learning_rate=1e-3,
        env=EASY_ENV,
        checkpoint_freq=0,
        eval_freq=0,
        eval_episodes=10,
        seed=0,
    )
    base.update(kw)
    return TrainConfig(**base)


def build_policy_dir(out: Path, *, algo: str = "ppo", policy_kwargs: dict | None = None) -> Path:
    """An untrained (randomly initialised, seeded) SB3 model saved as `thor-sim policy train`
    saves it: ``out/model.zip`` + ``out/policy.json``. Returns ``out``."""
    from agents.training.train import TrainConfig, build_model, run_metadata, save_trained_policy

    cfg = TrainConfig(
        out=out,
        algo=algo,
        predictor="none",
        n_envs=1,
        n_steps=16,
        batch_size=16,
        env=TINY_ENV,
        net_arch=(8, 8),
        extractor="flat",  # these files exercise the loader on the plain MLP layout
        action_prior="none",
        log_std_init=0.0,
        checkpoint_freq=0,
        eval_freq=0,
    )
    from agents.training.train import training_vec_env

    venv = training_vec_env(cfg, 1, seed=0)
    model = build_model(cfg, venv)
    if policy_kwargs is not None:  # rebuild with extra policy kwargs (e.g. an activation)
        from stable_baselines3 import A2C, PPO

        cls = {"ppo": PPO, "a2c": A2C}[algo]
        model = cls(
            "MlpPolicy",
            venv,
            n_steps=16,
            **({"batch_size": 16} if algo == "ppo" else {}),
            seed=0,
            device="cpu",
            policy_kwargs={"net_arch": [8, 8], **policy_kwargs},
        )
    keys = list(venv.envs[0].unwrapped.observation_space.spaces)
    save_trained_policy(model, out, run_metadata(model, cfg, keys))
    venv.close()
    return out


def copy_policy(src: Path, dst: Path) -> Path:
    """Copy a policy directory (model.zip + policy.json)."""
    shutil.copytree(src, dst)
    return dst


def read_zip(path: Path) -> dict[str, bytes]:
    with zipfile.ZipFile(path) as archive:
        return {name: archive.read(name) for name in archive.namelist()}


def write_zip(path: Path, entries: dict[str, bytes]) -> None:
    with zipfile.ZipFile(path, "w") as archive:
        for name, content in entries.items():
            archive.writestr(name, content)


def edit_data(policy_dir: Path, edit: Any) -> None:
    """Apply ``edit(data_dict)`` to the ``data`` JSON of ``policy_dir/model.zip``."""
    zpath = policy_dir / "model.zip"
    entries = read_zip(zpath)
    data = json.loads(entries["data"])
    edit(data)
    entries["data"] = json.dumps(data, indent=4).encode()
    write_zip(zpath, entries)


def edit_weights(policy_dir: Path, edit: Any) -> None:
    """Apply ``edit(state_dict)`` to ``policy.pth`` of ``policy_dir/model.zip``."""
    zpath = policy_dir / "model.zip"
    entries = read_zip(zpath)
    state = torch.load(io.BytesIO(entries["policy.pth"]), weights_only=True)
    edit(state)
    buf = io.BytesIO()
    torch.save(state, buf)
    entries["policy.pth"] = buf.getvalue()
    write_zip(zpath, entries)


class FileCreatingPayload:
    """Unpickling this runs ``exec`` of code that creates ``marker`` (a hostile model file)."""

    def __init__(self, marker: Path) -> None:
        self.marker = str(marker)

    def __reduce__(self) -> tuple[Any, tuple[str]]:
        return (exec, (f"open({self.marker!r}, 'w').write('code ran')",))


def payload_b64(marker: Path) -> str:
    """SB3's ``:serialized:`` form of the payload."""
    return base64.b64encode(pickle.dumps(FileCreatingPayload(marker))).decode()


def poison_serialized(policy_dir: Path, marker: Path, *, policy_class: bool) -> None:
    """Replace ``:serialized:`` entries of the zip's data by the payload: every entry but
    ``policy_class`` (the file still looks valid in plain JSON), or ``policy_class`` too."""

    def edit(data: dict[str, Any]) -> None:
        for key, value in data.items():
            poisonable = isinstance(value, dict) and ":serialized:" in value
            if poisonable and (key != "policy_class" or policy_class):
                value[":serialized:"] = payload_b64(marker)

    edit_data(policy_dir, edit)


def poison_weights(policy_dir: Path, marker: Path) -> None:
    """``policy.pth`` replaced by a plain pickle of the payload (torch.load without
    ``weights_only`` would run it)."""
    zpath = policy_dir / "model.zip"
    entries = read_zip(zpath)
    buf = io.BytesIO()
    torch.save(FileCreatingPayload(marker), buf)
    entries["policy.pth"] = buf.getvalue()
    write_zip(zpath, entries)
