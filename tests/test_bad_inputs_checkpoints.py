"""Bad predictor checkpoints through the CLI: each exits 2 with a message naming the file
and what is wrong; none runs code or silently forecasts nothing (issue 9)."""

from __future__ import annotations

import builtins
from pathlib import Path

import numpy as np
import pytest
import torch
from predictor_walkers import walkers
from typer.testing import CliRunner

from predictors.checkpoint import load_predictor, save_predictor
from predictors.learned import Scaler, TransformerPredictor
from predictors.specs import ModelConfig
from predictors.transformer import TrackletTransformer
from thor_sim.cli.main import app
from thor_sim.data.formats.act import write_act
from thor_sim.data.vocab import Vocabulary

runner = CliRunner()


class _CreatesFile:
    """Unpickling this calls ``open(target, "w")``: a payload that creates a file."""

    def __init__(self, target: Path) -> None:
        self.target = str(target)

    def __reduce__(self):  # noqa: ANN204 - the pickle protocol
        return (builtins.open, (self.target, "w"))


def _model(name: str = "tf") -> TransformerPredictor:
    torch.manual_seed(0)
    return TransformerPredictor(
        TrackletTransformer(ModelConfig(name=name)),
        Vocabulary(),
        Scaler(np.array([0.0, 0.0, 0.0, 0.0]), np.array([3.0, 3.0, 0.8, 0.8])),
        Scaler(np.array([0.0, 0.0]), np.array([0.8, 0.8])),
    )


@pytest.fixture(scope="module")
def good(tmp_path_factory) -> tuple[Path, dict]:
    """A valid ``tf`` checkpoint and its payload."""
    path = tmp_path_factory.mktemp("ckpt") / "good.pt"
    save_predictor(_model(), path)
    return path, torch.load(path, weights_only=True)


@pytest.fixture(scope="module")
def data(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("data") / "walkers.csv"
    write_act(walkers(20), path)
    return path


def _variant(payload: dict, **changes) -> dict:
    out = {**payload, "state_dict": dict(payload["state_dict"])}
    for key, value in changes.items():
        if value is _DROP:
            out.pop(key)
        else:
            out[key] = value
    return out


_DROP = object()
_FIRST = "input_mlp.0.weight"


def _with_tensor(payload: dict, name: str, value: torch.Tensor | None) -> dict:
    weights = dict(payload["state_dict"])
    if value is None:
        weights.pop(name)
    else:
        weights[name] = value
    return {**payload, "state_dict": weights}


def _nan(payload: dict) -> dict:
    w = payload["state_dict"][_FIRST].clone()
    w[0, 0] = float("nan")
    return _with_tensor(payload, _FIRST, w)


def _inf(payload: dict) -> dict:
    w = payload["state_dict"]["trajectory_decoder.2.bias"].clone()
    w[3] = float("inf")
    return _with_tensor(payload, "trajectory_decoder.2.bias", w)


CASES = {
    # name: (how to build the file from (good path, payload, tmp dir), message phrase)
    "nan_weights": (
        lambda g, p, d: torch.save(_nan(p), d / "x.pt"),
        "tensor 'input_mlp.0.weight' holds NaN weights (1 NaN, 0 inf of 64 values)",
    ),
    "inf_weights": (
        lambda g, p, d: torch.save(_inf(p), d / "x.pt"),
        "tensor 'trajectory_decoder.2.bias' holds inf weights (0 NaN, 1 inf",
    ),
    "random_bytes": (
        lambda g, p, d: (d / "x.pt").write_bytes(np.random.default_rng(0).bytes(4096)),
        "not a thor-sim-predictor checkpoint: torch.load(weights_only=True) cannot read it",
    ),
    "truncated": (
        lambda g, p, d: (d / "x.pt").write_bytes(g.read_bytes()[:20_000]),
        "cannot read it (a corrupt, truncated or unsafe file",
    ),
    "wrong_format": (
        lambda g, p, d: torch.save({**p, "format": "other-tool"}, d / "x.pt"),
        "not a thor-sim-predictor checkpoint (format 'other-tool')",
    ),
    "not_a_dict": (
        lambda g, p, d: torch.save([1, 2, 3], d / "x.pt"),
        "not a thor-sim-predictor checkpoint (format 'list')",
    ),
    "wrong_version": (
        lambda g, p, d: torch.save({**p, "version": 2}, d / "x.pt"),
        "checkpoint version 2 is not supported (expected 1)",
    ),
    "missing_keys": (
        lambda g, p, d: torch.save(_variant(p, state_dict=_DROP, dt=_DROP), d / "x.pt"),
        "checkpoint lacks keys ['state_dict', 'dt']",
    ),
    "wrong_shape": (
        lambda g, p, d: torch.save(_with_tensor(p, _FIRST, torch.zeros(16, 5)), d / "x.pt"),
        "weight 'input_mlp.0.weight' has shape (16, 5), model 'tf' expects (16, 4)",
    ),
    "missing_tensor": (
        lambda g, p, d: torch.save(_with_tensor(p, _FIRST, None), d / "x.pt"),
        "missing tensors ['input_mlp.0.weight'], unexpected tensors []",
    ),
    "nan_scaler": (
        lambda g, p, d: torch.save(
            {**p, "velocity_scaler": {"mean": [0.0, float("nan")], "std": [1.0, 1.0]}}, d / "x.pt"
        ),
        "'velocity_scaler' holds non-finite (NaN or inf) statistics",
    ),
    "unknown_model": (
        lambda g, p, d: torch.save({**p, "model": {**p["model"], "name": "tf-x"}}, d / "x.pt"),
        "malformed checkpoint: unknown model 'tf-x'",
    ),
    "bad_dt": (
        lambda g, p, d: torch.save({**p, "dt": float("inf")}, d / "x.pt"),
        "'dt' must be a finite time step > 0 s, got inf",
    ),
    "directory": (lambda g, p, d: (d / "x.pt").mkdir(), "is a directory, not a checkpoint file"),
}


@pytest.mark.parametrize("case", list(CASES))
def test_bad_checkpoint_exits_2(case: str, good, data: Path, tmp_path: Path) -> None:
    build, phrase = CASES[case]
    build(good[0], good[1], tmp_path)
    path = tmp_path / "x.pt"
    result = runner.invoke(
        app, ["predictors", "eval", "--predictor", str(path), "--data", str(data)]
    )
    assert result.exit_code == 2, result.output
    assert f"error: {path}: " in result.stderr
    assert phrase in result.stderr
    assert "Traceback" not in result.output


def test_good_checkpoint_evaluates(good, data: Path) -> None:
    result = runner.invoke(
        app, ["predictors", "eval", "--predictor", str(good[0]), "--data", str(data), "--json"]
    )
    assert result.exit_code == 0, result.output
    assert '"n": 20' in result.stdout


def test_pickle_payload_is_refused_and_runs_nothing(tmp_path: Path, data: Path) -> None:
    # The payload is real: an unsafe load creates its file.
    proof = tmp_path / "proof-created"
    torch.save({"format": "thor-sim-predictor", "x": _CreatesFile(proof)}, tmp_path / "p.pt")
    torch.load(tmp_path / "p.pt", weights_only=False)
    assert proof.is_file()
    # Through the CLI it is refused and its file is never created.
    target = tmp_path / "created-by-payload"
    path = tmp_path / "payload.pt"
    torch.save({"format": "thor-sim-predictor", "x": _CreatesFile(target)}, path)
    result = runner.invoke(
        app, ["predictors", "eval", "--predictor", str(path), "--data", str(data)]
    )
    assert result.exit_code == 2, result.output
    assert "torch.load(weights_only=True) cannot read it" in result.stderr
    assert "UnpicklingError" in result.stderr
    assert not target.exists()


def test_non_finite_weights_never_load(good, tmp_path: Path) -> None:
    """Before the fix a NaN checkpoint loaded and forecast NaN (the env's ``none``)."""
    torch.save(_nan(good[1]), tmp_path / "nan.pt")
    with pytest.raises(ValueError, match="NaN weights"):
        load_predictor(tmp_path / "nan.pt")
