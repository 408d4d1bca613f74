"""A reader of the recogniser's raw ``.bin`` export (``gfnn-gesture-raw``) that knows only the
manifest and docs/gesture.md ("Raw export"): what an engine would write. Used by the tests of
each architecture against the numpy runtime."""

from __future__ import annotations

import hashlib
import json

import numpy as np


def _tensor(folder, t, half=False):
    spec = t["float16"] if half else t
    raw = (folder / spec["file"]).read_bytes()[spec["offset"]: spec["offset"] + spec["nbytes"]]
    return np.frombuffer(raw, dtype="<f2" if half else "<f4").reshape(t["shape"]).astype(np.float32)


def reference_scores(folder, window: np.ndarray, half: bool = False) -> np.ndarray:
    """Scores and progress of the last frame of ``window (R, 12)``, by the documented recipe:
    normalise and clip, then per layer ``h'[t] = b + sum_j h[t - (taps - 1 - j) d] @ W[j]``
    over the window (valid convolution), tanh on all but the last, then the heads."""
    man = json.loads((folder / "manifest.json").read_text())
    assert man["format"] == "gfnn-gesture-raw" and man["byte_order"] == "little"
    for f, v in man["files"].items():
        assert hashlib.sha256((folder / f).read_bytes()).hexdigest() == v["sha256"]
    ts = {t["name"]: t for t in man["tensors"]}
    inp = man["input"]
    mean, std = _tensor(folder, ts["input.mean"]), _tensor(folder, ts["input.std"])
    np.testing.assert_allclose(mean, inp["mean"], rtol=1e-6)
    h = np.clip((window.astype(np.float32) - mean) / std, -inp["clip"], inp["clip"])
    assert len(h) == man["receptive_field"]
    for layer in man["layers"]:
        w = _tensor(folder, ts[layer["weight"]], half and "float16" in ts[layer["weight"]])
        b = _tensor(folder, ts[layer["bias"]])
        k, d = layer["taps"], layer["dilation"]
        assert w.shape == (k, layer["in"], layer["out"])
        n = len(h) - (k - 1) * d
        h = b + sum(h[j * d: j * d + n] @ w[j] for j in range(k))
        if layer["activation"] == "tanh":
            h = np.tanh(h)
        else:
            assert layer["activation"] == "none"
    last = h[-1]
    c = 1.0 / (1.0 + np.exp(-last[:-1]))
    return np.concatenate([c, [1.0 - c.max()], [1.0 / (1.0 + np.exp(-last[-1]))]])


def check_raw_export(path, tmp_path, take) -> None:
    """Export the recogniser at ``path`` twice (float16 copies once): the float32 bytes repeat,
    the manifest describes the model, and :func:`reference_scores` equals the numpy runtime on
    the features of ``take`` (a Recording) at three frames (float16: to 5e-2)."""
    from gfnn.gesture.evaluate import body_settings
    from gfnn.gesture.export import export_gesture_bin
    from gfnn.gesture.features import recording_features
    from gfnn.gesture.runtime import load_gesture_model, predict_logits, scores

    m = load_gesture_model(path)
    a = export_gesture_bin(path, tmp_path / "a", float16=True).parent
    b = export_gesture_bin(m, tmp_path / "b").parent
    assert (a / "weights_f32.bin").read_bytes() == (b / "weights_f32.bin").read_bytes()
    assert not (b / "weights_f16.bin").exists()
    man = json.loads((a / "manifest.json").read_text())
    assert [t["name"] for t in man["tensors"]][:2] == ["layer0.weight", "layer0.bias"]
    assert man["outputs"]["scores"] == [*m.labels, "progress"]
    assert [la["dilation"] for la in man["layers"]] == m.dilations
    assert [la["taps"] for la in man["layers"]] == m.taps
    assert man["receptive_field"] == m.receptive_field
    assert all(t["offset"] % man["alignment"] == 0 for t in man["tensors"])

    f = recording_features(take, **body_settings(m))
    sc, prog = scores(predict_logits(m, f))
    r = m.receptive_field
    x = np.concatenate([np.repeat(f[:1], r - 1, 0), f])
    for t in (0, 40, len(f) - 1):
        want = np.concatenate([sc[t], [prog[t]]])
        np.testing.assert_allclose(reference_scores(a, x[t: t + r]), want, atol=2e-5)
        np.testing.assert_allclose(reference_scores(a, x[t: t + r], half=True), want, atol=5e-2)
