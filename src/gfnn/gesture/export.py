"""Engine export of a gesture recogniser: ONNX with normalisation and output heads inside.

The graph takes a window of raw features ``x (batch, frames, 12)`` (the :data:`LAYOUT`
columns, computed by the engine as in :mod:`gfnn.gesture.features`) and returns
``y (batch, frames - R + 1, S + 2)``: the S strike scores, the No-gesture score
``1 - max``, and progress, for every frame with a full receptive field ``R`` (64; 1 for the
single-frame MLP, ``gfnn.gesture.receptive_field`` in the metadata). An engine
keeps the last R feature frames and reads the last row; the numpy runtime's
:class:`~gfnn.gesture.runtime.GestureRecognizer` is the reference (tested equal).
Ops: Conv (dilated), Tanh, Sigmoid, ReduceMax, Sub, Div, Clip, Concat, Transpose.

:func:`export_gesture_bin` writes the same weights as raw little-endian ``.bin`` tensors and a
``manifest.json`` (format ``gfnn-gesture-raw``; the packing of :mod:`gfnn.io.raw_export`) for
engines that run the convolution stack by hand: per layer its taps, dilation, sizes and
activation, the normalisation and clip, the receptive field and the output heads
(docs/gesture.md, "Raw export"; ``tests/gesture/raw_reader.py`` is a reader written from it).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from gfnn.gesture.runtime import GestureModel, load_gesture_model


def to_torch(model: GestureModel):
    """A :class:`~gfnn.gesture.model.GestureNet` (eval mode) holding ``model``'s weights."""
    import torch

    from gfnn.gesture.model import GestureNet, GestureNetConfig

    c = model.config
    net = GestureNet(GestureNetConfig(in_features=c["in_features"], hidden=tuple(c["hidden"]), kernel=c["kernel"],
                                      dropout=float(c.get("dropout", 0.0)), clip=float(c["clip"]),
                                      labels=tuple(c["labels"]), arch=model.arch))
    with torch.no_grad():
        for p, w in zip(net.weights, model.weights):
            p.copy_(torch.as_tensor(w, dtype=torch.float32))
        for p, b in zip(net.biases, model.biases):
            p.copy_(torch.as_tensor(b, dtype=torch.float32))
        net.mean.copy_(torch.as_tensor(model.mean, dtype=torch.float32))
        net.std.copy_(torch.as_tensor(model.std, dtype=torch.float32))
    return net.eval()


RAW_FORMAT = "gfnn-gesture-raw"
RAW_VERSION = 1


def export_gesture_bin(model: GestureModel | str | os.PathLike, out_dir: str | os.PathLike,
                       float16: bool = False) -> Path:
    """Write ``weights_f32.bin`` (``layer{i}.weight (taps, D_in, D_out)``, ``layer{i}.bias``, then
    ``input.mean``, ``input.std``; ``float16``: the layer weights again in ``weights_f16.bin``) and
    ``manifest.json`` into ``out_dir``; returns the manifest path."""
    from gfnn.gesture.features import LAYOUT
    from gfnn.io.raw_export import write_raw

    if not isinstance(model, GestureModel):
        model = load_gesture_model(model)
    n = len(model.weights)
    arrays = [a for i in range(n) for a in ((f"layer{i}.weight", model.weights[i]), (f"layer{i}.bias", model.biases[i]))]
    arrays += [("input.mean", model.mean), ("input.std", model.std)]
    layers = [{"weight": f"layer{i}.weight", "bias": f"layer{i}.bias", "taps": int(w.shape[0]), "dilation": int(d),
               "in": int(w.shape[1]), "out": int(w.shape[2]), "activation": "tanh" if i < n - 1 else "none"}
              for i, (w, d) in enumerate(zip(model.weights, model.dilations))]
    strikes = list(model.labels[:-1])
    manifest = {
        "format": RAW_FORMAT,
        "format_version": RAW_VERSION,
        "order": "C (row-major); layer weights W[j][i][o] (tap j, input i, output o), biases b[o]",
        "model": model.config,
        "receptive_field": model.receptive_field,
        "input": {"features": model.config["in_features"], "clip": float(model.config["clip"]),
                  "mean": model.mean.astype(float).tolist(), "std": model.std.astype(float).tolist(),
                  "normalise": "xn = clip((x - mean) / std, -clip, clip)"},
        "layers": layers,
        "outputs": {"logits": [*strikes, "progress"], "scores": [*model.labels, "progress"],
                    "heads": "c = sigmoid(logits[:S]); scores = (c, 1 - max(c)); progress = sigmoid(logits[S])"},
        "layout": json.loads(LAYOUT.to_json()),
        "meta": model.meta,
    }
    return write_raw(out_dir, arrays, manifest, tuple(name for name, _ in arrays if name.endswith(".weight") and float16))


def export_gesture_onnx(model: GestureModel | str | os.PathLike, path: str | os.PathLike, opset: int = 15) -> Path:
    """Write the recogniser as ONNX (dynamic batch and frames) to ``path``."""
    import torch

    from gfnn.gesture.model import probabilities
    from gfnn.io.onnx_export import trace_onnx, write_onnx

    if not isinstance(model, GestureModel):
        model = load_gesture_model(model)
    if not 11 <= int(opset) <= 20:
        raise ValueError(f"opset must be in 11..20, got {opset}")
    net = to_torch(model)

    class Head(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.net = net

        def forward(self, x):
            sc, prog = probabilities(self.net(x))
            return torch.cat([sc, prog.unsqueeze(-1)], -1)

    r = model.receptive_field
    x = torch.as_tensor(np.zeros((1, r + 2, model.config["in_features"]), np.float32))
    m = trace_onnx(Head().eval(), (x,), ["x"], ["y"], {"x": {0: "batch", 1: "frames"}, "y": {0: "batch", 1: "out_frames"}},
                   opset, Path(path).parent)
    return write_onnx(m, path, {"gfnn.gesture.model": json.dumps(model.config),
                                "gfnn.gesture.receptive_field": str(r),
                                "gfnn.gesture.outputs": json.dumps([*model.labels, "progress"])})
