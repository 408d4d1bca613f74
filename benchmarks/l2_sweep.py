"""L2 sweep: which reading of the thesis's lambda (1.0 in ch. 4, 100 in ch. 5) is sensible?

Eq. A.10 writes ``L' = L + lambda ||theta||^2``. Taken literally (``l2_reading="sum"``) the
term grows with the parameter count T; the trainer's default ``"mean"`` divides by T.
This script trains a small GFNN (3x3 grid) on a synthetic 2-D regression — the Ackley
function (eq. 3.15) on [-5, 5]^2, 320 noiseless training points as in §3.3 (200 per
region with an 80/20 split there; more here so that the validation is not the noise),
gamma = sigmoid of the normalised inputs as in §3.3 — for lambda in {0.01, 1, 100} under
each reading, over the weights only and over weights and biases, plus lambda = 0, and reports the validation MSE on 4 000 held-out points.

Run (about 3-4 min on one core)::

    .venv/bin/python benchmarks/l2_sweep.py

Writes ``benchmarks/results/l2_sweep.json``, ``docs/results/l2_sweep.png`` and
``docs/results/l2_sweep.md`` (atomically).
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import math
import os
import platform
import sys
import time
from pathlib import Path

import torch

from gfnn.provenance import cpu_name, git_commit

ROOT = Path(__file__).resolve().parents[1]
LAMBDAS = (0.01, 1.0, 100.0)
READINGS = ("mean", "sum")


def ackley(x: torch.Tensor) -> torch.Tensor:
    """Eq. 3.15 (a = 20, b = 0.2, c = 2 pi) on the columns of x (N, 2) -> (N, 1)."""
    r = torch.sqrt((x ** 2).sum(1, keepdim=True) / 50.0)
    c = torch.cos(2 * math.pi * x).sum(1, keepdim=True) / 2.0
    return -20.0 * torch.exp(-r) - torch.exp(c) + math.e + 20.0


def make_data(n_train: int, n_val: int, seed: int):
    g = torch.Generator().manual_seed(seed)
    x = torch.rand(n_train + n_val, 2, generator=g, dtype=torch.float64) * 10 - 5
    y = ackley(x)
    xt, yt = x[:n_train], y[:n_train]
    xm, xs = xt.mean(0), xt.std(0)
    ym, ys = yt.mean(0), yt.std(0)

    def pack(a, b):
        xn = ((a - xm) / xs).float()
        return {"x": xn, "gamma": torch.sigmoid(xn), "y": ((b - ym) / ys).float()}

    return pack(xt, yt), pack(x[n_train:], y[n_train:])


def run_one(reading: str, lam: float, biases: bool, data, val, args, seed: int) -> dict:
    import gfnn
    from gfnn.train import TrainConfig, regularised_parameters, train

    torch.manual_seed(seed)
    model = gfnn.GFNN(2, 1, hidden=tuple(args.hidden), grid_sizes=(3, 3), periodic=False)
    cfg = TrainConfig(steps=args.steps, batch_size=32, lr=1e-3, l2=lam, l2_reading=reading,
                      l2_biases=biases, seed=seed, progress=False, log_every=args.steps // 10,
                      val_every=args.steps // 10, checkpoint_every=0)
    t0 = time.perf_counter()
    res = train(model, data, cfg, val_data=val)
    wall = time.perf_counter() - t0
    reg = [p for _, p in regularised_parameters(model)]  # rms over the weights
    n_reg = sum(p.numel() for p in reg)
    with torch.no_grad():
        rms_w = math.sqrt(sum(float((p ** 2).sum()) for p in reg) / n_reg)
    train_mse = float(torch.mean((model(data["x"], data["gamma"]) - data["y"]) ** 2).detach())
    return {
        "reading": reading, "lambda": lam, "biases": biases, "seed": seed,
        "l2_parameters": res.l2_parameters,
        "coefficient_per_sum": (lam / res.l2_parameters if reading == "mean" else lam) if lam else 0.0,
        "val_mse": res.val_loss, "train_mse": train_mse, "rms_weight": rms_w,
        "regularised_parameters": n_reg, "wall_s": wall,
        "curve": [[r["step"], r["val_loss"]] for r in res.history if r["val_loss"] is not None],
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=2500)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    ap.add_argument("--hidden", type=int, nargs="+", default=[32, 32])
    ap.add_argument("--n-train", type=int, default=320)
    ap.add_argument("--n-val", type=int, default=4000)
    ap.add_argument("--json", type=Path, default=ROOT / "benchmarks/results/l2_sweep.json")
    ap.add_argument("--md", type=Path, default=ROOT / "docs/results/l2_sweep.md")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)

    from gfnn.train.checkpoint import atomic_write_bytes, atomic_write_text

    settings = [("none", 0.0, False)] + [(r, lam, b) for b in (False, True)
                                         for r in READINGS for lam in LAMBDAS]
    runs = []
    t0 = time.perf_counter()
    for seed in args.seeds:
        data, val = make_data(args.n_train, args.n_val, seed)
        for reading, lam, biases in settings:
            rec = run_one("mean" if reading == "none" else reading, lam, biases, data, val,
                          args, seed)
            rec["reading"] = reading
            runs.append(rec)
            print(f"seed {seed} {reading:>4} {'w+b' if biases else 'w'} lambda={lam:<6g} val {rec['val_mse']:.4f} "
                  f"train {rec['train_mse']:.4f} rms(w) {rec['rms_weight']:.4f} "
                  f"({rec['wall_s']:.1f}s)", flush=True)
    total = time.perf_counter() - t0

    summary = []
    for reading, lam, biases in settings:
        sel = [r for r in runs
               if r["reading"] == reading and r["lambda"] == lam and r["biases"] == biases]
        summary.append({
            "reading": reading, "lambda": lam, "biases": biases,
            "val_mse_mean": sum(r["val_mse"] for r in sel) / len(sel),
            "val_mse_min": min(r["val_mse"] for r in sel),
            "val_mse_max": max(r["val_mse"] for r in sel),
            "train_mse_mean": sum(r["train_mse"] for r in sel) / len(sel),
            "rms_weight_mean": sum(r["rms_weight"] for r in sel) / len(sel),
        })
    out = {
        "benchmark": "l2_sweep",
        "command": " ".join([".venv/bin/python", "benchmarks/l2_sweep.py", *(argv or sys.argv[1:])]),
        "git_commit": git_commit(ROOT),
        "date": dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds"),
        "machine": {"platform": platform.platform(), "processor": cpu_name(),
                    "cpus": os.cpu_count(), "torch": torch.__version__, "threads": 1},
        "seeds": args.seeds,
        "problem": {"function": "ackley (eq. 3.15)", "region": [[-5, 5], [-5, 5]],
                    "n_train": args.n_train, "n_val": args.n_val,
                    "gamma": "sigmoid of normalised inputs", "targets": "normalised"},
        "model": {"type": "GFNN", "grid_sizes": [3, 3], "hidden": args.hidden,
                  "regularised_parameters": runs[0]["regularised_parameters"]},
        "train": {"steps": args.steps, "batch_size": 32, "lr": 1e-3, "optimizer": "adam-fused",
                  "l2_covers": "weights only (biases=false) or weights and biases (true)"},
        "total_wall_s": total,
        "summary": summary,
        "runs": runs,
    }
    args.json.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(args.json, json.dumps(out, indent=1) + "\n")

    png = args.md.with_suffix(".png")
    atomic_write_bytes(png, plot(runs, settings, args))
    atomic_write_text(args.md, page(out, png.name))
    print(f"wrote {args.json}, {args.md}, {png} in {total:.0f} s")
    return 0


def plot(runs, settings, args) -> bytes:
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(12, 4.2))
    colors = {"none": "k", "mean": "tab:blue", "sum": "tab:red"}
    for reading in READINGS:
        for biases, ls in ((False, "-"), (True, "--")):
            ys = [[r["val_mse"] for r in runs if r["reading"] == reading
                   and r["lambda"] == lam and r["biases"] == biases] for lam in LAMBDAS]
            a.plot(LAMBDAS, [sum(y) / len(y) for y in ys], "o" + ls, color=colors[reading],
                   label=f"lambda * {reading}(theta^2), {'weights+biases' if biases else 'weights'}")
            for lam, y in zip(LAMBDAS, ys):
                a.scatter([lam] * len(y), y, color=colors[reading], s=8, alpha=0.5)
    base = [r["val_mse"] for r in runs if r["reading"] == "none"]
    a.axhline(sum(base) / len(base), color="k", ls=":", label="no L2")
    a.set_xscale("log")
    a.set_yscale("log")
    a.set_xlabel("lambda")
    a.set_ylabel("validation MSE (normalised targets)")
    a.set_title("GFNN 3x3 on Ackley: final validation loss")
    a.legend(fontsize=7)
    seed0 = args.seeds[0]
    for reading, lam, biases in settings:
        if biases:
            continue
        r = next(r for r in runs if r["reading"] == reading and r["lambda"] == lam
                 and r["biases"] == biases and r["seed"] == seed0)
        steps, vals = zip(*r["curve"])
        ls = {0.01: ":", 1.0: "-", 100.0: "--", 0.0: "-"}[lam]
        b.plot(steps, vals, ls, color=colors[reading], label=f"{reading} {lam:g}")
    b.set_yscale("log")
    b.set_xlabel("step")
    b.set_ylabel("validation MSE")
    b.set_title(f"validation curves, weights only (seed {seed0})")
    b.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    return buf.getvalue()


def page(out: dict, png: str) -> str:
    rows = "\n".join(
        f"| {s['reading']} | {'weights+biases' if s['biases'] else 'weights'} | {s['lambda']:g} "
        f"| {s['val_mse_mean']:.4f} ({s['val_mse_min']:.4f}-{s['val_mse_max']:.4f}) "
        f"| {s['train_mse_mean']:.4f} | {s['rms_weight_mean']:.4f} |" for s in out["summary"])
    m = out["machine"]
    return f"""# L2 sweep: reading the thesis's lambda

Generated by `{out['command']}` at commit `{out['git_commit'][:12]}` on {out['date']}
({m['platform']}, {m['cpus']} CPUs, torch {m['torch']}, 1 thread; seeds {out['seeds']};
{out['total_wall_s']:.0f} s in all). Raw numbers: `benchmarks/results/l2_sweep.json`.

Setup: GFNN 3x3, hidden {out['model']['hidden']}, {out['model']['regularised_parameters']}
weights (plus the per-expert biases when they are regularised too); Ackley (eq. 3.15) on
[-5, 5]^2, {out['problem']['n_train']} training / {out['problem']['n_val']} validation
points, inputs and targets normalised, gamma = sigmoid(normalised x); Adam (fused), lr 1e-3,
batch 32, {out['train']['steps']} steps. The L2 term is `lambda * mean(theta^2)` ("mean", the
trainer's default) or `lambda * sum(theta^2)` ("sum", eq. A.10 literally), over the weights
(default) or over weights and biases (the thesis's theta, app. A.1).

![validation loss against lambda]({png})

| reading | covers | lambda | val MSE mean (min-max over seeds) | train MSE | rms weight |
|---|---|---|---|---|---|
{rows}

"rms weight" is the root mean square of the weights (not the biases) at the end. A
validation MSE of 1 is what a constant prediction of the (normalised) mean gives. See
`docs/training.md` ("The L2 reading") for the conclusions.
"""


if __name__ == "__main__":
    sys.exit(main())
