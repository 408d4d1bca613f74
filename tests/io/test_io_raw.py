"""Raw .bin export: a tiny reference reader (what an engine would write) rebuilds the
model from the bytes and the manifest alone and matches torch."""

import hashlib
import json

import numpy as np
import pytest
import torch

from gfnn.grid import sparse_grid_weights
from gfnn.io import export_bin, save_model
from gfnn.io.examples import KINDS, example_predictor


def read_raw(folder, use_float16=False):
    """Reference reader: manifest + little-endian bytes -> dict of float32 arrays."""
    man = json.loads((folder / "manifest.json").read_text())
    assert man["byte_order"] == "little" and man["format"] == "gfnn-raw"
    blobs = {}
    for fname, info in man["files"].items():
        b = (folder / fname).read_bytes()
        assert len(b) == info["bytes"] and hashlib.sha256(b).hexdigest() == info["sha256"]
        blobs[fname] = b
    out = {}
    for t in man["tensors"]:
        src = t["float16"] if use_float16 and "float16" in t else t
        assert src["offset"] % man["alignment"] == 0
        dt = {"float32": "<f4", "float16": "<f2"}[src["dtype"]]
        n = int(np.prod(t["shape"]))
        a = np.frombuffer(blobs[src["file"]], dtype=dt, count=n, offset=src["offset"])
        assert a.nbytes == src["nbytes"]
        out[t["name"]] = a.astype(np.float32).reshape(t["shape"])  # W[e][i][o] row-major
    return man, out


def reference_forward(man, T, x, gamma=None):
    """Straight from docs/model_files.md: normalise, expert weights, blended layers."""
    cfg = man["model"]
    nrm = man["normalization"]
    xn = (x - np.float32(nrm["input"]["mean"])) / np.float32(nrm["input"]["std"])
    nl = len(cfg["hidden"]) + 1
    act = {"relu": lambda h: np.maximum(h, 0), "elu": lambda h: np.where(h > 0, h, np.expm1(np.minimum(h, 0)))}[man["activation"]]
    if cfg["type"] == "gfnn":
        gm = man["gamma"]
        if gm["name"] == "sigmoid":
            gamma = 1 / (1 + np.exp(-xn[:, gm["params"]["columns"]]))
        idx, w = sparse_grid_weights(gamma.astype(np.float64), man["grid"]["sizes"], man["grid"]["periodic"], man["grid"]["mode"])
        wd = np.zeros((x.shape[0], int(np.prod(man["grid"]["sizes"]))))
        np.put_along_axis(wd, idx, w, axis=1)
    elif cfg["type"] == "mann":
        h = xn[:, cfg["gating_features"]]
        ng = len(cfg["gating_hidden"]) + 1
        for i in range(ng):
            h = h @ T[f"model.gating.layers.{i}.weight"][0] + T[f"model.gating.layers.{i}.bias"][0]
            if i < ng - 1:
                h = act(h)
        e = np.exp(h - h.max(1, keepdims=True))
        wd = e / e.sum(1, keepdims=True)
    else:
        wd = np.ones((x.shape[0], 1))
    h = xn.astype(np.float64)
    for i in range(nl):
        W, b = T[f"model.layers.{i}.weight"], T[f"model.layers.{i}.bias"]
        h = np.einsum("be,bi,eio->bo", wd, h, W) + wd @ b
        if i < nl - 1:
            h = act(h)
    return h * np.float32(nrm["output"]["std"]) + np.float32(nrm["output"]["mean"])


@pytest.mark.parametrize("kind", ["cubic", "constant", "mann", "mlp", "external"])
def test_raw_export_rebuilds_model(tmp_path, kind):
    pred = example_predictor(kind)
    save_model(tmp_path / "m", pred)
    man_path = export_bin(tmp_path / "m.json", tmp_path / "raw", float16=True)
    man, T = read_raw(tmp_path / "raw")
    assert set(T) == set(pred.state_dict())
    for n, t in pred.state_dict().items():
        np.testing.assert_array_equal(T[n], t.numpy())
    x = pred.example_inputs[:7]
    g = np.random.default_rng(0).random((7, 2)).astype(np.float32) if pred.needs_gamma else None
    with torch.no_grad():
        ref = pred(torch.from_numpy(x), None if g is None else torch.from_numpy(g)).numpy()
    y = reference_forward(man, T, x, g)
    assert np.max(np.abs(y - ref) / (1 + np.abs(ref))) <= 1e-5
    # float16 weights: same reader, looser bound (half precision storage)
    _, T16 = read_raw(tmp_path / "raw", use_float16=True)
    y16 = reference_forward(man, T16, x, g)
    assert 0 < np.max(np.abs(y16 - ref) / (1 + np.abs(ref))) <= 5e-3
    assert man_path.name == "manifest.json"


def test_raw_export_from_predictor_layout_doc(tmp_path):
    pred = example_predictor("linear")
    export_bin(pred, tmp_path)
    man = json.loads((tmp_path / "manifest.json").read_text())
    t0 = man["tensors"][0]
    assert t0["name"] == "model.layers.0.weight" and t0["offset"] == 0 and t0["shape"] == [35, 6, 16]
    W = np.frombuffer((tmp_path / "weights_f32.bin").read_bytes(), "<f4", count=35 * 6 * 16).reshape(35, 6, 16)
    e, i, o = 17, 4, 9  # byte offset of W[e][i][o] is 4 * ((e * I + i) * O + o)
    raw = (tmp_path / "weights_f32.bin").read_bytes()[4 * ((e * 6 + i) * 16 + o):][:4]
    assert np.frombuffer(raw, "<f4")[0] == W[e, i, o] == pred.model.layers[0].weight[e, i, o].item()
    assert man["grid"]["sizes"] == [5, 7] and man["grid"]["mode"] == "linear"
    assert "weights_f16.bin" not in man["files"]


@pytest.mark.parametrize("kind", ["cubic", "mann"])
def test_raw_export_is_the_same_bytes_every_time(tmp_path, kind):
    """Engine importers hard-code offsets or cache by hash: the export of one model is the same
    bytes each time, from the file or from the predictor, in the architecture's order (layers,
    then gating, then norms; safetensors' own read order is not stable)."""
    from gfnn.io.modelfile import expected_tensors, read_model_file

    pred = example_predictor(kind)
    save_model(tmp_path / "m", pred)
    want = list(expected_tensors(read_model_file(tmp_path / "m.json")[0]["model"]))
    assert list(read_model_file(tmp_path / "m.json")[1]) == want
    runs = [export_bin(tmp_path / "m.json", tmp_path / f"a{i}", float16=True) for i in range(3)]
    runs.append(export_bin(pred, tmp_path / "p", float16=True))
    blobs = [(m.parent / "weights_f32.bin").read_bytes() + (m.parent / "weights_f16.bin").read_bytes() for m in runs]
    assert all(b == blobs[0] for b in blobs)
    names = [[t["name"] for t in json.loads(m.read_text())["tensors"]] for m in runs]
    assert all(n == want for n in names)
