"""Bad seed and backend options of compare-forecasts and policy train: exit 2, one line."""

from __future__ import annotations

import pytest

from agents.experiments.training_jobs import training_seeds


@pytest.mark.parametrize(
    ("args", "phrase"),
    [
        (["compare-forecasts", "--seeds", "1000,x"], "--seeds expects comma-separated integers"),
        (["compare-forecasts", "--seeds", "5,5"], "--seeds expects distinct integers >= 0"),
        (
            ["compare-forecasts", "--seeds", "5", "--train-seeds", "2"],
            "give either --seeds or --train-seeds",
        ),
        (["compare-forecasts", "--backend", "slurm"], "--backend must be one of ['local', 'ray']"),
        (["compare-forecasts", "--ray-address", "auto"], "--ray-address needs --backend ray"),
        (["train", "--backend", "ray"], "--backend ray trains several seeds"),
        (["train", "--seeds", "-1"], "--seeds expects distinct integers >= 0"),
    ],
)
def test_bad_seed_options_exit_2_in_one_line(tmp_path, monkeypatch, args, phrase):
    from typer.testing import CliRunner

    from thor_sim.cli.main import app

    monkeypatch.chdir(tmp_path)
    result = CliRunner().invoke(app, ["policy", *args, "--out", "x", "--timesteps", "64"])
    assert result.exit_code == 2, result.output
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert len(lines) == 1 and phrase in lines[0], result.output
    assert not (tmp_path / "x").exists()  # refused before anything was written


def test_train_seeds_count_from_seed():
    assert training_seeds(1000, None, None, default=3) == (1000, 1001, 1002)
    assert training_seeds(7, 2, None, default=3) == (7, 8)
    assert training_seeds(7, None, "3, 1", default=3) == (3, 1)


def test_ray_backend_without_ray_is_a_user_error(monkeypatch):
    import importlib.util

    from agents.experiments.training_jobs import check_backend

    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda name, *a: None if name == "ray" else real(name, *a)
    )
    with pytest.raises(ValueError, match=r"--backend ray needs Ray installed"):
        check_backend("ray", None)
    check_backend("local", None)


def test_pin_torch_threads_sets_and_returns_the_previous_count():
    import torch

    from agents.training.torch_threads import pin_torch_threads

    before = torch.get_num_threads()
    try:
        assert pin_torch_threads(1) == before
        assert torch.get_num_threads() == 1
        assert pin_torch_threads(2) == 1 and torch.get_num_threads() == 2
        with pytest.raises(ValueError, match="threads must be a positive integer, got 0"):
            pin_torch_threads(0)
    finally:
        torch.set_num_threads(before)
