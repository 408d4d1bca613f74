"""Torch crowd runtime (gfnn.nn.crowd): float32 path == the torch model, bfloat16 error
bounded, row guard, model-file loading, large baked grids refused."""

import numpy as np
import pytest
import torch

from gfnn.io import save_model
from gfnn.io.examples import example_predictor
from gfnn.nn.crowd import CrowdRuntime


def _inputs(pred, n, seed=0):
    rng = np.random.default_rng(seed)
    mean = pred.input_norm.mean.numpy()
    std = pred.input_norm.std.numpy()
    return (mean + std * rng.standard_normal((n, pred.in_features))).astype(np.float32)


def _torch(pred, x, g=None):
    with torch.no_grad():
        return pred(torch.from_numpy(x), None if g is None else torch.from_numpy(g)).numpy()


@pytest.mark.parametrize("kind", ["cubic", "external", "mann", "mlp"])
def test_float32_crowd_equals_torch_model(kind):
    pred = example_predictor(kind, grid=(3, 4))
    x = _inputs(pred, 257)
    g = np.random.default_rng(1).random((257, 2)).astype(np.float32) if kind == "external" else None
    ref = _torch(pred, x, g)
    y = CrowdRuntime(pred, dtype="float32").predict(x, g)
    assert y.shape == ref.shape and y.dtype == np.float32
    assert np.max(np.abs(y - ref) / (1 + np.abs(ref))) <= 1e-5


@pytest.mark.parametrize("kind", ["cubic", "mann"])
def test_bfloat16_crowd_error_is_small_but_real(kind):
    pred = example_predictor(kind, grid=(3, 3), hidden=(64, 64))
    x = _inputs(pred, 500)
    ref = _torch(pred, x)
    y = CrowdRuntime(pred, dtype="bfloat16").predict(x)
    nrmse = float(np.sqrt((((y - ref) / ref.std(0)) ** 2).mean()))
    assert 1e-5 < nrmse < 0.02  # reduced precision is visible, and bounded


def test_crowd_matches_per_character_calls_and_blocks():
    pred = example_predictor("cubic", grid=(3, 3))
    rt = CrowdRuntime(pred, dtype="float32")
    x = _inputs(pred, 6)
    one = np.concatenate([rt.predict(x[i : i + 1]) for i in range(6)])
    assert np.allclose(CrowdRuntime(pred, dtype="float32", block=4).predict(x), one, atol=1e-5)
    assert np.allclose(rt.predict(x[2]), one[2], atol=1e-6) and rt.predict(x[2]).shape == one[2].shape
    assert rt.header["model"]["type"] == "gfnn" and "meta" in rt.header
    assert np.allclose(rt.predict(x), one, atol=1e-5)


def test_row_guard_hold_and_raise():
    pred = example_predictor("cubic", grid=(3, 3))
    x = _inputs(pred, 4)
    with pytest.raises(ValueError, match="row 2") as err:
        bad = x.copy()
        bad[2, 1] = np.nan
        CrowdRuntime(pred).predict(bad)
    assert "normalised" not in str(err.value)   # the crowd runtime does not check normalisation overflow
    rt = CrowdRuntime(pred, dtype="float32", on_invalid="hold")
    first = rt.predict(x)
    bad = x.copy()
    bad[1, 0] = np.inf
    y = rt.predict(bad)
    assert np.isfinite(y).all() and rt.last_replaced.tolist() == [1]
    assert np.allclose(y[1], first[1], atol=1e-6)


def test_load_from_file_and_shape_errors(tmp_path):
    pred = example_predictor("mann")
    save_model(tmp_path / "m", pred)
    rt = CrowdRuntime.load(tmp_path / "m.json", dtype="float32")
    x = _inputs(pred, 3)
    assert np.allclose(rt.predict(x), _torch(pred, x), atol=1e-5)
    with pytest.raises(ValueError, match="characters"):
        rt.predict(x[:, :-1])
    with pytest.raises(ValueError, match="dtype"):
        CrowdRuntime(pred, dtype="float16")


def test_large_baked_grid_is_refused():
    pred = example_predictor("linear", baked=(5, 7))
    with pytest.raises(ValueError, match="numpy"):
        CrowdRuntime(pred)


def test_bfloat16_blocks_and_one_character_with_external_gamma():
    pred = example_predictor("external", grid=(3, 3))
    x = _inputs(pred, 9)
    g = np.random.default_rng(2).random((9, 2)).astype(np.float32)
    whole = CrowdRuntime(pred).predict(x, g)
    blocks = CrowdRuntime(pred, block=4).predict(x, g)
    assert np.allclose(whole, blocks, atol=1e-6)         # blocks change nothing but speed
    one = CrowdRuntime(pred).predict(x[3], g[3])
    assert one.shape == (pred.out_features,) and np.allclose(one, whole[3], atol=1e-6)
    # one character with gamma (1, K), as the numpy runtime accepts it
    assert np.allclose(CrowdRuntime(pred).predict(x[3], g[3:4]), one, atol=1e-6)
