"""Training-step time and page faults with and without ``TrainConfig(retain_memory=True)``.

    .venv/bin/python benchmarks/train_memory.py [--rounds 4] [--steps 300] [--threads 1]

Quadruped-size models (Table 4-1: 210 -> 512 -> 512 -> 351, batch 32, the locomotion
trainer's defaults): GFNN cubic 3x3 and MANN 8. malloc settings are process-wide, so every
reading is a fresh process (:mod:`gfnn.locomotion.train_steps`) running :func:`gfnn.train.train` for
``--steps`` steps after 20 warm-up steps; the process reports the wall time and the minor page faults (``ru_minflt``) of
those steps. Rounds alternate the order of the two settings; the reported number is the median
of per-round time ratios (default / retained) with a bootstrap 95 % CI. Writes
benchmarks/results/train_memory.json and docs/results/train_memory.md (+ .png).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

import numpy as np

from _common import RESULTS, ROOT, metadata, ratio_ci, write_json
from gfnn.train import TrainConfig

WARMUP = 20
SETTINGS = ("default", "retained")


def reading(model: str, setting: str, steps: int, threads: int) -> dict:
    env = {k: v for k, v in os.environ.items() if not k.startswith("MALLOC_")}
    out = subprocess.run([sys.executable, "-m", "gfnn.locomotion.train_steps", model,
                          "1" if setting == "retained" else "0", str(steps), str(threads), str(WARMUP)],
                         env=env, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rounds", type=int, default=4)
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    meta = metadata()   # before the readings: its load average is the one at the start
    meta["machine"]["torch_threads"] = args.threads   # the readings' (this process only waits)
    rows = []
    for model in ("gfnn_cubic_3x3", "mann8"):
        per = {s: [] for s in SETTINGS}
        for r in range(args.rounds):
            for s in (SETTINGS if r % 2 == 0 else SETTINGS[::-1]):
                per[s].append(reading(model, s, args.steps, args.threads))
                print(model, r, s, per[s][-1], flush=True)
        ms = {s: np.array([p["ms_per_step"] for p in per[s]]) for s in SETTINGS}
        faults = {s: np.array([p["faults_per_step"] for p in per[s]]) for s in SETTINGS}
        rows.append({
            "model": model, "batch": TrainConfig().batch_size,
            "ms_per_step": {s: ms[s].tolist() for s in SETTINGS},
            "faults_per_step": {s: faults[s].tolist() for s in SETTINGS},
            "median_ms_per_step": {s: float(np.median(ms[s])) for s in SETTINGS},
            "median_faults_per_step": {s: float(np.median(faults[s])) for s in SETTINGS},
            "speedup": ratio_ci(ms["default"], ms["retained"]),  # time ratio default / retained
        })
    meta["load_avg_at_end"] = os.getloadavg()
    res = {"meta": meta, "steps_per_reading": args.steps, "warmup_steps": WARMUP,
           "threads": args.threads, "rows": rows}
    write_json(RESULTS / "train_memory.json", res)
    page(res)


def page(res: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    docs = ROOT / "docs" / "results"
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.4))
    for ax, key, label in ((axes[0], "ms_per_step", "ms per training step"),
                           (axes[1], "faults_per_step", "minor page faults per step")):
        for i, row in enumerate(res["rows"]):
            for j, s in enumerate(SETTINGS):
                v = row[key][s]
                ax.scatter(np.full(len(v), i * 3 + j), v, s=18, label=s if i == 0 else None,
                           color=("tab:red", "tab:blue")[j])
        ax.set_xticks([0.5, 3.5], [r["model"] for r in res["rows"]])
        ax.set_ylabel(label)
        ax.set_ylim(bottom=0)
    axes[0].legend()
    fig.suptitle("one reading per process; rounds alternate the order")
    fig.tight_layout()
    fig.savefig(docs / "train_memory.png", dpi=110)
    m = res["meta"]
    lines = [
        "# Training with freed memory kept in the heap (`TrainConfig.retain_memory`)", "",
        f"Made by `{m['command']}` at commit `{m['git_commit'][:7]}`"
        f"{' (uncommitted changes)' if m['git_dirty'] else ''}, {m['date']}, on {m['machine']['cpu']} "
        f"({m['machine']['cores']} cores; load average {m['machine']['load_avg_at_start'][0]:.1f} at the start, "
        f"{m['load_avg_at_end'][0]:.1f} at the end), torch {m['machine']['torch']}, "
        f"{res['threads']} torch thread(s).", "",
        "Each reading is one process training a quadruped-size model (210 -> 512 -> 512 -> 351, batch 32, "
        f"SSE loss, L2 1.0, fused Adam) for {res['steps_per_reading']} steps after {res['warmup_steps']} "
        "warm-up steps, with glibc's default malloc settings or with `gfnn.train.memory.retain_freed_memory` "
        "(the trainer's default since 2026-12-20). No thesis number: the thesis reports no training speed. "
        f"With {len(res['rows'][0]['ms_per_step']['default'])} rounds a bootstrap interval of the median "
        "ratio is close to the range of the per-round ratios.", "",
        "| model | ms/step default | ms/step retained | speed-up (default / retained), 95 % CI | "
        "page faults/step default | retained |",
        "|---|---|---|---|---|---|",
    ]
    for r in res["rows"]:
        sp = r["speedup"]
        lines.append(f"| {r['model']} | {r['median_ms_per_step']['default']:.1f} | "
                     f"{r['median_ms_per_step']['retained']:.1f} | {sp['ratio']:.2f} "
                     f"[{sp['ci95'][0]:.2f}, {sp['ci95'][1]:.2f}] ({sp['rounds']} rounds) | "
                     f"{r['median_faults_per_step']['default']:.0f} | {r['median_faults_per_step']['retained']:.0f} |")
    lines += ["", "![ms per step and page faults per step, every reading](train_memory.png)", ""]
    disc = ROOT / "benchmarks" / "train_memory_discussion.md"
    if disc.exists():
        lines += [disc.read_text().rstrip(), ""]
    tmp = docs / "train_memory.md.tmp"
    tmp.write_text("\n".join(lines))
    os.replace(tmp, docs / "train_memory.md")


if __name__ == "__main__":
    main()
