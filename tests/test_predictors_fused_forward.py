"""The fused forward (predictors.fused_forward, the forward every forecast uses): exact
values on a hand-built model, within a stated bound of the BLAS reference forward, the
same bits run to run and whatever else is in the batch, an exp that is IEEE arithmetic
only, and no fused multiply-adds in the compiled code."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from numba import njit
from test_predictors_forward_kernels import random_inputs, random_network

from predictors import fused_forward as fused
from predictors import fused_kernels as kernels
from predictors.checkpoint import load_predictor
from predictors.inference import Decoder, EncoderLayerWeights, NumpyTransformer
from predictors.registry import SHIPPED_DIR
from predictors.specs import MODEL_SPECS, ModelConfig

REFERENCE_BOUND = 4e-6
"""|fused - reference| <= REFERENCE_BOUND * (1 + |reference|) for every output of random
models with weights up to twice the default initialisation (measured: 1.8e-6)."""
SHIPPED_BOUND = 1e-6
"""|fused - reference| <= SHIPPED_BOUND * (1 + max |reference|) on the shipped models
(measured: 2.3e-7; the largest difference 3.8e-6 on logits up to 16)."""


def _f32(rows: list) -> np.ndarray:
    return np.array(rows, dtype=np.float32)


def tiny_model() -> NumpyTransformer:
    """T=2, d=4, 2 heads of 2 dims, one layer, one decoder (no class embedding), eps 0.

    h_t = (x, -x, y, -y) + position; queries are the constant (100, 0) per head and keys
    and values are h, so each head attends one-hot (a score gap of 200: exp32 gives 0 and
    1 exactly) to the step with the larger x (head 0) or y (head 1)."""
    eye = np.eye(4, dtype=np.float32)
    zero = np.zeros(4, np.float32)
    w_in = np.concatenate([np.zeros((4, 4), np.float32), eye, eye], axis=1)
    b_in = np.concatenate([_f32([100, 0, 100, 0]), zero, zero])
    layer = EncoderLayerWeights(
        in_proj=(w_in, b_in),
        out_proj=(eye, zero),
        norm1=(np.ones(4, np.float32), zero),
        linear1=(eye, zero),
        linear2=(2 * eye, zero),
        norm2=(_f32([2, 3, 0.5, -1]), _f32([0.25, 0, 0, 1])),
        eps1=np.float32(0),
        eps2=np.float32(0),
    )
    config = ModelConfig(
        name="tf",
        obs_len=2,
        pred_len=1,
        d_model=4,
        n_heads=2,
        ff_dim=4,
        input_hidden=2,
        decoder_hidden=2,
    )
    return NumpyTransformer(
        config=config,
        state_in=_f32([[1, 0], [0, 1], [0, 0], [0, 0]]),
        action_table=np.zeros((1, 2), np.float32),
        input_out=(_f32([[1, -1, 0, 0], [0, 0, 1, -1]]), _f32([[0, 0, 0, 0], [0, 0, -10, 10]])),
        layers=(layer,),
        trajectory_decoder=Decoder(
            first=_f32([[1, 0], [0, 1], [0, 0], [1, 1]]),
            class_table=_f32([[0.5, 1]]),
            second=(_f32([[2, -1], [5, 5]]), _f32([0.5, 0])),
        ),
        action_decoder=None,
    )


def test_a_hand_built_model_gives_the_hand_computed_forecast() -> None:
    """Steps (1, 2), (3, 2): h = (1,-1,2,-2), (3,-3,-8,8); head 0 attends step 1, head 1
    step 0: context (3,-3,2,-2); norm1 of (4,-4,4,-4), (6,-6,-6,6) = (1,-1,1,-1),
    (1,-1,-1,1); feed-forward 2·relu(h1) added and normed: the same rows; norm2 gains
    → (2.25,-3,0.5,0), (2.25,-3,-0.5,2); pooled (2.25,-3,0,1); decoder hidden
    relu((3.25,-2) + (0.5,1)) = (3.75,0) → (3.75·2 + 0.5, -3.75) = (8, -3.75)."""
    nt = tiny_model()
    state = _f32([[[1, 2, 0, 0], [3, 2, 0, 0]]])
    actions = np.zeros((1, 2), np.int64)
    velocities, logits = nt.forward(state, actions, np.zeros(1, np.int64))
    assert logits is None
    assert velocities.dtype == np.float32 and velocities.shape == (1, 1, 2)
    assert velocities.tolist() == [[[8.0, -3.75]]]
    # uniform attention instead would give context (2,-3,...) and other numbers: the
    # reference forward agrees exactly on this model (every step is exact)
    ref, _ = nt.forward_reference(state, actions, np.zeros(1, np.int64))
    assert ref.tolist() == [[[8.0, -3.75]]]


@pytest.mark.parametrize("name", list(MODEL_SPECS))
def test_fused_forward_is_within_the_bound_of_the_reference_forward(name: str) -> None:
    worst = 0.0
    for seed, scale in ((0, 1.0), (1, 2.0)):
        nt = random_network(name, seed, scale)
        for b in (1, 8, 80):
            inputs = random_inputs(nt, b, seed=b + 10 * seed)
            for a, r in zip(nt.forward(*inputs), nt.forward_reference(*inputs), strict=True):
                assert (a is None) == (r is None)
                if a is not None:
                    assert a.dtype == np.float32 and a.shape == r.shape
                    rel = np.abs(a.astype(np.float64) - r) / (1.0 + np.abs(r))
                    worst = max(worst, float(rel.max()))
    assert worst <= REFERENCE_BOUND
    assert worst > 0.0  # they do round differently: the test compares two forwards


def test_fused_forward_on_the_shipped_checkpoints_is_close_to_the_reference() -> None:
    for name in MODEL_SPECS:
        nt = load_predictor(SHIPPED_DIR / f"{name}.pt")._forward
        inputs = random_inputs(nt, 40, seed=7)
        for a, r in zip(nt.forward(*inputs), nt.forward_reference(*inputs), strict=True):
            if a is not None:
                diff = np.abs(a.astype(np.float64) - r).max()
                assert diff <= SHIPPED_BOUND * (1 + np.abs(r).max()), name


@pytest.mark.parametrize("name", ["tf-agent-action", "mtl-agent-action", "act"])
def test_a_person_is_the_same_bits_alone_and_anywhere_in_a_batch_of_80(name: str) -> None:
    nt = random_network(name, 5, 2.0)
    state, actions, classes = random_inputs(nt, 80, seed=1)
    person = random_inputs(nt, 1, seed=99)
    alone = nt.forward(*person)
    again = nt.forward(*person)
    assert all(x is None or np.array_equal(x, y) for x, y in zip(alone, again, strict=True))
    rng = np.random.default_rng(0)
    for position in (0, 1, 40, 79):
        order = rng.permutation(80)  # other people, another order every time
        s, a, c = state[order].copy(), actions[order].copy(), classes[order].copy()
        s[position], a[position], c[position] = person[0][0], person[1][0], person[2][0]
        for x, y in zip(alone, nt.forward(s, a, c), strict=True):
            if x is not None:
                assert np.array_equal(x[0], y[position]), position


def test_fused_forward_is_the_same_bits_run_to_run() -> None:
    nt = load_predictor(SHIPPED_DIR / "tf-agent-action.pt")._forward
    inputs = random_inputs(nt, 33, seed=3)
    first = nt.forward(*inputs)[0]
    for _ in range(3):
        assert np.array_equal(nt.forward(*inputs)[0], first)


def test_exp32_is_float64_exp_rounded_once_and_handles_the_ends() -> None:
    x = np.linspace(-110.0, 89.0, 100_003).astype(np.float32)
    with np.errstate(over="ignore"):
        want = np.exp(x.astype(np.float64)).astype(np.float32)
    rows = x.reshape(1, -1).copy()
    kernels.exp_rows(rows)
    assert np.array_equal(rows[0], want)
    assert all(kernels.exp32(v) == want[i] for i, v in enumerate(x) if i % 1001 == 0)
    ends = _f32([[np.nan, -np.inf, np.inf, 0.0, -0.0, -104.5, 88.8]])
    kernels.exp_rows(ends)
    assert np.isnan(ends[0, 0])
    assert ends[0, 1:].tolist() == [0.0, np.inf, 1.0, 1.0, 0.0, np.inf]
    assert np.isnan(kernels.exp32(np.float32(np.nan))) and kernels.exp32(np.float32(0)) == 1.0


def test_the_compiled_kernels_use_no_fused_multiply_add_and_no_fast_math() -> None:
    """x86-64 CPUs without FMA round a product-then-sum the same as with it only if no
    contraction happens: compile the kernels' code afresh and look at the machine code."""
    for kernel in (fused.fused_forward, kernels.matmul, kernels.attention, kernels.exp_rows):
        assert not kernel.targetoptions.get("fastmath")
    x = np.ones((4, 70), np.float32)
    w = np.ones((70, 70), np.float32)
    fresh = njit(cache=False)(kernels.matmul.py_func)
    fresh(x, w, np.empty((4, 70), np.float32))
    asm = fresh.inspect_asm(fresh.signatures[0])
    assert "mulps" in asm or "mulss" in asm  # the code is there
    assert "fmadd" not in asm and "fmsub" not in asm and "fnmadd" not in asm


def test_the_torch_reference_still_agrees_after_fusing() -> None:
    """Raw network outputs of a random model: fused and torch within 1e-5."""
    torch.manual_seed(2)
    from predictors.transformer import TrackletTransformer

    network = TrackletTransformer(ModelConfig(name="mtl-agent-action")).eval()
    nt = NumpyTransformer.from_module(network)
    state, actions, classes = random_inputs(nt, 9, seed=4)
    with torch.inference_mode():
        ref = network(torch.from_numpy(state), torch.from_numpy(actions), torch.from_numpy(classes))
    for a, r in zip(nt.forward(state, actions, classes), ref, strict=True):
        np.testing.assert_allclose(a, r.numpy(), rtol=0, atol=1e-5)
