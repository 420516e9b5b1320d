"""The people-as-a-set features extractor: layout from the schema, masking, permutation
invariance, plain-SB3 use and loading through the safe loader's allow-list."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from agents.models.extractor import PeopleSetExtractor, default_policy_kwargs, extractor_kwargs
from agents.policy_files.spaces import flat_observation_space, observation_dict_space
from envs.config import EnvConfig
from envs.observation import PER_PERSON_SHAPES, ObservationSchema

K, R = 4, 8


def _space_and_keys(n_people=K, n_rays=R):
    dict_space = observation_dict_space(EnvConfig(n_people=n_people, n_rays=n_rays))
    keys = tuple(dict_space.spaces)
    return flat_observation_space(dict_space, keys), keys, dict_space


def _extractor(seed=0):
    torch.manual_seed(seed)
    space, keys, _ = _space_and_keys()
    return PeopleSetExtractor(space, **extractor_kwargs(K, R, keys=keys)), keys


def _random_obs(n_batch, present, seed=0):
    """Structured random observations (dict of (B, K, ...)) with people_mask = present."""
    rng = np.random.default_rng(seed)
    entries = ObservationSchema(K, R, 5.0).entries()
    obs = {
        name: rng.uniform(-1, 1, size=(n_batch, *shape)).astype(np.float32)
        for name, (_, _, shape) in entries.items()
    }
    obs["people_mask"] = np.broadcast_to(np.asarray(present, np.float32), (n_batch, K)).copy()
    return obs


def _flat(obs, keys):
    n = len(obs["robot"])
    return torch.as_tensor(np.concatenate([obs[k].reshape(n, -1) for k in keys], axis=1))


def test_shapes_and_branches_come_from_the_schema():
    ext, keys = _extractor()
    assert ext.features_dim == 64 + 2 * 64
    per_person = sum(int(np.prod(s)) for s in PER_PERSON_SHAPES.values())
    assert tuple(ext.person_index.shape) == (K, per_person)
    assert tuple(ext.robot_index.shape) == (5 + R,)  # robot (5,) + ranges (R,)
    out = ext(_flat(_random_obs(3, [1, 1, 0, 0]), keys))
    assert out.shape == (3, 192) and torch.isfinite(out).all()
    # The index buffers are derived from the kwargs: not saved with the weights.
    assert not any("index" in k or "scale" in k for k in ext.state_dict())


def test_absent_people_do_not_change_the_output():
    ext, keys = _extractor()
    present = [1, 0, 1, 0]
    a = _random_obs(5, present, seed=1)
    b = {k: v.copy() for k, v in a.items()}
    for name in PER_PERSON_SHAPES:
        if name == "people_mask":
            continue
        noise = np.random.default_rng(2).normal(size=b[name][:, [1, 3]].shape) * 10
        b[name][:, [1, 3]] = noise.astype(np.float32)
    with torch.no_grad():
        assert torch.equal(ext(_flat(a, keys)), ext(_flat(b, keys)))
        # ... while changing a present person does change it.
        b["people_position"][:, 0] += 1.0
        assert not torch.allclose(ext(_flat(a, keys)), ext(_flat(b, keys)))


def test_nobody_present_gives_zero_people_features():
    ext, keys = _extractor()
    with torch.no_grad():
        out = ext(_flat(_random_obs(2, [0, 0, 0, 0]), keys))
    assert torch.equal(out[:, 64:], torch.zeros(2, 128))


def test_permutation_invariance_across_people():
    ext, keys = _extractor()
    a = _random_obs(4, [1, 1, 1, 0], seed=3)
    perm = [2, 0, 3, 1]
    b = {k: (v[:, perm] if k in PER_PERSON_SHAPES else v) for k, v in a.items()}
    with torch.no_grad():
        torch.testing.assert_close(ext(_flat(a, keys)), ext(_flat(b, keys)), atol=1e-6, rtol=0)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"keys": ["robot"]}, "must name every observation entry"),
        ({"n_people": K + 1}, "does not match n_people"),
    ],
)
def test_bad_layout_is_refused(kwargs, message):
    space, keys, _ = _space_and_keys()
    base = extractor_kwargs(K, R, keys=keys)
    base.update(kwargs)
    if "n_people" in kwargs:
        base["keys"] = sorted(ObservationSchema(K + 1, R, 1.0).entries())
    with pytest.raises(ValueError, match=message):
        PeopleSetExtractor(space, **base)


def test_kwargs_are_plain_json():
    kw = extractor_kwargs(8, 16)
    assert json.loads(json.dumps(kw)) == kw
    assert kw["keys"] == sorted(ObservationSchema(8, 16, 5.0).entries())


def test_plain_sb3_ppo_with_policy_kwargs_and_safe_loading(tmp_path):
    """PPO('MlpPolicy', ..., policy_kwargs=...) works; the saved zip loads WITHOUT
    unpickling (PeopleSetExtractor is on the allow-list) and predicts the same."""
    from stable_baselines3 import PPO

    from agents.policy_files.allowlist import allowed_class_names
    from agents.registry import get_policy
    from agents.training.train import TrainConfig, run_metadata, save_trained_policy
    from agents.training.vec import make_vec_env

    assert "PeopleSetExtractor" in allowed_class_names("features_extractor")
    env = {"n_people": K, "n_rays": R, "time_limit": 4.0}
    venv = make_vec_env({**env, "predictor": "cvm"}, 2, seed=0)
    keys = list(venv.envs[0].unwrapped.observation_space.spaces)
    model = PPO(
        "MlpPolicy",
        venv,
        n_steps=32,
        batch_size=32,
        n_epochs=1,
        seed=0,
        device="cpu",
        policy_kwargs=default_policy_kwargs(K, R, keys=keys),
    )
    model.learn(64)
    config = TrainConfig(out=tmp_path, predictor="cvm", env=env)
    meta = run_metadata(model, config, keys)
    assert meta["policy_kwargs"]["features_extractor_class"] == "PeopleSetExtractor"
    save_trained_policy(model, tmp_path, meta)
    loaded = get_policy(tmp_path, trust_pickle=False)
    assert not loaded.trusted
    assert isinstance(loaded.policy.features_extractor, PeopleSetExtractor)
    for name, tensor in model.policy.state_dict().items():
        assert torch.equal(tensor, loaded.policy.state_dict()[name]), name
    obs = venv.reset()
    np.testing.assert_array_equal(
        loaded.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0]
    )


def _equivalence_batch(seed=0):
    """Observations with everyone, some and nobody present (and exact zeros, ties)."""
    masks = [[1, 1, 1, 1], [1, 0, 1, 0], [0, 0, 0, 0], [0, 0, 0, 1], [1, 1, 0, 0]]
    parts = [_random_obs(3, m, seed=seed + i) for i, m in enumerate(masks)]
    obs = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    obs["people_position"][0, 1] = obs["people_position"][0, 0]  # a duplicated person
    for name in PER_PERSON_SHAPES:
        if name != "people_mask":
            obs[name][1] = obs[name][1, [0, 0, 2, 3]]
    return obs


def _outputs_and_grads(ext, forward, x):
    ext.zero_grad()
    out = forward(x)
    weights = torch.linspace(-1.0, 1.0, out.shape[1])
    (out * weights).sum().backward()
    return out.detach(), {n: p.grad.clone() for n, p in ext.named_parameters()}


def _assert_same_grads(grads, ref_grads):
    """Same gradients up to float32 rounding (relative to the largest gradient: the
    softmax's shift invariance leaves some exactly-zero ones as rounding noise)."""
    atol = 1e-7 * max(float(g.abs().max()) for g in ref_grads.values())
    for name, g in ref_grads.items():
        torch.testing.assert_close(grads[name], g, atol=atol, rtol=1e-5, msg=name)
        assert not torch.equal(g, torch.zeros_like(g)) or name == "score.2.bias", name


@pytest.mark.parametrize(("seed", "action_forecasts"), [(0, True), (1, True), (2, False)])
def test_fast_forward_equals_the_direct_formulation(seed, action_forecasts):
    """forward (fused gathers, split score layer, one fill, amax, action-forecast columns
    skipped when the batch has none) gives the outputs and gradients of reference_forward
    (the original formulation) for the same weights."""
    ext, keys = _extractor(seed)
    assert ext.scale_in_weight  # the schema's bounds are the same for every person
    obs = _equivalence_batch(seed)
    if not action_forecasts:  # as with cvm: the first layer skips these 12 x 14 columns
        obs["forecast_action_probs"][:] = 0.0
    x = _flat(obs, keys)
    out, grads = _outputs_and_grads(ext, ext.forward, x)
    ref, ref_grads = _outputs_and_grads(ext, ext.reference_forward, x)
    torch.testing.assert_close(out, ref, atol=1e-6, rtol=0)
    assert torch.equal(out[6:9, 64:], torch.zeros(3, 128))  # nobody present: exactly 0
    probs_cols = torch.ones(ext.person_index.shape[1], dtype=torch.bool)
    probs_cols[ext.kept_cols] = False
    assert int(probs_cols.sum()) == 12 * 14
    first = grads["person_encoder.0.weight"][:, probs_cols]
    if action_forecasts:
        assert bool((first != 0).any())
    else:  # their weights get exactly no gradient, in both formulations
        assert torch.equal(first, torch.zeros_like(first))
    _assert_same_grads(grads, ref_grads)


def test_batches_without_action_forecasts_skip_those_columns():
    """The skip is real: NaN weights on the action-forecast columns reach the output only
    when the batch has action forecasts."""
    ext, keys = _extractor()
    with torch.no_grad():
        width = ext.person_index.shape[1]
        ext.person_encoder[0].weight[:, ~torch.isin(torch.arange(width), ext.kept_cols)] = torch.nan
        obs = _random_obs(3, [1, 1, 0, 1])
        assert torch.isnan(ext(_flat(obs, keys))).any()
        obs["forecast_action_probs"][:] = 0.0
        assert torch.isfinite(ext(_flat(obs, keys))).all()
        assert torch.isnan(ext.reference_forward(_flat(obs, keys))).any()


def test_fast_forward_with_per_person_bounds_equals_the_direct_formulation():
    """A flat space whose bounds differ between people scales the input, not the weight."""
    from gymnasium import spaces

    torch.manual_seed(3)
    space, keys, _ = _space_and_keys()
    high = np.array(space.high, dtype=np.float32)
    start = 0
    entries = ObservationSchema(K, R, 1.0).entries()
    for name in keys:
        n = int(np.prod(entries[name][2]))
        if name == "people_position":  # person 0's bound lowered: the scale rows differ
            high[start : start + 2] = 2.0
        start += n
    ext = PeopleSetExtractor(
        spaces.Box(-high, high, dtype=np.float32), **extractor_kwargs(K, R, keys=keys)
    )
    assert not ext.scale_in_weight
    x = _flat(_equivalence_batch(), keys)
    out, grads = _outputs_and_grads(ext, ext.forward, x)
    ref, ref_grads = _outputs_and_grads(ext, ext.reference_forward, x)
    torch.testing.assert_close(out, ref, atol=1e-6, rtol=0)
    _assert_same_grads(grads, ref_grads)
