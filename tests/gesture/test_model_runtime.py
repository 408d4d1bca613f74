"""The dilated-convolution recogniser (eq. 5.4-5.8): torch == numpy == streaming == ONNX."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from hypothesis import given, settings
from hypothesis import strategies as st

from gfnn.gesture.evaluate import body_settings
from gfnn.gesture.features import recording_features
from gfnn.gesture.model import GestureNet, GestureNetConfig, class_weights, gesture_loss, probabilities
from gfnn.gesture.runtime import (GestureRecognizer, load_gesture_model, predict_logits, scores)
from gfnn.gesture.train import GestureTrainConfig, sequences, train_gesture
from gfnn.io.modelfile import ModelFileError

from test_body_features import wander  # noqa: E402  (sibling module on sys.path under pytest)


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    d = tmp_path_factory.mktemp("gesture_model")
    recs = [wander(700, s) for s in range(3)]
    net, result, path = train_gesture(recs, [wander(500, 9)], GestureNetConfig(hidden=(12, 10)),
                                      GestureTrainConfig(epochs=4, sequence_frames=250, progress=False,
                                                         val_every_epochs=2, checkpoint_every_epochs=2),
                                      out_dir=d)
    return net, result, path


def test_receptive_field_is_k_to_the_h_plus_1():
    cfg = GestureNetConfig()
    assert cfg.dilations == (1, 4, 16) and cfg.receptive_field == 64  # thesis line 3231
    # which frames each output sees, causality included: test_architectures.py, for every arch


@settings(max_examples=30, deadline=None)
@given(st.lists(st.integers(1, 10_000), min_size=9, max_size=9))
def test_class_weights_eq_5_7(counts):
    n = np.array(counts, float)
    np.testing.assert_allclose(class_weights(n, 0.0), 1.0)
    w1 = class_weights(n, 1.0)
    np.testing.assert_allclose(n * w1, n.sum() / len(n))  # beta = 1: inversely proportional
    w = class_weights(n, 0.7)
    assert np.all(np.diff(w[np.argsort(n)]) <= 1e-12)  # rarer classes weigh more
    assert class_weights(np.array([0, 5, 5.0]), 0.7)[0] == 0


def test_loss_matches_the_equations():
    torch.manual_seed(0)
    logits = torch.randn(2, 7, 9)
    labels = torch.randint(0, 9, (2, 7))
    prog = torch.rand(2, 7)
    mask = torch.ones(2, 7, dtype=torch.bool)
    mask[1, 5:] = False
    w = torch.rand(9) + 0.5
    got = gesture_loss(logits, labels, prog, mask, w, eta_q=50.0)
    y_hat, q_hat = probabilities(logits)
    y = F.one_hot(labels, 9).float()
    ce = -(y * torch.log(y_hat) + (1 - y) * torch.log(1 - y_hat)).sum(-1)  # eq. 5.6, literally
    g = (labels != 8).float()
    lg = ce + g * 50.0 * (prog - q_hat) ** 2
    ww = w[labels] * mask
    assert torch.allclose(got, (ww * lg).sum() / ww.sum(), rtol=1e-5)  # eq. 5.8


def test_no_gesture_wins_only_below_one_half():
    logits = torch.tensor([[-0.1] * 8 + [0.0], [0.1] + [-3.0] * 7 + [0.0]])
    sc, _ = probabilities(logits)
    assert sc.argmax(-1).tolist() == [8, 0]


def test_sequences_cover_every_frame_once():
    f = np.random.default_rng(0).normal(size=(530, 12)).astype(np.float32)
    lab = np.arange(530) % 9
    d = sequences([(f, lab, np.zeros(530))], 200, 63)
    assert d["x"].shape == (3, 263, 12)
    assert d["mask"].sum() == 530
    np.testing.assert_array_equal(d["labels"][d["mask"]], lab)
    np.testing.assert_array_equal(d["x"][1, 63], f[200])  # scored frame 0 of row 1
    np.testing.assert_array_equal(d["x"][0, :63], np.repeat(f[:1], 63, 0))


def test_training_lowers_the_loss_and_writes_a_model(trained):
    net, result, path = trained
    vals = [r["val_loss"] for r in result.history if r.get("val_loss") is not None]
    assert len(vals) >= 2 and vals[-1] < vals[0]
    assert path.exists() and path.with_suffix(".safetensors").exists()
    header = json.loads(path.read_text())
    assert header["format"] == "gfnn-gesture" and header["meta"]["train"]["epochs"] == 4
    assert header["model"]["body"]["rotation"] == "yaw"
    assert (path.parent / "checkpoints").exists()


def test_torch_numpy_streaming_agree(trained):
    net, _, path = trained
    m = load_gesture_model(path)
    rec = wander(300, 11)
    f = recording_features(rec, **body_settings(m))
    lg = predict_logits(m, f)
    with torch.no_grad():
        lt = net(torch.as_tensor(np.concatenate([np.repeat(f[:1], 63, 0), f])[None])).numpy()[0]
    np.testing.assert_allclose(lg, lt, atol=1e-4)
    g = GestureRecognizer(m)
    sc_b, prog_b = scores(lg)
    for t in range(len(rec)):
        p = g.step(rec.positions[t], rec.rotations[t], rec.valid[t])
        np.testing.assert_allclose(p.scores, sc_b[t], atol=1e-6)  # offline features are float32
        assert p.index == sc_b[t].argmax()
        assert p.progress == (pytest.approx(prog_b[t], abs=1e-6) if p.index != 8 else 0.0)


def test_streaming_survives_garbage_input(trained):
    _, _, path = trained
    g = GestureRecognizer(path)
    rec = wander(120, 12)
    first = g.step(np.full((3, 3), np.nan), np.full((3, 4), np.nan))  # nothing tracked yet
    assert first.label == "none" and not first.valid_input
    for t in range(len(rec)):
        pos, rot = rec.positions[t].copy(), rec.rotations[t].copy()
        if t % 7 == 0:
            pos[2] = np.nan
        if t % 11 == 0:
            rot[0] = [0, 0, 0, 0]
        if t % 13 == 0:
            pos[2] = 1e12  # an absurd sample: features are clipped inside the model
        p = g.step(pos, rot, [True, True, t % 5 != 0])
        assert np.isfinite(p.scores).all() and 0 <= p.progress <= 1
    assert g.missing_samples > 0


def test_onnx_equals_numpy(trained, tmp_path):
    ort = pytest.importorskip("onnxruntime")
    from gfnn.gesture.export import export_gesture_onnx

    _, _, path = trained
    m = load_gesture_model(path)
    out = export_gesture_onnx(m, tmp_path / "g.onnx")
    f = recording_features(wander(200, 13), **body_settings(m))
    x = np.concatenate([np.repeat(f[:1], 63, 0), f])[None].astype(np.float32)
    y = ort.InferenceSession(str(out)).run(None, {"x": x})[0][0]
    sc, prog = scores(predict_logits(m, f))
    np.testing.assert_allclose(y[:, :9], sc, atol=1e-5)
    np.testing.assert_allclose(y[:, 9], prog, atol=1e-5)


def test_model_file_errors_name_the_field(trained, tmp_path):
    _, _, path = trained
    import shutil

    d = tmp_path / "copy"
    shutil.copytree(path.parent, d, ignore=shutil.ignore_patterns("checkpoints"))
    p = d / "model.json"
    st_path = d / "model.safetensors"
    data = bytearray(st_path.read_bytes())
    data[-1] ^= 1
    st_path.write_bytes(bytes(data))
    with pytest.raises(ModelFileError, match="sha256"):
        load_gesture_model(p)
    h = json.loads(p.read_text())
    h["model"]["kernel"] = "four"
    p.write_text(json.dumps(h))
    with pytest.raises(ModelFileError, match="model.kernel"):
        load_gesture_model(p, verify=False)
    with pytest.raises(ModelFileError, match="no such model file"):
        load_gesture_model(tmp_path / "nothing")


def test_unreadable_header_is_a_model_file_error(tmp_path):
    """A header that is not UTF-8 (or not JSON) raises ModelFileError naming the file."""
    (tmp_path / "m.json").write_bytes(b'{"format": "gfnn-gesture\xff"}')
    with pytest.raises(ModelFileError, match=r"m\.json: not a readable JSON header"):
        load_gesture_model(tmp_path / "m.json")
    (tmp_path / "m.json").write_text('{"format": ')
    with pytest.raises(ModelFileError, match=r"m\.json: not a readable JSON header"):
        load_gesture_model(tmp_path / "m")


def test_runtime_imports_no_torch():
    code = "import sys, gfnn.gesture.runtime, gfnn.gesture.evaluate; print(any(m == 'torch' for m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_event_stats_match_strikes_to_behaviour_events():
    from gfnn.gesture.evaluate import event_stats, summarise_events
    from gfnn.gesture.recording import NONE

    rec = wander(120, 14, gestures=False)
    rec.labels[10:41] = 0  # one "up" strike, frames 10-40
    rec.progress[10:41] = np.linspace(0, 1, 31)
    pred = np.full(120, NONE)
    prog = np.zeros(120)
    pred[12:41] = 0
    prog[12:41] = np.linspace(0, 1, 29)  # reaches 0.5 at frame 26
    pred[80:84] = 3  # a flicker in No-gesture time, late progress: a phantom "attacked"
    prog[80:84] = 0.7
    labels = ("up", "up_right", "right", "down_right", "down", "down_left", "left", "up_left", "none")
    s = event_stats(rec, pred, prog, labels)
    assert s["strikes"] == 1 and s["detected"] == 1 and s["early_correct"] == 1
    assert s["latency_frames"] == [26 - 10]
    assert s["spurious"] == 1 and s["spurious_attacking"] == 0 and s["wrong_direction"] == 0
    pred[12:41] = 4  # the wrong direction
    s = event_stats(rec, pred, prog, labels)
    assert s["detected"] == 0 and s["wrong_direction"] == 1
    summ = summarise_events([s], 90.0)
    assert summ["detected_fraction"] == 0 and summ["wrong_direction_fraction"] == 1


def test_streaming_equals_batch_when_the_take_starts_untracked(trained):
    from gfnn.gesture.runtime import predict_recording, start_frame
    from gfnn.gesture.recording import Recording

    _, _, path = trained
    m = load_gesture_model(path)
    rec = wander(200, 15)
    pos, rot = rec.positions.copy(), rec.rotations.copy()
    pos[:3, 0] = np.nan  # head missing first
    pos[:7, 2] = np.nan  # the hand longer
    pos[50:55, 2] = np.nan  # and a gap later
    gap = Recording(pos, rot, rec.labels, rec.progress)
    assert start_frame(gap) == 7
    sc_b, prog_b = scores(predict_recording(m, gap, **body_settings(m)))
    g = GestureRecognizer(m)
    for t in range(len(gap)):
        p = g.step(gap.positions[t], gap.rotations[t], gap.valid[t])
        np.testing.assert_allclose(p.scores, sc_b[t], atol=1e-6)
    assert sc_b[:7].argmax(-1).tolist() == [8] * 7


def test_model_file_rejects_bad_fields(trained, tmp_path):
    import shutil

    _, _, path = trained
    d = tmp_path / "m"
    shutil.copytree(path.parent, d, ignore=shutil.ignore_patterns("checkpoints"))
    p = d / "model.json"
    good = json.loads(p.read_text())
    for field, value, match in (("labels", ["a", "b"], "model.labels"), ("hidden", [8, "x"], "model.hidden"),
                                ("clip", -1, "model.clip"), ("clip", 1e300, "model.clip"), ("kernel", 1, "model.kernel"),
                                # dropout was never read at load and crashed the export later (or cast True to 1.0)
                                ("dropout", True, "model.dropout"), ("dropout", "x", "model.dropout"),
                                ("dropout", 1.0, "model.dropout"), ("dropout", None, "model.dropout")):
        h = json.loads(json.dumps(good))
        h["model"][field] = value
        p.write_text(json.dumps(h))
        with pytest.raises(ModelFileError, match=match):
            load_gesture_model(p, verify=False)
    for key, value, match in (("fps", 0, "model.body.fps"), ("fps", True, "model.body.fps"),
                              ("q_ref", [float("nan")] * 4, "model.body.q_ref"), ("q_ref", [0, 0, 0, 2], "model.body.q_ref"),
                              ("tua", 0.1, r"model\.body\.tua': unknown key")):   # a misspelt key fell back to a default
        h = json.loads(json.dumps(good))
        h["model"]["body"][key] = value
        p.write_text(json.dumps(h))
        with pytest.raises(ModelFileError, match=match):       # a NaN q_ref made every score NaN
            load_gesture_model(p, verify=False)
    for top, value, match in (("tensors", [1], "field 'tensors': must be an object"), ("format_version", True,
                                                                                       "format_version")):
        h = json.loads(json.dumps(good))
        h[top] = value
        p.write_text(json.dumps(h))
        with pytest.raises(ModelFileError, match=match):
            load_gesture_model(p, verify=False)
    p.write_text(json.dumps(good))
    load_gesture_model(p, verify=False)   # the untouched header still loads
    st_path = d / "model.safetensors"
    from safetensors.numpy import load_file, save_file

    t = load_file(str(st_path))
    t["input.std"][3] = 1e-38   # positive, yet (x - mean) / std overflows to Inf
    save_file(t, str(st_path))
    with pytest.raises(ModelFileError, match=r"input\.std.*must be >= 1e-12"):
        load_gesture_model(p, verify=False)


def test_raw_export_reference_reader(trained, tmp_path):
    from raw_reader import check_raw_export

    check_raw_export(trained[2], tmp_path, wander(150, 21))


def test_cli_export_bin(trained, tmp_path):
    from typer.testing import CliRunner

    from gfnn.cli import app

    _, _, path = trained
    runner = CliRunner()
    res = runner.invoke(app, ["gesture", "export-bin", str(path.parent), "--out", str(tmp_path / "raw")])
    assert res.exit_code == 0, res.output
    assert "last 64 feature frames" in res.output and (tmp_path / "raw" / "manifest.json").is_file()
    (tmp_path / "file").write_text("x")
    res = runner.invoke(app, ["gesture", "export-bin", str(path), "--out", str(tmp_path / "file")])
    assert res.exit_code == 2 and "a file; give the folder" in res.output
    res = runner.invoke(app, ["model", "export-bin", str(path), "--out", str(tmp_path / "m")])
    assert res.exit_code == 2 and "gfnn gesture export-bin" in res.output


def test_raw_export_refuses_a_damaged_model(trained, tmp_path):
    import shutil

    from gfnn.gesture.export import export_gesture_bin

    _, _, path = trained
    d = tmp_path / "copy"
    shutil.copytree(path.parent, d, ignore=shutil.ignore_patterns("checkpoints"))
    s = d / "model.safetensors"
    data = bytearray(s.read_bytes())
    data[-1] ^= 1
    s.write_bytes(bytes(data))
    with pytest.raises(ModelFileError, match="sha256"):
        export_gesture_bin(d / "model.json", tmp_path / "out")
    assert not (tmp_path / "out" / "manifest.json").exists()
