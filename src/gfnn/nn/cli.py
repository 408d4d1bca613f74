"""``gfnn model ...``: inspect, export and bake model files (see docs/model_files.md).

Heavy imports (torch, onnx) happen inside the commands so ``gfnn --help`` stays fast.
"""

from __future__ import annotations

import json
from pathlib import Path

import typer

from gfnn.cliutil import fail as _fail
from gfnn.cliutil import int_list, output_file, raw_export

app = typer.Typer(no_args_is_help=True, help="Model files: info, ONNX / raw exports, baking, training curves.")


@app.command("info")
def info(file: Path = typer.Argument(..., help="model file (.json, .safetensors or stem)"),
         as_json: bool = typer.Option(False, "--json", help="print as JSON: the header's format, model, gamma, layout and meta, the parameter count, tensor bytes and shapes")) -> None:
    """Validate a model file and describe it (architecture, grid, gamma, layouts, sizes)."""
    from gfnn.io.modelfile import ModelFileError, expected_tensors, read_model_file

    try:
        h, arrays = read_model_file(file)
    except ModelFileError as exc:
        _fail(str(exc))
    cfg = h["model"]
    nparams = int(sum(a.size for n, a in arrays.items() if n.startswith("model.")))
    nbytes = int(sum(a.nbytes for a in arrays.values()))
    if as_json:
        out = {k: h[k] for k in ("format", "format_version", "model", "weights_dtype", "gamma", "layout", "meta")}
        out.update(params=nparams, tensor_bytes=nbytes, tensors={n: list(s) for n, s in expected_tensors(cfg).items()})
        typer.echo(json.dumps(out, indent=1))
        return
    typer.echo(f"{file}: {h['format']} v{h['format_version']} (gfnn {h.get('gfnn_version', '?')}, {h.get('created', '?')})")
    dims = [cfg["in_features"], *cfg["hidden"], cfg["out_features"]]
    typer.echo(f"  model     {cfg['type']}  {' -> '.join(map(str, dims))}  activation={cfg['activation']}")
    if cfg["type"] == "gfnn":
        typer.echo(f"  grid      {'x'.join(map(str, cfg['grid_sizes']))}  periodic={cfg['periodic']}  mode={cfg['mode']}")
        typer.echo(f"  gamma     {h['gamma']['name']} {json.dumps(h['gamma'].get('params', {}))}")
    if cfg["type"] == "mann":
        typer.echo(f"  experts   {cfg['num_experts']}  gating features {cfg['gating_features']}  gating hidden {cfg['gating_hidden']}")
    for side in ("input", "output"):
        blocks = h["layout"][side]["blocks"]
        pooled = h["normalization"][side].get("pooled", [])
        txt = ", ".join(f"{b['name']}:{b['size']}" for b in blocks)
        typer.echo(f"  {side:<9} {txt}" + (f"  (pooled std: {', '.join(pooled)})" if pooled else ""))
    typer.echo(f"  params    {nparams:,}  tensors {nbytes / 2**20:.2f} MiB ({h['weights_dtype']} expert weights)")


@app.command("export-onnx")
def export_onnx_cmd(file: Path = typer.Argument(..., help="model file"),
                    out: Path = typer.Option(..., "--out", help="output .onnx path"),
                    opset: int = typer.Option(15, "--opset", help="ONNX opset (Unity Sentis loads <= 15)"),
                    check: bool = typer.Option(True, "--check/--no-check", help="compare onnxruntime with torch")) -> None:
    """Export a model file to ONNX (normalisation and gamma inside the graph)."""
    import numpy as np

    from gfnn.io import ModelFileError, export_onnx, load_model

    if out.is_dir():
        _fail(f"--out {out}: a folder; give the .onnx file to write")
    try:
        pred = load_model(file)
    except ModelFileError as exc:
        _fail(str(exc))
    try:
        path = export_onnx(pred, out, opset=opset)
    except ValueError as exc:             # an opset outside the supported range
        _fail(f"--opset {opset}: {exc}")
    except OSError as exc:
        _fail(f"--out {out}: cannot write ({exc.strerror or exc})")
    msg = f"wrote {path} (opset {opset})"
    if check:
        import onnxruntime as ort
        import torch

        rng = np.random.default_rng(0)
        mean = pred.input_norm.mean.numpy()
        std = pred.input_norm.std.numpy()
        x = (mean + std * rng.standard_normal((8, pred.in_features))).astype(np.float32)
        feeds = {"x": x}
        g = None
        if pred.needs_gamma:
            g = rng.random((8, len(pred.model.grid_sizes))).astype(np.float32)
            feeds["gamma"] = g
        y = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"]).run(None, feeds)[0]
        with torch.no_grad():
            y0 = pred(torch.from_numpy(x), None if g is None else torch.from_numpy(g)).numpy()
        err = float(np.max(np.abs(y - y0) / (1 + np.abs(y0))))
        msg += f"; onnxruntime vs torch max|diff|/(1+|y|) = {err:.2e}"
        if err > 1e-5:
            typer.echo(msg, err=True)
            _fail("ONNX output differs from torch beyond 1e-5")
    typer.echo(msg)


@app.command("export-bin")
def export_bin_cmd(file: Path = typer.Argument(..., help="model file"),
                   out: Path = typer.Option(..., "--out", help="output folder"),
                   float16: bool = typer.Option(False, "--float16", help="also write float16 expert weights")) -> None:
    """Export raw little-endian .bin tensors + manifest.json for engine runtimes."""
    from gfnn.io import export_bin

    raw_export(export_bin, file, out, float16)


@app.command("bake")
def bake_cmd(file: Path = typer.Argument(..., help="cubic GFNN model file"),
             sizes: str = typer.Option(..., "--sizes", help="dense grid sizes, e.g. 5,5 (one number: every dimension)"),
             mode: str = typer.Option("linear", "--mode", help="linear or constant (the runtimes of eq. 3.9-3.10); "
                                                               "cubic resamples the cubic grid itself"),
             out: Path = typer.Option(..., "--out", help="output model file")) -> None:
    """Bake a cubic GFNN into a denser linear/constant grid (eq. 3.9-3.10) and save it."""
    from gfnn.io import ModelFileError, load_model, save_model
    from gfnn.nn.bake import bake
    from gfnn.nn.predictor import Predictor

    dense = int_list(sizes, "--sizes")
    try:
        pred = load_model(file)
    except ModelFileError as exc:
        _fail(str(exc))
    if pred.kind != "gfnn":
        _fail(f"bake needs a GFNN model file, {file} holds a {pred.kind}")
    k = len(pred.model.grid_sizes)
    if len(dense) == 1:
        dense = dense * k
    elif len(dense) != k:
        _fail(f"--sizes {sizes}: the model's grid has {k} dimension(s) ({'x'.join(map(str, pred.model.grid_sizes))}); "
              f"give {k} sizes or one for all")
    if min(dense) < 2:
        _fail(f"--sizes {sizes}: a dimension of size 1 holds one expert, which ignores that grid coordinate; give >= 2")
    if any(d < s for d, s in zip(dense, pred.model.grid_sizes)):
        typer.echo(f"note: --sizes {'x'.join(map(str, dense))} is coarser than the model's grid "
                   f"({'x'.join(map(str, pred.model.grid_sizes))}) in some dimension: the bake loses detail "
                   "(the thesis bakes denser grids)", err=True)
    try:
        baked = bake(pred.model, dense, mode)
    except (ValueError, TypeError) as exc:
        _fail(str(exc))
    meta = {**pred.meta, "baked_from": str(file), "baked": {"sizes": list(dense), "mode": mode}}
    new = Predictor(baked, pred.input_norm.stats(), pred.output_norm.stats(), pred.gamma_spec(),
                    pred.input_layout, pred.output_layout, meta)
    path = save_model(out, new, weights_dtype=pred.header.get("weights_dtype", "float32"))
    typer.echo(f"wrote {path} ({'x'.join(map(str, dense))} {mode}, {baked.num_experts} experts)")


@app.command("curves")
def curves_cmd(runs: list[Path] = typer.Argument(..., help="run folders (or their train_log.csv), one curve each"),
               out: Path = typer.Option(Path("curves.png"), "--out", help="image to write (.png, .svg or .pdf; default: "
                                                                          "curves.png in the current folder)"),
               title: str = typer.Option("", "--title", help="figure title"),
               linear: bool = typer.Option(False, "--linear", help="linear loss axis (default: log)")) -> None:
    """Plot the training and validation losses of run folders side by side (any trainer's train_log.csv)."""
    from gfnn.train.plot import CurveError, load_curves, plot_curves

    output_file(out, "--out", ".png", ".svg", ".pdf")     # the suffix picks the format
    try:
        curves = load_curves(runs)
        path = plot_curves(runs, out, title=title, log_y=not linear)
    except (CurveError, ValueError) as exc:   # ValueError: a log that is not UTF-8 (named)
        _fail(str(exc))
    for label, c in curves.items():
        last = f"step {int(c['step'][-1]):,}, loss {c['loss'][-1]:.4g}" if len(c["step"]) else "no training rows"
        best = (f"lowest validation {c['val_loss'].min():.4g} at step {int(c['val_step'][c['val_loss'].argmin()]):,}"
                if len(c["val_step"]) else "no validation rows")
        typer.echo(f"{label}: {last}; {best}")
    typer.echo(f"wrote {path}")
