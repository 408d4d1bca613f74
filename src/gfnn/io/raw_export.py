"""Raw engine export: little-endian ``.bin`` tensors plus a JSON manifest, for hand-written
engine runtimes (C#, C++, shaders). Byte layout: docs/model_files.md, "Raw export".

``export_bin(model, out_dir, float16=False)`` writes, in ``out_dir``:

* ``weights_f32.bin`` - every tensor of the model file (expert weight stacks ``W[e][i][o]``,
  biases ``b[e][o]``, MANN gating layers, normalisation mean/std), float32 little-endian,
  C (row-major) order, each tensor starting at a multiple of 64 bytes (zero padding);
* ``weights_f16.bin`` (``float16=True``) - the expert weight stacks again in IEEE
  binary16 little-endian, same ordering and alignment;
* ``manifest.json`` - format/version, byte order, alignment, the model config, grid spec,
  gamma spec, feature layouts, normalisation statistics (also as JSON numbers), and per
  tensor its name, shape, dtype, file, byte offset and byte count, plus each file's size and
  sha256. Written last, atomically.

Torch-free when given a model file path; a Predictor is converted through its state dict.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import numpy as np

RAW_FORMAT = "gfnn-raw"
RAW_VERSION = 1
ALIGN = 64


def _arrays_and_header(src):
    from gfnn.io.modelfile import read_model_file

    if isinstance(src, (str, os.PathLike)):
        return read_model_file(src)
    from gfnn.io.modelfile import build_header

    arrays = {n: t.detach().cpu().float().numpy() for n, t in src.state_dict().items()}
    return build_header(src), arrays


def _pack(items: list[tuple[str, np.ndarray]], dtype: str) -> tuple[bytes, dict[str, tuple[int, int]]]:
    buf = bytearray()
    where: dict[str, tuple[int, int]] = {}
    for name, a in items:
        pad = (-len(buf)) % ALIGN
        buf += b"\0" * pad
        b = np.ascontiguousarray(a, dtype=np.dtype(dtype).newbyteorder("<")).tobytes(order="C")
        where[name] = (len(buf), len(b))
        buf += b
    return bytes(buf), where


def write_raw(out_dir: str | os.PathLike, arrays: list[tuple[str, np.ndarray]], manifest: dict,
              float16_names: tuple[str, ...] = ()) -> Path:
    """Pack ``arrays`` (name, array; in that order) into ``weights_f32.bin`` and the tensors named
    in ``float16_names`` again into ``weights_f16.bin``; write them and ``manifest.json``
    (``manifest`` plus ``byte_order``, ``alignment``, ``tensors`` and ``files``), the manifest
    last, every file atomically. The one writer of both raw formats (models and recognisers)."""
    from gfnn.fsutil import atomic_write_bytes

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    data32, where32 = _pack([(n, np.asarray(a, np.float32)) for n, a in arrays], "float32")
    files = {"weights_f32.bin": data32}
    where16: dict[str, tuple[int, int]] = {}
    if float16_names:
        data16, where16 = _pack([(n, a) for n, a in arrays if n in float16_names], "float16")
        files["weights_f16.bin"] = data16
    tensors = []
    for n, a in arrays:
        off, nb = where32[n]
        t = {"name": n, "shape": list(np.shape(a)), "dtype": "float32", "file": "weights_f32.bin",
             "offset": off, "nbytes": nb}
        if n in where16:
            o16, n16 = where16[n]
            t["float16"] = {"dtype": "float16", "file": "weights_f16.bin", "offset": o16, "nbytes": n16}
        tensors.append(t)
    full = {**manifest, "byte_order": "little", "alignment": ALIGN, "tensors": tensors,
            "files": {f: {"bytes": len(b), "sha256": hashlib.sha256(b).hexdigest()} for f, b in files.items()}}
    for fname, b in files.items():
        atomic_write_bytes(out / fname, b)
    mpath = out / "manifest.json"
    atomic_write_bytes(mpath, (json.dumps(full, indent=1) + "\n").encode("utf-8"))
    return mpath


def export_bin(model_file_or_predictor, out_dir: str | os.PathLike, float16: bool = False) -> Path:
    """Write the raw export into ``out_dir``; returns the manifest path."""
    from gfnn.io.modelfile import expected_tensors, is_expert_weight

    header, arrays = _arrays_and_header(model_file_or_predictor)
    names = list(expected_tensors(header["model"]))   # the architecture's order: layers, gating, norms
    cfg = header["model"]
    grid = None
    if cfg["type"] == "gfnn":
        grid = {"sizes": cfg["grid_sizes"], "periodic": cfg["periodic"], "mode": cfg["mode"],
                "expert_order": "C (row-major): e = ((g_1 * N_2 + g_2) * N_3 + g_3) ...",
                "control_points": "c(g) = g / N (periodic) or g / (N - 1) (clamped), eq. 3.3"}
    norm = {}
    for side, key in (("input", "input_norm"), ("output", "output_norm")):
        norm[side] = {"mean": arrays[f"{key}.mean"].astype(float).tolist(),
                      "std": arrays[f"{key}.std"].astype(float).tolist(),
                      **{k: v for k, v in header["normalization"][side].items()}}
    manifest = {
        "format": RAW_FORMAT,
        "format_version": RAW_VERSION,
        "order": "C (row-major); expert weights W[e][i][o], biases b[e][o]",
        "model": cfg,
        "activation": cfg.get("activation", "relu"),
        "grid": grid,
        "gamma": header.get("gamma"),
        "layout": header["layout"],
        "normalization": norm,
        "source": {k: header.get(k) for k in ("format_version", "gfnn_version", "created")},
    }
    return write_raw(out_dir, [(n, arrays[n]) for n in names], manifest,
                     tuple(n for n in names if float16 and is_expert_weight(n)))
