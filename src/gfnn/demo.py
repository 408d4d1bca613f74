"""``gfnn demo``: the main job on embedded data, in a couple of minutes on a laptop CPU.

Trains a GFNN 5x5 (18, 18 hidden: 10 375 parameters) and an MLP of the same size
(100, 100: 10 501 parameters) on the small-region Ackley problem of thesis §3.3 (Table 3-2,
all data generated, nothing downloaded), prints their test errors beside the thesis's, and
writes a plot of both reconstructions and their error maps. The full reproduction is
``gfnn bench synthetic`` (see docs/results/synthetic.md).
"""

from __future__ import annotations

from pathlib import Path

import typer


def demo(
    out: Path = typer.Option(Path("demo_out"), help="folder for the plot and the JSON summary"),
    steps: int = typer.Option(20_000, min=1, help="training steps per model (the thesis uses 100 000)"),
    seed: int = typer.Option(0, help="seed of the data sample, initialisation and batches"),
) -> None:
    """Train a GFNN and an MLP on a synthetic 2-D function and compare them."""
    import json

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    import torch
    from rich.console import Console
    from rich.progress import Progress
    from rich.table import Table

    from gfnn.bench.synth_problems import ackley, dense_grid
    from gfnn.bench.synth_stack import predict
    from gfnn.bench.synthetic import DENSE_N, run_problem
    from gfnn.fsutil import atomic_path, atomic_write_text

    torch.set_num_threads(1)  # tiny models: more threads only add synchronisation cost
    console = Console()
    region = ((-1.0, 1.0), (-1.0, 1.0))
    models = [("MLP 100x2", (1, 1), (100, 100), 0.424), ("GFNN 5x5 18x2", (5, 5), (18, 18), 0.052)]
    results = []
    with Progress(console=console) as bar:
        for name, grid, hidden, _ in models:
            task = bar.add_task(f"training {name}", total=steps)
            results.append(
                run_problem(ackley, region, grid, hidden, steps=steps, seed=seed,
                            progress=lambda n, t=task: bar.update(t, completed=n))
            )
            bar.update(task, completed=steps)

    table = Table(title=f"Ackley, small region [-1, 1]^2: |error| after {steps} steps, seed {seed}",
                  caption=f"test: held-out sample; grid: {DENSE_N}x{DENSE_N} grid over the region; thesis: "
                          "its test mean after 100 000 steps")
    for col in ("model", "params", "test mean", "median", "grid mean", "thesis", "train s"):
        table.add_column(col, justify="right")
    for (name, *_, thesis), r in zip(models, results):
        table.add_row(name, f"{r['params']:,}", f"{r['mean']:.3f}", f"{r['median']:.3f}",
                      f"{r['dense']['mean']:.3f}", f"{thesis:.3f}", f"{r['seconds']:.0f}")
    console.print(table)
    ratio = results[0]["dense"]["mean"] / max(results[1]["dense"]["mean"], 1e-12)
    console.print(f"GFNN grid error is {ratio:.1f}x smaller than the MLP's." if ratio > 1
                  else f"The MLP's dense-grid error is {1 / ratio:.1f}x smaller than the GFNN's.")

    out.mkdir(parents=True, exist_ok=True)
    n = DENSE_N   # the table's grid: the panels' means are its "grid mean"
    _, _, xy = dense_grid(region, n)  # rows of xy in C order over (x index, y index)
    truth = ackley(xy[:, 0], xy[:, 1]).reshape(n, n).T  # image rows = y
    fig, axes = plt.subplots(2, 3, figsize=(11, 6.5))
    axes[0, 0].imshow(truth, origin="lower", extent=(-1, 1, -1, 1), cmap="viridis")
    axes[0, 0].set_title("Ackley (truth)")
    axes[1, 0].axis("off")
    lines = [f"|error| after {steps:,} steps (seed {seed})", "", "test mean (thesis, 100k steps):"]
    lines += [f"  {name}: {r['mean']:.3f} ({thesis:.3f})" for (name, *_, thesis), r in zip(models, results)]
    params = ", ".join(f"{r['params']:,}" for r in results)
    lines += ["", f"parameters: {params}"]
    axes[1, 0].text(0.0, 0.95, "\n".join(lines), va="top", ha="left", family="monospace", fontsize=9,
                    transform=axes[1, 0].transAxes)
    for j, ((name, *_), r) in enumerate(zip(models, results), start=1):
        pred = predict(r["model"], xy, r["normaliser"], r["gamma_map"]).reshape(n, n).T
        axes[0, j].imshow(pred, origin="lower", extent=(-1, 1, -1, 1), cmap="viridis",
                          vmin=truth.min(), vmax=truth.max())
        axes[0, j].set_title(f"{name}")
        im = axes[1, j].imshow(np.abs(pred - truth), origin="lower", extent=(-1, 1, -1, 1), cmap="magma", vmin=0, vmax=1.0)
        axes[1, j].set_title(f"|error|, grid mean {np.abs(pred - truth).mean():.3f}", fontsize=10)
    fig.colorbar(im, ax=axes[1, 1:].tolist(), shrink=0.8)
    png = out / "demo_ackley_small.png"
    with atomic_path(png, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=80)
    plt.close(fig)
    summary = {
        "problem": "ackley_small", "region": region, "steps": steps, "seed": seed,
        "models": [{k: r[k] for k in ("grid", "hidden", "params", "median", "mean", "sd", "seconds")}
                   | {"dense_mean": r["dense"]["mean"], "thesis_mean": m[3]} for m, r in zip(models, results)],
    }
    atomic_write_text(out / "demo_summary.json", json.dumps(summary, indent=2))
    console.print(f"wrote {png} and {out / 'demo_summary.json'}")
