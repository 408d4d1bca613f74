"""Model files: round trip, float16 storage, and clear errors on corrupt/truncated/mismatched files."""

import hashlib
import json
import os

import numpy as np
import pytest
import torch
from safetensors.numpy import load_file, save_file

from gfnn import GFNN
from gfnn.io import ModelFileError, load_model, model_paths, read_model_file, save_model
from gfnn.io.examples import KINDS, example_predictor


def _io(pred, n=5, seed=0):
    x = torch.from_numpy(pred.example_inputs[:n])
    g = torch.from_numpy(np.random.default_rng(seed).random((n, 2), dtype=np.float32)) if pred.needs_gamma else None
    return x, g


@pytest.mark.parametrize("kind", KINDS)
def test_roundtrip_every_kind(tmp_path, kind):
    pred = example_predictor(kind)
    path = save_model(tmp_path / "m", pred, meta={"note": "hello"})
    assert path == tmp_path / "m.json" and (tmp_path / "m.safetensors").exists()
    assert not [p for p in os.listdir(tmp_path) if p.endswith(".tmp")]
    q = load_model(tmp_path / "m.safetensors")  # any of the two names works
    x, g = _io(pred)
    with torch.no_grad():
        assert torch.equal(pred(x, g), q(x, g))
    assert q.model.config() == pred.model.config()
    assert q.gamma_spec() == pred.gamma_spec()
    assert q.input_layout == pred.input_layout and q.output_layout == pred.output_layout
    assert q.input_norm.pooled == pred.input_norm.pooled
    assert torch.equal(q.input_norm.constant, pred.input_norm.constant)
    assert q.meta["note"] == "hello" and q.meta["example"] == kind
    h = json.loads(path.read_text())
    assert h["tensors"]["sha256"] == hashlib.sha256((tmp_path / "m.safetensors").read_bytes()).hexdigest()


def test_bare_model_with_pieces_and_float16(tmp_path):
    torch.manual_seed(0)
    m = GFNN(5, 3, (8,), (4,), True)
    save_model(tmp_path / "a", m, gamma={"name": "sigmoid", "params": {"columns": [2]}},
               input_layout=[("a", 2), ("b", 3)], weights_dtype="float16")
    h, arrays = read_model_file(tmp_path / "a.json")
    assert arrays["model.layers.0.weight"].dtype == np.float16
    assert arrays["model.layers.0.bias"].dtype == np.float32
    q = load_model(tmp_path / "a")
    assert q.model.layers[0].weight.dtype == torch.float32
    err = (q.model.layers[0].weight - m.layers[0].weight).abs().max().item()
    assert 0 < err <= 2**-11 * m.layers[0].weight.abs().max().item()
    assert q.input_layout.block_names == ["a", "b"]


def test_predictor_and_pieces_conflict(tmp_path):
    with pytest.raises(ValueError, match="carries its own"):
        save_model(tmp_path / "x", example_predictor("mlp"), gamma={"name": "external", "params": {"dims": 1}})


@pytest.fixture()
def saved(tmp_path):
    save_model(tmp_path / "m", example_predictor("cubic"))
    return model_paths(tmp_path / "m")


def _edit_header(jpath, fn):
    h = json.loads(jpath.read_text())
    fn(h)
    jpath.write_text(json.dumps(h))


def test_truncated_tensor_file(saved):
    jpath, spath = saved
    data = spath.read_bytes()
    spath.write_bytes(data[: len(data) // 2])
    with pytest.raises(ModelFileError, match=r"m\.safetensors.*tensors\.bytes.*truncated"):
        load_model(jpath)
    with pytest.raises(ModelFileError, match="not a readable safetensors"):
        read_model_file(jpath, verify=False)


def test_corrupt_tensor_bytes(saved):
    jpath, spath = saved
    data = bytearray(spath.read_bytes())
    data[-3] ^= 0xFF
    spath.write_bytes(bytes(data))
    with pytest.raises(ModelFileError, match="sha256"):
        load_model(jpath)


def test_truncated_and_garbage_header(saved):
    jpath, _ = saved
    text = jpath.read_text()
    jpath.write_text(text[: len(text) // 3])
    with pytest.raises(ModelFileError, match=r"m\.json.*invalid JSON"):
        load_model(jpath)
    jpath.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(ModelFileError, match="UTF-8|invalid JSON"):
        load_model(jpath)


@pytest.mark.parametrize(
    "edit, field",
    [
        (lambda h: h.update(format="other"), "format"),
        (lambda h: h.update(format_version=99), "format_version"),
        (lambda h: h["model"].pop("hidden"), "model.hidden"),
        (lambda h: h["model"].update(grid_sizes=[3, "4"]), "model.grid_sizes"),
        (lambda h: h["model"].update(mode="quadratic"), "model.mode"),
        (lambda h: h.update(weights_dtype="int8"), "weights_dtype"),
        (lambda h: h["grid"].update(sizes=[4, 4]), "grid"),
        (lambda h: h.update(gamma=None), "gamma"),
        (lambda h: h["layout"]["input"]["blocks"].pop(), "layout.input"),
        (lambda h: h["model"].update(dropout=2.0), "model.dropout"),            # passed the numpy runtime
        (lambda h: h["model"].update(dropout="x"), "model.dropout"),
        (lambda h: h["gamma"].update(name="nope", module="gfnn.nope"), "gamma"),   # was ModuleNotFoundError
    ],
)
def test_header_field_errors_name_the_field(saved, edit, field):
    jpath, _ = saved
    _edit_header(jpath, edit)
    with pytest.raises(ModelFileError) as ei:
        load_model(jpath)
    assert ei.value.field == field and "m.json" in str(ei.value)


@pytest.mark.parametrize(
    "edit, field",
    [
        (lambda h: h["model"].update(activation="wiggle"), "model.activation"),
        (lambda h: h["gamma"].update(params={"columns": [100, 1]}), "gamma"),
        (lambda h: h["gamma"].update(name="nosuch"), "gamma"),
        (lambda h: h["normalization"]["input"].update(constant=[10**6]), "normalization.input.constant"),
        (lambda h: h["normalization"]["input"].update(constant="abc"), "normalization.input.constant"),
        (lambda h: h["normalization"]["input"].update(pooled=[["x", 5]]), "normalization.input.pooled"),
        (lambda h: h.update(meta=[1]), "meta"),
        (lambda h: h["tensors"].update(file=""), "tensors.file"),
    ],
)
def test_header_errors_are_found_by_both_loaders(saved, edit, field):
    """Fields that the torch loader used to trip over later (raw TypeError), or that the numpy
    runtime accepted and then failed on (or ignored) at predict time, are rejected on load by
    both, naming the header and the field."""
    from gfnn.runtime import load_runtime

    jpath, _ = saved
    _edit_header(jpath, edit)
    for loader in (load_model, load_runtime):
        with pytest.raises(ModelFileError) as ei:
            loader(jpath)
        assert ei.value.field == field and "m.json" in str(ei.value), (loader, str(ei.value))


def test_directories_in_place_of_files(saved):
    jpath, spath = saved
    spath.unlink()
    spath.mkdir()
    with pytest.raises(ModelFileError, match=r"m\.safetensors: tensor file named by m\.json is not a file"):
        load_model(jpath)
    jpath.unlink()
    jpath.mkdir()
    with pytest.raises(ModelFileError, match=r"m\.json: a folder without model\.json"):
        load_model(jpath)


def test_mismatched_architecture_and_tensor_files(saved, tmp_path):
    jpath, spath = saved
    # a header whose architecture disagrees with the tensors (hash still matches)
    _edit_header(jpath, lambda h: h["model"].update(hidden=[16, 17]))
    with pytest.raises(ModelFileError, match=r"model\.layers\.1\.weight.*shape"):
        load_model(jpath)
    # tensors of another save: the sha256 no longer matches
    save_model(tmp_path / "other", example_predictor("cubic", seed=1))
    jpath2, spath2 = model_paths(tmp_path / "other")
    spath2.write_bytes(spath.read_bytes())
    with pytest.raises(ModelFileError, match="sha256"):
        load_model(jpath2)


def test_wrong_dtype_missing_and_extra_tensors(saved):
    jpath, spath = saved

    def rewrite(arrays):
        save_file(arrays, str(spath))
        data = spath.read_bytes()
        _edit_header(jpath, lambda h: h["tensors"].update(sha256=hashlib.sha256(data).hexdigest(), bytes=len(data)))

    arrays = load_file(str(spath))
    a = dict(arrays)
    a["input_norm.mean"] = a["input_norm.mean"].astype(np.float64)
    rewrite(a)
    with pytest.raises(ModelFileError, match=r"input_norm\.mean.*dtype float64"):
        load_model(jpath)
    a = dict(arrays)
    del a["model.layers.2.bias"]
    rewrite(a)
    with pytest.raises(ModelFileError, match=r"model\.layers\.2\.bias.*missing"):
        load_model(jpath)
    a = dict(arrays)
    a["evil"] = np.zeros(3, np.float32)
    rewrite(a)
    with pytest.raises(ModelFileError, match="evil.*unexpected"):
        load_model(jpath)
    a = dict(arrays)
    a["output_norm.std"] = np.full_like(a["output_norm.std"], np.nan)
    rewrite(a)
    with pytest.raises(ModelFileError, match="NaN"):
        load_model(jpath)
    # a positive but tiny std (the fuzzer's 1e-38) would turn every normalised input into Inf
    for name, value in (("input_norm.std", 1e-38), ("output_norm.std", 0.0), ("input_norm.std", -1.0)):
        a = dict(arrays)
        a[name] = a[name].copy()
        a[name][1] = value
        rewrite(a)
        with pytest.raises(ModelFileError, match=rf"{name.replace('.', '[.]')}.*column 1 is"):
            load_model(jpath)
    a = dict(arrays)
    a["input_norm.std"] = np.full_like(a["input_norm.std"], 1e-12)   # the floor itself is accepted
    rewrite(a)
    load_model(jpath)


def test_missing_files(tmp_path, saved):
    with pytest.raises(ModelFileError, match=r"absent\.json: no such model file"):
        load_model(tmp_path / "absent")
    run = tmp_path / "run"                            # a run folder: its model.json
    run.mkdir()
    with pytest.raises(ModelFileError, match=r"run: a folder without model\.json"):
        load_model(run)
    jpath, _ = saved
    (run / "model.json").write_bytes(jpath.read_bytes())       # (its header names m.safetensors)
    (run / "m.safetensors").write_bytes(jpath.with_suffix(".safetensors").read_bytes())
    assert load_model(run).in_features == load_model(jpath).in_features
    (tmp_path / "m.onnx").write_bytes(b"\x08\x07")   # an export handed back: said so, not "m.onnx.json not found"
    with pytest.raises(ModelFileError, match=r"m\.onnx: not a gfnn model file \(a \.onnx file\)"):
        load_model(tmp_path / "m.onnx")
    jpath, spath = saved
    spath.unlink()
    with pytest.raises(ModelFileError, match="tensor file"):
        load_model(jpath)


def test_no_pickle_in_io_sources():
    import gfnn.io
    import gfnn.runtime

    for pkg in (gfnn.io, gfnn.runtime):
        d = os.path.dirname(pkg.__file__)
        for f in os.listdir(d):
            if f.endswith(".py"):
                src = open(os.path.join(d, f)).read()
                assert "import pickle" not in src and "torch.load" not in src and "allow_pickle=True" not in src
