"""GreedyTransformerPlanner (PyTorch and compiled loops) computes the reference loop's function, and notices
weight changes."""

from __future__ import annotations

import os

import pytest
import torch

from lerobot_seq2seq import Seq2SeqConfig, planner
from lerobot_seq2seq.modeling_seq2seq import Seq2Seq

TOL = 2e-5  # float32 rounding: the planner folds scales and biases into its matrices


def _model(**overrides) -> Seq2Seq:
    kwargs = dict(device="cpu", max_exploration_steps=10, max_skill_steps=20)
    kwargs.update(overrides)
    torch.manual_seed(0)
    model = Seq2Seq(Seq2SeqConfig(**kwargs)).eval()
    with torch.no_grad():  # non-trivial LayerNorm affines and standardisation, so folding them is tested
        for module in model.modules():
            if isinstance(module, torch.nn.LayerNorm):
                module.weight.uniform_(0.5, 1.5)
                module.bias.normal_(0.0, 0.2)
        model.viapoint_loc.normal_(0.0, 0.05)
        model.viapoint_scale.uniform_(0.01, 0.1)
    return model


def _both(model: Seq2Seq, B: int, seed: int = 1) -> tuple[torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    z, p0 = torch.randn(B, 3, generator=g), 0.05 * torch.randn(B, 6, generator=g)
    fast, _ = model.plan(z, p0, "mode")
    return fast, model.plan_stepwise(z, p0, "mode")


@pytest.mark.parametrize("B", [1, 3])
@pytest.mark.parametrize(
    "overrides",
    [{}, {"n_decoder_layers": 1, "n_heads": 2}, {"n_decoder_layers": 3, "dim_model": 64, "n_heads": 8}],
)
@pytest.mark.slow
def test_planner_matches_the_stepwise_loop(B, overrides):
    model = _model(**overrides)
    fast, ref = _both(model, B)
    assert fast.shape == ref.shape == (B, model.config.max_skill_steps, 6)
    assert float(ref.std()) > 0.01  # a real trajectory, not constants
    torch.testing.assert_close(fast, ref, atol=TOL, rtol=0)


def test_planner_rows_are_independent_of_the_batch():
    model = _model()
    fast3, _ = _both(model, 3)
    g = torch.Generator().manual_seed(1)
    z, p0 = torch.randn(3, 3, generator=g), 0.05 * torch.randn(3, 6, generator=g)
    one, _ = model.plan(z[1:2], p0[1:2])
    torch.testing.assert_close(one[0], fast3[1], atol=TOL, rtol=0)


@pytest.mark.slow
def test_planner_follows_weight_updates_and_loads():
    """Cached layouts are rebuilt after an optimiser step and after load_state_dict."""
    model = _model()
    before, _ = _both(model, 1)
    opt = torch.optim.SGD(model.parameters(), lr=0.02)
    model.train()
    for p in model.parameters():
        p.grad = torch.randn_like(p)
    opt.step()
    model.eval()
    after, ref = _both(model, 1)
    assert (after - before).abs().max() > 1e-3
    torch.testing.assert_close(after, ref, atol=TOL, rtol=0)

    other = _model()
    other.load_state_dict(model.state_dict())
    loaded, _ = _both(other, 1)
    torch.testing.assert_close(loaded, after, atol=TOL, rtol=0)


def test_planner_works_under_inference_mode_and_no_grad_alike():
    model = _model()
    z, p0 = torch.randn(1, 3), torch.zeros(1, 6)
    with torch.inference_mode():
        a, _ = model.plan(z, p0)
    with torch.no_grad():
        b, _ = model.plan(z, p0)
    c, _ = model.plan(z, p0)
    assert torch.equal(a, b) and torch.equal(b, c)
    c.add_(1.0)  # the result is an ordinary tensor the caller may modify
    d, _ = model.plan(z, p0)
    assert torch.equal(d, b)


@pytest.mark.slow
def test_training_mode_and_sampling_use_the_stepwise_loop():
    model = _model(dropout=0.5)
    z, p0 = torch.randn(1, 3), torch.zeros(1, 6)
    model.train()
    torch.manual_seed(3)
    a, _ = model.plan(z, p0)
    torch.manual_seed(3)
    b = model.plan_stepwise(z, p0)
    assert torch.equal(a, b)  # same dropout draws: the same loop ran
    model.eval()
    torch.manual_seed(4)
    s1, _ = model.plan(z, p0, "sample")
    torch.manual_seed(4)
    s2 = model.plan_stepwise(z, p0, "sample")
    assert torch.equal(s1, s2)


def test_lstm_has_no_planner_and_still_plans():
    model = _model(backbone="lstm")
    assert model._planner is None
    fast, ref = _both(model, 2)
    assert torch.equal(fast, ref)


def _native_required() -> bool:
    return os.environ.get("SEQ2SEQ_REQUIRE_NATIVE") == "1"


def test_compiled_planner_is_built_where_required():
    """CI sets SEQ2SEQ_REQUIRE_NATIVE=1: there the compiled loop must be usable, not silently skipped."""
    planner.native_planner.cache_clear()
    fn = planner.native_planner()
    if fn is None and not _native_required():
        pytest.skip("lerobot_seq2seq._planner is not built (pip install -e . with a C compiler)")
    assert fn is not None, "the compiled planner is missing: pip install -e . with a C compiler"


@pytest.mark.parametrize("overrides", [{}, {"n_decoder_layers": 3, "n_heads": 8, "dim_feedforward": 64}])
@pytest.mark.slow
def test_compiled_and_pytorch_loops_agree(overrides):
    if planner.native_planner() is None:
        pytest.skip("lerobot_seq2seq._planner is not built")
    model = _model(**overrides)
    model._planner.native = True
    native, ref = _both(model, 1)
    model._planner.native = False
    torch_loop, _ = _both(model, 1)
    torch.testing.assert_close(native, torch_loop, atol=TOL, rtol=0)
    torch.testing.assert_close(native, ref, atol=TOL, rtol=0)


def test_native_planner_can_be_switched_off(monkeypatch):
    monkeypatch.setenv("SEQ2SEQ_NATIVE_PLANNER", "0")
    planner.native_planner.cache_clear()
    try:
        assert planner.native_planner() is None
    finally:
        monkeypatch.delenv("SEQ2SEQ_NATIVE_PLANNER")
        planner.native_planner.cache_clear()
