"""Training throughput of the expert-blending layer vs the naive per-sample weight blend.

    .venv/bin/python benchmarks/core_training.py [--rounds 7] [--threads 2] [--quick]

Quadruped-size models (Table 4-1: 210 -> 512 -> 512 -> 351): GFNN cubic 3x3 and MANN 8.
One training step = forward + MSE backward + fused Adam step. "naive" blends full weight
matrices per sample and then multiplies (what the PFNN and MANN reference code does): our
``strategy="weights"``; "ours" is ``strategy="auto"``. Also times every exact strategy on a
few grid/batch cases to back :func:`gfnn.nn.blend.choose_strategy`. Rounds alternate between
the variants; the reported number is the median of per-round ratios with a bootstrap CI.
Writes the ``training`` and ``strategies`` sections of benchmarks/results/core_training.json.
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

from _common import RESULTS, interleaved, metadata, ratio_ci, write_json
from gfnn.nn import GFNN, MANN
from gfnn.nn.bake import bake

DIMS = (210, 351, (512, 512))


def step_fn(model, B, strategy, gamma_dims, seed=0):
    g = torch.Generator().manual_seed(seed)
    x = torch.randn(B, DIMS[0], generator=g)
    y = torch.randn(B, DIMS[1], generator=g)
    gam = torch.rand(B, gamma_dims, generator=g) if gamma_dims else None
    opt = torch.optim.Adam(model.parameters(), lr=1e-4, fused=True)

    def step():
        opt.zero_grad(set_to_none=True)
        out = model(x, gam, strategy=strategy) if gam is not None else model(x, strategy=strategy)
        torch.nn.functional.mse_loss(out, y).backward()
        opt.step()

    return step


def training(rounds: int, quick: bool) -> list[dict]:
    rows = []
    for name, make, K in (
        ("gfnn_cubic_3x3", lambda: GFNN(DIMS[0], DIMS[1], DIMS[2], (3, 3)), 2),
        ("mann8", lambda: MANN(DIMS[0], DIMS[1], DIMS[2], 8, list(range(17))), 0),
    ):
        for B in (32, 256):
            torch.manual_seed(0)
            m = make()
            fns = {"ours": step_fn(m, B, "auto", K), "naive": step_fn(m, B, "weights", K)}
            t = interleaved(fns, rounds=rounds, inner=1 if quick else 2)
            r = ratio_ci(t["naive"], t["ours"])  # time ratio naive/ours = speed-up
            rows.append({
                "model": name, "batch": B,
                "samples_per_s": {k: float(B / np.median(v)) for k, v in t.items()},
                "speedup_vs_naive": r,
            })
            print(f"{name:16s} B={B:4d}  ours {rows[-1]['samples_per_s']['ours']:8.0f}/s  naive "
                  f"{rows[-1]['samples_per_s']['naive']:8.0f}/s  x{r['ratio']:.2f} {r['ci95']}")
    return rows


def strategies(rounds: int) -> list[dict]:
    """Forward+backward time of each exact strategy (smaller layers: 128 x 2 hidden)."""
    rows = []
    torch.manual_seed(0)
    base = GFNN(64, 64, (128, 128), (3, 3))
    cases = [("cubic 3x3", base), ("cubic 8x8", GFNN(64, 64, (128, 128), (8, 8))),
             ("linear 11x11", bake(base, (11, 11), "linear")), ("constant 11x11", bake(base, (11, 11), "constant"))]
    for label, m in cases:
        for B in (1, 32, 256):
            x, g = torch.randn(B, 64), torch.rand(B, 2)

            def run(s, m=m, x=x, g=g):
                m.zero_grad(set_to_none=True)
                m(x, g, strategy=s).sum().backward()

            fns = {s: (lambda s=s: run(s)) for s in ("outputs_dense", "outputs_sparse", "weights")}
            t = interleaved(fns, rounds=rounds, inner=3)
            med = {k: float(np.median(v) * 1e3) for k, v in t.items()}
            from gfnn.nn.blend import choose_strategy

            picks = {choose_strategy(m.mixture(g), L.in_features, L.out_features) for L in m.layers}
            rows.append({"case": label, "batch": B, "ms": med, "fastest": min(med, key=med.get),
                         "auto_picks": sorted(picks)})
            print(f"{label:15s} B={B:4d} " + "  ".join(f"{k} {v:7.2f}ms" for k, v in med.items()) + f"  auto={rows[-1]['auto_picks']}")
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args(argv)
    torch.set_num_threads(a.threads)
    out = {"meta": metadata(seeds=[0]), "training": training(a.rounds, a.quick), "strategies": strategies(a.rounds)}
    write_json(RESULTS / "core_training.json", out)


if __name__ == "__main__":
    main()
