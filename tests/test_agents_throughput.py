"""Speed plumbing of the PPO recipe that must not change what is learned: the fused Adam
is SB3's Adam (same eps, same update) and loads through the safe loader."""

from __future__ import annotations

import json

import pytest
import torch
from policy_files import TINY_ENV, tiny_train_config

from agents.training.train import (
    PPO_OPTIMIZER_KWARGS,
    build_model,
    policy_kwargs_for,
    training_vec_env,
)


def _config(tmp_path, **kw):
    return tiny_train_config(tmp_path, n_envs=1, n_steps=16, batch_size=16, env=TINY_ENV, **kw)


def test_ppo_recipe_uses_sb3s_adam_eps_as_one_fused_kernel(tmp_path):
    cfg = _config(tmp_path)
    keys = sorted(cfg.observation_space().spaces)
    kwargs = policy_kwargs_for(cfg, keys)
    # SB3 sets eps=1e-5 for Adam only when optimizer_kwargs is None: ours must repeat it.
    assert kwargs["optimizer_kwargs"] == {"eps": 1e-5, "fused": True} == PPO_OPTIMIZER_KWARGS
    optimizer = build_model(cfg, training_vec_env(cfg, 1, seed=0)).policy.optimizer
    assert type(optimizer) is torch.optim.Adam
    assert optimizer.defaults["eps"] == 1e-5 and optimizer.defaults["fused"] is True
    # A2C keeps SB3's RMSprop (A2C replaces optimizer_kwargs itself).
    assert "optimizer_kwargs" not in policy_kwargs_for(_config(tmp_path, algo="a2c"), keys)


def test_fused_adam_makes_the_default_adam_update():
    """200 steps of the fused kernel and of SB3's default (per-parameter) Adam on the same
    parameters and gradients agree to float32 rounding."""
    gen = torch.Generator().manual_seed(0)
    shapes = [(64, 219), (64,), (64, 64), (1, 64), (2,)]
    start = [torch.randn(s, generator=gen) for s in shapes]
    grads = [[torch.randn(s, generator=gen) for s in shapes] for _ in range(200)]
    results = []
    for kwargs in ({"eps": 1e-5}, PPO_OPTIMIZER_KWARGS):
        params = [p.clone().requires_grad_() for p in start]
        opt = torch.optim.Adam(params, lr=3e-4, **kwargs)
        for step in grads:
            for p, g in zip(params, step, strict=True):
                p.grad = g.clone()
            opt.step()
        results.append([p.detach() for p in params])
    for a, b, s in zip(*results, start, strict=True):
        assert not torch.equal(a, s)  # they moved (by up to 200 * lr)
        torch.testing.assert_close(a, b, atol=1e-6, rtol=0)


@pytest.mark.parametrize("extractor", ["set", "flat"])
def test_policy_json_with_the_fused_adam_loads_safely(tmp_path, extractor):
    from agents.registry import get_policy
    from agents.training.train import run_metadata, save_trained_policy

    cfg = _config(tmp_path, extractor=extractor)
    venv = training_vec_env(cfg, 1, seed=0)
    model = build_model(cfg, venv)
    keys = list(cfg.observation_space().spaces)
    save_trained_policy(model, tmp_path, run_metadata(model, cfg, keys))
    meta = json.loads((tmp_path / "policy.json").read_text())
    assert meta["policy_kwargs"]["optimizer_kwargs"] == {"eps": 1e-5, "fused": True}
    loaded = get_policy(tmp_path, trust_pickle=False)
    assert not loaded.trusted
    for name, tensor in model.policy.state_dict().items():
        assert torch.equal(tensor, loaded.policy.state_dict()[name]), name
