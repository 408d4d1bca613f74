"""gfnn.nn.smooth: neighbour pairs of a grid and the grid-smoothness penalty (ours)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from gfnn.nn import GFNN
from gfnn.nn.smooth import add_grid_smoothness_grad_, grid_laplacian, grid_neighbour_pairs, grid_smoothness

grids = st.lists(st.tuples(st.integers(1, 5), st.booleans()), min_size=1, max_size=3)


def _brute_pairs(sizes, periodic):
    """Every unordered pair of knots whose coordinates differ by one step (mod n on a periodic
    axis) along exactly one axis, from the coordinates themselves."""
    coords = list(itertools.product(*(range(n) for n in sizes)))
    out = set()
    for a, ca in enumerate(coords):
        for b, cb in enumerate(coords):
            if a >= b:
                continue
            diff = [d for d in range(len(sizes)) if ca[d] != cb[d]]
            if len(diff) != 1:
                continue
            d = diff[0]
            step = abs(ca[d] - cb[d])
            if step == 1 or (periodic[d] and step == sizes[d] - 1):
                out.add((a, b))
    return sorted(out)


@given(grids)
def test_pairs_are_the_adjacent_knots(grid):
    sizes, periodic = zip(*grid)
    pairs = grid_neighbour_pairs(sizes, periodic)
    assert [tuple(p) for p in pairs.tolist()] == _brute_pairs(sizes, periodic)
    # count: (n - 1) per line on a clamped axis, n per line on a periodic one of 3 or more
    per_axis = [(n if p and n > 2 else n - 1) * int(np.prod(sizes)) // n for n, p in zip(sizes, periodic)]
    assert len(pairs) == sum(per_axis)


def test_pairs_of_the_locomotion_grid():
    # 3x3, both axes clamped (the locomotion GFNN): 12 pairs; a periodic direction adds 3
    assert len(grid_neighbour_pairs((3, 3), (False, False))) == 12
    assert len(grid_neighbour_pairs((3, 3), (True, False))) == 15
    assert grid_neighbour_pairs((2,), (True,)).tolist() == [[0, 1]]   # the wrap is the same pair
    assert grid_neighbour_pairs((1, 1), (True, True)).shape == (0, 2)
    with pytest.raises(ValueError, match="one positive size per flag"):
        grid_neighbour_pairs((3, 3), (True,))


@settings(max_examples=30, deadline=None)
@given(grids, st.integers(0, 2**31 - 1))
def test_penalty_is_the_mean_squared_neighbour_difference(grid, seed):
    sizes, periodic = zip(*grid)
    E = int(np.prod(sizes))
    g = torch.Generator().manual_seed(seed)
    ws = [torch.randn(E, 3, 4, generator=g, dtype=torch.float64), torch.randn(E, 4, 2, generator=g, dtype=torch.float64)]
    pairs = _brute_pairs(sizes, periodic)
    s = grid_smoothness(ws, grid_laplacian(sizes, periodic))
    if not pairs:
        assert float(s) == 0.0
        return
    expect = sum(float(((w[a] - w[b]) ** 2).sum()) for w in ws for a, b in pairs) / (len(pairs) * (12 + 8))
    assert float(s) == pytest.approx(expect, rel=1e-12)
    # zero for identical experts, unchanged by one tensor added to every expert
    same = [w[:1].repeat(E, 1, 1) for w in ws]
    assert float(grid_smoothness(same, grid_laplacian(sizes, periodic))) == 0.0
    shifted = [w + torch.randn(w.shape[1:], generator=g, dtype=torch.float64) for w in ws]
    assert float(grid_smoothness(shifted, grid_laplacian(sizes, periodic))) == pytest.approx(float(s), rel=1e-9)


def test_gradient_pulls_each_expert_to_its_neighbours():
    torch.manual_seed(0)
    w = torch.randn(9, 5, 6, dtype=torch.float64, requires_grad=True)
    pairs = grid_neighbour_pairs((3, 3), (False, False))
    grid_smoothness([w], grid_laplacian((3, 3), (False, False))).backward()
    nbrs = {e: [b if a == e else a for a, b in pairs.tolist() if e in (a, b)] for e in range(9)}
    for e in range(9):
        expect = 2.0 / (len(pairs) * 30) * sum(w[e] - w[n] for n in nbrs[e])
        torch.testing.assert_close(w.grad[e], expect.detach())
    assert len(nbrs[0]) == 2 and len(nbrs[4]) == 4      # a corner has two neighbours, the centre four


@settings(max_examples=25, deadline=None)
@given(grids, st.floats(0.01, 100.0), st.integers(0, 2**31 - 1))
def test_the_added_gradient_is_the_penalty_s(grid, lam, seed):
    sizes, periodic = zip(*grid)
    E = int(np.prod(sizes))
    g = torch.Generator().manual_seed(seed)
    auto = [torch.randn(E, 3, 4, generator=g, dtype=torch.float64, requires_grad=True),
            torch.randn(E, 2, generator=g, dtype=torch.float64, requires_grad=True)]
    lap = grid_laplacian(sizes, periodic)
    (lam * grid_smoothness(auto, lap)).backward()
    added = [w.detach().clone().requires_grad_(True) for w in auto]
    added[0].grad = torch.ones_like(added[0])     # adds to a gradient already there ...
    add_grid_smoothness_grad_(added, lap, lam)     # ... and starts one that is missing
    torch.testing.assert_close(added[0].grad, auto[0].grad + 1.0)
    torch.testing.assert_close(added[1].grad, auto[1].grad)


def test_laplacian_counts_the_pairs_and_rejects_a_wrong_grid():
    lap = grid_laplacian((3, 3), (False, False))
    assert np.trace(lap) / 2 == 12 and np.allclose(lap.sum(1), 0) and np.allclose(lap, lap.T)
    with pytest.raises(ValueError, match="does not fit 4 experts"):
        grid_smoothness([torch.zeros(4, 2)], lap)


def test_gfnn_method_covers_every_layer_and_no_bias():
    torch.manual_seed(1)
    m = GFNN(4, 3, (8, 8), (3, 2), (False, True))
    s = m.grid_smoothness()
    lap = grid_laplacian((3, 2), (False, True))
    torch.testing.assert_close(s, grid_smoothness([layer.weight for layer in m.layers], lap))
    with torch.no_grad():
        for layer in m.layers:
            layer.bias.normal_()          # biases are not in the penalty
    torch.testing.assert_close(m.grid_smoothness(), s)
