"""Each expert of a trained GFNN run alone on the training inputs: its weights' and biases' shares.

    .venv/bin/python benchmarks/expert_alone.py RUN_DIR [RUN_DIR ...] [--every 20]

A GFNN's grid coordinate at a knot gives that knot's expert the whole blend (Catmull-Rom and
linear weights interpolate: eq. 3.6-3.7 are one-hot at the knots), so "gamma at the knot" is
"the expert alone". For every expert of each run's ``model.json`` this feeds every
``--every``-th training input of the run's ``data.npz`` (normalised with the model's own input
statistics) through that expert's layers and reports, per layer, the rms of ``h W_e`` and of
``b_e`` and their ratio, the output layer in normalised output units (the data's own std is 1).

Why: the grid-smoothness and L2 entries act on the weights only (biases excluded, as the
thesis's L2 term as we read it; docs/training.md "Biases"), so whether the outsized outputs of
the rarely weighted corner experts come from their weights or their biases decides whether a
weights-only penalty aims at the right part (benchmarks/locomotion_discussion.md, "What drives
the corner experts' outputs"). Writes benchmarks/results/expert_alone.json (one entry per run,
merged with the entries already there) and docs/results/expert_alone.md. No thesis number:
the analysis is ours.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from _common import RESULTS, ROOT, metadata, write_json
from gfnn.grid import grid_weights, knots as grid_knots
from gfnn.io.modelfile import read_model_file
from gfnn.runtime.kernel import activate
from gfnn.runtime.normalize import NormStats

PAGE = ROOT / "docs" / "results" / "expert_alone.md"


def expert_alone(header: dict, arrays: dict, x: np.ndarray) -> dict:
    """Per expert and layer: rms of ``h W_e``, rms of ``b_e`` (``x``: raw inputs (N, I)).
    ``knot_weight_max_off``: how far the grid's blend weights at the knots are from one-hot
    (the premise that gamma at a knot is its expert alone; an error above 1e-6)."""
    cfg = header["model"]
    if cfg["type"] != "gfnn":
        raise ValueError(f"expert_alone: needs a GFNN model file, this one is a {cfg['type']!r}")
    sizes, periodic = tuple(cfg["grid_sizes"]), tuple(cfg["periodic"])
    n_layers = len(cfg["hidden"]) + 1
    h0 = NormStats(arrays["input_norm.mean"], arrays["input_norm.std"]).apply(x.astype(np.float32))
    knots = grid_knots(sizes, periodic)
    wk = grid_weights(knots, sizes, periodic, mode=cfg.get("mode", "cubic"))
    E = wk.shape[1]
    off = float(np.max(np.abs(wk - np.eye(E))))
    if off > 1e-6:
        raise ValueError(f"expert_alone: the {cfg.get('mode')} blend is not one-hot at the knots (off by {off:.1e})")
    rms_wh = np.zeros((n_layers, E))
    rms_b = np.zeros((n_layers, E))
    for e in range(E):
        h = h0
        for i in range(n_layers):
            W, b = arrays[f"model.layers.{i}.weight"][e], arrays[f"model.layers.{i}.bias"][e]
            wh = h @ W
            rms_wh[i, e] = float(np.sqrt(np.mean(np.square(wh, dtype=np.float64))))
            rms_b[i, e] = float(np.sqrt(np.mean(np.square(b, dtype=np.float64))))
            h = wh + b
            if i < n_layers - 1:
                h = activate(h, cfg.get("activation", "relu"))
    return {"grid_sizes": list(sizes), "periodic": list(periodic),
            "knot_weight_max_off": off,
            "rms_wh": rms_wh.tolist(), "rms_b": rms_b.tolist(),
            "frames": int(len(x))}


def run_label(run: Path) -> str:
    """``dataset/entry/seedN`` from a run folder's last three parts."""
    return "/".join(run.resolve().parts[-3:])


def _grid_table(vals: np.ndarray, sizes, fmt: str) -> list[str]:
    """Rows: axis 0 (direction: left, straight, right for a locomotion 3x3), columns: axis 1."""
    g = vals.reshape(sizes)
    head = "| axis 0 \\ axis 1 | " + " | ".join(str(j) for j in range(sizes[1])) + " |"
    lines = [head, "|---" * (sizes[1] + 1) + "|"]
    for i in range(sizes[0]):
        lines.append(f"| {i} | " + " | ".join(format(v, fmt) for v in g[i]) + " |")
    return lines


def page(res: dict) -> str:
    out = ["# Each expert alone: weights' and biases' shares of its output", "",
           "Made by `.venv/bin/python benchmarks/expert_alone.py RUN_DIR ...` (method: the",
           "script's docstring). Per run, every expert is fed the run's training inputs (every",
           f"{res['every']}-th) with the grid coordinate at its knot, where the blend is that expert",
           "alone. The output layer is in normalised output units (the data's std is 1 per",
           "feature). The grids are 3x3 locomotion grids: axis 0 is the direction (0: A = -pi,",
           "1: straight ahead, 2: A = +pi), axis 1 the speed (0: standing, 1: VMax / 2, 2: VMax).",
           "No thesis number: the analysis is ours. Reading: the results page for locomotion,",
           "[\"What drives the corner experts' outputs\"](locomotion.md) (from",
           "`benchmarks/locomotion_discussion.md`).", ""]
    for label, r in sorted(res["runs"].items()):
        sizes = tuple(r["grid_sizes"])
        if len(sizes) != 2:
            out += [f"## {label}", "", "(not a 2-D grid: see the JSON)", ""]
            continue
        wh, b = np.asarray(r["rms_wh"]), np.asarray(r["rms_b"])
        last = len(wh) - 1
        out += [f"## {label}", "",
                f"{r['frames']} frames; made at commit `{r['git_commit'][:7]}`, {r['date']}.", "",
                "Output layer, rms of `h W_e` (the weights' part):", "", *_grid_table(wh[last], sizes, ".2f"), "",
                "Output layer, rms of `b_e` (the bias):", "", *_grid_table(b[last], sizes, ".2f"), "",
                "Ratio rms(b) / rms(h W) per layer (input, hidden, output):", ""]
        for i in range(len(wh)):
            out += [f"Layer {i}:", "", *_grid_table(b[i] / np.maximum(wh[i], 1e-12), sizes, ".2f"), ""]
    return "\n".join(out) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("runs", nargs="+", type=Path, help="run folders holding model.json and data.npz")
    ap.add_argument("--every", type=int, default=20, help="use every N-th training input")
    args = ap.parse_args()
    if args.every < 1:
        raise SystemExit("--every must be >= 1")
    path = RESULTS / "expert_alone.json"
    res = json.loads(path.read_text()) if path.exists() else {"runs": {}}
    meta = metadata()
    res["meta"], res["every"] = meta, args.every
    for run in args.runs:
        if not (run / "model.json").exists() or not (run / "data.npz").exists():
            raise SystemExit(f"{run}: needs model.json and data.npz (a finished `gfnn locomotion` run folder)")
        header, arrays = read_model_file(run / "model.json")
        with np.load(run / "data.npz", allow_pickle=False) as d:
            if "x_train" not in d.files:
                raise SystemExit(f"{run / 'data.npz'}: no x_train array")
            x = d["x_train"][:: args.every]
        r = expert_alone(header, arrays, x)
        r.update(git_commit=meta["git_commit"], date=meta["date"], command=meta["command"])
        res["runs"][run_label(run)] = r
        print(run_label(run), "output rms(hW):", np.round(np.asarray(r["rms_wh"][-1]), 2).tolist())
    write_json(path, res)
    PAGE.write_text(page(res))
    print(f"wrote {path.relative_to(ROOT)} and {PAGE.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
