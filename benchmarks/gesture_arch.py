"""Gesture recogniser architectures: the thesis's dilated stack against the two designs it argues
against (thesis lines 3157-3177), by the amendment of 2026-12-21 06:04 in
docs/results/gesture_protocol.md.

    .venv/bin/python benchmarks/gesture.py --arch window --epochs 300 --seeds 0   # each run (resumable)
    .venv/bin/python benchmarks/gesture.py --arch frame --epochs 300 --seeds 0
    .venv/bin/python benchmarks/gesture_arch.py [--rounds 7]                      # this comparison

Reads the finished runs (``runs/gesture_bench/seed*`` for the dilated stack,
``runs/gesture_bench_arch_{window,frame}/seed*``: model files and cached evaluations), predicts
the protocol's test takes again with the numpy runtime (the same frames the evaluations scored),
and compares each baseline with the dilated stack:

* per metric the difference dilated - baseline of the seed-averaged metric, with a 95 % paired
  bootstrap over the test players (takes; the same resampled players for every model) and an
  across-seed Welch t interval; the verdict by the amendment's rule;
* the lowest validation loss of each run (train_log.csv), across seeds;
* size and compute: parameters, multiply-adds per frame, and ms per frame of the streaming
  recogniser (:class:`gfnn.gesture.runtime.GestureRecognizer`, one thread), all architectures
  interleaved in one run, each baseline's ratio to the dilated stack with a bootstrap interval
  over rounds.

Writes benchmarks/results/gesture_arch.json and docs/results/gesture_arch.md (with
benchmarks/gesture_arch_discussion.md appended when it exists).
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

import numpy as np

from _common import RESULTS, ROOT, interleaved, mean_ci, metadata, ratio_ci, write_json
from gfnn.behaviour.directions import DISPLAY, LABELS

ARCHS = ("dilated", "window", "frame")
RUNS = {"dilated": ROOT / "runs" / "gesture_bench", "window": ROOT / "runs" / "gesture_bench_arch_window",
        "frame": ROOT / "runs" / "gesture_bench_arch_frame"}
PAGE = ROOT / "docs" / "results" / "gesture_arch.md"
DISCUSSION = ROOT / "benchmarks" / "gesture_arch_discussion.md"
EPOCHS = 300
#: metric -> (label, which direction the thesis predicts for the dilated stack: +1 higher, -1 lower)
METRICS = {"strike_recall": ("mean strike recall (8 classes)", +1),
           "progress_mae_mid": ("progress error, middle half", -1),
           "frame_accuracy": ("frame accuracy", +1),
           "none_precision": ("No gesture precision", +1)}


def finished_runs(folder: Path, epochs: int = EPOCHS) -> list[tuple[int, Path, dict]]:
    """``(seed, run folder, cached evaluation)`` of every finished run in ``folder``."""
    out = []
    for d in sorted(Path(folder).glob("seed*")):
        ev = d / "eval.json"
        if not (ev.exists() and (d / "model.json").exists()):
            continue
        e = json.loads(ev.read_text())
        if e.get("epochs") == epochs:
            out.append((int(e["seed"]), d, e))
    return sorted(out)


def _metrics(summary: dict) -> dict[str, float]:
    rec = np.asarray(summary["recall"], float)
    prec = np.asarray(summary["precision"], float)
    conf = np.asarray(summary["confusion"])
    return {"strike_recall": float(np.nanmean(rec[:-1])), "progress_mae_mid": float(summary["progress_mae_mid"]),
            "frame_accuracy": float(np.trace(conf) / conf.sum()), "none_precision": float(prec[-1])}


def take_stats_of(model, test) -> list[dict]:
    from gfnn.gesture.evaluate import predict_take, take_stats

    n = len(model.labels)
    return [take_stats(r, p, q, n) for r, (p, _, q) in zip(test, (predict_take(model, r) for r in test))]


def paired_bootstrap(stats: dict[str, list[list[dict]]], resamples: int, seed: int = 0) -> dict:
    """Per architecture, per metric: the seed-averaged value on all takes and on ``resamples``
    bootstrap resamples of the takes (one pick shared by every model)."""
    from gfnn.gesture.evaluate import summarise

    labels = LABELS
    n_takes = len(next(iter(stats.values()))[0])
    rng = np.random.default_rng(seed)
    picks = [np.arange(n_takes)] + [rng.integers(0, n_takes, n_takes) for _ in range(resamples)]
    out = {}
    for arch, per_seed in stats.items():
        vals = {m: np.empty(len(picks)) for m in METRICS}
        for j, pick in enumerate(picks):
            ms = [_metrics(summarise([s[i] for i in pick], labels)) for s in per_seed]
            for m in METRICS:
                vals[m][j] = np.mean([x[m] for x in ms])
        out[arch] = vals
    return out


def welch(a, b) -> list[float] | None:
    """95 % Welch t interval of mean(a) - mean(b); None with fewer than 2 values a side."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    if len(a) < 2 or len(b) < 2:
        return None
    from scipy import stats

    va, vb = a.var(ddof=1) / len(a), b.var(ddof=1) / len(b)
    se = np.sqrt(va + vb)
    if se == 0:
        d = float(a.mean() - b.mean())
        return [d, d]
    df = (va + vb) ** 2 / (va ** 2 / (len(a) - 1) + vb ** 2 / (len(b) - 1))
    h = float(stats.t.ppf(0.975, df) * se)
    d = float(a.mean() - b.mean())
    return [d - h, d + h]


def verdict(ci: list[float], direction: int) -> str:
    """The amendment's rule on the bootstrap interval of dilated - baseline."""
    if ci is None:
        return "undefined"
    lo, hi = ci
    if direction > 0:
        return "thesis holds" if lo > 0 else ("reversed" if hi < 0 else "no difference shown")
    return "thesis holds" if hi < 0 else ("reversed" if lo > 0 else "no difference shown")


def min_val_loss(run: Path) -> float | None:
    with open(run / "train_log.csv") as f:
        v = [float(r["val_loss"]) for r in csv.DictReader(f) if r.get("val_loss")]
    return min(v) if v else None


def compute_cost(models: dict, take, rounds: int, frames: int) -> dict:
    """ms per streamed frame of each architecture (interleaved rounds, one thread)."""
    from gfnn.gesture.runtime import GestureRecognizer

    pos, rot, valid = take.positions[:frames], take.rotations[:frames], take.valid[:frames]

    def runner(m):
        def run():
            g = GestureRecognizer(m)
            for t in range(len(pos)):
                g.step(pos[t], rot[t], valid[t])
        return run

    t = interleaved({a: runner(m) for a, m in models.items()}, rounds=rounds, inner=1)
    out = {}
    for a, m in models.items():
        ms = t[a] * 1e3 / len(pos)
        out[a] = {"parameters": m.parameters, "multiply_adds": m.multiply_adds, "receptive_field": m.receptive_field,
                  "ms_per_frame_median": float(np.median(ms)), "ms_per_frame_rounds": ms.tolist(),
                  "ratio_to_dilated": None if a == "dilated" else ratio_ci(t[a], t["dilated"])}
    return out


def compare(resamples: int, rounds: int, frames: int, runs_dirs: dict | None = None, test=None,
            epochs: int = EPOCHS) -> dict:
    """Everything on the page. ``runs_dirs`` (default :data:`RUNS`), ``test`` (default the
    protocol's test takes) and ``epochs`` for tests."""
    from gfnn.gesture.dataset import GestureDataConfig, procedural_split
    from gfnn.gesture.evaluate import summarise
    from gfnn.gesture.runtime import load_gesture_model
    from gfnn.runtime.threads import set_blas_threads

    set_blas_threads(1)          # per-frame inference wants one BLAS thread (gfnn.runtime.threads)
    runs_dirs = runs_dirs or RUNS
    runs = {a: finished_runs(runs_dirs[a], epochs) for a in ARCHS}
    if not runs["dilated"]:
        raise SystemExit(f"no finished dilated run in {runs_dirs['dilated']} "
                         f"(python benchmarks/gesture.py --epochs {epochs})")
    have = [a for a in ARCHS if runs[a]]
    test = test if test is not None else procedural_split(GestureDataConfig(seed=0), "test")
    models = {a: [load_gesture_model(d / "model.json") for _, d, _ in runs[a]] for a in have}
    stats = {a: [take_stats_of(m, test) for m in models[a]] for a in have}
    boot = paired_bootstrap(stats, resamples)
    per_arch = {}
    for a in have:
        seeds = [s for s, _, _ in runs[a]]
        seed_metrics = [_metrics(summarise(st, LABELS)) for st in stats[a]]
        # the re-prediction must be the evaluation the run cached (same frames, same numbers)
        for (s, _, e), x in zip(runs[a], seed_metrics):
            if abs(x["progress_mae_mid"] - e["progress_mae_mid"]) > 1e-9:
                raise SystemExit(f"{a} seed {s}: re-predicted progress error {x['progress_mae_mid']} "
                                 f"!= the cached evaluation's {e['progress_mae_mid']} (evaluation code changed?)")
        per_arch[a] = {
            "seeds": seeds,
            "metrics": {m: {"value": float(boot[a][m][0]),
                            "across_seeds": mean_ci([x[m] for x in seed_metrics]),
                            "per_seed": [x[m] for x in seed_metrics]} for m in METRICS},
            "false_triggers_per_idle_min": mean_ci([e["false_triggers_per_idle_min"] for _, _, e in runs[a]]),
            "min_val_loss": mean_ci([min_val_loss(d) for _, d, _ in runs[a]]),
            "min_val_loss_per_seed": [min_val_loss(d) for _, d, _ in runs[a]],
            "classes": {DISPLAY[k]: {m: mean_ci([e["classes"][DISPLAY[k]][m] for _, _, e in runs[a]])["mean"]
                                     for m in ("precision", "recall", "most_correct")} for k in LABELS},
        }
    comparisons = {}
    for a in have:
        if a == "dilated":
            continue
        rows = {}
        for m, (_, direction) in METRICS.items():
            d = boot["dilated"][m] - boot[a][m]       # a resample without some class's frames gives NaN
            ok = d[1:][np.isfinite(d[1:])]
            ci = [float(np.percentile(ok, 2.5)), float(np.percentile(ok, 97.5))] if len(ok) else None
            rows[m] = {"difference": float(d[0]) if np.isfinite(d[0]) else None, "bootstrap_ci95": ci,
                       "bootstrap_undefined": int(np.isnan(d[1:]).sum()),
                       "t_ci95": welch(per_arch["dilated"]["metrics"][m]["per_seed"], per_arch[a]["metrics"][m]["per_seed"]),
                       "predicted": "dilated higher" if direction > 0 else "dilated lower",
                       "verdict": verdict(ci, direction)}
        vd, vb = per_arch["dilated"]["min_val_loss_per_seed"], per_arch[a]["min_val_loss_per_seed"]
        t = welch(vd, vb)
        rows["min_val_loss"] = {"difference": float(np.mean(vd) - np.mean(vb)), "t_ci95": t,
                                "predicted": "dilated lower",
                                "verdict": ("insufficient seeds" if t is None else verdict(t, -1))}
        comparisons[a] = rows
    first = {a: models[a][0] for a in have}
    cost = compute_cost(first, test[0], rounds, frames)
    return {"meta": metadata(sorted({s for a in have for s, _, _ in runs[a]})),
            "amendment": "docs/results/gesture_protocol.md, 2026-12-21 06:04",
            "epochs": epochs, "bootstrap": {"resamples": resamples, "unit": "test take (one player each)",
                                            "paired": True, "takes": len(test)},
            "architectures": per_arch, "comparisons": comparisons, "compute": cost,
            "compute_setup": {"frames": frames, "rounds": rounds, "threads": 1,
                              "runtime": "gfnn.gesture.runtime.GestureRecognizer.step (numpy)"}}


def _f(x, nd=3):
    return "-" if x is None else f"{x:.{nd}f}"


def _ci(ci, nd=3):
    return "-" if ci is None else f"[{ci[0]:.{nd}f}, {ci[1]:.{nd}f}]"


def page(res: dict) -> str:
    arch = res["architectures"]
    have = [a for a in ARCHS if a in arch]
    missing = [a for a in ARCHS if a not in arch]
    cmd = "python benchmarks/gesture_arch.py"
    lines = [
        "# Gesture recogniser: the dilated stack against a window MLP and a single-frame MLP",
        "",
        f"Made by `{res['meta']['command'] or cmd}` at commit `{res['meta']['git_commit'][:10]}` on "
        f"{res['meta']['date']} ({res['meta']['machine']['cpu']}); each run by `python benchmarks/gesture.py "
        f"--arch ARCH --epochs {res['epochs']} --seeds N` (the dilated stack's runs are the protocol's, "
        "[gesture.md](gesture.md)). Pre-registered: the amendment of 2026-12-21 06:04 in "
        "[gesture_protocol.md](gesture_protocol.md), written before any baseline was trained. The thesis "
        "argues against both designs (lines 3157-3177) and measures neither; no thesis number exists for "
        "any cell below.",
        "",
        "Runs finished: " + "; ".join(f"`{a}` seeds {', '.join(map(str, arch[a]['seeds']))}" for a in have)
        + (f"; not yet: {', '.join(f'`{a}`' for a in missing)}" if missing else "") + ".",
        "",
        "## Size and compute (one run, interleaved rounds, one thread)",
        "",
        "| architecture | layers (taps x dilation) | receptive field | parameters | multiply-adds per frame | "
        "ms per frame (streaming, median) | ratio to dilated [95 % CI] |",
        "|---|---|---|---|---|---|---|",
    ]
    geo = {"dilated": "4x1, 4x4, 4x16", "window": "64x1, 1x1, 1x1", "frame": "1x1, 1x1, 1x1"}
    for a in have:
        c = res["compute"][a]
        r = c["ratio_to_dilated"]
        ratio = "1" if r is None else f"{r['ratio']:.2f} {_ci(r['ci95'], 2)}"
        big = lambda n: f"{n:,}".replace(",", " ")  # noqa: E731
        lines.append(f"| {a} | {geo[a]} | {c['receptive_field']} | {big(c['parameters'])} | {big(c['multiply_adds'])} | "
                     f"{c['ms_per_frame_median']:.4f} | {ratio} |")
    lines += ["", f"({res['compute_setup']['frames']} frames of the first test take per round, "
              f"{res['compute_setup']['rounds']} rounds; the first finished seed's model of each.)", "",
              "## Against the dilated stack",
              "",
              "Each cell: the seed-averaged metric on the test players (± sd across seeds). Difference = dilated - "
              "baseline, with the paired bootstrap interval over the "
              f"{res['bootstrap']['takes']} test players ({res['bootstrap']['resamples']} resamples) and the "
              "across-seed Welch t interval (needs 2 seeds a side); the verdict is the bootstrap's.", ""]
    head = "| metric | " + " | ".join(have) + " | " + " | ".join(
        f"dilated - {a}: difference, bootstrap CI, t CI, verdict" for a in have if a != "dilated") + " |"
    lines += [head, "|" + "---|" * (1 + len(have) + len(have) - 1)]
    for m, (label, _) in METRICS.items():
        cells = []
        for a in have:
            mc = arch[a]["metrics"][m]
            sd = mc["across_seeds"]["sd"]
            cells.append(_f(mc["value"]) + ("" if sd is None else f" ± {sd:.3f}"))
        comp = []
        for a in have:
            if a == "dilated":
                continue
            r = res["comparisons"][a][m]
            diff = "-" if r["difference"] is None else f"{r['difference']:+.3f}"
            comp.append(f"{diff} {_ci(r['bootstrap_ci95'])} {_ci(r['t_ci95'])}: **{r['verdict']}** "
                        f"(predicted {r['predicted']})")
        lines.append(f"| {label} | " + " | ".join(cells) + " | " + " | ".join(comp) + " |")
    cells = [_f(arch[a]["min_val_loss"]["mean"]) + ("" if arch[a]["min_val_loss"]["sd"] is None
                                                     else f" ± {arch[a]['min_val_loss']['sd']:.3f}") for a in have]
    comp = []
    for a in have:
        if a == "dilated":
            continue
        r = res["comparisons"][a]["min_val_loss"]
        comp.append(f"{r['difference']:+.3f} (t CI {_ci(r['t_ci95'])}): **{r['verdict']}** (predicted {r['predicted']})")
    lines.append("| lowest validation loss (validation players) | " + " | ".join(cells) + " | " + " | ".join(comp) + " |")
    ft = [_f(arch[a]["false_triggers_per_idle_min"]["mean"], 2) for a in have]
    lines.append("| false triggers per idle minute (idle takes; not judged) | " + " | ".join(ft) + " | "
                 + " | ".join("" for a in have if a != "dilated") + " |")
    lines += ["", "## Per class (Table 5-1's figures, mean over seeds)", "",
              "| class | " + " | ".join(f"{a}: precision / recall / most correct" for a in have) + " |",
              "|---|" + "---|" * len(have)]
    for k in LABELS:
        n = DISPLAY[k]
        lines.append(f"| {n} | " + " | ".join(
            f"{_f(arch[a]['classes'][n]['precision'])} / {_f(arch[a]['classes'][n]['recall'])} / "
            f"{_f(None if arch[a]['classes'][n]['most_correct'] is None else 100 * arch[a]['classes'][n]['most_correct'], 1)} %"
            for a in have) + " |")
    lines.append("")
    if DISCUSSION.exists():
        lines += [DISCUSSION.read_text().rstrip(), ""]
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--resamples", type=int, default=2000)
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--frames", type=int, default=1800, help="frames streamed per round and architecture")
    args = ap.parse_args(argv)
    res = compare(args.resamples, args.rounds, args.frames)
    write_json(RESULTS / "gesture_arch.json", res)
    PAGE.write_text(page(res))
    print(f"wrote {RESULTS / 'gesture_arch.json'} and {PAGE}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
