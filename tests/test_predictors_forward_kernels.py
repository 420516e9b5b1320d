"""The reference forward (``NumpyTransformer.forward_reference``: BLAS products, compiled
element-wise steps from predictors.forward_kernels) is bit-identical to the plain numpy
forward, for every model kind and batch size; a row's forecast (through the forward every
forecast uses) is the same bits alone or in any batch up to 80; the compiled
encode/decode equal the numpy ones and bad inputs still get the numpy path's errors."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from predictor_walkers import walkers

from predictors import ObservedBatch
from predictors import forward_kernels as kernels
from predictors.checkpoint import load_predictor
from predictors.inference import NumpyTransformer
from predictors.learned import Scaler, TransformerPredictor
from predictors.registry import SHIPPED_DIR
from predictors.specs import MODEL_SPECS, ModelConfig
from predictors.transformer import TrackletTransformer
from thor_sim.data.errors import DataError
from thor_sim.data.vocab import ACTION_INDEX, NO_ACTION, Vocabulary


# ------------------------------------------------ the uncompiled forward, kept as reference
def _layer_norm(x: np.ndarray, norm: tuple[np.ndarray, np.ndarray], eps: np.float32) -> np.ndarray:
    d = x.shape[-1]
    centred = x - np.add.reduce(x, axis=-1, keepdims=True) / d
    var = np.add.reduce(centred * centred, axis=-1, keepdims=True) / d
    centred /= np.sqrt(var + eps)
    centred *= norm[0]
    centred += norm[1]
    return centred


def _decode_reference(dec, pooled: np.ndarray, classes: np.ndarray) -> np.ndarray:
    hidden = pooled @ dec.first
    if len(dec.class_table) > 1:
        hidden += dec.class_table[classes][:, None]
    else:
        hidden += dec.class_table
    np.maximum(hidden, 0.0, out=hidden)
    out = hidden @ dec.second[0]
    out += dec.second[1]
    return out


def reference_forward(nt: NumpyTransformer, state, actions, agent_class):
    """The numpy forward as it was before its element-wise steps were compiled."""
    cfg = nt.config
    b, t = state.shape[:2]
    d, heads = cfg.d_model, cfg.n_heads
    dh = d // heads
    h = state.astype(np.float32, copy=False) @ nt.state_in
    h += nt.action_table[actions] if len(nt.action_table) > 1 else nt.action_table
    np.maximum(h, 0.0, out=h)
    h = h @ nt.input_out[0]
    h += nt.input_out[1]
    for w in nt.layers:
        qkv = h @ w.in_proj[0]
        qkv += w.in_proj[1]
        qkv = qkv.reshape(b, t, 3, heads, dh).transpose(2, 0, 3, 1, 4)
        weights = qkv[1] @ qkv[0].transpose(0, 1, 3, 2)
        weights -= weights.max(axis=-2, keepdims=True)
        np.exp(weights, out=weights)
        weights /= np.add.reduce(weights, axis=-2, keepdims=True)
        context = (weights.transpose(0, 1, 3, 2) @ qkv[2]).transpose(0, 2, 1, 3)
        context = context.reshape(b, t, d)
        attn = context @ w.out_proj[0]
        attn += w.out_proj[1]
        attn += h
        h = _layer_norm(attn, w.norm1, w.eps1)
        ff = h @ w.linear1[0]
        ff += w.linear1[1]
        np.maximum(ff, 0.0, out=ff)
        out = ff @ w.linear2[0]
        out += w.linear2[1]
        out += h
        h = _layer_norm(out, w.norm2, w.eps2)
    pooled = np.add.reduce(h, axis=1, keepdims=True) / np.float32(t)
    p = cfg.pred_len
    vel = (
        None
        if nt.trajectory_decoder is None
        else _decode_reference(nt.trajectory_decoder, pooled, agent_class).reshape(b, p, 2)
    )
    logits = (
        None
        if nt.action_decoder is None
        else _decode_reference(nt.action_decoder, pooled, agent_class).reshape(b, p, cfg.n_actions)
    )
    return vel, logits


def reference_softmax(logits: np.ndarray) -> np.ndarray:
    x = np.array(logits, dtype=np.float32)
    x -= x.max(axis=-1, keepdims=True)
    np.exp(x, out=x)
    x /= np.add.reduce(x, axis=-1, keepdims=True)
    return x


# ----------------------------------------------------------------------------- helpers
def random_network(name: str, seed: int, scale: float) -> NumpyTransformer:
    torch.manual_seed(seed)
    network = TrackletTransformer(ModelConfig(name=name))
    with torch.no_grad():  # larger weights: peaked attention, large activations
        for p in network.parameters():
            p.mul_(scale)
    return NumpyTransformer.from_module(network)


def random_inputs(nt: NumpyTransformer, b: int, seed: int):
    rng = np.random.default_rng(seed)
    cfg = nt.config
    state = rng.normal(0, 2.0, (b, cfg.obs_len, 4)).astype(np.float32)
    actions = rng.integers(0, cfg.n_actions + 1, (b, cfg.obs_len))
    classes = rng.integers(0, cfg.n_agent_classes, b)
    return state, actions, classes


def assert_bits(a: np.ndarray | None, b: np.ndarray | None) -> None:
    assert (a is None) == (b is None)
    if a is not None:
        assert a.dtype == b.dtype and a.shape == b.shape
        assert np.array_equal(a, b), f"max |diff| {np.abs(a - b).max()}"


# ------------------------------------------------------------------------------- tests
@pytest.mark.parametrize("name", list(MODEL_SPECS))
def test_compiled_reference_forward_is_bit_identical_to_the_numpy_forward(name: str) -> None:
    for seed, scale in ((0, 1.0), (1, 3.0)):
        nt = random_network(name, seed, scale)
        for b in (1, 2, 8, 40, 80):
            inputs = random_inputs(nt, b, seed=b + 10 * seed)
            fast, ref = nt.forward_reference(*inputs), reference_forward(nt, *inputs)
            for a, r in zip(fast, ref, strict=True):
                assert_bits(a, r)
            if fast[1] is not None:
                assert_bits(NumpyTransformer.softmax(fast[1]), reference_softmax(fast[1]))


@pytest.mark.parametrize("name", ["tf-agent-action", "mtl-agent-action", "tf"])
def test_a_row_is_the_same_bits_alone_or_in_any_batch_up_to_80(name: str) -> None:
    nt = load_predictor(SHIPPED_DIR / f"{name}.pt")._forward
    state, actions, classes = random_inputs(nt, 80, seed=4)
    full = nt.forward(state, actions, classes)
    for b in range(1, 81):
        part = nt.forward(state[:b], actions[:b], classes[:b])
        for a, f in zip(part, full, strict=True):
            if f is not None:
                assert np.array_equal(a, f[:b]), f"batch {b}"
    for i in (0, 17, 39, 79):  # alone vs. at row i of 80 (and of 40 for i < 40)
        alone = nt.forward(state[i : i + 1], actions[i : i + 1], classes[i : i + 1])
        for a, f in zip(alone, full, strict=True):
            if f is not None:
                assert np.array_equal(a[0], f[i])


def test_pairwise_sum_follows_numpys_order() -> None:
    """Sums in numpy's pairwise order, not left to right: for these float32 values the
    two orders differ in the last bits, the kernel must equal ``np.add.reduce``."""
    rng = np.random.default_rng(0)
    differs = 0
    for n in [*range(0, 140), 255, 256, 257, 1000, 4099]:
        x = (rng.normal(size=n) * 10.0 ** rng.integers(-3, 4, n)).astype(np.float32)
        got = kernels.pairwise_sum(x, 0, n)
        assert got == np.add.reduce(x), n
        left_to_right = np.float32(0.0)
        for v in x:
            left_to_right = np.float32(left_to_right + v)
        differs += bool(got != left_to_right)
    assert differs > 50  # the test can tell the orders apart
    x = rng.normal(size=300).astype(np.float32)
    assert kernels.pairwise_sum(x, 17, 200) == np.add.reduce(x[17:217])


def test_forward_refuses_an_index_outside_an_embedding_table() -> None:
    """A negative action index used to wrap around (numpy indexing) silently."""
    nt = random_network("tf-agent-action", 0, 1.0)
    state, actions, classes = random_inputs(nt, 3, seed=0)
    actions[1, 2] = -1
    with pytest.raises(IndexError, match="outside the embedding table"):
        nt.forward(state, actions, classes)
    actions[1, 2] = nt.config.n_actions + 1
    with pytest.raises(IndexError, match="outside the embedding table"):
        nt.forward(state, actions, classes)
    classes[0] = -2
    actions[1, 2] = 0
    with pytest.raises(IndexError, match="outside the embedding table"):
        nt.forward(state, actions, classes)


def _predictor(name: str, seed: int = 3) -> TransformerPredictor:
    torch.manual_seed(seed)
    return TransformerPredictor(
        TrackletTransformer(ModelConfig(name=name)),
        Vocabulary(),
        Scaler(np.array([0.5, -1.0, 0.1, 0.2]), np.array([3.0, 2.5, 0.7, 0.9])),
        Scaler(np.array([0.1, -0.1]), np.array([0.7, 0.9])),
    )


@pytest.mark.parametrize("name", list(MODEL_SPECS))
def test_compiled_encode_and_decode_equal_the_numpy_code(name: str) -> None:
    predictor = _predictor(name)
    rng = np.random.default_rng(1)
    obs = ObservedBatch.from_tracklets(walkers(40, seed=5)[np.arange(40)])
    for positions, velocities in (
        (obs.positions, obs.velocities),
        ((obs.positions * 37.3).astype(np.float32), obs.velocities.astype(np.float32)),
        (rng.normal(0, 20, obs.positions.shape), rng.normal(0, 2, obs.positions.shape)),
    ):
        batch = ObservedBatch(positions, velocities, obs.actions, obs.agent_class, dt=obs.dt)
        fast = predictor._encode_checked(batch)
        ref = predictor.encode(positions, velocities, batch.actions, batch.agent_class)
        for a, r in zip(fast, ref, strict=True):
            assert_bits(a, r)
        vel, logits = predictor._forward.forward(*ref)
        got = predictor.predict(batch)
        if vel is None:
            assert np.isnan(got.positions).all()
        else:
            v = vel.astype(np.float64) * predictor._vel_std + predictor._vel_mean
            want = positions[:, -1, None, :] + np.cumsum(v, axis=1) * predictor.dt
            assert_bits(got.positions, want)
        if logits is not None:
            probs = np.zeros((len(batch), predictor.pred_len, 14))
            probs[..., predictor._global_actions] = reference_softmax(logits)
            assert_bits(got.action_probs, probs)


def test_inputs_the_compiled_encode_refuses_get_the_numpy_errors() -> None:
    predictor = _predictor("tf-agent-action")
    obs = ObservedBatch.from_tracklets(walkers(4, seed=5)[np.arange(4)])

    def with_actions(actions: np.ndarray) -> ObservedBatch:
        return ObservedBatch(obs.positions, obs.velocities, actions, obs.agent_class, dt=obs.dt)

    unlabelled = obs.actions.copy()
    unlabelled[2, 3] = NO_ACTION
    with pytest.raises(DataError, match="needs observed action labels; the batch has NO_ACTION"):
        predictor.predict(with_actions(unlabelled))
    outside = obs.actions.copy()
    known = predictor.vocabulary.global_actions()
    outside[1, 0] = next(g for g in ACTION_INDEX.values() if g not in known)
    with pytest.raises(DataError, match="outside the model vocabulary"):
        predictor.predict(with_actions(outside))
    with pytest.raises(DataError, match="observes 8 steps, the batch holds 7"):
        predictor.predict(
            ObservedBatch(
                obs.positions[:, :7],
                obs.velocities[:, :7],
                obs.actions[:, :7],
                obs.agent_class,
                dt=obs.dt,
            )
        )
    # a model without actions ignores NO_ACTION steps, as the numpy code does
    plain = _predictor("tf")
    got = plain.predict(with_actions(unlabelled))
    ref = plain.encode(obs.positions, obs.velocities, unlabelled, obs.agent_class)
    vel, _ = plain._forward.forward(*ref)
    v = vel.astype(np.float64) * plain._vel_std + plain._vel_mean
    assert_bits(got.positions, obs.positions[:, -1, None, :] + np.cumsum(v, axis=1) * plain.dt)


@pytest.mark.parametrize("d", [3, 8, 37, 64, 128, 130, 300])
def test_residual_norm_equals_the_numpy_layer_norm_for_any_width(d: int) -> None:
    """Rows shorter than 8, one pairwise block, and longer than numpy's 128-element
    block: the same bits as ``LayerNorm((x + bias) + residual)`` in numpy, x unchanged."""
    rng = np.random.default_rng(d)
    x = (rng.normal(size=(3, 5, d)) * 10.0 ** rng.integers(-3, 4, (3, 5, d))).astype(np.float32)
    residual = rng.normal(size=(3, 5, d)).astype(np.float32)
    bias, gain, shift = (rng.normal(size=d).astype(np.float32) for _ in range(3))
    eps = np.float32(1e-5)
    out = np.empty_like(x)
    x_before = x.copy()
    kernels.residual_norm(x, bias, residual, gain, shift, eps, out)
    want = _layer_norm((x_before + bias) + residual, (gain, shift), eps)
    assert np.array_equal(out.view(np.uint32), want.view(np.uint32))
    assert np.array_equal(x, x_before)
