"""Numpy runtime == torch (== ONNX) within max|diff| <= 1e-5 (1 + |y|), torch-free import,
batch 1 and batched, crowd grouping, float16 storage bound, non-finite input handling."""

import subprocess
import sys

import numpy as np
import onnxruntime as ort
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from gfnn.io import export_onnx, save_model
from gfnn.io.examples import KINDS, example_predictor
from gfnn.runtime import RuntimeModel, load_runtime


def _rel(a, ref):
    return float(np.max(np.abs(a - ref) / (1 + np.abs(ref))))


def _torch(pred, x, g=None):
    with torch.no_grad():
        return pred(torch.from_numpy(x), None if g is None else torch.from_numpy(g)).numpy()


def test_import_is_torch_free():
    code = (
        "import sys, gfnn.runtime, gfnn.io, gfnn.data, gfnn.runtime.kernel;"
        "from gfnn.runtime import load_runtime;"
        "assert 'torch' not in sys.modules, 'torch imported'"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr


def test_load_and_predict_without_torch(tmp_path):
    pred = example_predictor("linear")
    save_model(tmp_path / "m", pred)
    x = pred.example_inputs[:3]
    np.save(tmp_path / "x.npy", x)
    np.save(tmp_path / "ref.npy", _torch(pred, x))
    code = (
        "import sys, numpy as np; from gfnn.runtime import load_runtime;"
        f"rt = load_runtime(r'{tmp_path / 'm.json'}'); x = np.load(r'{tmp_path / 'x.npy'}');"
        f"ref = np.load(r'{tmp_path / 'ref.npy'}'); y = rt.predict(x);"
        "assert np.max(np.abs(y - ref) / (1 + np.abs(ref))) <= 1e-5;"
        "assert 'torch' not in sys.modules"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr


@pytest.mark.parametrize("kind", KINDS)
def test_runtime_matches_torch_batch1_and_batched(tmp_path, kind):
    pred = example_predictor(kind)
    save_model(tmp_path / "m", pred)
    rt = load_runtime(tmp_path / "m")
    rng = np.random.default_rng(3)
    x = np.concatenate([pred.example_inputs, pred.example_inputs * 3])  # 128 rows, some far out
    g = rng.uniform(-0.3, 1.3, (x.shape[0], 2)).astype(np.float32) if pred.needs_gamma else None
    ref = _torch(pred, x, g)
    assert _rel(rt.predict(x, g), ref) <= 1e-5
    for i in range(0, 128, 37):  # batch 1, both 1-D and (1, D) input
        gi = None if g is None else g[i]
        assert rt.predict(x[i], gi).shape == (pred.out_features,)
        assert _rel(rt.predict(x[i], gi), ref[i]) <= 1e-5
        assert _rel(rt.predict(x[i : i + 1], None if g is None else g[i : i + 1]), ref[i : i + 1]) <= 1e-5


def test_dense_and_sparse_layouts_agree():
    pred = example_predictor("cubic", grid=(5, 6))  # 16 of 30 active: sparse by default
    x = pred.example_inputs
    ref = _torch(pred, x)
    a = RuntimeModel.from_predictor(pred)
    b = RuntimeModel.from_predictor(pred, layout="dense")
    assert a.layout == "sparse" and b.layout == "dense"
    assert _rel(a.predict(x), ref) <= 1e-5 and _rel(b.predict(x), ref) <= 1e-5
    assert _rel(b.predict(x[:1]), ref[:1]) <= 1e-5


def test_crowd_grouping_few_distinct_experts():
    pred = example_predictor("constant", baked=(9, 9))
    rt = RuntimeModel.from_predictor(pred)
    # 200 characters on 3 distinct grid cells: grouped products per expert
    base = pred.example_inputs[:3]
    x = np.repeat(base, [50, 70, 80], axis=0)
    y = rt.predict(x)
    # equal up to rounding: BLAS may tile the rows of one product differently (1 ulp apart)
    np.testing.assert_allclose(y[:50], np.repeat(y[:1], 50, axis=0), rtol=1e-6, atol=1e-6)
    assert _rel(y, _torch(pred, x)) <= 1e-5


def test_float16_storage_error_bound():
    pred = example_predictor("cubic", hidden=(64, 64))
    x = pred.example_inputs
    ref = _torch(pred, x)
    rt16 = RuntimeModel.from_predictor(pred, weights_dtype="float16")
    rt32 = RuntimeModel.from_predictor(pred)
    assert rt16.weight_bytes < 0.51 * rt32.weight_bytes + 4 * 1000
    err16 = _rel(rt16.predict(x), ref)
    # half precision rounding of weights: relative 2^-11 per weight, accumulated ~ sqrt(depth)
    assert 1e-6 < err16 <= 5e-3
    assert _rel(rt16.predict(x[:1]), ref[:1]) <= 5e-3


def test_nonfinite_input_raise_and_hold():
    pred = example_predictor("cubic")
    x = pred.example_inputs[:4].copy()
    rt = RuntimeModel.from_predictor(pred)
    bad = x.copy()
    bad[2, 3] = np.nan
    with pytest.raises(ValueError, match=r"row 2 .*columns \[3\]"):
        rt.predict(bad)
    hold = RuntimeModel.from_predictor(pred, on_invalid="hold")
    with pytest.raises(ValueError, match="no good input"):
        hold.predict(bad)
    y0 = hold.predict(x)
    bad[1, 0] = np.inf
    y1 = hold.predict(bad)
    assert hold.last_replaced.tolist() == [1, 2]
    np.testing.assert_array_equal(y1, y0)  # bad rows reuse the last good input at that row
    assert np.isfinite(y1).all()
    ext = RuntimeModel.from_predictor(example_predictor("external"))
    with pytest.raises(ValueError, match="gamma"):
        ext.predict(x, np.array([[0.5, np.nan]] * 4, np.float32))
    with pytest.raises(ValueError, match="pass gamma"):
        ext.predict(x)
    # last_replaced is the last call's: an empty batch after a replacing call reports none
    assert hold.predict(np.zeros((0, x.shape[1]), np.float32)).shape[0] == 0 and hold.last_replaced.tolist() == []
    # finite but beyond float32 once normalised (std 0.5 here): an invalid row like a NaN (the
    # output was NaN, also with on_invalid="raise")
    small = example_predictor("cubic")
    with torch.no_grad():
        small.input_norm.std[0] = 0.5
    rt_s, hold_s = RuntimeModel.from_predictor(small), RuntimeModel.from_predictor(small, on_invalid="hold")
    huge = x.copy()
    huge[3, 0] = 3e38
    with pytest.raises(ValueError, match=r"row 3 .*columns \[0\]; or too large once normalised"):
        rt_s.predict(huge)
    hold_s.predict(x)
    y2 = hold_s.predict(huge)
    assert np.isfinite(y2).all() and hold_s.last_replaced.tolist() == [3]


def test_float16_storage_refuses_weights_it_would_make_infinite():
    pred = example_predictor("cubic")
    with torch.no_grad():
        pred.model.layers[0].weight[0, 0, 0] = 1e5   # beyond float16's 65504: the cast gives inf
    with pytest.raises(ValueError, match="does not fit float16"):
        RuntimeModel.from_predictor(pred, weights_dtype="float16")
    RuntimeModel.from_predictor(pred)                 # float32 storage keeps it


def test_blas_threads_are_set_only_after_a_successful_load(tmp_path, monkeypatch):
    import gfnn.runtime.threads as threads

    calls = []
    monkeypatch.setattr(threads, "set_blas_threads", lambda n: calls.append(n))
    with pytest.raises(Exception):
        load_runtime(tmp_path / "missing.json", blas_threads=3)
    assert calls == []
    path = save_model(tmp_path / "m", example_predictor("mlp"))
    load_runtime(path, blas_threads=3)
    assert calls == [3]


@pytest.mark.parametrize("kind", ["cubic", "linear", "constant", "mann", "mlp"])
@settings(max_examples=4, deadline=None)
@given(
    hidden=st.lists(st.integers(1, 12), min_size=0, max_size=2),
    grid=st.lists(st.integers(1, 5), min_size=1, max_size=2),
    activation=st.sampled_from(["relu", "elu", "tanh", "identity"]),
    seed=st.integers(0, 1000),
)
def test_torch_numpy_onnx_agree_random_architectures(tmp_path_factory, kind, hidden, grid, activation, seed):
    """Every model kind (parametrised, so none is left undrawn), random widths, grids and
    activations: torch, the numpy runtime and onnxruntime give the same outputs."""

    pred = example_predictor(kind, in_features=6, out_features=3, hidden=hidden, grid=grid,
                             baked=[n + 2 for n in grid], experts=3, activation=activation, seed=seed)
    rng = np.random.default_rng(seed)
    x = (pred.example_inputs[:5] + rng.normal(0, 2, (5, 6))).astype(np.float32)
    ref = _torch(pred, x)
    assert _rel(RuntimeModel.from_predictor(pred).predict(x), ref) <= 1e-5
    path = export_onnx(pred, tmp_path_factory.mktemp("onnx") / "m.onnx")
    y = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"]).run(None, {"x": x})[0]
    assert _rel(y, ref) <= 1e-5


@settings(max_examples=40, deadline=None)
@given(
    sizes=st.lists(st.integers(1, 6), min_size=1, max_size=3),
    data=st.data(),
    mode=st.sampled_from(["cubic", "linear", "constant"]),
)
def test_batch1_row_grid_equals_batched_grid(sizes, data, mode):
    from gfnn.grid import grid_weights
    from gfnn.runtime.rowgrid import grid_row

    periodic = data.draw(st.lists(st.booleans(), min_size=len(sizes), max_size=len(sizes)))
    gamma = data.draw(st.lists(st.floats(-1.5, 2.5), min_size=len(sizes), max_size=len(sizes)))
    dense = grid_weights(np.asarray([gamma], np.float64), sizes, periodic, mode)[0]
    idx, w = grid_row(gamma, sizes, periodic, mode)
    assert len(set(idx)) == len(idx)
    row = np.zeros(int(np.prod(sizes)))
    row[idx] = w
    np.testing.assert_allclose(row, dense, atol=1e-12)


def test_blas_thread_control_roundtrip():
    from gfnn.runtime import get_blas_threads, set_blas_threads

    before = get_blas_threads()
    if before is None:
        pytest.skip("numpy is not linked against OpenBLAS here")
    try:
        assert set_blas_threads(1) and get_blas_threads() == 1
    finally:
        set_blas_threads(before)
    assert get_blas_threads() == before
    with pytest.raises(ValueError):
        set_blas_threads(0)


# --- "cells" layout for baked linear grids ------------------------------------------------
@settings(max_examples=40, deadline=None)
@given(st.lists(st.sampled_from([0.0, 1.0, 0.5, 0.25, 1e-7, 1 - 1e-7]) | st.floats(-0.5, 1.5), min_size=2, max_size=2),
       st.sampled_from([(False, False), (True, False), (False, True), (True, True)]),
       st.sampled_from([(2, 3), (3, 3), (5, 4)]))
def test_linear_cells_equal_the_sparse_linear_weights(g, periodic, sizes):
    from gfnn.grid import grid_weights
    from gfnn.runtime.rowgrid import cell_corners, linear_cell_row, linear_cells

    gamma = np.asarray([g], np.float64)
    cells, w = linear_cells(gamma, sizes, periodic)
    corners = cell_corners(sizes, periodic)
    dense = np.zeros(int(np.prod(sizes)))
    np.add.at(dense, corners[cells[0]], w[0])
    ref = grid_weights(gamma, sizes, periodic, "linear")[0]
    assert np.allclose(dense, ref, atol=1e-6) and abs(w.sum() - 1) < 1e-6
    c1, w1 = linear_cell_row(list(g), sizes, periodic)
    assert c1 == cells[0] and np.allclose(w1, w[0], atol=1e-6)


@pytest.mark.parametrize("periodic", [(False, False), (True, False)])
def test_cells_layout_equals_sparse_layout_batched_and_single(periodic):
    pred = example_predictor("linear", grid=(3, 4), baked=(5, 7), periodic=periodic)
    sparse = RuntimeModel.from_predictor(pred, layout="sparse")
    cells = RuntimeModel.from_predictor(pred, layout="cells")
    rng = np.random.default_rng(3)
    x = (pred.input_norm.mean.numpy() + pred.input_norm.std.numpy() * rng.standard_normal((40, 6))).astype(np.float32)
    ref = _torch(pred, x)
    assert _rel(cells.predict(x), ref) <= 1e-5
    assert _rel(np.stack([cells.predict(x[i]) for i in range(40)]), ref) <= 1e-5
    assert _rel(cells.predict(x), sparse.predict(x)) <= 1e-5
    # duplicated storage, reported honestly: (cells * 4) / experts times the sparse bytes
    n_cells = (5 if periodic[0] else 4) * 6
    assert cells.weight_bytes > sparse.weight_bytes * (n_cells * 4 / 35) * 0.95


def test_cells_layout_rejects_what_it_cannot_do():
    with pytest.raises(ValueError, match="linear"):
        RuntimeModel.from_predictor(example_predictor("cubic"), layout="cells")
    with pytest.raises(ValueError, match="linear"):
        RuntimeModel.from_predictor(example_predictor("mann"), layout="cells")
    with pytest.raises(ValueError, match="float32"):
        RuntimeModel.from_predictor(example_predictor("linear"), layout="cells", weights_dtype="float16")
    from gfnn.runtime.rowgrid import cell_sizes

    with pytest.raises(ValueError, match=">= 2"):
        cell_sizes((1, 4), (False, False))


@pytest.mark.parametrize("sizes,periodic", [((4,), (False,)), ((3,), (True,)), ((2, 3, 4), (False, True, False))])
def test_linear_cells_in_one_and_three_dimensions(sizes, periodic):
    from gfnn.grid import grid_weights
    from gfnn.runtime.rowgrid import cell_corners, linear_cell_row, linear_cells

    g = np.random.default_rng(len(sizes)).uniform(-0.2, 1.2, (64, len(sizes)))
    g[0] = 1.0
    g[1] = 0.0
    cells, w = linear_cells(g, sizes, periodic)
    corners = cell_corners(sizes, periodic)
    assert corners.shape == (int(np.prod([n if p else n - 1 for n, p in zip(sizes, periodic)])), 2 ** len(sizes))
    dense = np.zeros((64, int(np.prod(sizes))))
    for r in range(64):
        np.add.at(dense[r], corners[cells[r]], w[r])
        c1, w1 = linear_cell_row(g[r].tolist(), sizes, periodic)
        assert c1 == cells[r] and np.allclose(w1, w[r], atol=1e-6)
    assert np.allclose(dense, grid_weights(g, sizes, periodic, "linear"), atol=1e-6)


def test_row_guard_hold_with_gamma_after_calls_without_it():
    from gfnn.runtime.guard import RowGuard

    gd = RowGuard("hold")
    x = np.ones((2, 3), np.float32)
    gd.check(x, None)                                  # remembered without gamma
    bad = x.copy()
    bad[0, 0] = np.nan
    with pytest.raises(ValueError, match="no good input"):
        gd.check(bad, np.zeros((2, 1), np.float32))     # no good gamma for row 0 yet: clear error
    gd.check(x, np.full((2, 1), 0.5, np.float32))
    xx, gg = gd.check(bad, np.full((2, 1), np.nan, np.float32))
    assert np.isfinite(xx).all() and gg.tolist() == [[0.5], [0.5]] and gd.last_replaced.tolist() == [0, 1]


def test_auto_layout_takes_cells_for_linear_grids_within_the_memory_bound(monkeypatch):
    import gfnn.runtime.model as rm

    pred = example_predictor("linear", grid=(3, 4), baked=(5, 7))
    x = pred.example_inputs
    auto = RuntimeModel.from_predictor(pred)
    assert auto.layout == "cells"                                   # a few KiB: within the bound
    assert _rel(auto.predict(x), _torch(pred, x)) <= 1e-5
    assert auto.weight_bytes <= rm.CELLS_AUTO_MAX_BYTES
    monkeypatch.setattr(rm, "CELLS_AUTO_MAX_BYTES", auto.weight_bytes - 1)
    assert RuntimeModel.from_predictor(pred).layout == "sparse"     # one byte over: sparse memory
    monkeypatch.setattr(rm, "CELLS_AUTO_MAX_BYTES", auto.weight_bytes)
    assert RuntimeModel.from_predictor(pred).layout == "cells"
    # never for cubic/constant grids, MANN or float16 storage
    assert RuntimeModel.from_predictor(example_predictor("cubic", grid=(5, 6))).layout == "sparse"
    assert RuntimeModel.from_predictor(example_predictor("constant", baked=(9, 9))).layout == "sparse"
    assert RuntimeModel.from_predictor(pred, weights_dtype="float16").layout == "sparse"
    assert RuntimeModel.from_predictor(example_predictor("mann")).layout == "dense"
