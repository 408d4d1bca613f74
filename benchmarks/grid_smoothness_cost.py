"""Training-step time with and without the grid-smoothness penalty (``TrainConfig.grid_smoothness``).

    .venv/bin/python benchmarks/grid_smoothness_cost.py [--rounds 4] [--steps 100] [--threads 1]

The locomotion GFNN (Table 4-1: 210 -> 512 -> 512 -> 351, cubic 3x3, batch 32, SSE, L2 1.0,
fused Adam; :func:`gfnn.locomotion.train_steps.measure`) trained for ``--steps`` steps after 20
warm-up steps with lambda_s = 0 and lambda_s = 100 (the entry ``gfnn_cubic_3x3_smooth``), the
two alternating in order every round; the number is the median of per-round time ratios
(smooth / plain) with a bootstrap 95 % CI. Writes benchmarks/results/grid_smoothness_cost.json
and docs/results/grid_smoothness_cost.md. No thesis number: the penalty is ours.
"""

from __future__ import annotations

import argparse
import os

import numpy as np

from _common import RESULTS, ROOT, metadata, ratio_ci, write_json
from gfnn.locomotion.train_steps import measure

SETTINGS = {"plain": 0.0, "smooth": 100.0}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rounds", type=int, default=4)
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    meta = metadata()   # before the readings: its load average is the one at the start
    meta["machine"]["torch_threads"] = args.threads
    ms = {k: [] for k in SETTINGS}
    for r in range(args.rounds):
        for k in (list(SETTINGS) if r % 2 == 0 else list(SETTINGS)[::-1]):
            ms[k].append(measure("gfnn_cubic_3x3", True, args.steps, args.threads, grid_smoothness=SETTINGS[k])["ms_per_step"])
            print(r, k, round(ms[k][-1], 2), flush=True)
    meta["load_avg_at_end"] = os.getloadavg()
    res = {"meta": meta, "steps_per_reading": args.steps, "lambda_s": SETTINGS["smooth"],
           "ms_per_step": ms, "median_ms_per_step": {k: float(np.median(v)) for k, v in ms.items()},
           "slowdown": ratio_ci(np.array(ms["smooth"]), np.array(ms["plain"]))}
    write_json(RESULTS / "grid_smoothness_cost.json", res)
    m, sd = res["meta"], res["slowdown"]
    lines = [
        "# Training-step cost of the grid-smoothness penalty", "",
        f"Made by `{m['command']}` at commit `{m['git_commit'][:7]}`{' (uncommitted changes)' if m['git_dirty'] else ''}, "
        f"{m['date']}, on {m['machine']['cpu']} ({m['machine']['cores']} cores; load average "
        f"{m['machine']['load_avg_at_start'][0]:.1f} at the start, {m['load_avg_at_end'][0]:.1f} at the end), "
        f"torch {m['machine']['torch']}, {args.threads} torch thread(s).", "",
        "The locomotion GFNN (cubic 3x3, 512x2, batch 32, SSE, L2 1.0, fused Adam) trained for "
        f"{args.steps} steps after 20 warm-up steps per reading, lambda_s = 0 and 100 alternating "
        "every round (docs/training.md \"Grid smoothness\"). No thesis number: the penalty is ours.", "",
        "| setting | ms/step (median) | per round |", "|---|---|---|",
        *[f"| {k} (lambda_s {SETTINGS[k]:g}) | {res['median_ms_per_step'][k]:.1f} | "
          f"{', '.join(f'{v:.1f}' for v in ms[k])} |" for k in SETTINGS],
        "", f"Slowdown (smooth / plain, median of per-round ratios): **{sd['ratio']:.2f}**, 95 % CI "
        f"[{sd['ci95'][0]:.2f}, {sd['ci95'][1]:.2f}] over {sd['rounds']} rounds (with this few rounds the interval "
        "is close to the range of the per-round ratios).", "",
    ]
    page = ROOT / "docs" / "results" / "grid_smoothness_cost.md"
    tmp = page.with_suffix(".md.tmp")
    tmp.write_text("\n".join(lines))
    os.replace(tmp, page)


if __name__ == "__main__":
    main()
