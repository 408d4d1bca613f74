"""ONNX export: parity with torch through onnxruntime (<= 1e-5), opset, dynamic batch, ops."""

import json

import numpy as np
import onnx
import onnxruntime as ort
import pytest
import torch

from gfnn.io import export_onnx, save_model
from gfnn.io.examples import KINDS, example_predictor
from gfnn.io.onnx_export import FORBIDDEN_OPS, onnx_ops


def _run(path, x, g=None):
    s = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    feeds = {"x": x}
    if g is not None:
        feeds["gamma"] = g
    return s.run(None, feeds)[0]


def _rel(a, ref):
    return float(np.max(np.abs(a - ref) / (1 + np.abs(ref))))


@pytest.mark.parametrize("kind", KINDS)
def test_onnx_parity_every_kind(tmp_path, kind):
    pred = example_predictor(kind)
    path = export_onnx(pred, tmp_path / f"{kind}.onnx")  # default opset 15
    m = onnx.load(str(path))
    assert [o.version for o in m.opset_import if o.domain in ("", "ai.onnx")] == [15]
    assert not (onnx_ops(path) & set(FORBIDDEN_OPS))
    meta = {p.key: p.value for p in m.metadata_props}
    assert json.loads(meta["gfnn.model"]) == pred.model.config()
    rng = np.random.default_rng(1)
    for B in (1, 9):  # dynamic batch
        x = np.concatenate([pred.example_inputs, pred.example_inputs])[:B] + rng.normal(0, 0.3, (B, pred.in_features)).astype(np.float32)
        # far outside the training range too: clamped and wrapped grid coordinates
        x[0, :2] *= 10
        g = rng.uniform(-0.5, 1.5, (B, 2)).astype(np.float32) if pred.needs_gamma else None
        with torch.no_grad():
            ref = pred(torch.from_numpy(x), None if g is None else torch.from_numpy(g)).numpy()
        assert _rel(_run(path, x, g), ref) <= 1e-5


def test_onnx_baked_weights_strategy_and_opsets(tmp_path):
    pred = example_predictor("linear", baked=(9, 9))
    assert pred.export_strategy() == "weights"
    x = pred.example_inputs[:6]
    with torch.no_grad():
        ref = pred(torch.from_numpy(x)).numpy()
    for opset, strategy in ((13, None), (17, "outputs_dense")):
        path = export_onnx(pred, tmp_path / f"o{opset}.onnx", opset=opset, strategy=strategy)
        assert [o.version for o in onnx.load(str(path)).opset_import if o.domain in ("", "ai.onnx")] == [opset]
        assert _rel(_run(path, x), ref) <= 1e-5
    with pytest.raises(ValueError, match="opset"):
        export_onnx(pred, tmp_path / "bad.onnx", opset=9)
    with pytest.raises(ValueError, match="data-dependent"):
        export_onnx(pred, tmp_path / "bad.onnx", strategy="outputs_sparse")


def test_onnx_from_model_file(tmp_path):
    pred = example_predictor("mann")
    save_model(tmp_path / "m", pred)
    path = export_onnx(tmp_path / "m.json", tmp_path / "m.onnx")
    x = pred.example_inputs[:3]
    with torch.no_grad():
        assert _rel(_run(path, x), pred(torch.from_numpy(x)).numpy()) <= 1e-5


@pytest.mark.parametrize("grid, periodic, activation", [((5, 6), (False, True), "relu"), ((4,), (True,), "elu")])
def test_onnx_cubic_large_grid_and_pfnn(tmp_path, grid, periodic, activation):
    # 5x6: non-merged clamped windows and periodic wrap, traced with gathered weights;
    # (4,) periodic + elu: the PFNN configuration
    pred = example_predictor("cubic", grid=grid, periodic=periodic, activation=activation)
    path = export_onnx(pred, tmp_path / "m.onnx")
    x = pred.example_inputs[:8].copy()
    x[:4, : len(grid)] *= 5  # clamped ends / several periods
    with torch.no_grad():
        ref = pred(torch.from_numpy(x)).numpy()
    assert _rel(_run(path, x), ref) <= 1e-5
