"""Bad sizes and inputs get errors that say what to fix, and an empty batch (no character
this frame) is a valid one, in the grid, the models, the runtimes and the helpers (review 5)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

import gfnn
from gfnn.nn.bake import bake, bake_error
from gfnn.nn.cost import cost
from gfnn.nn.crowd import CrowdRuntime
from gfnn.nn.predictor import Predictor


@pytest.mark.parametrize("sizes, periodic, match", [
    ((2.5, 3), (False, False), "grid size of dimension 0 must be a whole number, got 2.5"),
    ((3, True), (False, False), "dimension 1 must be a whole number"),
    ("33", (False, False), "grid sizes must be a sequence of whole numbers"),
    ((3, 3), "false", "periodic must be a bool or one bool per dimension, got 'false'"),
    ((3, 3), (False, "no"), "periodic flag of dimension 1 must be True or False"),
])
def test_grid_spec_errors(sizes, periodic, match):
    with pytest.raises(ValueError, match=match):
        gfnn.grid_weights(np.zeros((1, 2)), sizes, periodic)
    with pytest.raises(ValueError, match=match):
        gfnn.GFNN(2, 1, hidden=(4,), grid_sizes=sizes, periodic=periodic)


def test_periodic_flags_as_numpy_bools_or_0_1_still_work():
    w = gfnn.grid_weights(np.full((1, 2), 0.3), np.array([3, 4]), np.array([True, False]))
    assert w.shape == (1, 12) and np.allclose(w, gfnn.grid_weights(np.full((1, 2), 0.3), (3, 4), (1, 0)))


@pytest.mark.parametrize("kw, match", [
    (dict(hidden=(0,)), r"hidden must hold whole numbers >= 1, got \(0,\)"),
    (dict(hidden=(-8,)), "hidden must hold whole numbers >= 1"),
    (dict(hidden=8), r"hidden must be a sequence of layer widths, e.g. \(512, 512\) or \(8,\); got 8"),
    (dict(in_features=0), "in_features must be a whole number >= 1, got 0"),
    (dict(out_features=-1), "out_features must be a whole number >= 1"),
])
def test_layer_size_errors(kw, match):
    args = dict(in_features=4, out_features=2, hidden=(8,))
    args.update(kw)
    for cls in (gfnn.GFNN, gfnn.MLP):
        with pytest.raises(ValueError, match=match):
            cls(**args)


def test_forward_input_errors():
    m = gfnn.GFNN(4, 2, hidden=(8,), grid_sizes=(3, 3))
    x, g = torch.zeros(5, 4), torch.zeros(5, 2)
    with pytest.raises(TypeError, match=r"GFNN needs gamma, the grid coordinates"):
        m(x, None)
    with pytest.raises(TypeError, match=r"expects x as a torch tensor, got numpy.ndarray .*gfnn.runtime"):
        m(x.numpy(), g)
    with pytest.raises(TypeError, match=r"expects gamma as a torch tensor"):
        m(x, g.numpy())
    with pytest.raises(TypeError, match=r"x is torch.float64 but the model's weights are torch.float32"):
        m(x.double(), g)
    assert m(x, g.double()).dtype == torch.float32             # gamma's dtype does not matter
    with pytest.raises(TypeError, match="MLP: x is torch.float64"):
        gfnn.MLP(4, 2, hidden=(8,))(x.double())


def test_a_one_expert_grid_still_checks_gamma():
    m = gfnn.GFNN(4, 2, hidden=(8,), grid_sizes=(1, 1))
    x = torch.zeros(3, 4)
    assert m(x, torch.rand(3, 2)).shape == (3, 2)
    with pytest.raises(ValueError, match=r"gamma row 1 is not finite"):
        m(x, torch.tensor([[0.1, 0.2], [float("nan"), 0.0], [0.3, 0.3]]))
    with pytest.raises(ValueError, match=r"gamma of shape \(batch, 2\)"):
        m(x, torch.rand(3, 3))


def test_an_empty_batch_everywhere(tmp_path):
    from gfnn.io import save_model
    from gfnn.runtime import load_runtime

    for mode in ("cubic", "linear", "constant"):
        for g in (torch.zeros(0, 2), np.zeros((0, 2))):
            w = gfnn.grid_weights(g, (3, 3), (False, True), mode)
            assert tuple(w.shape) == (0, 9)
    torch.manual_seed(0)
    cubic = gfnn.GFNN(4, 2, hidden=(8,), grid_sizes=(3, 3))
    assert cubic(torch.zeros(0, 4), torch.zeros(0, 2)).shape == (0, 2)
    models = {"cubic": cubic, "linear": bake(cubic, (5, 5), "linear"), "constant": bake(cubic, (5, 5), "constant"),
              "mann": gfnn.MANN(4, 2, hidden=(8,), num_experts=4, gating_features=[0, 1]), "mlp": gfnn.MLP(4, 2, hidden=(8,))}
    for name, m in models.items():
        p = Predictor(m)
        save_model(tmp_path / name, p)
        g = np.zeros((0, 2)) if name in ("cubic", "linear", "constant") else None
        y = load_runtime(tmp_path / f"{name}.json").predict(np.zeros((0, 4)), g)
        assert y.shape == (0, 2) and y.dtype == np.float32, name
        assert CrowdRuntime(p, dtype="float32", max_experts=32).predict(np.zeros((0, 4)), g).shape == (0, 2), name
        one = load_runtime(tmp_path / f"{name}.json").predict(np.ones(4), None if g is None else np.full(2, 0.4))
        assert one.shape == (2,) and np.isfinite(one).all()     # and a frame with characters still runs


def test_helpers_say_what_they_need():
    m = gfnn.GFNN(4, 2, hidden=(8,), grid_sizes=(3, 3), dropout=0.3)
    with pytest.raises(TypeError, match="cost needs a gfnn GFNN, MANN or MLP, got Linear"):
        cost(torch.nn.Linear(2, 2))
    with pytest.raises(TypeError, match="CrowdRuntime needs a Predictor"):
        CrowdRuntime(m)
    with pytest.raises(ValueError, match=r"dense grid \(5, 5, 5\) has 3 dimensions, the model's grid \(3, 3\) has 2"):
        bake(m, (5, 5, 5))
    b = bake(m, (5, 5), "linear")
    m.train()
    b.eval()
    e = bake_error(m, b, torch.rand(16, 4), torch.rand(16, 2))
    assert e["n"] == 16 and 0 < e["rmse"] < float("inf")       # dropout off: a deterministic comparison
    assert bake_error(m, b, torch.rand(16, 4), torch.rand(16, 2))["n"] == 16
    assert m.training and not b.training                        # each model's mode restored


def test_predictor_takes_numpy_arrays():
    torch.manual_seed(0)
    p = Predictor(gfnn.GFNN(4, 2, hidden=(8,), grid_sizes=(3, 3)))
    x, g = np.random.default_rng(0).random((5, 4)), np.random.default_rng(1).random((5, 2))
    xn, gg = p.inputs(x, g)
    assert isinstance(xn, torch.Tensor) and xn.dtype == torch.float32
    torch.testing.assert_close(p(x, g), p(torch.as_tensor(x, dtype=torch.float32), torch.as_tensor(g, dtype=torch.float32)))
