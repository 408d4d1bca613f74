"""GFNN / PFNN / MANN / MLP behaviour, blending strategies, parameter counts, baking."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

import gfnn
from gfnn.grid import knots
from gfnn.nn import GFNN, MANN, MLP, PFNN, count_parameters
from gfnn.nn.bake import bake, bake_error

STRATS = ["outputs_dense", "outputs_sparse", "weights"]


@pytest.mark.parametrize(
    "grid,hidden,params",
    [((1, 1), 100, 10501), ((2, 2), 48, 10180), ((3, 3), 31, 10053), ((4, 4), 23, 10320),
     ((5, 5), 18, 10375), ((6, 6), 14, 9612), ((7, 7), 12, 10045),
     ((1, 1), 250, 63751), ((7, 7), 33, 61495), ((14, 14), 15, 58996), ((15, 15), 14, 60075)],
)
def test_parameter_counts_tables_3_1_and_3_3(grid, hidden, params):
    assert count_parameters(GFNN(2, 1, (hidden, hidden), grid)) == params


def test_parameter_counts_table_4_1():
    assert count_parameters(GFNN(210, 351, (512, 512), (3, 3))) == 4_956_759
    assert count_parameters(MANN(210, 351, (512, 512), 8, list(range(17)))) == 4_407_904
    assert count_parameters(MANN(210, 351, (512, 512), 9, list(range(17)))) == 4_958_688


def test_public_names():
    assert gfnn.GFNN is GFNN and gfnn.MANN is MANN and gfnn.MLP is MLP


def _copy_expert(src: GFNN | MANN, dst: MLP, e: int):
    with torch.no_grad():
        for a, b in zip(src.layers, dst.layers):
            b.weight[0].copy_(a.weight[e])
            b.bias[0].copy_(a.bias[e])


def test_gfnn_1x1_is_exactly_mlp():
    torch.manual_seed(0)
    g = GFNN(5, 3, (7, 6), (1, 1))
    m = MLP(5, 3, (7, 6))
    _copy_expert(g, m, 0)
    x = torch.randn(11, 5)
    torch.testing.assert_close(g(x, torch.rand(11, 2)), m(x), rtol=0, atol=0)


def test_at_a_knot_gfnn_is_that_experts_mlp():
    torch.manual_seed(1)
    g = GFNN(4, 2, (8,), (3, 4), (False, True), dtype=torch.float64)
    c = torch.tensor(knots((3, 4), (False, True)))
    m = MLP(4, 2, (8,), dtype=torch.float64)
    x = torch.randn(1, 4, dtype=torch.float64)
    for e in range(12):
        _copy_expert(g, m, e)
        torch.testing.assert_close(g(x, c[e : e + 1]), m(x), atol=1e-12, rtol=0)


@settings(max_examples=15, deadline=None)
@given(
    st.lists(st.integers(1, 5), min_size=1, max_size=3),
    st.data(),
    st.integers(1, 9),
    st.sampled_from(["cubic", "linear", "constant"]),
)
def test_strategies_agree(sizes, data, batch, mode):
    periodic = [data.draw(st.booleans()) for _ in sizes]
    torch.manual_seed(batch)
    for dtype, tol in ((torch.float64, 1e-10), (torch.float32, 1e-5)):
        m = GFNN(6, 4, (9, 5), sizes, periodic, mode=mode, dtype=dtype)
        x = torch.randn(batch, 6, dtype=dtype)
        g = torch.rand(batch, len(sizes), dtype=dtype) * 1.4 - 0.2
        ys = [m(x, g, strategy=s) for s in STRATS]
        for y in ys[1:]:
            assert ((y - ys[0]).abs() <= tol * (1 + ys[0].abs())).all()


def test_strategies_agree_mann():
    torch.manual_seed(0)
    m = MANN(10, 3, (16, 16), 8, [0, 3, 5], dtype=torch.float64)
    x = torch.randn(7, 10, dtype=torch.float64)
    torch.testing.assert_close(m(x, "outputs_dense"), m(x, "weights"), atol=1e-10, rtol=0)
    with pytest.raises(ValueError, match="sparse"):
        m(x, "outputs_sparse")


def test_batched_equals_per_sample():
    torch.manual_seed(2)
    m = GFNN(3, 2, (8, 8), (5, 3), (False, True), dtype=torch.float64)
    x, g = torch.randn(6, 3, dtype=torch.float64), torch.rand(6, 2, dtype=torch.float64)
    y = m(x, g)
    for b in range(6):
        torch.testing.assert_close(m(x[b : b + 1], g[b : b + 1]), y[b : b + 1], atol=1e-13, rtol=0)


def test_gradcheck_gfnn_and_mann():
    torch.manual_seed(3)
    m = GFNN(3, 2, (4,), (3, 2), (False, True), activation="tanh", dtype=torch.float64)
    x = torch.randn(4, 3, dtype=torch.float64, requires_grad=True)
    g = torch.tensor([[0.1, 0.3], [0.45, 0.8], [0.7, 0.05], [0.2, 0.6]], dtype=torch.float64, requires_grad=True)
    for s in STRATS:
        assert torch.autograd.gradcheck(lambda a, b: m(a, b, strategy=s), (x, g))
    mann = MANN(3, 2, (4,), 3, [0, 2], activation="tanh", dtype=torch.float64)
    assert torch.autograd.gradcheck(mann, (x,))


def test_gradients_reach_active_experts_only():
    m = GFNN(2, 1, (4,), (6,), (False,))
    x = torch.randn(3, 2)
    g = torch.full((3, 1), 0.1)  # clamped axis, between knots 0 and 1: experts 0..2 have non-zero weights
    grads = {}
    for s in STRATS:
        m.zero_grad(set_to_none=True)
        m(x, g, strategy=s).sum().backward()
        grads[s] = m.layers[0].weight.grad.clone()
        used = grads[s].abs().sum(dim=(1, 2)) > 0
        assert used.tolist() == [True, True, True, False, False, False], s
    for s in STRATS:   # every strategy gives the same gradient, the sparse ones included
        torch.testing.assert_close(grads[s], grads[STRATS[0]])


def test_pfnn_is_periodic_4():
    p = PFNN(5, 2, (8, 8))
    assert p.grid_sizes == (4,) and p.periodic == (True,)
    assert isinstance(p, PFNN) and isinstance(p, GFNN) and p.config()["type"] == "gfnn"
    assert PFNN(5, 2, (8,), control_points=6).grid_sizes == (6,)
    x = torch.randn(3, 5)
    torch.testing.assert_close(p(x, torch.full((3, 1), 0.2)), p(x, torch.full((3, 1), 1.2)))


def test_mann_gating_is_softmax_over_selected_features():
    torch.manual_seed(4)
    m = MANN(6, 2, (5,), 4, [1, 4])
    x = torch.randn(9, 6)
    mix = m.mixture(x)
    torch.testing.assert_close(mix.weights.sum(1), torch.ones(9))
    x2 = x.clone()
    x2[:, [0, 2, 3, 5]] = torch.randn(9, 4)  # non-gating features change: weights don't
    torch.testing.assert_close(m.mixture(x2).weights, mix.weights)
    # eq. 3.1: exactly the softmax of the gating MLP on columns 1 and 4, not merely a partition
    m.eval()
    with torch.no_grad():
        torch.testing.assert_close(m.mixture(x).weights, torch.softmax(m.gating(x[:, [1, 4]]), dim=1))
    assert mix.weights.std(1).min() > 1e-4        # the weights vary across experts (not uniform)


def test_dropout_is_drop_probability():
    m = GFNN(50, 50, (400,), (2,), dropout=0.75)
    x = torch.ones(64, 50)
    g = torch.rand(64, 1)
    m.eval()
    torch.testing.assert_close(m(x, g), m(x, g))  # no dropout at evaluation
    m.train()
    assert not torch.equal(m(x, g), m(x, g))  # dropout active in training
    seen = []  # what the first expert layer receives: the dropped-out input
    hook = m.layers[0].register_forward_pre_hook(lambda _mod, args: seen.append(args[0].detach().clone()))
    m(torch.ones(200, 50), torch.rand(200, 1))
    hook.remove()
    h = seen[0]
    assert abs((h == 0).float().mean().item() - 0.75) < 0.03   # 0.75 of the units dropped, not kept
    torch.testing.assert_close(h[h != 0], torch.full_like(h[h != 0], 4.0))  # survivors scaled by 1 / (1 - p)
    with pytest.raises(ValueError, match="drop probability"):
        GFNN(2, 1, (4,), (2,), dropout=1.0)


def test_input_errors():
    m = GFNN(3, 1, (4,), (3, 3))
    with pytest.raises(ValueError, match=r"x of shape \(batch, 3\)"):
        m(torch.zeros(2, 4), torch.zeros(2, 2))
    with pytest.raises(ValueError, match="rows"):
        m(torch.zeros(2, 3), torch.zeros(3, 2))
    with pytest.raises(ValueError, match="not finite"):
        m(torch.zeros(2, 3), torch.tensor([[0.1, float("nan")], [0.2, 0.2]]))
    with pytest.raises(ValueError, match="outside"):
        MANN(3, 1, (4,), 2, [3])
    with pytest.raises(ValueError, match="activation"):
        MLP(2, 1, (3,), activation="swish")


@pytest.mark.parametrize("mode", ["linear", "constant"])
def test_bake_exact_at_own_points_and_converges(mode):
    torch.manual_seed(5)
    m = GFNN(3, 2, (16, 16), (3, 4), (False, True), dtype=torch.float64)
    for dense in [(5, 8), (9, 12)]:
        b = bake(m, dense, mode)
        assert b.mode == mode and b.grid_sizes == dense
        c = torch.tensor(knots(dense, (False, True)))
        x = torch.randn(len(c), 3, dtype=torch.float64)
        torch.testing.assert_close(b(x, c), m(x, c), atol=1e-12, rtol=0)
    x = torch.randn(400, 3, dtype=torch.float64)
    g = torch.rand(400, 2, dtype=torch.float64)
    errs = [bake_error(m, bake(m, n, mode), x, g)["rmse"] for n in (4, 8, 16, 32)]
    assert all(a > b for a, b in zip(errs, errs[1:])), errs
    assert errs[0] > 1e-4  # baking does approximate between points


def test_bake_rejects_bad_input():
    m = GFNN(2, 1, (4,), (3, 3))
    with pytest.raises(ValueError, match="dimensions"):
        bake(m, (5,))
    with pytest.raises(TypeError):
        bake(MLP(2, 1, (4,)), (5, 5))
    with pytest.raises(ValueError, match="cubic"):
        bake(bake(m, 5), 9)


def test_single_frame_sparse_path_keeps_gradients_at_knots():
    """At a knot the neighbours' weights are 0 but their derivatives are not."""
    torch.manual_seed(6)
    m = GFNN(3, 2, (5,), (5,), (False,), dtype=torch.float64)
    x = torch.randn(1, 3, dtype=torch.float64)
    g = torch.tensor([[0.5]], dtype=torch.float64, requires_grad=True)  # exactly on knot 2
    (ga,) = torch.autograd.grad(m(x, g, strategy="outputs_sparse").sum(), g)
    g2 = g.detach().clone().requires_grad_(True)
    (gb,) = torch.autograd.grad(m(x, g2, strategy="outputs_dense").sum(), g2)
    torch.testing.assert_close(ga, gb)
    assert ga.abs().item() > 0


def test_choose_strategy_follows_the_fitted_rules():
    """The documented rules of gfnn.nn.blend.choose_strategy (fitted to core_training.py)."""
    from gfnn.nn.blend import Mixture, choose_strategy

    def mix(B, A, E):
        idx = torch.arange(A).repeat(B, 1) if A < E else None
        return Mixture(E, torch.full((B, A), 1.0 / A), idx)

    big = (512, 512)
    assert choose_strategy(mix(32, 9, 9), *big) == "outputs_dense"       # cubic 3x3: all active
    assert choose_strategy(Mixture(8, torch.full((32, 8), 0.125)), *big) == "outputs_dense"  # MANN
    assert choose_strategy(mix(1, 16, 64), 64, 128) == "outputs_dense"   # cubic 8x8, one frame
    assert choose_strategy(mix(1, 16, 64), *big) == "outputs_sparse"     # same, large layer
    assert choose_strategy(mix(1, 4, 9), *big) == "outputs_sparse"       # linear 3x3 quadruped frame
    assert choose_strategy(mix(1, 4, 121), *big) == "outputs_sparse"     # linear 11x11, one frame
    assert choose_strategy(mix(1, 4, 121), 64, 128) == "weights"         # same, small layer
    assert choose_strategy(mix(32, 4, 121), *big) == "outputs_dense"     # batches: one GEMM
    assert choose_strategy(mix(32, 1, 400), 64, 64) == "weights"         # huge grid, tiny layer
    assert choose_strategy(mix(4096, 1, 400), *big) == "outputs_dense"   # gather too large
