"""Why does our MLP do so much better than Table 3-2's? A probe of preprocessing choices.

    .venv/bin/python benchmarks/synthetic_probe.py [--steps 100000] [--seed 0] [--grid 1]

Trains the Table 3-1 model of the given grid side on the three Table 3-2 problems (stored
dataset of ``--seed``, same initialisation and batches as the main run) under variants of
the preprocessing that the thesis text might not have meant, all in one stack:

* ``paper``     inputs and output normalised by the training mean/std (the main run);
* ``raw_y``     inputs normalised, output left in function units;
* ``raw_xy``    neither inputs nor output normalised;
* ``gamma_in``  the network's input is the squashed sigmoid(normalised x) (gamma itself).

Writes ``benchmarks/results/synthetic_probe.json`` (atomic).
"""

from __future__ import annotations

import argparse
import datetime as _dt
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
VARIANTS = ("paper", "raw_y", "raw_xy", "gamma_in")


def main(argv=None) -> None:
    import torch

    from gfnn.bench.synth_problems import PROBLEMS, dense_grid, stored_dataset
    from gfnn.bench.synth_stack import Normaliser, Replica, predict, train_stack
    from gfnn.bench.synthetic import MODELS_T31, T32_PROBLEMS, abs_error_stats, git_commit, machine, write_json_atomic

    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=100_000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--grid", type=int, default=1)
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "synthetic_probe.json")
    a = ap.parse_args(argv)
    torch.set_num_threads(1)
    grid, hidden = next((g, h) for g, h in MODELS_T31 if g[0] == a.grid)
    data_root = ROOT / "benchmarks" / "data" / "synthetic"

    reps, meta = [], []
    for p in T32_PROBLEMS:
        d = stored_dataset(PROBLEMS[p], a.seed, data_root)
        base = Normaliser.fit(d["x_train"], d["y_train"])
        for v in VARIANTS:
            xt = d["x_train"]
            if v == "gamma_in":
                xt = base.gamma(d["x_train"], "sigmoid")
            r = Replica(xt, d["y_train"], "sigmoid", init_seed=a.seed, batch_seed=a.seed, tag={"problem": p, "variant": v})
            n = r.norm
            if v == "raw_y":
                r.norm = Normaliser(n.x_mean, n.x_std, 0.0, 1.0, n.x_min, n.x_max)
            elif v in ("raw_xy", "gamma_in"):
                # identity on x; gamma of the GFNN is still sigmoid(normalised raw x) for raw_xy
                r.norm = Normaliser(np.zeros(2), np.ones(2), 0.0 if v == "raw_xy" else n.y_mean,
                                    1.0 if v == "raw_xy" else n.y_std, n.x_min, n.x_max)
            reps.append(r)
            meta.append((p, v, d, base))
    if a.grid > 1:
        raise SystemExit("the probe's raw-input variants only make sense for the MLP (gamma needs the normalised input)")
    t0 = time.time()
    models, info = train_stack(reps, grid, hidden, a.steps, compile=True,
                               progress=lambda s: print(f"step {s} ({time.time() - t0:.0f} s)", flush=True) if s % 10_000 == 0 else None)
    out = {"command": " ".join([".venv/bin/python", "benchmarks/synthetic_probe.py", *sys.argv[1:]]),
           "git_commit": git_commit(ROOT), "date": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
           "machine": machine(), "steps": a.steps, "seed": a.seed,
           "grid": list(grid), "hidden": list(hidden), "seconds": info["seconds"], "results": {}}
    for m, r, (p, v, d, base), mse in zip(models, reps, meta, info["final_train_mse"]):
        xt, xd = d["x_test"], dense_grid(PROBLEMS[p].region, 200)[2]
        if v == "gamma_in":
            xt, xd_in = base.gamma(xt, "sigmoid"), base.gamma(xd, "sigmoid")
        else:
            xd_in = xd
        e = np.abs(predict(m, xt, r.norm, "sigmoid") - d["y_test"])
        ed = np.abs(predict(m, xd_in, r.norm, "sigmoid") - PROBLEMS[p].fn(xd[:, 0], xd[:, 1]))
        out["results"].setdefault(p, {})[v] = {**{k: abs_error_stats(e)[k] for k in ("median", "mean", "sd")},
                                               "dense_mean": float(ed.mean()), "final_train_mse_model_units": mse}
        print(p, v, f"mean {e.mean():.4g} dense {ed.mean():.4g}", flush=True)
    write_json_atomic(a.out, out)


if __name__ == "__main__":
    main()
