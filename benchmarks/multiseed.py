"""Several seeds in one process: S models stepped one after another vs one ``torch.func.vmap`` step.

    .venv/bin/python benchmarks/multiseed.py [--rounds 9] [--inner 3] [--seeds 3 6] [--threads 1]
    .venv/bin/python benchmarks/multiseed.py --page-only   # figure and page again from the committed JSON

Issue 5's compute plan suggests training several seeds of a locomotion entry in one process
(e.g. with ``torch.func``). This measures what that buys on the CPU before anything is built on
it. Quadruped-size models (Table 4-1: 210 -> 512 -> 512 -> 351, batch 32 per seed, dropout 0.3,
the locomotion trainer's defaults): GFNN cubic 3x3 and MANN 8. One *seed-step* is forward + MSE
backward + fused Adam step of one model on its own batch.

* ``sequential``: S independent models, each with its own fused Adam, stepped in turn (what
  S queue jobs do, minus the data sampling and logging both variants would share);
* ``vmap``: the S models' parameters stacked (``torch.func.stack_module_state``), one
  ``vmap(functional_call)`` forward over (S, 32, ...) inputs with dropout drawn per seed
  (``randomness="different"``), the sum of the S losses backpropagated once, one fused Adam
  over the stacked tensors. Each seed's gradient is exactly its own loss's (the losses share
  no parameters). GFNN's expert weights are computed for all S x 32 rows in one call outside
  the vmap (the input checks of :func:`gfnn.grid.sparse_grid_weights` are data-dependent control
  flow, which vmap refuses; the weights depend only on the data, not on the parameters).

Both variants run on the trainer's memory setting (:func:`gfnn.train.memory.retain_freed_memory`).
Rounds alternate the variants; the reported number is the median of per-round ratios
(sequential / vmap time per seed-step, > 1 means vmap is faster) with a bootstrap 95 % CI.
Writes benchmarks/results/multiseed.json, docs/results/multiseed.png (the speed-ups with their
CIs) and docs/results/multiseed.md.
"""

from __future__ import annotations

import argparse
import copy
import math
import os
from pathlib import Path

import numpy as np
import torch
from torch.func import functional_call, stack_module_state, vmap

from _common import ROOT, RESULTS, interleaved, metadata, ratio_ci, rebuild_page, write_json
from gfnn.nn import GFNN, MANN
from gfnn.nn.blend import Mixture
from gfnn.train.memory import retain_freed_memory

DIMS = (210, 351, (512, 512))
BATCH = 32
DROPOUT = 0.3
MODELS = {
    "gfnn_cubic_3x3": lambda dropout=DROPOUT: GFNN(DIMS[0], DIMS[1], DIMS[2], (3, 3), dropout=dropout),
    "mann8": lambda dropout=DROPOUT: MANN(DIMS[0], DIMS[1], DIMS[2], 8, list(range(17)), dropout=dropout),
}
#: grid coordinates per row a model reads besides x (0: none, MANN gates on x itself)
GRID_DIMS = {"gfnn_cubic_3x3": 2, "mann8": 0}
JSON = RESULTS / "multiseed.json"
PAGE = ROOT / "docs" / "results" / "multiseed.md"
FIGURE = ROOT / "docs" / "results" / "multiseed.png"
DISCUSSION = ROOT / "benchmarks" / "multiseed_discussion.md"


class _DenseMixtureRun(torch.nn.Module):
    """A GFNN's layers on precomputed dense expert weights (vmap-able: no data checks)."""

    def __init__(self, model: GFNN):
        super().__init__()
        self.model = model

    def forward(self, x, wd):
        return self.model.run(x, Mixture(self.model.num_experts, wd, None), "outputs_dense")


def _data(S: int, K: int, seed: int = 0):
    g = torch.Generator().manual_seed(seed)
    x = torch.randn(S, BATCH, DIMS[0], generator=g)
    y = torch.randn(S, BATCH, DIMS[1], generator=g)
    gam = torch.rand(S, BATCH, K, generator=g) if K else None
    return x, y, gam


def _seed_loss(m, x, y, gam, i: int) -> torch.Tensor:
    """Seed i's MSE on its own model (GFNN reads its grid coordinates, MANN gates on x)."""
    out = m(x[i], gam[i]) if gam is not None else m(x[i])
    return torch.nn.functional.mse_loss(out, y[i])


def sequential_step(models, x, y, gam):
    opts = [torch.optim.Adam(m.parameters(), lr=1e-4, fused=True) for m in models]

    def step():
        for i, (m, opt) in enumerate(zip(models, opts)):
            opt.zero_grad(set_to_none=True)
            _seed_loss(m, x, y, gam, i).backward()
            opt.step()

    return step


def vmap_step(models, x, y, gam):
    S = len(models)
    first = models[0] if gam is not None else None
    wrapped = [_DenseMixtureRun(m) for m in models] if gam is not None else list(models)
    params, buffers = stack_module_state(wrapped)   # new stacked leaf tensors: the models stay as they are
    base = copy.deepcopy(wrapped[0]).to("meta")
    fn = vmap(lambda p, b, *a: functional_call(base, (p, b), a), randomness="different")
    opt = torch.optim.Adam(params.values(), lr=1e-4, fused=True)

    def step():
        opt.zero_grad(set_to_none=True)
        if first is not None:
            wd = first.mixture(gam.reshape(S * BATCH, -1)).dense().reshape(S, BATCH, -1)
            out = fn(params, buffers, x, wd)
        else:
            out = fn(params, buffers, x)
        ((out - y) ** 2).mean(dim=(1, 2)).sum().backward()
        opt.step()

    step.params, step.opt = params, opt
    return step


def check_same_gradients(name: str, S: int = 2) -> float:
    """vmap's gradients == the S separate models' gradients (dropout off, same inputs and
    initial weights): the largest absolute difference over every parameter of every seed,
    relative to that tensor's largest gradient."""
    torch.manual_seed(1)
    models = [MODELS[name](dropout=0.0) for _ in range(S)]
    x, y, gam = _data(S, GRID_DIMS[name], seed=1)
    vstep = vmap_step(models, x, y, gam)
    vstep.opt.step = lambda: None          # keep the gradients, skip the update
    vstep()
    for i, m in enumerate(models):
        _seed_loss(m, x, y, gam, i).backward()
    prefix = "model." if gam is not None else ""
    worst = 0.0
    for k, stacked in vstep.params.items():
        ref = torch.stack([dict(m.named_parameters())[k[len(prefix):]].grad for m in models])
        rel = float((stacked.grad - ref).abs().max() / ref.abs().max())
        worst = max(worst, rel if math.isfinite(rel) else math.inf)   # a NaN gradient is the worst case
    return worst


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rounds", type=int, default=9)
    ap.add_argument("--inner", type=int, default=3)
    ap.add_argument("--seeds", type=int, nargs="+", default=[3, 6])
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--page-only", action="store_true",
                    help="figure and page again from the committed JSON (nothing timed, the JSON untouched)")
    a = ap.parse_args(argv)
    if a.page_only:
        rebuild_page(JSON, write_page, (FIGURE, PAGE))
        return
    torch.set_num_threads(a.threads)
    retain_freed_memory()
    meta = metadata(seeds=[0])   # before the readings: its date and load average are the start's
    rows = []
    for name, make in MODELS.items():
        diff = check_same_gradients(name)
        for S in a.seeds:
            torch.manual_seed(0)
            models = [make() for _ in range(S)]
            x, y, gam = _data(S, GRID_DIMS[name])
            fns = {"sequential": sequential_step(models, x, y, gam), "vmap": vmap_step(models, x, y, gam)}
            t = interleaved(fns, rounds=a.rounds, inner=a.inner, warmup=2)
            r = ratio_ci(t["sequential"], t["vmap"])
            rows.append({
                "model": name, "seeds": S, "batch_per_seed": BATCH,
                "ms_per_seed_step": {k: float(1e3 * np.median(v) / S) for k, v in t.items()},
                "speedup_vmap": r, "gradient_max_rel_diff": diff,
            })
            print(f"{name:15s} S={S}: sequential {rows[-1]['ms_per_seed_step']['sequential']:.1f} ms, "
                  f"vmap {rows[-1]['ms_per_seed_step']['vmap']:.1f} ms per seed-step; "
                  f"speed-up {r['ratio']:.2f} [{r['ci95'][0]:.2f}, {r['ci95'][1]:.2f}]", flush=True)
    meta["machine"]["load_avg_at_end"] = os.getloadavg()
    out = {"meta": meta, "rows": rows}
    write_json(JSON, out)
    write_page(out)


def figure(out: dict, path: Path = FIGURE) -> Path:
    """The speed-up (sequential / vmap per seed-step) of each (model, seeds) row: median of the
    per-round ratios with its bootstrap 95 % CI (the JSON keeps no per-round times), and 1.0
    (no gain) as a line."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from gfnn.fsutil import save_figure

    rows = out["rows"]
    models = list(dict.fromkeys(r["model"] for r in rows))
    seeds = sorted({r["seeds"] for r in rows})
    colors = dict(zip(seeds, ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple")))
    w = 0.6 / max(len(seeds), 1)
    fig, ax = plt.subplots(figsize=(6.4, 3.4))
    for r in rows:
        s = r["speedup_vmap"]
        x = models.index(r["model"]) + (seeds.index(r["seeds"]) - (len(seeds) - 1) / 2) * w
        lo, hi = s["ci95"]
        ax.errorbar([x], [s["ratio"]], yerr=[[s["ratio"] - lo], [hi - s["ratio"]]], fmt="o", capsize=4,
                    color=colors.get(r["seeds"], "k"),
                    label=f"{r['seeds']} seeds in one step" if models.index(r["model"]) == 0 else None)
        ax.annotate(f"{s['ratio']:.2f}", (x, s["ratio"]), xytext=(6, 0), textcoords="offset points",
                    va="center", fontsize=8)
    ax.axhline(1.0, color="k", ls=":", lw=1, label="1.0: no gain")
    ax.set_xticks(range(len(models)), models)
    ax.set_xlim(-0.5, len(models) - 0.5)
    ax.set_ylabel("speed-up, sequential / vmap")
    rounds = sorted({r["speedup_vmap"]["rounds"] for r in rows})
    ax.set_title("vmap-stacked seeds vs one after another, per seed-step: median of per-round ratios,\n"
                 f"95 % bootstrap CI ({', '.join(map(str, rounds))} rounds; "
                 f"{out['meta']['machine']['torch_threads']} torch thread(s))", fontsize=9)
    ax.legend(fontsize=8, loc="upper right")
    fig.tight_layout()
    return save_figure(fig, path, dpi=100)


def _load_text(mc: dict) -> str:
    """The load averages of the "Made by" line. The committed run predates reading the metadata
    ahead of the rounds: its one reading, taken after them, is kept as the end's and its start's
    is null (not recorded)."""
    start, end = mc["load_avg_at_start"], mc["load_avg_at_end"]
    if start is None:
        return (f"load average {end[0]:.1f} at the end: this run read its metadata, date included, only after "
                "the rounds, so the start's load is not recorded; fixed in the script since")
    return f"load average {start[0]:.1f} at the start, {end[0]:.1f} at the end"


def page(out: dict) -> str:
    m = out["meta"]
    mc = m["machine"]
    lines = [
        "# Several seeds in one process (`torch.func.vmap`) vs one after another",
        "",
        f"Made by `{m['command']}` at commit `{m['git_commit'][:7]}`{' (dirty tree)' if m['git_dirty'] else ''}, "
        f"{m['date']}, on {mc['cpu']} ({mc['cores']} cores; {_load_text(mc)}), torch {mc['torch']}, "
        f"{mc['torch_threads']} torch thread(s).",
        "",
        "Issue 5's compute plan suggests training several seeds in one process. Quadruped-size models "
        "(210 -> 512 -> 512 -> 351, batch 32 per seed, dropout 0.3, fused Adam, the trainer's memory setting); "
        "a seed-step is one model's forward + MSE backward + Adam step. `sequential`: S models stepped in turn; "
        "`vmap`: the S models stacked and stepped as one (`torch.func.stack_module_state` + `vmap`, dropout per seed). "
        "Speed-up = sequential / vmap time per seed-step, median of per-round ratios with a bootstrap 95 % CI. "
        "`gradient diff`: vmap's gradients vs each separate model's on the same inputs and initial weights, dropout off: largest absolute difference over every parameter tensor of every seed, relative to that tensor's largest gradient (float32 rounding if the two compute the same thing). "
        "No thesis number: the thesis reports no training speed. Method: `benchmarks/multiseed.py` docstring.",
        "",
        "| model | seeds in one step | ms/seed-step sequential | ms/seed-step vmap | speed-up, 95 % CI | gradient diff |",
        "|---|---|---|---|---|---|",
    ]
    for r in out["rows"]:
        s = r["speedup_vmap"]
        lines.append(
            f"| {r['model']} | {r['seeds']} | {r['ms_per_seed_step']['sequential']:.1f} | "
            f"{r['ms_per_seed_step']['vmap']:.1f} | {s['ratio']:.2f} [{s['ci95'][0]:.2f}, {s['ci95'][1]:.2f}] "
            f"({s['rounds']} rounds) | {r['gradient_max_rel_diff']:.1e} |")
    lines += ["", f"![speed-up of the vmap step per model and number of seeds, with 95 % CIs]({FIGURE.name})"]
    lines += ["", "## Reading", "", DISCUSSION.read_text().strip() if DISCUSSION.exists() else "(no discussion yet)", ""]
    return "\n".join(lines)


def write_page(out: dict) -> None:
    """The figure, then the page that links it (its "Reading" section is the discussion file)."""
    from gfnn.fsutil import atomic_write_text

    figure(out, FIGURE)
    atomic_write_text(PAGE, page(out))

if __name__ == "__main__":
    main()
