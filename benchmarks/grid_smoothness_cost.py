"""Training-step time with and without the grid-smoothness penalty (``TrainConfig.grid_smoothness``).

    .venv/bin/python benchmarks/grid_smoothness_cost.py [--rounds 4] [--steps 100] [--threads 1]
    .venv/bin/python benchmarks/grid_smoothness_cost.py --page-only   # figure and page again from the committed JSON

The locomotion GFNN (Table 4-1: 210 -> 512 -> 512 -> 351, cubic 3x3, batch 32, SSE, L2 1.0,
fused Adam; :func:`gfnn.locomotion.train_steps.measure`) trained for ``--steps`` steps after 20
warm-up steps with lambda_s = 0 and lambda_s = 100 (the entry ``gfnn_cubic_3x3_smooth``), the
two alternating in order every round; the number is the median of per-round time ratios
(smooth / plain) with a bootstrap 95 % CI. Writes benchmarks/results/grid_smoothness_cost.json,
docs/results/grid_smoothness_cost.png (every reading and the per-round ratios) and
docs/results/grid_smoothness_cost.md. No thesis number: the penalty is ours.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import numpy as np

from _common import RESULTS, ROOT, metadata, ratio_ci, rebuild_page, write_json

SETTINGS = {"plain": 0.0, "smooth": 100.0}
JSON = RESULTS / "grid_smoothness_cost.json"
PAGE = ROOT / "docs" / "results" / "grid_smoothness_cost.md"
FIGURE = ROOT / "docs" / "results" / "grid_smoothness_cost.png"


def _root_command(cmd: str) -> str:
    """The recorded command as one pastes it at the repository root: the first run recorded the
    script's bare name, as run from ``benchmarks/`` (before ``_common.command`` made it
    root-relative)."""
    name = Path(__file__).name
    parts = cmd.split(" ", 2)
    if len(parts) >= 2 and parts[1] == name:
        parts[1] = f"benchmarks/{name}"
    return " ".join(parts)


def figure(res: dict, path: Path = FIGURE) -> Path:
    """Left: every reading's ms/step by round, plain and smooth, with each setting's median as a
    line. Right: the per-round ratio smooth / plain, its median and the bootstrap 95 % CI."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from gfnn.fsutil import save_figure

    ms = {k: np.asarray(v, float) for k, v in res["ms_per_step"].items()}
    rounds = np.arange(1, len(ms["plain"]) + 1)
    colors = {"plain": "tab:blue", "smooth": "tab:red"}
    lam = {"plain": 0.0, "smooth": res["lambda_s"]}
    fig, (a, b) = plt.subplots(1, 2, figsize=(8.4, 3.2))
    for k, v in ms.items():
        a.plot(rounds, v, "o", color=colors[k], label=f"{k} (lambda_s {lam[k]:g})")
        a.axhline(res["median_ms_per_step"][k], color=colors[k], ls="--", lw=1)
    a.set_xticks(rounds)
    a.set_xlabel("round (the order alternates every round)")
    a.set_ylabel("ms per training step")
    a.set_ylim(0, 1.08 * max(v.max() for v in ms.values()))
    a.set_title(f"each reading ({res['steps_per_reading']} steps); dashed: median", fontsize=9)
    a.legend(fontsize=8, loc="lower right")
    sd = res["slowdown"]
    b.axhspan(*sd["ci95"], color="tab:gray", alpha=0.25, label=f"95 % CI [{sd['ci95'][0]:.2f}, {sd['ci95'][1]:.2f}]")
    b.axhline(sd["ratio"], color="k", lw=1.2, label=f"median {sd['ratio']:.2f}")
    b.axhline(1.0, color="k", ls=":", lw=1, label="no cost (1.0)")
    ratios = ms["smooth"] / ms["plain"]
    b.plot(rounds, ratios, "o", color="tab:purple", label="per round", zorder=3)
    b.set_ylim(min(0.98, ratios.min() - 0.02), max(ratios.max(), sd["ci95"][1]) + 0.03)
    b.set_xticks(rounds)
    b.set_xlabel("round")
    b.set_ylabel("smooth / plain time per step")
    b.set_title(f"slowdown over {sd['rounds']} rounds", fontsize=9)
    b.legend(fontsize=7, loc="lower right")
    fig.suptitle("Training-step cost of the grid-smoothness penalty (locomotion GFNN, cubic 3x3)", fontsize=10)
    fig.tight_layout()
    return save_figure(fig, path, dpi=100)


def page(res: dict) -> str:
    m, sd, ms = res["meta"], res["slowdown"], res["ms_per_step"]
    lam = {"plain": 0.0, "smooth": res["lambda_s"]}
    lines = [
        "# Training-step cost of the grid-smoothness penalty", "",
        f"Made by `{_root_command(m['command'])}` at commit `{m['git_commit'][:7]}`{' (uncommitted changes)' if m['git_dirty'] else ''}, "
        f"{m['date']}, on {m['machine']['cpu']} ({m['machine']['cores']} cores; load average "
        f"{m['machine']['load_avg_at_start'][0]:.1f} at the start, {m['load_avg_at_end'][0]:.1f} at the end), "
        f"torch {m['machine']['torch']}, {m['machine']['torch_threads']} torch thread(s).", "",
        "The locomotion GFNN (cubic 3x3, 512x2, batch 32, SSE, L2 1.0, fused Adam) trained for "
        f"{res['steps_per_reading']} steps after 20 warm-up steps per reading, lambda_s = 0 and {lam['smooth']:g} alternating "
        "every round (docs/training.md \"Grid smoothness\"). No thesis number: the penalty is ours.", "",
        "| setting | ms/step (median) | per round |", "|---|---|---|",
        *[f"| {k} (lambda_s {lam[k]:g}) | {res['median_ms_per_step'][k]:.1f} | "
          f"{', '.join(f'{v:.1f}' for v in ms[k])} |" for k in lam],
        "", f"Slowdown (smooth / plain, median of per-round ratios): **{sd['ratio']:.2f}**, 95 % CI "
        f"[{sd['ci95'][0]:.2f}, {sd['ci95'][1]:.2f}] over {sd['rounds']} rounds (with this few rounds the interval "
        "is close to the range of the per-round ratios).", "",
        f"![ms per step of every reading, plain and smooth, and the per-round slowdown with its CI]({FIGURE.name})", "",
    ]
    return "\n".join(lines)


def write_page(res: dict) -> None:
    """The figure, then the page that links it."""
    from gfnn.fsutil import atomic_write_text

    figure(res, FIGURE)
    atomic_write_text(PAGE, page(res))


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rounds", type=int, default=4)
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--page-only", action="store_true",
                    help="figure and page again from the committed JSON (nothing trained, the JSON untouched)")
    args = ap.parse_args(argv)
    if args.page_only:
        rebuild_page(JSON, write_page, (FIGURE, PAGE))
        return
    from gfnn.locomotion.train_steps import measure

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
    write_json(JSON, res)
    write_page(res)


if __name__ == "__main__":
    main()
