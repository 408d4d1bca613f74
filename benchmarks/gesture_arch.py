"""Gesture recogniser architectures: the thesis's dilated stack against the two designs it argues
against (thesis lines 3157-3177), by the amendment of 2026-12-21 06:04 in
docs/results/gesture_protocol.md.

    .venv/bin/python benchmarks/gesture.py --arch window --epochs 300 --seeds 0   # each run (resumable)
    .venv/bin/python benchmarks/gesture.py --arch frame --epochs 300 --seeds 0
    .venv/bin/python benchmarks/gesture_arch.py [--rounds 7]                      # this comparison

Reads the finished runs of the registered seeds 0-2 (``runs/gesture_bench/seed*`` for the
dilated stack, ``runs/gesture_bench_arch_{window,frame}/seed*``: model files and cached
evaluations), predicts the protocol's test takes again with the numpy runtime (checked equal to
the cached evaluations), and compares each baseline with the dilated stack on the seeds finished
on both sides:

* per metric the difference dilated - baseline of the seed-averaged metric, with a 95 % paired
  bootstrap over the test players (takes; the same resampled players for every model) and an
  across-seed Welch t interval; a verdict by the amendment's rule **only for its four
  predictions** (:data:`PREDICTIONS`), marked provisional until all registered seeds are in;
  every other row is descriptive;
* the lowest validation loss of each run and its training loss at the end (train_log.csv);
* size and compute: parameters, multiply-adds per frame, and ms per frame of the streaming
  recogniser's network alone and of its whole step (body filter and features included), all
  architectures interleaved in one run, each baseline's ratio to the dilated stack with a
  bootstrap interval over rounds.

Writes benchmarks/results/gesture_arch.json and docs/results/gesture_arch.md (with
benchmarks/gesture_arch_discussion.md appended when it exists).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

import gesture as gesture_bench  # benchmarks/gesture.py: aggregate() and the Table 5-1 statements
from _common import RESULTS, ROOT, interleaved, mean_ci, metadata, ratio_ci, write_json
from gfnn.behaviour.directions import DISPLAY, LABELS

ARCHS = ("dilated", "window", "frame")
PAGE = ROOT / "docs" / "results" / "gesture_arch.md"
#: each architecture's figures (relative to the page) and runs, where benchmarks/gesture.py puts them
FIG_DIRS = {a: gesture_bench.outputs("windup", a)["figs"].relative_to(PAGE.parent).as_posix()
            for a in ARCHS}
RUNS = {a: gesture_bench.outputs("windup", a)["runs"] for a in FIG_DIRS}
DISCUSSION = ROOT / "benchmarks" / "gesture_arch_discussion.md"
EPOCHS = 300
SEEDS = (0, 1, 2)          # the amendment's training seeds, the same for every architecture
#: metrics measured on the test players (paired bootstrap), label
METRICS = {"strike_recall": "mean strike recall (8 classes)",
           "progress_mae_mid": "progress error, middle half",
           "frame_accuracy": "frame accuracy",
           "none_precision": "No gesture precision"}
#: the amendment's predictions, (baseline, metric) -> +1: the dilated stack higher, -1: lower.
#: Every other cell is descriptive (a difference with its interval, no verdict).
PREDICTIONS = {("frame", "strike_recall"): +1, ("frame", "progress_mae_mid"): -1,
               ("window", "strike_recall"): +1, ("window", "min_val_loss"): -1}


def finished_runs(folder: Path, epochs: int = EPOCHS, seeds=SEEDS) -> list[tuple[int, Path, dict]]:
    """``(seed, run folder, cached evaluation)`` of every finished run in ``folder`` among ``seeds``."""
    out = []
    for d in sorted(Path(folder).glob("seed*")):
        ev = d / "eval.json"
        if not (ev.exists() and (d / "model.json").exists()):
            continue
        e = json.loads(ev.read_text())
        if e.get("epochs") == epochs and int(e["seed"]) in seeds:
            out.append((int(e["seed"]), d, e))
    return sorted(out)


def metrics_of(stats: list[dict]) -> dict[str, float]:
    """The metrics of a set of test takes' counts; NaN where undefined (a strike class with no
    frame in the set, no middle-half gesture frame, no frame predicted No gesture)."""
    from gfnn.gesture.evaluate import summarise

    sm = summarise(stats, LABELS)
    rec = np.asarray(sm["recall"], float)
    prec = np.asarray(sm["precision"], float)
    conf = np.asarray(sm["confusion"])
    mid = sum(s["mid_frames"] for s in stats)
    return {"strike_recall": float(rec[:-1].mean()),            # NaN if any strike class is absent
            "progress_mae_mid": float(sm["progress_mae_mid"]) if mid else float("nan"),
            "frame_accuracy": float(np.trace(conf) / conf.sum()), "none_precision": float(prec[-1])}


def take_stats_of(model, test) -> list[dict]:
    from gfnn.gesture.evaluate import predict_take, take_stats

    n = len(model.labels)
    return [take_stats(r, p, q, n) for r, (p, _, q) in zip(test, (predict_take(model, r) for r in test))]


def paired_bootstrap(stats: dict[str, list[list[dict]]], resamples: int, seed: int = 0) -> dict:
    """Per architecture, per metric: the seed-averaged value on all takes (index 0) and on
    ``resamples`` bootstrap resamples of the takes, one pick shared by every model and seed."""
    n_takes = len(next(iter(stats.values()))[0])
    rng = np.random.default_rng(seed)
    picks = [np.arange(n_takes)] + [rng.integers(0, n_takes, n_takes) for _ in range(resamples)]
    out = {}
    for arch, per_seed in stats.items():
        vals = {m: np.empty(len(picks)) for m in METRICS}
        for j, pick in enumerate(picks):
            ms = [metrics_of([s[i] for i in pick]) for s in per_seed]
            for m in METRICS:
                vals[m][j] = np.mean([x[m] for x in ms])
        out[arch] = vals
    return out


def welch(a, b) -> list[float] | None:
    """95 % Welch t interval of mean(a) - mean(b); None with fewer than 2 values a side."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    if len(a) < 2 or len(b) < 2 or not (np.isfinite(a).all() and np.isfinite(b).all()):
        return None
    from scipy import stats

    va, vb = a.var(ddof=1) / len(a), b.var(ddof=1) / len(b)
    se = np.sqrt(va + vb)
    d = float(a.mean() - b.mean())
    if se == 0:
        return [d, d]
    df = (va + vb) ** 2 / (va ** 2 / (len(a) - 1) + vb ** 2 / (len(b) - 1))
    h = float(stats.t.ppf(0.975, df) * se)
    return [d - h, d + h]


def verdict(ci: list[float] | None, direction: int) -> str:
    """The amendment's rule on the interval of dilated - baseline (``direction`` +1: the thesis
    predicts the dilated stack higher, -1: lower)."""
    if ci is None:
        return "undefined"
    lo, hi = ci
    if direction > 0:
        return "thesis holds" if lo > 0 else ("reversed" if hi < 0 else "no difference shown")
    return "thesis holds" if hi < 0 else ("reversed" if lo > 0 else "no difference shown")


def run_summary(run: Path) -> dict:
    """Lowest validation loss and the training loss over the last 10 logged epochs (dropout on)."""
    from gfnn.train.logs import read_log

    log = read_log(run / "train_log.csv")
    val = [r["val_loss"] for r in log if r["val_loss"] is not None]
    tr = [r["loss"] for r in log if r["loss"] is not None]
    return {"min_val_loss": min(val) if val else None, "final_train_loss": float(np.mean(tr[-10:])) if tr else None}


def compute_cost(models: dict, take, rounds: int, frames: int) -> dict:
    """Per architecture: parameters, multiply-adds, and ms per frame of the streaming recogniser,
    the network alone (:meth:`GestureRecognizer.network_step` on precomputed normalised features)
    and the whole step (body filter and features included); interleaved rounds, one thread."""
    from gfnn.gesture.evaluate import body_settings
    from gfnn.gesture.features import recording_features
    from gfnn.gesture.runtime import GestureRecognizer

    pos, rot, valid = take.positions[:frames], take.rotations[:frames], take.valid[:frames]
    feats = {a: m.normalise(recording_features(take.slice(0, frames), **body_settings(m))) for a, m in models.items()}

    def net(a, m):
        def run():
            g = GestureRecognizer(m)
            for h in feats[a]:
                g.network_step(h)
        return run

    def step(m):
        def run():
            g = GestureRecognizer(m)
            for t in range(len(pos)):
                g.step(pos[t], rot[t], valid[t])
        return run

    tn = interleaved({a: net(a, m) for a, m in models.items()}, rounds=rounds, inner=1)
    ts = interleaved({a: step(m) for a, m in models.items()}, rounds=rounds, inner=1)
    out = {}
    for a, m in models.items():
        n_ms, s_ms = tn[a] * 1e3 / len(pos), ts[a] * 1e3 / len(pos)
        out[a] = {"parameters": m.parameters, "multiply_adds": m.multiply_adds, "receptive_field": m.receptive_field,
                  "taps": m.taps, "dilations": m.dilations,
                  "network_ms_per_frame_median": float(np.median(n_ms)), "network_ms_rounds": n_ms.tolist(),
                  "step_ms_per_frame_median": float(np.median(s_ms)), "step_ms_rounds": s_ms.tolist(),
                  "network_ratio_to_dilated": None if a == "dilated" else ratio_ci(tn[a], tn["dilated"]),
                  "step_ratio_to_dilated": None if a == "dilated" else ratio_ci(ts[a], ts["dilated"])}
    return out


def _finite(x):
    return float(x) if x is not None and np.isfinite(x) else None


def _clean(obj):
    """NaN -> None everywhere (strict JSON)."""
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, float) and not np.isfinite(obj):
        return None
    return obj


def compare(resamples: int, rounds: int, frames: int, runs_dirs: dict | None = None, test=None,
            epochs: int = EPOCHS, seeds=SEEDS) -> dict:
    """Everything on the page. ``runs_dirs`` (default :data:`RUNS`), ``test`` (default the
    protocol's test takes), ``epochs`` and ``seeds`` for tests."""
    from gfnn.gesture.dataset import GestureDataConfig, procedural_split
    from gfnn.gesture.runtime import load_gesture_model
    from gfnn.runtime.threads import set_blas_threads

    set_blas_threads(1)          # per-frame inference wants one BLAS thread (gfnn.runtime.threads)
    runs_dirs = runs_dirs or RUNS
    runs = {a: finished_runs(runs_dirs[a], epochs, seeds) for a in ARCHS}
    if not runs["dilated"]:
        raise SystemExit(f"no finished dilated run in {runs_dirs['dilated']} "
                         f"(python benchmarks/gesture.py --epochs {epochs})")
    have = [a for a in ARCHS if runs[a]]
    test = test if test is not None else procedural_split(GestureDataConfig(seed=0), "test")
    models = {a: {s: load_gesture_model(d / "model.json") for s, d, _ in runs[a]} for a in have}
    stats = {a: {s: take_stats_of(m, test) for s, m in models[a].items()} for a in have}
    per_arch = {}
    for a in have:
        seed_metrics = {s: metrics_of(stats[a][s]) for s in stats[a]}
        # the re-prediction must be the evaluation the run cached (same frames, same numbers)
        for s, _, e in runs[a]:
            mine = seed_metrics[s]["progress_mae_mid"]
            if not abs(mine - e["progress_mae_mid"]) <= 1e-9:
                raise SystemExit(f"{a} seed {s}: re-predicted progress error {mine} != the cached evaluation's "
                                 f"{e['progress_mae_mid']} (evaluation code changed?)")
        evals = [e for _, _, e in runs[a]]
        summ = {s: run_summary(d) for s, d, _ in runs[a]}
        agg = gesture_bench.aggregate(evals)
        per_arch[a] = {
            "seeds": sorted(stats[a]),
            "metrics": {m: {"across_seeds": mean_ci([seed_metrics[s][m] for s in sorted(stats[a])]),
                            "per_seed": {str(s): seed_metrics[s][m] for s in sorted(stats[a])}} for m in METRICS},
            "false_triggers_per_idle_min": mean_ci([e["false_triggers_per_idle_min"] for e in evals]),
            "min_val_loss": mean_ci([summ[s]["min_val_loss"] for s in sorted(summ)]),
            "final_train_loss": mean_ci([summ[s]["final_train_loss"] for s in sorted(summ)]),
            "runs": {str(s): summ[s] for s in sorted(summ)},
            "classes": {DISPLAY[k]: {m: agg["classes"][DISPLAY[k]][m] for m in ("precision", "recall", "most_correct")}
                        for k in LABELS},
            "table_5_1_statements": gesture_bench.claims(agg),
            "events": {key: {f: mean_ci([e[key][f] for e in evals if e.get(key)])["mean"]
                             for f in ("detected_fraction", "latency_ms_median", "spurious_attacking_per_min",
                                       "spurious_attacked_per_min")}
                       for key in ("events", "events_debounced")},
        }
    comparisons = {}
    for a in have:
        if a == "dilated":
            continue
        common = sorted(set(stats["dilated"]) & set(stats[a]))
        complete = tuple(common) == tuple(seeds)
        rows = {"seeds": common, "complete": complete}
        if not common:
            rows["note"] = "no seed finished on both sides"
            comparisons[a] = rows
            continue
        boot = paired_bootstrap({"dilated": [stats["dilated"][s] for s in common],
                                 a: [stats[a][s] for s in common]}, resamples)
        for m in METRICS:
            d = boot["dilated"][m] - boot[a][m]
            ok = d[1:][np.isfinite(d[1:])]
            ci = [float(np.percentile(ok, 2.5)), float(np.percentile(ok, 97.5))] if len(ok) else None
            direction = PREDICTIONS.get((a, m))
            pd = [per_arch["dilated"]["metrics"][m]["per_seed"][str(s)] for s in common]
            pb = [per_arch[a]["metrics"][m]["per_seed"][str(s)] for s in common]
            rows[m] = {"dilated": _finite(d[0] + boot[a][m][0]), a: _finite(boot[a][m][0]),
                       "difference": _finite(d[0]), "bootstrap_ci95": ci,
                       "bootstrap_undefined": int(len(d) - 1 - len(ok)), "t_ci95": welch(pd, pb),
                       "predicted": None if direction is None else ("dilated higher" if direction > 0 else "dilated lower"),
                       "verdict": None if direction is None else verdict(ci, direction)}
        vd = [per_arch["dilated"]["runs"][str(s)]["min_val_loss"] for s in common]
        vb = [per_arch[a]["runs"][str(s)]["min_val_loss"] for s in common]
        direction = PREDICTIONS.get((a, "min_val_loss"))
        t = welch(vd, vb) if None not in vd + vb else None
        rows["min_val_loss"] = {"dilated": None if None in vd else float(np.mean(vd)),
                                a: None if None in vb else float(np.mean(vb)),
                                "difference": None if None in vd + vb else float(np.mean(vd) - np.mean(vb)),
                                "t_ci95": t,
                                "predicted": None if direction is None else "dilated lower",
                                "verdict": None if direction is None else
                                ("insufficient seeds" if t is None else verdict(t, direction))}
        comparisons[a] = rows
    first = {a: models[a][min(models[a])] for a in have}
    cost = compute_cost(first, test[0], rounds, frames)
    return _clean({"meta": metadata(sorted({s for a in have for s in stats[a]})),
                   "amendment": "docs/results/gesture_protocol.md, 2026-12-21 06:04",
                   "epochs": epochs, "seeds_registered": list(seeds),
                   "bootstrap": {"resamples": resamples, "unit": "test take (one player each)",
                                 "paired": True, "takes": len(test)},
                   "predictions": [{"baseline": b, "metric": m, "dilated": "higher" if v > 0 else "lower"}
                                   for (b, m), v in PREDICTIONS.items()],
                   "architectures": per_arch, "comparisons": comparisons, "compute": cost,
                   "compute_setup": {"frames": frames, "rounds": rounds, "threads": 1,
                                     "network": "GestureRecognizer.network_step on precomputed normalised features",
                                     "step": "GestureRecognizer.step (body filter, features, network)"}})


def _f(x, nd=3):
    return "-" if x is None else f"{x:.{nd}f}"


def _ci(ci, nd=3):
    return "-" if ci is None or None in ci else f"[{ci[0]:.{nd}f}, {ci[1]:.{nd}f}]"


def _sd(agg, nd=3):
    return _f(agg["mean"], nd) + ("" if agg.get("sd") is None else f" ± {agg['sd']:.{nd}f}")


def page(res: dict) -> str:
    arch = res["architectures"]
    have = [a for a in ARCHS if a in arch]
    base = [a for a in have if a != "dilated"]
    missing = [a for a in ARCHS if a not in arch]
    big = lambda n: f"{n:,}".replace(",", " ")  # noqa: E731
    lines = [
        "# Gesture recogniser: the dilated stack against a window MLP and a single-frame MLP",
        "",
        f"Made by `{res['meta']['command']}` at commit `{res['meta']['git_commit'][:10]}` on "
        f"{res['meta']['date']} ({res['meta']['machine']['cpu']}); each run by `python benchmarks/gesture.py "
        f"--arch ARCH --epochs {res['epochs']} --seeds N` (the dilated stack's runs are the protocol's, "
        "[gesture.md](gesture.md)). Pre-registered: the amendment of 2026-12-21 06:04 in "
        "[gesture_protocol.md](gesture_protocol.md), committed before any baseline was trained. The thesis "
        "argues against both designs (lines 3157-3177) and measures neither: no cell below has a thesis number.",
        "",
        "Runs finished (registered seeds " + ", ".join(map(str, res["seeds_registered"])) + "): "
        + "; ".join(f"`{a}` seeds {', '.join(map(str, arch[a]['seeds']))}" for a in have)
        + (f"; not yet: {', '.join(f'`{a}`' for a in missing)}" if missing else "") + ".",
        "",
        "## Against the dilated stack",
        "",
        "Each comparison uses the seeds finished on both sides. Difference = dilated - baseline of the "
        f"seed-averaged metric on the {res['bootstrap']['takes']} test players, with the paired bootstrap "
        f"interval over the players ({res['bootstrap']['resamples']} resamples, the same players for both models) "
        "and the across-seed Welch t interval (2 seeds a side or more). **Verdicts only for the four "
        "pre-registered predictions**, by the bootstrap interval (the validation loss by the t interval); every "
        "other row is descriptive. A verdict on fewer than all registered seeds is marked provisional.",
        "",
    ]
    for a in base:
        c = res["comparisons"][a]
        if not c["seeds"]:
            lines += [f"`{a}`: {c.get('note', '')}.", ""]
            continue
        tag = "" if c["complete"] else " (provisional)"
        lines += [f"### `{a}`: seed{'s' if len(c['seeds']) > 1 else ''} {', '.join(map(str, c['seeds']))} on both sides"
                  + ("" if c["complete"] else ", provisional"), "",
                  f"| metric | dilated | {a} | difference | bootstrap 95 % CI | t 95 % CI | prediction | verdict |",
                  "|---|---|---|---|---|---|---|---|"]
        for m, label in METRICS.items():
            r = c[m]
            v = "descriptive" if r["verdict"] is None else f"**{r['verdict']}**{tag}"
            lines.append(f"| {label} | {_f(r['dilated'])} | {_f(r[a])} | {_f(r['difference'])} | "
                         f"{_ci(r['bootstrap_ci95'])} | {_ci(r['t_ci95'])} | {r['predicted'] or '-'} | {v} |")
        r = c["min_val_loss"]
        v = "descriptive" if r["verdict"] is None else f"**{r['verdict']}**{tag}"
        lines.append(f"| lowest validation loss (validation players) | {_f(r['dilated'])} | {_f(r[a])} | "
                     f"{_f(r['difference'])} | - | {_ci(r['t_ci95'])} | {r['predicted'] or '-'} | {v} |")
        lines.append("")
    lines += ["## Per architecture (all finished seeds; mean ± sd across seeds)", "",
              "| | " + " | ".join(f"`{a}`" for a in have) + " |", "|---|" + "---|" * len(have)]
    rows = [("mean strike recall", lambda a: _sd(arch[a]["metrics"]["strike_recall"]["across_seeds"])),
            ("progress error, middle half", lambda a: _sd(arch[a]["metrics"]["progress_mae_mid"]["across_seeds"])),
            ("frame accuracy", lambda a: _sd(arch[a]["metrics"]["frame_accuracy"]["across_seeds"])),
            ("No gesture precision", lambda a: _sd(arch[a]["metrics"]["none_precision"]["across_seeds"])),
            ("lowest validation loss", lambda a: _sd(arch[a]["min_val_loss"])),
            ("training loss, last 10 epochs (dropout on)", lambda a: _sd(arch[a]["final_train_loss"])),
            ("false triggers per idle minute", lambda a: _sd(arch[a]["false_triggers_per_idle_min"], 2)),
            ("strikes raising *attacked* with the right direction (direct / 5-frame debounce)",
             lambda a: f"{_f(arch[a]['events']['events']['detected_fraction'])} / "
                       f"{_f(arch[a]['events']['events_debounced']['detected_fraction'])}"),
            ("phantom *attacking* per No-gesture minute (direct / debounce)",
             lambda a: f"{_f(arch[a]['events']['events']['spurious_attacking_per_min'], 2)} / "
                       f"{_f(arch[a]['events']['events_debounced']['spurious_attacking_per_min'], 2)}")]
    for label, fn in rows:
        lines.append(f"| {label} | " + " | ".join(fn(a) for a in have) + " |")
    lines += ["", "Table 5-1's statements (thesis figures; [gesture.md](gesture.md) for their wording):", "",
              "| statement | " + " | ".join(f"`{a}`" for a in have) + " |", "|---|" + "---|" * len(have)]
    for i, st in enumerate(arch["dilated"]["table_5_1_statements"]):
        lines.append(f"| {st['claim']} | " + " | ".join(
            f"{arch[a]['table_5_1_statements'][i]['ours']} ({'holds' if arch[a]['table_5_1_statements'][i]['holds'] else 'no'})"
            for a in have) + " |")
    lines += ["", "Per class, precision / recall / most correct (mean over seeds):", "",
              "| class | " + " | ".join(f"`{a}`" for a in have) + " |", "|---|" + "---|" * len(have)]
    for k in LABELS:
        n = DISPLAY[k]

        def cell(a):
            c = arch[a]["classes"][n]
            mc = None if c["most_correct"] is None else 100 * c["most_correct"]
            return f"{_f(c['precision'])} / {_f(c['recall'])} / {_f(mc, 1)} %"
        lines.append(f"| {n} | " + " | ".join(cell(a) for a in have) + " |")
    figs = [(a, f) for a in have for f in ("progress", "confusion", "timeline")
            if (PAGE.parent / FIG_DIRS[a] / f"{f}.png").is_file()]
    if figs:   # each architecture's seed-0 figures, drawn by benchmarks/gesture.py (--arch)
        lines += ["", "## Figures (seed 0 of each architecture, first test take)", ""]
        for a in have:
            got = [f for b, f in figs if b == a]
            if got:
                lines += [f"`{a}`: " + " ".join(f"![{a} {f}]({FIG_DIRS[a]}/{f}.png)" for f in got), ""]
    lines += ["", "## Size and compute (one run, interleaved rounds, one thread)", "",
              "| architecture | layers (taps x dilation) | receptive field | parameters | multiply-adds per frame | "
              "network ms/frame (median) | network ratio to dilated [95 % CI] | whole step ms/frame | "
              "whole-step ratio [95 % CI] |",
              "|---|---|---|---|---|---|---|---|---|"]
    for a in have:
        c = res["compute"][a]
        geo = ", ".join(f"{k}x{d}" for k, d in zip(c["taps"], c["dilations"]))
        nr, sr = c["network_ratio_to_dilated"], c["step_ratio_to_dilated"]
        fr = lambda r: "1" if r is None else f"{r['ratio']:.2f} {_ci(r['ci95'], 2)}"  # noqa: E731
        lines.append(f"| {a} | {geo} | {c['receptive_field']} | {big(c['parameters'])} | {big(c['multiply_adds'])} | "
                     f"{c['network_ms_per_frame_median']:.4f} | {fr(nr)} | {c['step_ms_per_frame_median']:.3f} | "
                     f"{fr(sr)} |")
    lines += ["", f"({res['compute_setup']['frames']} frames of the first test take per round, "
              f"{res['compute_setup']['rounds']} rounds, the first finished seed's model of each. The multiply-adds "
              "are the size argument; at these sizes numpy's per-call overhead, not arithmetic, sets the network's "
              "time, and the body filter and features dominate a whole step, so neither time is a measure of the "
              "thesis's \"slower\" on an engine.)", ""]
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
