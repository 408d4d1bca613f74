"""Replacing unsupported experts (gfnn.nn.prune)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from gfnn.grid import grid_weights
from gfnn.nn import GFNN
from gfnn.nn.prune import nearest_supported, replace_experts


def test_nearest_supported_on_the_locomotion_grid():
    # 3x3, direction axis 0 (columns), speed axis 1 (rows): the fast outer experts 2 and 8 unsupported
    sup = np.ones(9, bool)
    sup[[2, 8]] = False
    assert nearest_supported((3, 3), sup, axis=0) == {2: 5, 8: 5}
    sup[[1, 7]] = False                                   # mid-speed outer ones too
    assert nearest_supported((3, 3), sup, axis=0) == {1: 4, 2: 5, 7: 4, 8: 5}
    assert nearest_supported((3, 3), sup, axis=1) == {1: 0, 2: 0, 7: 6, 8: 6}
    sup[5] = False                                        # the whole fast row: nothing to copy from
    assert nearest_supported((3, 3), sup, axis=0) == {1: 4, 7: 4}
    assert nearest_supported((3, 3), np.ones(9, bool)) == {}


def test_nearest_supported_ties_take_the_lower_index_and_errors_are_named():
    sup = np.array([True, False, True])
    assert nearest_supported((3,), sup) == {1: 0}
    with pytest.raises(ValueError, match="experts"):
        nearest_supported((3, 3), np.ones(8, bool))
    with pytest.raises(ValueError, match="axis"):
        nearest_supported((3, 3), np.ones(9, bool), axis=2)


@settings(max_examples=25, deadline=None)
@given(st.lists(st.booleans(), min_size=9, max_size=9), st.integers(0, 1))
def test_nearest_supported_maps_only_unsupported_to_supported_on_the_same_line(sup, axis):
    sup = np.array(sup)
    m = nearest_supported((3, 3), sup, axis=axis)
    other = 1 - axis
    for e, s in m.items():
        assert not sup[e] and sup[s]
        assert np.unravel_index(e, (3, 3))[other] == np.unravel_index(s, (3, 3))[other]
    for e in np.flatnonzero(~sup):                        # left out only when its line has no support
        line = [np.ravel_multi_index(tuple(i if d == axis else np.unravel_index(e, (3, 3))[d] for d in (0, 1)),
                                     (3, 3)) for i in range(3)]
        assert (e in m) == bool(sup[line].any())


def test_replace_experts_copies_parameters_and_keeps_the_blend_where_only_supported_experts_weigh():
    torch.manual_seed(0)
    model = GFNN(5, 4, hidden=(8,), grid_sizes=(3, 3))
    out = replace_experts(model, {2: 5, 8: 5})
    for a, b in zip(model.layers, out.layers):
        assert torch.equal(b.weight[2], a.weight[5]) and torch.equal(b.weight[8], a.weight[5])
        assert torch.equal(b.bias[8], a.bias[5])
        keep = [0, 1, 3, 4, 5, 6, 7]
        assert torch.equal(b.weight[keep], a.weight[keep])
    # gamma whose Catmull-Rom weights on experts 2 and 8 are exactly zero: the speed coordinate at the
    # slow knot (gamma_2 = 0) gives weight only to row 0
    g = torch.tensor([[0.1, 0.0], [0.5, 0.0], [0.9, 0.0], [0.0, 0.5], [1.0, 0.5]])[:3]
    w = np.asarray(grid_weights(g.numpy(), (3, 3), (False, False), "cubic"))
    assert np.all(w[:, [2, 8]] == 0)
    x = torch.randn(3, 5)
    assert torch.allclose(model(x, g), out(x, g))
    gf = torch.tensor([[0.0, 1.0]])                       # at expert 2 itself: now expert 5's output
    assert torch.allclose(out(torch.ones(1, 5), gf), model(torch.ones(1, 5), torch.tensor([[0.5, 1.0]])))
    # the original is untouched, bad mappings are refused
    assert not torch.equal(model.layers[0].weight[2], model.layers[0].weight[5])
    with pytest.raises(ValueError, match="outside"):
        replace_experts(model, {9: 0})
    with pytest.raises(TypeError):
        replace_experts(torch.nn.Linear(2, 2), {})
