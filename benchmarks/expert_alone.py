"""Each expert of a trained GFNN run alone on the training inputs: its weights' and biases' shares.

    .venv/bin/python benchmarks/expert_alone.py RUN_DIR [RUN_DIR ...] [--every 20]
    .venv/bin/python benchmarks/expert_alone.py --page-only   # figure and page again from the committed JSON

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
merged with the entries already there), docs/results/expert_alone.png (the output layer's two
grids per run) and docs/results/expert_alone.md. No thesis number: the analysis is ours.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

import numpy as np

from _common import RESULTS, ROOT, metadata, rebuild_page, write_json
from gfnn.grid import grid_weights, knots as grid_knots
from gfnn.io.modelfile import read_model_file
from gfnn.runtime.kernel import activate
from gfnn.runtime.normalize import NormStats

JSON = RESULTS / "expert_alone.json"
PAGE = ROOT / "docs" / "results" / "expert_alone.md"
FIGURE = ROOT / "docs" / "results" / "expert_alone.png"
#: the locomotion 3x3 grid's knots, as the page names them
DIRECTION = ("0: A = -pi", "1: straight", "2: A = +pi")
SPEED = ("0: standing", "1: VMax / 2", "2: VMax")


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


def _drawn_runs(res: dict) -> list[tuple[str, dict]]:
    """The runs the figure draws: those on a 2-D grid, in the page's order."""
    return [(k, r) for k, r in sorted(res["runs"].items()) if len(r["grid_sizes"]) == 2]


def figure(res: dict, path: Path = FIGURE) -> Path | None:
    """One row per run (2-D grids only), the output layer's rms of ``h W_e`` and of ``b_e`` as
    heatmaps over the grid, cell values written in, one log colour scale for every panel (the
    weights' part spans 0.1-100, the bias 0.1-1.5: one scale shows which of the two is large).
    None (nothing written) when no run has a 2-D grid."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm

    from gfnn.fsutil import save_figure

    runs = _drawn_runs(res)
    if not runs:
        return None
    grids = [(np.asarray(r["rms_wh"])[-1], np.asarray(r["rms_b"])[-1]) for _, r in runs]
    vals = np.concatenate([np.concatenate(g) for g in grids])
    pos = vals[vals > 0]
    norm = LogNorm(vmin=float(pos.min()) if len(pos) else 1e-3, vmax=float(max(vals.max(), 1e-3)))
    fig = plt.figure(figsize=(7.4, 2.9 * len(runs) + 0.4), layout="constrained")
    rows = fig.subfigures(len(runs), 1, squeeze=False)[:, 0]
    cmap = plt.get_cmap("viridis")
    for sub, (label, r), grid in zip(rows, runs, grids):
        sizes = tuple(r["grid_sizes"])
        locomotion = sizes == (3, 3)
        axes = sub.subplots(1, 2)
        for ax, v, what in zip(axes, grid, ("rms(h W_e): the weights' part", "rms(b_e): the bias")):
            g = v.reshape(sizes)
            im = ax.imshow(np.maximum(g, norm.vmin), cmap=cmap, norm=norm)
            for i in range(sizes[0]):
                for j in range(sizes[1]):
                    shade = cmap(norm(max(g[i, j], norm.vmin)))
                    light = 0.299 * shade[0] + 0.587 * shade[1] + 0.114 * shade[2] > 0.5
                    ax.text(j, i, f"{g[i, j]:.2f}", ha="center", va="center", fontsize=8,
                            color="black" if light else "white")
            ax.set_xticks(range(sizes[1]), SPEED if locomotion else range(sizes[1]), fontsize=7)
            ax.set_yticks(range(sizes[0]), DIRECTION if locomotion else range(sizes[0]), fontsize=7)
            ax.set_xlabel("axis 1 (speed)", fontsize=8)
            ax.set_title(what, fontsize=9)
        axes[0].set_ylabel("axis 0 (direction)", fontsize=8)
        sub.colorbar(im, ax=axes, shrink=0.85, label="rms (log scale)")
        sub.suptitle(f"{label} ({r['frames']} frames)", fontsize=10, fontweight="bold")
    fig.suptitle("Output layer, each expert alone on its run's training inputs\n"
                 "(normalised output units; one log colour scale for every panel)", fontsize=9)
    return save_figure(fig, path, dpi=100)


def page(res: dict) -> str:
    everies = sorted({r.get("every", res["every"]) for r in res["runs"].values()} or {res["every"]})
    mixed = len(everies) > 1   # runs made with different --every: each run's section says its own
    every = "k-th, given per run" if mixed else f"{everies[0]}-th"
    out = ["# Each expert alone: weights' and biases' shares of its output", "",
           "Made by `.venv/bin/python benchmarks/expert_alone.py RUN_DIR ...` (method: the",
           "script's docstring). Per run, every expert is fed the run's training inputs (every",
           f"{every}) with the grid coordinate at its knot, where the blend is that expert",
           "alone. The output layer is in normalised output units (the data's std is 1 per",
           "feature). The grids are 3x3 locomotion grids: axis 0 is the direction (0: A = -pi,",
           "1: straight ahead, 2: A = +pi), axis 1 the speed (0: standing, 1: VMax / 2, 2: VMax).",
           "No thesis number: the analysis is ours. Reading: the results page for locomotion,",
           "[\"What drives the corner experts' outputs\"](locomotion.md) (from",
           "`benchmarks/locomotion_discussion.md`).", ""]
    if _drawn_runs(res):
        out += [f"![Output layer per expert, rms(h W_e) and rms(b_e) on the grid, one row per run]({FIGURE.name})", ""]
    for label, r in sorted(res["runs"].items()):
        sizes = tuple(r["grid_sizes"])
        if len(sizes) != 2:
            out += [f"## {label}", "", "(not a 2-D grid: see the JSON)", ""]
            continue
        wh, b = np.asarray(r["rms_wh"]), np.asarray(r["rms_b"])
        last = len(wh) - 1
        out += [f"## {label}", "",
                f"{r['frames']} frames" + (f" (every {r.get('every', res['every'])}-th)" if mixed else "")
                + f"; made at commit `{r['git_commit'][:7]}`, {r['date']}.", "",
                "Output layer, rms of `h W_e` (the weights' part):", "", *_grid_table(wh[last], sizes, ".2f"), "",
                "Output layer, rms of `b_e` (the bias):", "", *_grid_table(b[last], sizes, ".2f"), "",
                "Ratio rms(b) / rms(h W) per layer (input, hidden, output):", ""]
        for i in range(len(wh)):
            out += [f"Layer {i}:", "", *_grid_table(b[i] / np.maximum(wh[i], 1e-12), sizes, ".2f"), ""]
    return "\n".join(out) + "\n"


def write_page(res: dict) -> None:
    """The figure, then the page that links it."""
    from gfnn.fsutil import atomic_write_text

    figure(res, FIGURE)
    atomic_write_text(PAGE, page(res))


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("runs", nargs="*", type=Path, help="run folders holding model.json and data.npz")
    ap.add_argument("--every", type=int, default=20, help="use every N-th training input")
    ap.add_argument("--page-only", action="store_true",
                    help="figure and page again from the committed JSON (no runs read, the JSON untouched)")
    args = ap.parse_args(argv)
    if args.page_only:
        if args.runs:
            ap.error("--page-only reads no run folders: give either RUN_DIRs or --page-only")
        rebuild_page(JSON, write_page, (FIGURE, PAGE), "run the analysis on a run folder first")
        return
    if not args.runs:
        ap.error("give at least one RUN_DIR (or --page-only to rebuild the figure and page from the JSON)")
    if args.every < 1:
        raise SystemExit("--every must be >= 1")
    path = JSON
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
        r.update(git_commit=meta["git_commit"], date=meta["date"], command=meta["command"], every=args.every)
        res["runs"][run_label(run)] = r
        print(run_label(run), "output rms(hW):", np.round(np.asarray(r["rms_wh"][-1]), 2).tolist())
    write_json(path, res)
    write_page(res)
    print(f"wrote {os.path.relpath(path, ROOT)}, {os.path.relpath(FIGURE, ROOT)} and {os.path.relpath(PAGE, ROOT)}")


if __name__ == "__main__":
    main()
