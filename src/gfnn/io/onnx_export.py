"""ONNX export of a :class:`~gfnn.nn.predictor.Predictor`: normalisation, gamma function,
expert weights (eq. 3.6 / 3.1) and the blended network (eq. 3.7) all inside one graph.

Graph interface: input ``x`` (batch, in_features) float32 raw features (plus ``gamma``
(batch, K) when the gamma function is "external"); output ``y`` (batch, out_features)
raw; the batch axis is dynamic. Default opset 15 (Unity Sentis loads opsets <= 15).

Exporter choice (torch 2.13): ``torch.onnx.export(..., dynamo=False)``, the TorchScript
tracing exporter, still exists (deprecated, with a warning) and exports this model at any
opset 11-20 directly. The default dynamo exporter implements opset >= 18 only (lower
opsets go through a version converter that may fail) and ``torch.export`` rejects the
data-dependent finiteness check of :func:`gfnn.grid.sparse_grid_weights`, so it is not
used. The blending strategy is forced to one with a static graph
(:meth:`Predictor.export_strategy`: dense one-hot expert weights for <= 16 experts or
MANN, gathered-and-blended weights for large baked grids); the grid's scatter-add is a
one-hot contraction, so the graph contains no ScatterElements/ScatterND (checked).
"""

from __future__ import annotations

import json
import os
import tempfile
import warnings
from pathlib import Path

FORBIDDEN_OPS = ("ScatterElements", "ScatterND", "Scatter")


def _wrapper(pred, strategy: str):
    import torch

    class _Export(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.pred = pred

        def forward(self, x, gamma=None):
            return self.pred(x, gamma, strategy=strategy)

    return _Export().eval()


def export_onnx(predictor, path: str | os.PathLike, opset: int = 15, strategy: str | None = None,
                batch_example: int = 2) -> Path:
    """Export a Predictor (or a model file path) to ONNX at ``path``; returns the path.

    ``opset`` 11-20 (default 15); ``strategy``: blending strategy traced into the graph
    (default :meth:`Predictor.export_strategy`).
    """
    import torch

    from gfnn.io.modelfile import load_model
    from gfnn.nn.predictor import Predictor

    if not isinstance(predictor, Predictor):
        predictor = load_model(predictor)
    if not 11 <= int(opset) <= 20:
        raise ValueError(f"opset must be in 11..20 (Sentis loads <= 15), got {opset}")
    strategy = strategy or predictor.export_strategy()
    if strategy not in ("outputs_dense", "weights"):
        raise ValueError(f"strategy {strategy!r} has a data-dependent graph; use 'outputs_dense' or 'weights'")
    was = predictor.training
    predictor.eval()
    module = _wrapper(predictor, strategy)
    D = predictor.in_features
    x = torch.zeros(batch_example, D)
    args: tuple = (x,)
    names = ["x"]
    if predictor.needs_gamma:
        args = (x, torch.full((batch_example, len(predictor.model.grid_sizes)), 0.5))
        names.append("gamma")
    dyn = {n: {0: "batch"} for n in names}
    dyn["y"] = {0: "batch"}
    path = Path(path)
    try:
        m = trace_onnx(module, args, names, ["y"], dyn, opset, path.parent)
    finally:
        predictor.train(was)
    meta = {
        "gfnn.model": json.dumps(predictor.model.config()),
        "gfnn.gamma": json.dumps(predictor.gamma_spec()),
        "gfnn.input_layout": json.dumps(predictor.input_layout.to_dict()),
        "gfnn.output_layout": json.dumps(predictor.output_layout.to_dict()),
        "gfnn.strategy": strategy,
    }
    write_onnx(m, path, meta)
    return path


def trace_onnx(module, args: tuple, input_names: list[str], output_names: list[str], dynamic_axes: dict,
               opset: int, folder: str | os.PathLike):
    """Trace ``module`` (TorchScript exporter, constant folding) to an ``onnx.ModelProto``;
    the temporary file lives in ``folder`` (created) and is removed."""
    import onnx
    import torch

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=".export.", suffix=".onnx.tmp", dir=folder)
    os.close(fd)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            torch.onnx.export(module, args, tmp, input_names=input_names, output_names=output_names,
                              dynamic_axes=dynamic_axes, opset_version=int(opset), dynamo=False,
                              do_constant_folding=True)
        return onnx.load(tmp)
    finally:
        os.unlink(tmp)


def write_onnx(m, path: str | os.PathLike, meta: dict[str, str]) -> Path:
    """Refuse ops some engines cannot load (:data:`FORBIDDEN_OPS`), add ``meta`` as metadata
    properties, set the producer, check and write atomically."""
    import onnx

    from gfnn.fsutil import atomic_write_bytes

    bad = sorted({n.op_type for n in m.graph.node if n.op_type in FORBIDDEN_OPS})
    if bad:
        raise RuntimeError(f"exported graph contains {bad}; not loadable by every engine")
    for k, v in meta.items():
        p = m.metadata_props.add()
        p.key, p.value = k, v
    m.producer_name = "gfnn"
    onnx.checker.check_model(m)
    atomic_write_bytes(path, m.SerializeToString())
    return Path(path)


def onnx_ops(path: str | os.PathLike) -> set[str]:
    """The op types used by an ONNX file (for checks and docs)."""
    import onnx

    return {n.op_type for n in onnx.load(str(path)).graph.node}
