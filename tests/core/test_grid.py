"""Property tests of the grid interpolation weights (thesis eq. 2.4-2.5, 3.3-3.6, 3.11, 3.13)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from gfnn.grid import (
    active_count,
    axis_weights,
    catmull_rom,
    grid_weights,
    knots,
    sparse_grid_weights,
)

MODES = ["cubic", "linear", "constant"]
FAST = settings(max_examples=60, deadline=None)


@st.composite
def grids(draw, max_dims=3, max_n=7):
    K = draw(st.integers(1, max_dims))
    sizes = tuple(draw(st.integers(1, max_n)) for _ in range(K))
    periodic = tuple(draw(st.booleans()) for _ in range(K))
    return sizes, periodic


def gammas(K, n=5, lo=-0.5, hi=1.5):
    return st.lists(
        st.lists(st.floats(lo, hi, allow_nan=False), min_size=K, max_size=K), min_size=1, max_size=n
    ).map(lambda r: np.asarray(r, dtype=np.float64))


# ---- a literal implementation of eq. 3.4 + 3.6 (recursion over dimensions), 1-based as printed
def _sg(gamma_i, values, periodic):
    """SG(gamma_i, {theta_1..theta_N}) of eq. 3.4 on arrays stacked along axis 0."""
    N = values.shape[0]
    if periodic:
        gamma_i = gamma_i - math.floor(gamma_i)
        beta = N * gamma_i
    else:
        gamma_i = min(max(gamma_i, 0.0), 1.0)
        beta = (N - 1) * gamma_i
    fb = math.floor(beta)
    alpha = beta - fb
    if periodic:
        t = [1 + ((fb + i - 2) % N) for i in range(1, 5)]
    else:
        t = [min(max(fb + i - 1, 1), N) for i in range(1, 5)]
    a, a2, a3 = alpha, alpha**2, alpha**3
    c = [-0.5 * a + a2 - 0.5 * a3, 1 - 2.5 * a2 + 1.5 * a3, 0.5 * a + 2 * a2 - 1.5 * a3, -0.5 * a2 + 0.5 * a3]
    return sum(ci * values[ti - 1] for ci, ti in zip(c, t))


def _recursive(gamma, theta, periodic):
    """psi^0(gamma) of eq. 3.6: interpolate the last dimension first, down to a point."""
    psi = theta
    for i in reversed(range(theta.ndim)):
        psi = np.apply_along_axis(lambda v: _sg(gamma[i], v, periodic[i]), i, psi)
    return psi


@FAST
@given(grids(), st.data())
def test_matches_literal_recursion_of_eq_3_6(grid, data):
    sizes, periodic = grid
    g = data.draw(gammas(len(sizes), n=3))
    theta = np.random.default_rng(0).normal(size=sizes)
    w = grid_weights(g, sizes, periodic)
    for b in range(len(g)):
        ref = _recursive(g[b], theta, periodic)
        np.testing.assert_allclose(w[b] @ theta.reshape(-1), ref, atol=1e-12)


@FAST
@given(grids(), st.data(), st.sampled_from(MODES))
def test_partition_of_unity(grid, data, mode):
    sizes, periodic = grid
    g = data.draw(gammas(len(sizes)))
    w = grid_weights(g, sizes, periodic, mode)
    assert w.shape == (len(g), math.prod(sizes))
    np.testing.assert_allclose(w.sum(axis=1), 1.0, atol=1e-12)


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("sizes,periodic", [((4,), (True,)), ((3, 5), (False, True)), ((2, 3, 6), (True, False, False)), ((1, 7), (False, False))])
def test_interpolates_at_knots(mode, sizes, periodic):
    c = knots(sizes, periodic)
    w = grid_weights(c, sizes, periodic, mode)
    np.testing.assert_allclose(w, np.eye(math.prod(sizes)), atol=1e-12)


@pytest.mark.parametrize("n,periodic", [(4, True), (6, True), (5, False), (8, False), (3, False)])
def test_c1_continuity_across_segments(n, periodic):
    """Weights are C1 in gamma: one-sided derivatives agree at every segment boundary."""
    segs = n if periodic else n - 1
    h = 1e-6
    for s in range(1, segs):
        b = s / segs
        g = np.array([[b - 2 * h], [b - h], [b], [b + h], [b + 2 * h]])
        w = grid_weights(g, (n,), (periodic,))
        left = (w[2] - w[1]) / h
        right = (w[3] - w[2]) / h
        np.testing.assert_allclose(left, right, atol=1e-3)  # O(h w'') truncation
        np.testing.assert_allclose(w[1], w[3], atol=1e-4)  # continuity


def test_linear_mode_is_not_c1_but_continuous():
    """Sanity check that the C1 test can fail: linear weights have a derivative jump."""
    h = 1e-6
    g = np.array([[0.5 - h], [0.5], [0.5 + h]])
    w = grid_weights(g, (3,), (False,), "linear")
    assert np.abs((w[1] - w[0]) / h - (w[2] - w[1]) / h).max() > 1.0
    np.testing.assert_allclose(w[0], w[2], atol=1e-5)


@FAST
@given(grids(), st.data(), st.sampled_from(MODES))
def test_periodic_wrap(grid, data, mode):
    sizes, periodic = grid
    periodic = tuple(True for _ in sizes)
    g = data.draw(gammas(len(sizes), lo=0.0, hi=1.0))
    w0 = grid_weights(g, sizes, periodic, mode)
    for shift in (1.0, -1.0, 3.0):
        np.testing.assert_allclose(grid_weights(g + shift, sizes, periodic, mode), w0, atol=1e-9)
    # gamma 0 == gamma 1
    z = np.zeros((1, len(sizes)))
    np.testing.assert_allclose(
        grid_weights(z, sizes, periodic, mode), grid_weights(z + 1.0, sizes, periodic, mode), atol=1e-12
    )


@FAST
@given(grids(), st.data(), st.sampled_from(MODES))
def test_clamped_dims_clamp_gamma(grid, data, mode):
    sizes, periodic = grid
    g = data.draw(gammas(len(sizes), lo=-3, hi=4))
    gc = g.copy()
    for k, p in enumerate(periodic):
        if not p:
            gc[:, k] = np.clip(gc[:, k], 0, 1)
    np.testing.assert_allclose(grid_weights(g, sizes, periodic, mode), grid_weights(gc, sizes, periodic, mode), atol=1e-12)


@FAST
@given(grids(), st.data(), st.sampled_from(MODES))
def test_dimension_order_independent(grid, data, mode):
    sizes, periodic = grid
    g = data.draw(gammas(len(sizes)))
    perm = data.draw(st.permutations(range(len(sizes))))
    w = grid_weights(g, sizes, periodic, mode).reshape(len(g), *sizes)
    wp = grid_weights(g[:, perm], [sizes[p] for p in perm], [periodic[p] for p in perm], mode)
    wp = wp.reshape(len(g), *[sizes[p] for p in perm])
    inv = np.argsort(perm)
    np.testing.assert_allclose(np.transpose(wp, (0, *(1 + inv))), w, atol=1e-12)


@FAST
@given(grids(), st.data(), st.sampled_from(MODES))
def test_batched_equals_per_sample_and_sparse_equals_dense(grid, data, mode):
    sizes, periodic = grid
    g = data.draw(gammas(len(sizes), n=6))
    w = grid_weights(g, sizes, periodic, mode)
    idx, sw = sparse_grid_weights(g, sizes, periodic, mode)
    assert idx.shape == sw.shape == (len(g), active_count(sizes, mode))
    for b in range(len(g)):
        np.testing.assert_array_equal(grid_weights(g[b : b + 1], sizes, periodic, mode)[0], w[b])
        assert len(set(idx[b].tolist())) == idx.shape[1], "sparse indices must be distinct"
        dense = np.zeros(math.prod(sizes))
        dense[idx[b]] = sw[b]
        np.testing.assert_allclose(dense, w[b], atol=1e-15)


def test_duplicates_are_merged_by_scatter_add():
    """Periodic N=2: neighbours f-1 and f+1 are the same control point; weights add."""
    a = 0.3
    cr = catmull_rom(np.array([a]))[0]  # weights of points f-1, f, f+1, f+2
    g = np.array([[a / 2]])  # beta = 2 * gamma = a, f = 0
    w = grid_weights(g, (2,), (True,))[0]
    np.testing.assert_allclose(w, [cr[1] + cr[3], cr[0] + cr[2]], atol=1e-15)
    # clamped end of a large grid: f-1 clamps onto point 0, merged with f = 0
    start, wk = axis_weights(np.array([0.1 * 1 / 7]), 8, False, "cubic")
    cr = catmull_rom(np.array([0.1]))[0]
    assert start[0] == 0
    np.testing.assert_allclose(wk[0], [cr[0] + cr[1], cr[2], cr[3], 0.0], atol=1e-15)


@pytest.mark.parametrize("p", [0.0, 0.1, 0.26, 0.5, 0.74, 0.99])
def test_pfnn_convention(p):
    """Holden et al.: at phase p the active control points are floor(4p) mod 4 and neighbours."""
    idx, w = sparse_grid_weights(np.array([[p]]), (4,), (True,))
    f = math.floor(4 * p) % 4
    assert idx[0].tolist() == [(f - 1) % 4, f, (f + 1) % 4, (f + 2) % 4]
    np.testing.assert_allclose(w[0], catmull_rom(np.array([4 * p - math.floor(4 * p)]))[0])


@FAST
@given(st.integers(2, 9), st.booleans(), st.floats(0, 1))
def test_linear_and_constant_follow_eq_3_11_and_3_13(n, periodic, g):
    beta = n * g if periodic else (n - 1) * g
    w = grid_weights(np.array([[g]]), (n,), (periodic,), "linear")[0]
    ref = np.zeros(n)
    f = math.floor(beta)
    if not periodic:
        f = min(f, n - 2)
    a = beta - f
    ref[f % n] += 1 - a
    ref[(f + 1) % n] += a
    np.testing.assert_allclose(w, ref, atol=1e-12)
    c = grid_weights(np.array([[g]]), (n,), (periodic,), "constant")[0]
    r = math.floor(beta + 0.5)
    r = r % n if periodic else min(r, n - 1)
    assert c[r] == 1.0 and c.sum() == 1.0


@FAST
@given(grids(), st.data(), st.sampled_from(MODES))
def test_torch_equals_numpy(grid, data, mode):
    sizes, periodic = grid
    g = data.draw(gammas(len(sizes)))
    wn = grid_weights(g, sizes, periodic, mode)
    wt = grid_weights(torch.from_numpy(g), sizes, periodic, mode)
    assert isinstance(wt, torch.Tensor)
    np.testing.assert_allclose(wt.numpy(), wn, atol=1e-14)
    i_n, s_n = sparse_grid_weights(g, sizes, periodic, mode)
    i_t, s_t = sparse_grid_weights(torch.from_numpy(g), sizes, periodic, mode)
    np.testing.assert_array_equal(i_t.numpy(), i_n)
    np.testing.assert_allclose(s_t.numpy(), s_n, atol=1e-14)


def test_gradcheck_float64():
    g = torch.tensor([[0.13, 0.71], [0.42, 0.27], [0.9, 0.55]], dtype=torch.float64, requires_grad=True)
    for sizes, per in [((3, 3), (False, False)), ((4, 5), (True, False)), ((2, 6), (True, True))]:
        assert torch.autograd.gradcheck(lambda x: grid_weights(x, sizes, per), (g,))


def test_errors():
    with pytest.raises(ValueError, match=r"row 1"):
        grid_weights(np.array([[0.1, 0.2], [np.nan, 0.3]]), (3, 3), False)
    with pytest.raises(ValueError, match=r"row 0"):
        grid_weights(torch.tensor([[np.inf, 0.2]]), (3, 3), False)
    with pytest.raises(ValueError, match=r"shape \(batch, 2\)"):
        grid_weights(np.zeros((4, 3)), (3, 3), False)
    with pytest.raises(ValueError, match=r"shape \(batch, 2\)"):
        grid_weights(np.zeros(4), (3, 3), False)
    with pytest.raises(ValueError, match="periodic has 3 flags"):
        grid_weights(np.zeros((1, 2)), (3, 3), (True, False, True))
    with pytest.raises(ValueError, match=">= 1"):
        grid_weights(np.zeros((1, 2)), (3, 0), False)
    with pytest.raises(ValueError, match="mode"):
        grid_weights(np.zeros((1, 2)), (3, 3), False, "quadratic")


def test_kind_and_dtype_preserved():
    g32 = np.random.rand(3, 2).astype(np.float32)
    assert grid_weights(g32, (3, 3), False).dtype == np.float32
    assert grid_weights(torch.from_numpy(g32), (3, 3), False).dtype == torch.float32
    assert grid_weights([[0.5, 0.5]], (3, 3), False).shape == (1, 9)


def test_knots_order_is_c_order():
    c = knots((2, 3), (False, True))
    expected = [[i / 1, j / 3] for i, j in itertools.product(range(2), range(3))]
    np.testing.assert_allclose(c, expected)
