"""Gesture recognition (thesis §5.4.5-5.4.6, Table 5-1, fig. 5-4): train, evaluate, report.

    .venv/bin/python benchmarks/gesture.py [--epochs 100] [--seeds 0,1,2] [--runs runs/gesture_bench]
    .venv/bin/python benchmarks/gesture.py --report-only      # rebuild JSON + page from finished runs
    .venv/bin/python benchmarks/gesture.py --from-json        # same, from the JSON's per-seed records
    .venv/bin/python benchmarks/gesture.py --label-onset cut --seeds 0   # the label-onset amendment
    .venv/bin/python benchmarks/gesture.py --arch window --epochs 300 --seeds 0   # the architecture amendment

The pre-registered protocol is docs/results/gesture_protocol.md. Each training seed is one
resumable run (``RUNS/seed{N}``: checkpoints every 10 epochs; a killed run continues where it
stopped when the command is repeated); a finished run's evaluation is cached in its folder
(``eval.json``). Data: the procedural protocol (:class:`gfnn.gesture.dataset.GestureDataConfig`
defaults, data seed 0) for every training seed. Writes benchmarks/results/gesture.json (SPEC
keys: ``classes`` with ``precision``/``recall``/``most_correct``, ``progress_mae_mid``,
``false_triggers_per_idle_min``: means over the finished seeds) and docs/results/gesture.md
with the thesis's Table 5-1 beside ours and figures under docs/results/gesture/.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from _common import RESULTS, ROOT, mean_ci as _mean_ci, metadata, rebuilt_text, stored_records, write_json
from gfnn.behaviour.directions import DISPLAY, LABELS

PAGE = ROOT / "docs" / "results" / "gesture.md"
FIGS = ROOT / "docs" / "results" / "gesture"
DISCUSSION = ROOT / "benchmarks" / "gesture_discussion.md"


def outputs(label_onset: str, arch: str = "dilated") -> dict:
    """Where a variant's results go: the protocol (``windup``) writes gesture.json / gesture.md,
    the label-onset amendment (``cut``) gesture_onset_cut.json / .md and its own runs folder, the
    architecture amendment (``arch`` window / frame) gesture_arch_{arch}.json and its runs folder
    (its page, comparing the architectures, is made by benchmarks/gesture_arch.py)."""
    if arch != "dilated":
        if label_onset != "windup":
            raise SystemExit("the architecture amendment uses the protocol's wind-up onset only")
        n = f"gesture_arch_{arch}"
        return {"json": RESULTS / f"{n}.json", "page": None, "figs": ROOT / "docs" / "results" / "gesture_arch" / arch,
                "discussion": None, "runs": ROOT / "runs" / f"gesture_bench_arch_{arch}", "name": n}
    if label_onset == "windup":
        return {"json": RESULTS / "gesture.json", "page": PAGE, "figs": FIGS, "discussion": DISCUSSION,
                "runs": ROOT / "runs" / "gesture_bench", "name": "gesture"}
    n = f"gesture_onset_{label_onset}"
    return {"json": RESULTS / f"{n}.json", "page": ROOT / "docs" / "results" / f"{n}.md",
            "figs": ROOT / "docs" / "results" / n, "discussion": ROOT / "benchmarks" / f"{n}_discussion.md",
            "runs": ROOT / "runs" / f"gesture_bench_onset_{label_onset}", "name": n}

#: Table 5-1 of the thesis (lines 3282-3296): examples, precision, recall, most correct (%).
THESIS_TABLE_5_1 = {
    "none": (125, 0.928, 0.747, 90.4), "up": (23, 0.688, 0.819, 100.0), "up_right": (15, 0.576, 0.918, 100.0),
    "right": (12, 0.676, 0.939, 100.0), "down_right": (17, 0.760, 0.912, 100.0), "down": (13, 0.676, 0.833, 100.0),
    "down_left": (8, 0.645, 0.862, 100.0), "left": (16, 0.831, 0.899, 100.0), "up_left": (12, 0.557, 0.842, 100.0),
}


def run_seed(seed: int, epochs: int, runs: Path, threads: int, data, reevaluate: bool = False,
             arch: str = "dilated") -> dict:
    """Train (or resume) one seed, evaluate it once (or again with ``reevaluate``: after a
    change to the evaluation code), return its evaluation. The cached evaluation records the
    commit it was made at."""
    from gfnn.gesture.evaluate import evaluate
    from gfnn.gesture.model import GestureNetConfig
    from gfnn.gesture.runtime import load_gesture_model
    from gfnn.gesture.train import GestureTrainConfig, train_gesture

    out = runs / f"seed{seed}"
    cache = out / "eval.json"
    if cache.exists() and not reevaluate:
        ev = json.loads(cache.read_text())
        if ev.get("epochs") == epochs:
            return ev
    cfg = GestureTrainConfig(epochs=epochs, seed=seed, num_threads=threads)
    train_gesture(data["train"], data["val"], GestureNetConfig(arch=arch), cfg, out_dir=out, resume=True,
                  meta={"data": data["info"]})
    model = load_gesture_model(out / "model.json")
    ev = evaluate(model, data["test"], data["idle"])
    ev["epochs"] = epochs
    ev["seed"] = seed
    ev["arch"] = model.arch
    ev["evaluated_at_commit"] = metadata()["git_commit"]
    ev["model_meta"] = {k: model.meta[k] for k in ("steps", "steps_per_epoch", "train_frames", "seam_fraction",
                                                   "class_counts") if k in model.meta}
    log = (out / "train_log.csv").read_text().splitlines()
    ev["train_log_tail"] = log[-1]
    write_json(cache, ev)
    return ev


def aggregate(evals: list[dict]) -> dict:
    classes = {}
    for k in LABELS:
        name = DISPLAY[k]
        row = {"id": k}
        for m in ("precision", "recall", "most_correct"):
            agg = _mean_ci([e["classes"][name][m] for e in evals], lower=0.0, upper=1.0)
            row[m] = agg["mean"]
            row[f"{m}_across_seeds"] = agg
        row["examples"] = evals[0]["classes"][name]["examples"]
        row["frames"] = evals[0]["classes"][name]["frames"]
        row["thesis"] = dict(zip(("examples", "precision", "recall", "most_correct"),
                                 (THESIS_TABLE_5_1[k][0], THESIS_TABLE_5_1[k][1], THESIS_TABLE_5_1[k][2],
                                  THESIS_TABLE_5_1[k][3] / 100)))
        classes[name] = row
    out = {"classes": classes}
    for key in ("progress_mae_mid", "false_triggers_per_idle_min", "frame_accuracy", "strike_direction_accuracy"):
        # an error, a rate per minute or a share: the t-interval is cut at 0 (a share also at 1)
        agg = _mean_ci([e[key] for e in evals], lower=0.0, upper=1.0 if key.endswith("accuracy") else None)
        out[key] = agg["mean"]
        out[f"{key}_across_seeds"] = agg
    return out


def claims(agg: dict) -> list[dict]:
    """The thesis's Table 5-1 statements, each checked on our numbers (means over seeds).
    A class with no prediction at all has no precision: it counts as not holding."""
    c = agg["classes"]
    strikes = [DISPLAY[k] for k in LABELS if k != "none"]

    def v(k, m):
        x = c[k][m]
        return float("nan") if x is None else x

    rec = [v(k, "recall") for k in strikes]
    most = [v(k, "most_correct") for k in strikes]
    pr = [v(k, "precision") < v(k, "recall") for k in strikes]
    return [
        {"claim": "every strike class reaches a recall of at least 0.82 (thesis 0.82-0.94)",
         "ours": f"{np.nanmin(rec):.3f}-{np.nanmax(rec):.3f}", "holds": bool(all(r >= 0.82 for r in rec))},
        {"claim": "every strike example is mostly classified correctly (thesis 100 % per class)",
         "ours": f"{np.nanmin(most) * 100:.1f} % (worst class)", "holds": bool(all(m >= 0.995 for m in most))},
        {"claim": "strikes favour recall over precision (thesis: precision < recall in every strike class)",
         "ours": f"{sum(pr)} of 8 classes", "holds": bool(all(pr))},
        {"claim": "No gesture: high precision, lower recall (thesis 0.928 / 0.747)",
         "ours": f"{_fmt(c['No gesture']['precision'])} / {_fmt(c['No gesture']['recall'])}",
         "holds": bool(v("No gesture", "precision") > v("No gesture", "recall"))},
        {"claim": "most No-gesture stretches mostly correct (thesis 90.4 %)",
         "ours": f"{v('No gesture', 'most_correct') * 100:.1f} %",
         "holds": bool(v("No gesture", "most_correct") >= 0.85)},
    ]


def figures(evals: list[dict], data, runs: Path, out: dict | None = None) -> dict:
    from gfnn.gesture.evaluate import predict_take
    from gfnn.gesture.plots import plot_confusion, plot_progress_curve, plot_take
    from gfnn.gesture.runtime import load_gesture_model

    figs_dir = (out or outputs("windup"))["figs"]
    figs_dir.mkdir(parents=True, exist_ok=True)
    e0 = evals[0]
    figs = {"progress": plot_progress_curve(e0["progress_curve"], figs_dir / "progress.png",
                                            f"Test players, training seed {e0['seed']} (cf. thesis fig. 5-4)"),
            "confusion": plot_confusion(e0["confusion"]["counts"], e0["confusion"]["labels"], figs_dir / "confusion.png",
                                        f"Per-frame confusion, test players, seed {e0['seed']}")}
    m = load_gesture_model(runs / f"seed{e0['seed']}" / "model.json")
    rec = data["test"][0]
    pred, _, prog = predict_take(m, rec)
    figs["timeline"] = plot_take(rec, pred, prog, figs_dir / "timeline.png", seconds=20)
    return {k: str(Path(v).resolve().relative_to(ROOT)) for k, v in figs.items()}


def _fmt(x, nd=3):
    return "-" if x is None else f"{x:.{nd}f}"


def _events_row(ev, name: str) -> str:
    if not ev:
        return f"| {name} | (not measured for this run) | | | | | | | |"
    pc = lambda x: "-" if x is None else f"{100 * x:.1f} %"  # noqa: E731
    return (f"| {name} | {ev['strikes']} | {pc(ev['detected_fraction'])} | {pc(ev['attacking_correct_fraction'])} | "
            f"{pc(ev['wrong_direction_fraction'])} | {_fmt(ev['latency_ms_median'], 0)} / {_fmt(ev['latency_ms_p90'], 0)} ms "
            f"| {_fmt(ev['spurious_attacked_per_min'], 2)} | {_fmt(ev.get('spurious_attacking_per_min'), 2)} | "
            f"{_fmt(ev['idle_attacked_per_min'], 2)} / {_fmt(ev.get('idle_attacking_per_min'), 2)} |")


def _onset_flag(res: dict) -> str:
    onset = res.get("label_onset", "windup")
    return "" if onset == "windup" else f" --label-onset {onset}"


def page(res: dict, discussion: Path = DISCUSSION) -> str:
    a = res
    lines = [
        "# Gesture recognition (thesis §5.4, Table 5-1, fig. 5-4)" + (
            "" if res.get("label_onset", "windup") == "windup" else
            f": label-onset amendment (button pressed at the {res['label_onset']})"),
        "",
        f"Made by `{res['meta']['command']}` at commit `{res['meta']['git_commit'][:10]}` on "
        f"{res['meta']['date']} ({res['meta']['machine']['cpu']}); each seed's run was made by "
        f"`python benchmarks/gesture.py{_onset_flag(res)} --epochs {res['schedule']['epochs']} --seeds N` "
        "(resumable; one torch thread each, beside other jobs). Protocol (fixed before the runs): "
        "[gesture_protocol.md](gesture_protocol.md). Code: `gfnn.gesture` ([docs/gesture.md](../gesture.md))."
        + rebuilt_text(res["meta"]),
        "",
        f"Training seeds finished: {', '.join(str(s) for s in res['seeds_finished'])} (evaluated at commit "
        f"{', '.join(sorted({str(e.get('evaluated_at_commit', '?'))[:10] for e in res['per_seed']}))}) "
        f"(schedule {res['schedule']['epochs']} epochs = {res['schedule']['steps']} steps of "
        f"{res['schedule']['batch_sequences']} sequences x {res['schedule']['sequence_frames']} frames; "
        "the thesis trained 10 000 epochs). Data: procedural takes, test players never seen in training "
        f"({res['data']['test_takes']} takes, {res['data']['test_minutes']:.1f} min; idle-only takes "
        f"{res['data']['idle_minutes']:.1f} min). The thesis's data are ~12 min of real VR recordings of "
        "its own players: **the two columns measure the same method on different data**, so agreement "
        "or disagreement says how our procedural players compare with the thesis's, not whether the "
        "thesis's numbers reproduce on its own data (which are not available).",
        "",
        "## Table 5-1 side by side",
        "",
        "Per-frame precision and recall, and the share of examples (a whole gesture, or a continuous "
        "No-gesture stretch) whose frames are mostly classified correctly. Ours: mean over training "
        "seeds (± sd across seeds where there are several); 95 % bootstrap interval over test players "
        "for the first seed in brackets.",
        "",
        "| class | examples (thesis / ours) | precision thesis | precision ours | recall thesis | recall ours "
        "| most correct thesis | most correct ours |",
        "|---|---|---|---|---|---|---|---|",
    ]
    e0 = res["per_seed"][0]
    for k in LABELS:
        c = a["classes"][DISPLAY[k]]
        t = c["thesis"]

        def cell(m):
            agg = c[f"{m}_across_seeds"]
            s = _fmt(agg["mean"]) + (f" ± {agg['sd']:.3f}" if agg["sd"] is not None else "")
            ci = e0["classes"][DISPLAY[k]].get(f"{m}_ci95")
            return s + (f" [{ci[0]:.3f}, {ci[1]:.3f}]" if ci else "")

        lines.append(f"| {DISPLAY[k]} | {t['examples']} / {c['examples']} | {t['precision']:.3f} | {cell('precision')} "
                     f"| {t['recall']:.3f} | {cell('recall')} | {t['most_correct'] * 100:.1f} % | "
                     f"{_fmt(c['most_correct'] * 100 if c['most_correct'] is not None else None, 1)} % |")
    lines += ["", "## The thesis's statements, checked", "", "| statement | ours | holds here |", "|---|---|---|"]
    for c in res["claims"]:
        lines.append(f"| {c['claim']} | {c['ours']} | {'yes' if c['holds'] else 'no'} |")
    lines += [
        "",
        "## Progress and beyond the thesis",
        "",
        f"* Progress, mean absolute error on gesture frames in the middle half (true progress 0.25-0.75): "
        f"**{_fmt(a['progress_mae_mid'])}** (the thesis shows fig. 5-4 without a number).",
        f"* False triggers (runs of >= {e0['idle']['min_trigger_frames']} frames recognised as one strike) on "
        f"idle-only takes: **{_fmt(a['false_triggers_per_idle_min'], 2)} per minute**; share of idle frames "
        f"recognised as a strike {_fmt(e0['idle']['strike_frame_fraction'])} (seed {e0['seed']}).",
        f"* Frame accuracy {_fmt(a['frame_accuracy'])}; direction accuracy on frames where both label and "
        f"recognition are strikes {_fmt(a['strike_direction_accuracy'])}.",
        "",
        "What the behaviour layer sees: the per-frame stream through `gfnn.behaviour.events.GestureEvents` "
        "(*player attacking* below progress 0.5, *player attacked* from 0.5; §5.5.2), matched to the "
        "labelled strikes (seed " + str(e0["seed"]) + "):",
        "",
        "| bridge | strikes | *attacked* with the right direction | *attacking* with the right direction | "
        "wrong direction only | latency press -> *attacked*, median / p90 | phantom *attacked* per No-gesture min "
        "| phantom *attacking* per No-gesture min | on idle-only takes, *attacked* / *attacking* per min |",
        "|---|---|---|---|---|---|---|---|---|",
        _events_row(e0.get("events"), "direct (thesis)"),
        _events_row(e0.get("events_debounced"), "5-frame debounce (ours)"),
        "",
        f"![progress]({Path(res['figures']['progress']).relative_to('docs/results')})",
        f"![confusion]({Path(res['figures']['confusion']).relative_to('docs/results')})",
        "",
        f"One test take, first 20 s: ![timeline]({Path(res['figures']['timeline']).relative_to('docs/results')})",
        "",
    ]
    if discussion.exists():
        lines += [discussion.read_text().rstrip(), ""]
    return "\n".join(lines) + "\n"


def rebuild_from_json(out: dict) -> int:
    """Aggregate the per-seed records stored in the variant's JSON again (new aggregation or page
    code) without its runs; ``meta.rebuilt`` records the rebuild."""
    path = out["json"]
    res, evals = stored_records(path, "per_seed")
    res.update(aggregate(evals))
    res["claims"] = claims(res)
    res["meta"]["rebuilt"] = metadata(res["meta"].get("seeds"))
    write_json(path, res)
    if out["page"] is not None:
        out["page"].write_text(page(res, out["discussion"]))
    print(f"rebuilt {path.relative_to(ROOT)}" + (f" and {out['page'].relative_to(ROOT)}" if out["page"] else ""))
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--epochs", type=int, default=None,
                    help="schedule (default 100; 300 with --arch window/frame, as the amendment fixes)")
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--runs", type=Path, default=None, help="runs folder (default: runs/gesture_bench[_onset_cut])")
    ap.add_argument("--label-onset", choices=("windup", "cut"), default="windup",
                    help="button press at the wind-up (protocol) or at the cut (amendment, own result files)")
    ap.add_argument("--arch", choices=("dilated", "window", "frame"), default="dilated",
                    help="the thesis's dilated stack, or a design it argues against (amendment 2026-12-21 06:04)")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--report-only", action="store_true", help="only seeds already evaluated")
    ap.add_argument("--reevaluate", action="store_true", help="evaluate finished runs again (new evaluation code)")
    ap.add_argument("--no-page", action="store_true", help="skip the JSON and page (tests)")
    ap.add_argument("--from-json", action="store_true",
                    help="rebuild the aggregates, claims and page from the committed JSON's per-seed records "
                         "(no runs folder needed; the figures are kept)")
    args = ap.parse_args(argv)
    if args.from_json:
        return rebuild_from_json(outputs(args.label_onset, args.arch))
    from gfnn.gesture.dataset import GestureDataConfig, procedural_data

    if args.epochs is None:
        args.epochs = 100 if args.arch == "dilated" else 300
    out = outputs(args.label_onset, args.arch)
    runs = args.runs or out["runs"]
    cfg = GestureDataConfig(seed=0, label_onset=args.label_onset)
    data = procedural_data(cfg)
    data["info"] = {"source": "procedural", "protocol": cfg.to_dict(), "protocol_hash": cfg.hash()}
    evals = []
    for s in [int(x) for x in args.seeds.split(",") if x.strip()]:
        cache = runs / f"seed{s}" / "eval.json"
        if args.report_only:
            if cache.exists():
                evals.append(json.loads(cache.read_text()))
            continue
        evals.append(run_seed(s, args.epochs, runs, args.threads, data, args.reevaluate, args.arch))
        rec = [evals[-1]["classes"][DISPLAY[k]]["recall"] for k in LABELS[:-1]]
        print(f"seed {s}: strike recall {min(rec):.3f}-{max(rec):.3f}, progress MAE mid "
              f"{evals[-1]['progress_mae_mid']:.3f}", flush=True)
    if not evals:
        print("no finished seeds", file=sys.stderr)
        return 1
    if args.no_page:
        return 0
    res = aggregate(evals)
    first = evals[0]
    res.update({
        "meta": metadata([e["seed"] for e in evals]),
        "seeds_finished": [e["seed"] for e in evals],
        "schedule": {"epochs": first["epochs"], "steps": first["model_meta"].get("steps"),
                     "batch_sequences": 25, "sequence_frames": 2000, "lr": 1e-3, "thesis_epochs": 10_000},
        "data": {"protocol": data["info"]["protocol"], "protocol_hash": data["info"]["protocol_hash"],
                 "test_takes": first["test"]["takes"], "test_minutes": first["test"]["minutes"],
                 "idle_minutes": first["idle"]["minutes"], "train_frames": first["model_meta"].get("train_frames")},
        "claims": None,
        "per_seed": evals,
    })
    res["claims"] = claims(res)
    res["label_onset"] = args.label_onset
    res["arch"] = args.arch
    res["figures"] = figures(evals, data, runs, out)
    write_json(out["json"], res)
    if out["page"] is None:
        print(f"wrote {out['json']} (the comparison page: python benchmarks/gesture_arch.py)")
        return 0
    out["page"].write_text(page(res, out["discussion"]))
    print(f"wrote {out['json']} and {out['page']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
