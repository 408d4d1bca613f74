"""The window MLP and single-frame MLP the thesis argues against (lines 3157-3177), built as the
same convolution stack with other taps: geometry, causality, sizes, and torch == numpy ==
streaming == ONNX for each, and old model files still loading as the dilated stack."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from gfnn.gesture.arch import ARCHITECTURES, layer_geometry, receptive_field
from gfnn.gesture.evaluate import body_settings
from gfnn.gesture.features import recording_features
from gfnn.gesture.model import GestureNet, GestureNetConfig
from gfnn.gesture.runtime import GestureRecognizer, load_gesture_model, predict_logits, scores
from gfnn.gesture.train import GestureTrainConfig, train_gesture
from gfnn.io.modelfile import ModelFileError

from test_body_features import wander  # noqa: E402  (sibling module on sys.path under pytest)


def test_geometry_of_the_three_designs():
    assert layer_geometry("dilated", 4, 3) == ((4, 4, 4), (1, 4, 16))
    assert layer_geometry("window", 4, 3) == ((64, 1, 1), (1, 1, 1))
    assert layer_geometry("frame", 4, 3) == ((1, 1, 1), (1, 1, 1))
    for arch, rf in (("dilated", 64), ("window", 64), ("frame", 1)):
        assert GestureNetConfig(arch=arch).receptive_field == rf
    with pytest.raises(ValueError, match="window"):
        GestureNetConfig(arch="lstm")


@settings(max_examples=40, deadline=None)
@given(st.sampled_from(ARCHITECTURES), st.integers(2, 5), st.integers(1, 4))
def test_receptive_field_of_any_stack(arch, k, layers):
    taps, dil = layer_geometry(arch, k, layers)
    assert len(taps) == len(dil) == layers
    want = 1 if arch == "frame" else k ** layers
    assert receptive_field(taps, dil) == want


def test_sizes_match_the_protocol_amendment():
    # docs/results/gesture_protocol.md, amendment of 2026-12-21 06:04
    counts = {a: GestureNetConfig(arch=a).parameters_count() for a in ARCHITECTURES}
    assert counts == {"dilated": 48_609, "window": 87_909, "frame": 12_309}
    for a in ARCHITECTURES:
        net = GestureNet(GestureNetConfig(arch=a))
        assert sum(p.numel() for p in net.parameters()) == counts[a]


def test_window_is_a_dense_mlp_over_the_last_64_frames_and_frame_sees_one():
    torch.manual_seed(0)
    for arch in ("window", "frame"):
        net = GestureNet(GestureNetConfig(hidden=(7, 5), arch=arch, dropout=0.0)).eval()
        r = net.cfg.receptive_field
        x = torch.randn(2, r - 1 + 9, 12)
        with torch.no_grad():
            y = net(x)
            h = torch.clamp((x - net.mean) / net.std, -net.cfg.clip, net.cfg.clip)
            for t in range(9):
                v = h[:, t: t + r].reshape(2, -1)                   # frames t .. t + r - 1, oldest first
                v = torch.tanh(v @ net.weights[0].reshape(-1, 7) + net.biases[0])
                v = torch.tanh(v @ net.weights[1][0] + net.biases[1])
                v = v @ net.weights[2][0] + net.biases[2]
                torch.testing.assert_close(y[:, t], v, rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("arch", ARCHITECTURES)
def test_each_output_sees_exactly_its_receptive_field(arch):
    cfg = GestureNetConfig(hidden=(16, 12), arch=arch)
    r = cfg.receptive_field
    net = GestureNet(cfg).eval()
    x = torch.randn(1, r - 1 + 30, 12)
    with torch.no_grad():
        y = net(x)
        assert y.shape == (1, 30, 9)
        x2 = x.clone()
        x2[0, 0] += 5.0                     # the oldest frame of output 0's window
        assert not torch.allclose(net(x2)[0, 0], y[0, 0])
        assert torch.allclose(net(x2)[0, 1:], y[0, 1:])
        x3 = x.clone()
        x3[0, r - 1 + 10] += 5.0            # the current frame of output 10: the past does not see it
        assert torch.allclose(net(x3)[0, :10], y[0, :10])
        assert not torch.allclose(net(x3)[0, 10], y[0, 10])


@pytest.fixture(scope="module", params=["window", "frame"])
def trained(request, tmp_path_factory):
    d = tmp_path_factory.mktemp(f"gesture_{request.param}")
    recs = [wander(600, s) for s in range(3)]
    net, result, path = train_gesture(recs, [wander(400, 9)], GestureNetConfig(hidden=(12, 10), arch=request.param),
                                      GestureTrainConfig(epochs=3, sequence_frames=250, progress=False,
                                                         val_every_epochs=1, checkpoint_every_epochs=3),
                                      out_dir=d)
    return request.param, net, result, path


def test_file_torch_numpy_streaming_agree(trained):
    arch, net, result, path = trained
    vals = [r["val_loss"] for r in result.history if r.get("val_loss") is not None]
    assert len(vals) >= 2 and vals[-1] < vals[0]
    m = load_gesture_model(path)
    assert m.arch == arch and json.loads(path.read_text())["model"]["arch"] == arch
    assert m.parameters == sum(p.numel() for p in net.parameters())
    r = m.receptive_field
    rec = wander(220, 11)
    f = recording_features(rec, **body_settings(m))
    lg = predict_logits(m, f)
    with torch.no_grad():
        lt = net(torch.as_tensor(np.concatenate([np.repeat(f[:1], r - 1, 0), f])[None])).numpy()[0]
    np.testing.assert_allclose(lg, lt, atol=1e-4)
    g = GestureRecognizer(m)
    sc_b, _ = scores(lg)
    for t in range(len(rec)):
        p = g.step(rec.positions[t], rec.rotations[t], rec.valid[t])
        np.testing.assert_allclose(p.scores, sc_b[t], atol=1e-6)


def test_onnx_equals_numpy(trained, tmp_path):
    ort = pytest.importorskip("onnxruntime")
    from gfnn.gesture.export import export_gesture_onnx

    _, _, _, path = trained
    m = load_gesture_model(path)
    out = export_gesture_onnx(m, tmp_path / "g.onnx")
    f = recording_features(wander(150, 13), **body_settings(m))
    x = np.concatenate([np.repeat(f[:1], m.receptive_field - 1, 0), f])[None].astype(np.float32)
    y = ort.InferenceSession(str(out)).run(None, {"x": x})[0][0]
    sc, prog = scores(predict_logits(m, f))
    np.testing.assert_allclose(y[:, :9], sc, atol=1e-5)
    np.testing.assert_allclose(y[:, 9], prog, atol=1e-5)


def test_raw_export_reference_reader(trained, tmp_path):
    from raw_reader import check_raw_export

    check_raw_export(trained[3], tmp_path, wander(150, 21))


def test_arch_in_the_file_is_checked_and_old_files_are_dilated(trained, tmp_path):
    arch, _, _, path = trained
    d = tmp_path / "m"
    shutil.copytree(path.parent, d, ignore=shutil.ignore_patterns("checkpoints"))
    p = d / "model.json"
    good = json.loads(p.read_text())
    h = json.loads(json.dumps(good))
    h["model"]["arch"] = "lstm"
    p.write_text(json.dumps(h))
    with pytest.raises(ModelFileError, match="model.arch"):
        load_gesture_model(p, verify=False)
    # without the key the file is read as the dilated stack: these tensors then have the wrong taps
    h = json.loads(json.dumps(good))
    del h["model"]["arch"]
    p.write_text(json.dumps(h))
    with pytest.raises(ModelFileError, match="layer0.weight"):
        load_gesture_model(p, verify=False)


def test_a_file_written_before_arch_existed_is_the_dilated_stack():
    from pathlib import Path

    import gfnn.interaction

    shipped = Path(gfnn.interaction.__file__).parent / "models" / "gesture.json"
    g = load_gesture_model(shipped)       # the shipped recogniser (no "arch" in its header)
    assert "arch" not in g.config
    assert g.arch == "dilated" and g.taps == [4, 4, 4] and g.dilations == [1, 4, 16] and g.receptive_field == 64
    assert g.parameters == 48_609 and g.multiply_adds == 48_400
