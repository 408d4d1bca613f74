"""Model files: a JSON header beside a safetensors tensor file (format in docs/model_files.md).

``save_model("walk", predictor)`` writes ``walk.json`` (architecture from
``model.config()``, grid, gamma spec, feature layouts, normalisation info, tensor index,
format version, sha256 of the tensor file) and ``walk.safetensors`` (every parameter and
normalisation buffer). ``load_model("walk")`` (or ``walk.json`` / ``walk.safetensors``)
returns a torch :class:`gfnn.nn.predictor.Predictor`; :func:`read_model_file` returns the
validated header and numpy arrays without importing torch (the numpy runtime uses it).

Every check failure raises :class:`ModelFileError` naming the file and the field: bad
JSON, unknown format or version, missing or ill-typed fields, tensor file missing,
truncated or modified (sha256), a tensor missing, extra, of the wrong shape or dtype.
No pickle anywhere; writes are atomic (temporary file + ``os.replace``; tensors first,
header last, so a reader never sees a header pointing at tensors of another save).
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from gfnn.fsutil import atomic_write_bytes
from gfnn.runtime.normalize import MIN_STD

FORMAT = "gfnn-model"
FORMAT_VERSION = 1
WEIGHT_DTYPES = ("float32", "float16")


class ModelFileError(ValueError):
    """A model file is corrupt, truncated, of another format, or does not match its header."""

    def __init__(self, path, field: str | None, message: str):
        self.path, self.field = str(path), field
        where = f"{self.path}" + (f": field {field!r}" if field else "")
        super().__init__(f"{where}: {message}")


# --------------------------------------------------------------------------------------
# paths and small helpers
# --------------------------------------------------------------------------------------
def model_paths(path: str | os.PathLike) -> tuple[Path, Path]:
    """``(header.json, tensors.safetensors)`` for a path given with either suffix or none."""
    p = Path(path)
    base = p.with_suffix("") if p.suffix in (".json", ".safetensors") else p
    return base.with_name(base.name + ".json"), base.with_name(base.name + ".safetensors")


def sha256_file(path: str | os.PathLike, chunk: int = 1 << 20) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while True:
            b = f.read(chunk)
            if not b:
                break
            h.update(b)
    return h.hexdigest()


def expected_tensors(cfg: dict[str, Any]) -> dict[str, tuple[int, ...]]:
    """Tensor name -> shape that a model of config ``cfg`` must have in its file."""
    dims = [int(cfg["in_features"]), *[int(h) for h in cfg["hidden"]], int(cfg["out_features"])]
    kind = cfg["type"]
    if kind == "gfnn":
        E = math.prod(int(n) for n in cfg["grid_sizes"])
    elif kind == "mann":
        E = int(cfg["num_experts"])
    elif kind == "mlp":
        E = 1
    else:
        raise KeyError("type")
    out: dict[str, tuple[int, ...]] = {}
    for i in range(len(dims) - 1):
        out[f"model.layers.{i}.weight"] = (E, dims[i], dims[i + 1])
        out[f"model.layers.{i}.bias"] = (E, dims[i + 1])
    if kind == "mann":
        g = [len(cfg["gating_features"]), *[int(h) for h in cfg["gating_hidden"]], E]
        for i in range(len(g) - 1):
            out[f"model.gating.layers.{i}.weight"] = (1, g[i], g[i + 1])
            out[f"model.gating.layers.{i}.bias"] = (1, g[i + 1])
    out["input_norm.mean"] = (dims[0],)
    out["input_norm.std"] = (dims[0],)
    out["output_norm.mean"] = (dims[-1],)
    out["output_norm.std"] = (dims[-1],)
    return out


def is_expert_weight(name: str) -> bool:
    """Tensors that float16 storage applies to: the main network's expert weight stacks."""
    return name.startswith("model.layers.") and name.endswith(".weight")


# --------------------------------------------------------------------------------------
# header validation (torch-free)
# --------------------------------------------------------------------------------------
def _req(d: dict, key: str, typ, path, prefix: str = ""):
    field = f"{prefix}{key}"
    if not isinstance(d, dict) or key not in d:
        raise ModelFileError(path, field, "missing")
    v = d[key]
    if typ is int and isinstance(v, bool):
        raise ModelFileError(path, field, f"must be an integer, got {v!r}")
    if not isinstance(v, typ):
        tn = typ.__name__ if isinstance(typ, type) else "/".join(t.__name__ for t in typ)
        raise ModelFileError(path, field, f"must be of type {tn}, got {type(v).__name__}")
    return v


def _int_list(d, key, path, prefix, allow_empty=False):
    v = _req(d, key, list, path, prefix)
    if (not v and not allow_empty) or not all(isinstance(i, int) and not isinstance(i, bool) and i >= 0 for i in v):
        raise ModelFileError(path, prefix + key, f"must be a list of non-negative integers, got {v!r}")
    return v


def check_dropout(cfg: dict, path) -> float:
    """A model header's ``model.dropout`` (training only, default 0), else :class:`ModelFileError`:
    a file that says NaN, 2 or ``true`` is not a model gfnn wrote."""
    drop = cfg.get("dropout", 0.0)
    if isinstance(drop, bool) or not isinstance(drop, (int, float)) or not 0.0 <= drop < 1.0:
        raise ModelFileError(path, "model.dropout", f"must be a drop probability in [0, 1), got {str(drop)[:40]!r}")
    return float(drop)


def validate_header(h: Any, path) -> dict:
    """Check a parsed header's fields; return it. Raises :class:`ModelFileError`."""
    if not isinstance(h, dict):
        raise ModelFileError(path, None, "header is not a JSON object")
    fmt = _req(h, "format", str, path)
    if fmt != FORMAT:
        hint = {"gfnn-gesture": ": a gesture recogniser, which has its own file (`gfnn gesture export` makes its "
                                "ONNX, `gfnn gesture export-bin` its raw weights; docs/gesture.md)"}.get(fmt, "")
        raise ModelFileError(path, "format", f"expected {FORMAT!r}, got {fmt!r}{hint}")
    ver = _req(h, "format_version", int, path)
    if ver > FORMAT_VERSION or ver < 1:
        raise ModelFileError(path, "format_version", f"version {ver} is not supported (this gfnn reads <= {FORMAT_VERSION})")
    cfg = _req(h, "model", dict, path)
    kind = _req(cfg, "type", str, path, "model.")
    if kind not in ("gfnn", "mann", "mlp"):
        raise ModelFileError(path, "model.type", f"unknown model type {kind!r}")
    for k in ("in_features", "out_features"):
        if _req(cfg, k, int, path, "model.") < 1:
            raise ModelFileError(path, f"model.{k}", "must be >= 1")
    _int_list(cfg, "hidden", path, "model.", allow_empty=True)
    if any(v < 1 for v in cfg["hidden"]):
        raise ModelFileError(path, "model.hidden", "sizes must be >= 1")
    from gfnn.runtime.kernel import ACTIVATIONS

    if _req(cfg, "activation", str, path, "model.") not in ACTIVATIONS:
        raise ModelFileError(path, "model.activation", f"must be one of {list(ACTIVATIONS)}, got {cfg['activation']!r}")
    check_dropout(cfg, path)
    if kind == "gfnn":
        sizes = _int_list(cfg, "grid_sizes", path, "model.")
        if any(v < 1 for v in sizes):
            raise ModelFileError(path, "model.grid_sizes", "sizes must be >= 1")
        per = _req(cfg, "periodic", list, path, "model.")
        if len(per) != len(sizes) or not all(isinstance(p, bool) for p in per):
            raise ModelFileError(path, "model.periodic", f"must be {len(sizes)} booleans, got {per!r}")
        mode = _req(cfg, "mode", str, path, "model.")
        if mode not in ("cubic", "linear", "constant"):
            raise ModelFileError(path, "model.mode", f"unknown grid mode {mode!r}")
    if kind == "mann":
        if _req(cfg, "num_experts", int, path, "model.") < 1:
            raise ModelFileError(path, "model.num_experts", "must be >= 1")
        gf = _int_list(cfg, "gating_features", path, "model.")
        if max(gf) >= cfg["in_features"]:
            raise ModelFileError(path, "model.gating_features", "index outside the input")
        _int_list(cfg, "gating_hidden", path, "model.", allow_empty=True)
    if "grid" in h and h["grid"] is not None:
        gi = h["grid"]
        if kind != "gfnn" or not isinstance(gi, dict) or (
            gi.get("sizes"), gi.get("periodic"), gi.get("mode")) != (cfg["grid_sizes"], cfg["periodic"], cfg["mode"]):
            raise ModelFileError(path, "grid", "does not match model.grid_sizes/periodic/mode")
    wd = _req(h, "weights_dtype", str, path)
    if wd not in WEIGHT_DTYPES:
        raise ModelFileError(path, "weights_dtype", f"must be one of {WEIGHT_DTYPES}, got {wd!r}")
    tens = _req(h, "tensors", dict, path)
    if not _req(tens, "file", str, path, "tensors."):
        raise ModelFileError(path, "tensors.file", "must name the tensor file")
    sha = _req(tens, "sha256", str, path, "tensors.")
    if len(sha) != 64:
        raise ModelFileError(path, "tensors.sha256", "must be 64 hex digits")
    _req(tens, "bytes", int, path, "tensors.")
    _req(tens, "index", dict, path, "tensors.")
    g = h.get("gamma")
    if kind == "gfnn":
        if not isinstance(g, dict) or not isinstance(g.get("name"), str):
            raise ModelFileError(path, "gamma", "a GFNN needs a gamma spec {'name', 'params'}")
        from gfnn.runtime.gamma import gamma_from_spec

        try:
            fn = gamma_from_spec(g)
            fn.check_input(cfg["in_features"])
        except (ValueError, TypeError) as exc:
            raise ModelFileError(path, "gamma", str(exc)) from None
        if fn.dims != len(cfg["grid_sizes"]):
            raise ModelFileError(path, "gamma", f"gamma function {fn.name!r} gives {fn.dims} dims, "
                                 f"the grid has {len(cfg['grid_sizes'])}")
    elif g is not None:
        raise ModelFileError(path, "gamma", f"a {kind} model takes no gamma function")
    lay = _req(h, "layout", dict, path)
    for side, n in (("input", cfg["in_features"]), ("output", cfg["out_features"])):
        ld = _req(lay, side, dict, path, "layout.")
        from gfnn.data.layout import FeatureLayout

        try:
            L = FeatureLayout.from_dict(ld)
        except ValueError as exc:
            raise ModelFileError(path, f"layout.{side}", str(exc)) from None
        if L.size != n:
            raise ModelFileError(path, f"layout.{side}", f"has {L.size} columns, the model has {n}")
    norm = _req(h, "normalization", dict, path)
    for side, n in (("input", cfg["in_features"]), ("output", cfg["out_features"])):
        nd = _req(norm, side, dict, path, "normalization.")
        const = nd.get("constant", [])
        if not isinstance(const, list) or not all(isinstance(c, int) and not isinstance(c, bool) and 0 <= c < n
                                                  for c in const):
            raise ModelFileError(path, f"normalization.{side}.constant",
                                 f"must be column indices in [0, {n}), got {const!r}")
        pooled = nd.get("pooled", [])
        if not isinstance(pooled, list) or not all(isinstance(b, str) for b in pooled):
            raise ModelFileError(path, f"normalization.{side}.pooled", f"must be a list of block names, got {pooled!r}")
    if h.get("meta") is not None and not isinstance(h["meta"], dict):
        raise ModelFileError(path, "meta", f"must be a JSON object, got {type(h['meta']).__name__}")
    return h


# --------------------------------------------------------------------------------------
# reading (torch-free)
# --------------------------------------------------------------------------------------
def model_file_of(path: str | os.PathLike) -> Path:
    """``path``, or for a run folder its ``model.json`` (a folder without one is a
    :class:`ModelFileError`). Every model loader (gfnn, gesture) takes either."""
    p = Path(path)
    if p.is_dir():
        if not (p / "model.json").is_file():
            raise ModelFileError(p, None, "a folder without model.json: give the model file (or a run folder "
                                 "that a trainer wrote)")
        return p / "model.json"
    return p


def read_header(path: str | os.PathLike) -> tuple[dict, Path, Path]:
    """The validated header of a model file given as its ``.json``, its ``.safetensors``, its
    stem, or a run folder holding ``model.json``."""
    p = model_file_of(path)
    jpath, _ = model_paths(p)
    if not jpath.exists():
        if p.is_file() and p.suffix.lower() in (".onnx", ".bin", ".npz", ".pt", ".pth", ".ckpt", ".bvh"):
            raise ModelFileError(p, None, f"not a gfnn model file (a {p.suffix} file): give the model's .json "
                                 "header (or its .safetensors, or the stem)")
        raise ModelFileError(jpath, None, "no such model file (give the model's .json, its .safetensors or "
                             "the stem, or a run folder holding model.json)")
    if not jpath.is_file():
        raise ModelFileError(jpath, None, "model header is not a file")
    try:
        h = json.loads(jpath.read_text(encoding="utf-8"))
    except UnicodeDecodeError as exc:
        raise ModelFileError(jpath, None, f"not UTF-8 text ({exc.reason})") from None
    except json.JSONDecodeError as exc:
        raise ModelFileError(jpath, None, f"invalid JSON at line {exc.lineno} column {exc.colno}: {exc.msg} (truncated?)") from None
    h = validate_header(h, jpath)
    spath = jpath.parent / h["tensors"]["file"]
    if Path(h["tensors"]["file"]).name != h["tensors"]["file"]:
        raise ModelFileError(jpath, "tensors.file", "must be a bare file name beside the header")
    return h, jpath, spath


def read_model_file(path: str | os.PathLike, verify: bool = True) -> tuple[dict, dict[str, np.ndarray]]:
    """Validated ``(header, {name: numpy array})`` of a model file; never imports torch.

    ``verify``: check the tensor file's size and sha256 against the header.
    """
    from safetensors import SafetensorError
    from safetensors.numpy import load as st_load

    h, jpath, spath = read_header(path)
    if not spath.exists():
        raise ModelFileError(spath, None, f"tensor file named by {jpath.name} not found")
    if not spath.is_file():
        raise ModelFileError(spath, None, f"tensor file named by {jpath.name} is not a file")
    data = spath.read_bytes()
    if verify:
        if len(data) != h["tensors"]["bytes"]:
            raise ModelFileError(spath, "tensors.bytes",
                                 f"file has {len(data)} bytes, header says {h['tensors']['bytes']} (truncated or replaced)")
        sha = hashlib.sha256(data).hexdigest()
        if sha != h["tensors"]["sha256"]:
            raise ModelFileError(spath, "tensors.sha256", "content does not match the header's sha256 (corrupt or from another save)")
    try:
        arrays = st_load(data)
    except (SafetensorError, Exception) as exc:  # noqa: BLE001 - any parse failure is a corrupt file
        raise ModelFileError(spath, None, f"not a readable safetensors file: {exc}") from None
    cfg = h["model"]
    expect = expected_tensors(cfg)
    for name in sorted(set(arrays) - set(expect)):
        raise ModelFileError(spath, name, "unexpected tensor (file does not match its architecture)")
    wd = h["weights_dtype"]
    for name, shape in expect.items():
        if name not in arrays:
            raise ModelFileError(spath, name, "tensor missing")
        a = arrays[name]
        if tuple(a.shape) != shape:
            raise ModelFileError(spath, name, f"shape {tuple(a.shape)}, expected {shape} from the header's model config")
        want = wd if is_expert_weight(name) else "float32"
        if a.dtype != np.dtype(want):
            raise ModelFileError(spath, name, f"dtype {a.dtype}, expected {want}")
        if a.dtype.kind == "f" and not np.isfinite(a).all():
            raise ModelFileError(spath, name, "contains NaN or Inf")
    for name in ("input_norm.std", "output_norm.std"):
        if (arrays[name] < MIN_STD).any():
            col = int(np.argmin(arrays[name]))
            raise ModelFileError(spath, name, f"std must be >= {MIN_STD:g} (column {col} is {float(arrays[name][col]):g}); "
                                 "a smaller std overflows the normalised input")
    return h, {name: arrays[name] for name in expect}   # the architecture's order (safetensors' is not stable)


# --------------------------------------------------------------------------------------
# writing
# --------------------------------------------------------------------------------------
def _to_predictor(obj, **kw):
    from gfnn.nn.predictor import Predictor

    if isinstance(obj, Predictor):
        extra = {k: v for k, v in kw.items() if v is not None}
        if extra:
            raise ValueError(f"save_model: a Predictor carries its own {sorted(extra)}; pass a bare model to set them")
        return obj
    return Predictor(obj, **kw)


def _grid_info(cfg: dict) -> dict | None:
    """Redundant, human-readable grid summary (the model config is authoritative)."""
    if cfg["type"] != "gfnn":
        return None
    from gfnn.grid import active_count

    return {"sizes": list(cfg["grid_sizes"]), "periodic": list(cfg["periodic"]), "mode": cfg["mode"],
            "num_experts": math.prod(cfg["grid_sizes"]),
            "active_experts": active_count(cfg["grid_sizes"], cfg["mode"])}


def build_header(pred, weights_dtype: str = "float32", meta: dict | None = None) -> dict:
    """The JSON header of a Predictor (without the tensors' sha256/bytes/index)."""
    import gfnn

    cfg = pred.model.config()
    return {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "gfnn_version": gfnn.__version__,
        "created": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "model": cfg,
        "weights_dtype": weights_dtype,
        "grid": _grid_info(cfg),
        "gamma": pred.gamma_spec(),
        "layout": {"input": pred.input_layout.to_dict(), "output": pred.output_layout.to_dict()},
        "normalization": {
            "input": {"pooled": list(pred.input_norm.pooled),
                      "constant": np.flatnonzero(pred.input_norm.stats().constant).tolist()},
            "output": {"pooled": list(pred.output_norm.pooled),
                       "constant": np.flatnonzero(pred.output_norm.stats().constant).tolist()},
        },
        "meta": {**pred.meta, **(meta or {})},
    }


def save_model(
    path: str | os.PathLike,
    predictor_or_model,
    *,
    input_stats=None,
    output_stats=None,
    gamma=None,
    input_layout=None,
    output_layout=None,
    meta: dict | None = None,
    weights_dtype: str = "float32",
) -> Path:
    """Save a :class:`~gfnn.nn.predictor.Predictor` (or a bare GFNN/MANN/MLP plus the
    keyword pieces, which build one) to ``<path>.json`` + ``<path>.safetensors``.

    ``weights_dtype="float16"`` stores the expert weight stacks in float16 (biases,
    gating network and statistics stay float32). Returns the header path.
    """
    import torch
    from safetensors.numpy import save as st_save

    if weights_dtype not in WEIGHT_DTYPES:
        raise ValueError(f"weights_dtype must be one of {WEIGHT_DTYPES}, got {weights_dtype!r}")
    pred = _to_predictor(predictor_or_model, input_stats=input_stats, output_stats=output_stats, gamma=gamma,
                         input_layout=input_layout, output_layout=output_layout)
    header = build_header(pred, weights_dtype, meta)
    jpath, spath = model_paths(path)
    arrays: dict[str, np.ndarray] = {}
    with torch.no_grad():
        for name, t in pred.state_dict().items():
            a = t.detach().cpu().to(torch.float32).numpy()
            if is_expert_weight(name) and weights_dtype == "float16":
                a = a.astype(np.float16)
            arrays[name] = np.ascontiguousarray(a)
    expect = expected_tensors(header["model"])
    if set(arrays) != set(expect):
        raise RuntimeError(f"state dict names {sorted(set(arrays) ^ set(expect))} differ from the file format")
    for name, a in arrays.items():
        if not np.isfinite(a).all():
            raise ValueError(f"save_model: tensor {name} contains NaN or Inf")
    data = st_save(arrays, metadata={"format": FORMAT, "format_version": str(FORMAT_VERSION)})
    header["tensors"] = {
        "file": spath.name,
        "sha256": hashlib.sha256(data).hexdigest(),
        "bytes": len(data),
        "index": {n: {"shape": list(a.shape), "dtype": str(a.dtype)} for n, a in arrays.items()},
    }
    atomic_write_bytes(spath, data)
    atomic_write_bytes(jpath, (json.dumps(header, indent=1) + "\n").encode("utf-8"))
    return jpath


def load_model(path: str | os.PathLike, verify: bool = True):
    """Load a model file as a torch :class:`~gfnn.nn.predictor.Predictor` (eval mode, float32)."""
    import torch

    from gfnn.nn.normalize import NormStats
    from gfnn.nn.predictor import Predictor, model_from_config

    h, arrays = read_model_file(path, verify)
    jpath, _ = model_paths(path)
    try:
        model = model_from_config(h["model"])
    except (KeyError, ValueError, TypeError) as exc:
        raise ModelFileError(jpath, "model", f"cannot build the model: {exc}") from None
    stats = {}
    for side, key in (("input", "input_norm"), ("output", "output_norm")):
        nd = h["normalization"][side]
        mean = arrays[f"{key}.mean"]
        const = np.zeros(mean.shape, bool)
        try:
            const[np.asarray(nd.get("constant", []), dtype=np.int64)] = True
        except (IndexError, ValueError, TypeError):
            raise ModelFileError(jpath, f"normalization.{side}.constant", "bad column indices") from None
        stats[side] = NormStats(mean, arrays[f"{key}.std"], list(nd.get("pooled", [])), const)
    try:
        pred = Predictor(model, stats["input"], stats["output"], h["gamma"], h["layout"]["input"],
                         h["layout"]["output"], meta=h.get("meta"))
    except ValueError as exc:
        raise ModelFileError(jpath, "gamma", str(exc)) from None
    sd = {n: torch.from_numpy(np.ascontiguousarray(a, dtype=np.float32)) for n, a in arrays.items()}
    pred.load_state_dict(sd, strict=True)
    pred.header = h
    return pred.eval()
