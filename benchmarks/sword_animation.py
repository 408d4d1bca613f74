"""Sword animation (thesis §5.6, eq. 5.12, fig. 5-7, Table 5-2): GFNN 4x4x2 vs MLP vs MANN.

Protocol, fixed before the runs: docs/results/sword_animation_protocol.md. Every (model, seed)
run trains on the procedural defence takes of :mod:`gfnn.sword.dataset` (resumable: its run
folder keeps checkpoints), is rolled out on the test takes (fighters never seen in training)
and cached as ``eval.json``; the page and JSON aggregate what is there.

    python benchmarks/sword_animation.py --steps 60000 --seeds 0,1,2 [--models gfnn,mlp,mann]
    python benchmarks/sword_animation.py --worker 1/2 ...        # every 2nd job, from the 2nd
    python benchmarks/sword_animation.py --report-only            # rebuild page and JSON
    python benchmarks/sword_animation.py --from-json              # same, from the JSON's per-run records
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import (  # noqa: E402
    RESULTS, ROOT, ci_text, mean_ci as _mean_ci, metadata, rebuilt_text, stored_records, worker_share, write_json)

from gfnn.locomotion.claims import verdict  # noqa: E402
from gfnn.locomotion.evaluate import bootstrap_ratio  # noqa: E402
from gfnn.sword.evaluate import TABLE_5_2, THESIS  # noqa: E402

MODELS = ("gfnn", "mlp", "mann", "gfnn_smooth")
#: the models of the registered matrix; ``gfnn_smooth`` is the amendment of 2026-12-20 22:50
MATRIX = ("gfnn", "mlp", "mann")
NAMES = {"gfnn": "GFNN 4x4x2 (thesis)", "mlp": "MLP 774x2", "mann": "MANN 32 experts",
         "gfnn_smooth": "GFNN 4x4x2 + grid smoothness 1e4 (amendment)"}
#: (trainer model, extra SwordTrainConfig fields) per entry
ENTRIES = {"gfnn": ("gfnn", {}), "mlp": ("mlp", {}), "mann": ("mann", {}),
           "gfnn_smooth": ("gfnn", {"grid_smoothness": 10_000.0})}
RUNS = ROOT / "runs" / "sword_bench"
JSON = RESULTS / "sword_animation.json"
PAGE = ROOT / "docs" / "results" / "sword_animation.md"
FIGS = ROOT / "docs" / "results" / "sword_animation"
DISCUSSION = ROOT / "benchmarks" / "sword_animation_discussion.md"


def data_sets(seed: int = 0):
    from gfnn.sword.dataset import SwordDataConfig, procedural_split

    cfg = SwordDataConfig(seed=seed)
    return cfg, {s: procedural_split(cfg, s) for s in ("train", "val", "test")}


def run_one(model: str, seed: int, steps: int, runs: Path, threads: int, data, reevaluate: bool = False) -> dict:
    from gfnn.runtime import load_runtime
    from gfnn.sword.evaluate import evaluate_rollouts
    from gfnn.sword.train import SwordTrainConfig, train_sword
    from gfnn.train.logs import val_curve

    out = runs / model / f"seed{seed}"
    cache = out / "eval.json"
    if cache.exists() and not reevaluate:
        return json.loads(cache.read_text())
    cfg_data, sets = data
    run_path = out / "run.json"
    done = run_path.exists() and json.loads(run_path.read_text()).get("steps") == steps
    if not done:
        kind, extra = ENTRIES[model]
        cfg = SwordTrainConfig(model=kind, steps=steps, seed=seed, num_threads=threads, **extra)
        train_sword(cfg, sets["train"], out, sets["val"], resume=True,
                    meta={"data": {"protocol": cfg_data.to_dict(), "protocol_hash": cfg_data.hash()},
                          "command": metadata()["command"]})
    run = json.loads(run_path.read_text())
    t0 = time.perf_counter()
    ev = evaluate_rollouts(load_runtime(out / "model.json"), sets["test"])
    ev.update({"model": model, "seed": seed, "steps": run["steps"], "parameters": run["parameters"],
               "train_wall_s": run["wall_time_s"], "final_loss": run["loss"], "final_val_loss": run["val_loss"],
               "val_curve": val_curve(out), "eval_s": time.perf_counter() - t0,
               "evaluated_at_commit": metadata()["git_commit"]})
    write_json(cache, ev)
    return ev


KEYS = ("pose_difference_mean", "pose_difference_sd", "pose_difference_median", "one_step_mean", "block_rate",
        "rejected_frames")


def aggregate(evals: list[dict]) -> dict:
    models = {}
    for m in MODELS:
        ev = sorted([e for e in evals if e["model"] == m], key=lambda e: e["seed"])
        if not ev:
            continue
        # every key is a distance, a count or a rate: the t-interval is cut at 0 (and a rate at 1)
        row = {k: _mean_ci([e[k] for e in ev], lower=0.0, upper=1.0 if k == "block_rate" else None) for k in KEYS}
        # SPEC keys: the across-seed means
        row.update({"pose_difference_mean": row["pose_difference_mean"]["mean"], "block_rate": row["block_rate"]["mean"],
                    "across_seeds": {k: row.pop(k) for k in list(row)}})
        row["bones"] = {b: {"mean": float(np.mean([e["bones"][b]["mean"] for e in ev])),
                            "ratio_pct": float(np.mean([e["bones"][b]["ratio_pct"] for e in ev]))} for b in TABLE_5_2}
        row["rest_of_bones_max"] = {k: float(np.mean([e["rest_of_bones_max"][k] for e in ev])) for k in ("mean", "ratio_pct")}
        row["seeds"] = [e["seed"] for e in ev]
        row["parameters"] = ev[0]["parameters"]
        row["steps"] = ev[0]["steps"]
        models[m] = row
    return models


def claims(evals: list[dict], models: dict) -> list[dict]:
    out = []
    by = {m: {e["seed"]: e for e in evals if e["model"] == m} for m in MODELS}
    pairs = [("gfnn", "mlp", ""), ("gfnn", "mann", ""),
             ("gfnn_smooth", "gfnn", " (amendment)"), ("gfnn_smooth", "mlp", " (amendment)")]
    for one, other, tag in pairs:
        seeds = sorted(set(by[one]) & set(by[other]))
        if not seeds:
            continue
        a = [by[one][s]["pose_difference_mean"] for s in seeds]
        b = [by[other][s]["pose_difference_mean"] for s in seeds]
        r = bootstrap_ratio(a, b, paired=True)
        out.append({"claim": f"{NAMES[one]}: mean pose difference lower than that of the {NAMES[other]} (ratio < 1){tag}",
                    "rule": "below1", **r, "seeds": seeds,
                    "verdict": verdict(r["ci95"], "below1", len(a), len(b))})
    if "gfnn" in models:
        shares = {b: v["ratio_pct"] for b, v in models["gfnn"]["bones"].items()}
        rest = models["gfnn"]["rest_of_bones_max"]["ratio_pct"]
        order = sorted(shares, key=shares.get, reverse=True)
        holds = (order[0] == "Sword tip" and set(order[1:3]) == {"Left wrist", "Right wrist"}
                 and set(order[3:5]) == {"Left elbow", "Right elbow"} and min(shares.values()) > rest)
        out.append({"claim": "Table 5-2's order: sword tip, then the wrists, then the elbows, then every other bone",
                    "rule": "order", "ours": " > ".join(f"{b} {shares[b]:.1f} %" for b in order) + f" > rest max {rest:.1f} %",
                    "verdict": "reproduced" if holds else "not reproduced"})
    return out


def figures(evals: list[dict], data, runs: Path) -> dict:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from gfnn.fsutil import save_figure

    FIGS.mkdir(parents=True, exist_ok=True)
    figs = {}
    colors = {"gfnn": "tab:orange", "mlp": "tab:blue", "mann": "tab:green", "gfnn_smooth": "tab:purple"}
    # fig. 5-7: histogram of the pose difference (first seed of each model)
    fig, ax = plt.subplots(figsize=(7, 3.6))
    for m in MODELS:
        ev = sorted([e for e in evals if e["model"] == m], key=lambda e: e["seed"])
        if not ev:
            continue
        h = ev[0]["histogram"]
        edges, counts = np.asarray(h["edges"]), np.asarray(h["counts"], float)
        ax.stairs(counts / counts.sum(), edges, color=colors[m], lw=2 if m == "gfnn" else 1.2,
                  label=f"{NAMES[m]} seed {ev[0]['seed']}: median {ev[0]['pose_difference_median']:.3f}")
        if m == "gfnn":
            ax.axvspan(ev[0]["pose_difference_q25"], ev[0]["pose_difference_q75"], color=colors[m], alpha=0.15,
                       label="GFNN: 50 % of frames around the median")
    ax.axvline(THESIS["pose_difference_median"], color="k", ls="--", lw=1, label="thesis median 0.361")
    ax.set_xlabel("pose difference (m$^2$, eq. 5.12; the last bin holds every frame at 2 or more)")
    ax.set_ylabel("share of frames")
    ax.legend(fontsize=7)
    fig.tight_layout()
    figs["histogram"] = str(save_figure(fig, FIGS / "histogram.png", dpi=110).relative_to(ROOT))
    # validation curves
    fig, ax = plt.subplots(figsize=(7, 3.4))
    for e in evals:
        c = np.asarray(e["val_curve"], float)
        if len(c):
            ax.plot(c[:, 0], c[:, 1], color=colors[e["model"]], alpha=0.8, lw=1,
                    label=NAMES[e["model"]] if e["seed"] == min(x["seed"] for x in evals if x["model"] == e["model"]) else None)
    ax.set_xlabel("step")
    ax.set_ylabel("validation loss (eq. 5.11, normalised)")
    ax.set_yscale("log")
    ax.legend(fontsize=8)
    fig.tight_layout()
    figs["val_curves"] = str(save_figure(fig, FIGS / "val_curves.png", dpi=110).relative_to(ROOT))
    # a block, synthesised vs recorded (GFNN, first seed, first threatening strike of test take 0)
    shown = [(m, colors[m]) for m in ("gfnn", "gfnn_smooth") if any(e["model"] == m and e["seed"] == 0 for e in evals)]
    if shown:
        figs["block"] = block_figure([(runs / m / "seed0", c, NAMES[m]) for m, c in shown], data[1]["test"][0],
                                     plt, save_figure)
    return figs


def block_figure(runs: list, take, plt, save_figure) -> str:
    """Three strikes of ``take``: the recording and each run's rollout (seed 0), front and side."""
    from gfnn.runtime import load_runtime
    from gfnn.sword.runtime import rollout

    preds = [(rollout(load_runtime(r / "model.json"), [take]).positions[0], c, n) for r, c, n in runs]
    par = take.skeleton.parents
    ih, it = take.joint("SwordHilt"), take.joint("SwordTip")
    st = [s for s in take.strikes if s.cut > 10][:3]
    fig, axes = plt.subplots(2, max(len(st), 1), figsize=(4 * max(len(st), 1), 7), squeeze=False)
    for k, s in enumerate(st):
        f = (s.cut + s.end) // 2
        for row, (u, v, lab) in enumerate(((0, 1, "front (x-y)"), (2, 1, "side (z-y)"))):
            ax = axes[row, k]
            for P, c, name in [(take.positions[f], "0.55", "recorded")] + [(p[f], c, n) for p, c, n in preds]:
                for j in range(1, len(par)):
                    ax.plot(P[[par[j], j], u], P[[par[j], j], v], color=c, lw=1.5)
                ax.plot(P[[ih, it], u], P[[ih, it], v], color=c, lw=3, label=name)
            ax.plot([take.player_hilt[f, u], take.player_tip[f, u]], [take.player_hilt[f, v], take.player_tip[f, v]],
                    color="tab:red", lw=3, label="player's sword")
            ax.set_aspect("equal")
            ax.set_xlim(-100, 150)
            ax.set_ylim(-5, 230)
            ax.set_title(f"strike {k + 1}, frame {f}: {lab}", fontsize=9)
            if row == 0 and k == 0:
                ax.legend(fontsize=6, loc="upper left")
    fig.tight_layout()
    return str(save_figure(fig, FIGS / "block.png", dpi=100).relative_to(ROOT))


def _f(x, nd=3):
    return "-" if x is None else f"{x:.{nd}f}"


def _agg_cell(row, key, nd=3):
    a = row["across_seeds"][key]
    s = _f(a["mean"], nd)
    if a["sd"] is not None:
        s += f" ± {a['sd']:.{nd}f}"
    if a["ci95"] is not None:
        s += " " + ci_text(a, nd)
    return s


def _any_clipped(ms: dict) -> bool:
    return any(any(a.get("ci95_clipped") or ()) for row in ms.values() for a in row["across_seeds"].values())


def page(res: dict) -> str:
    ms = res["models"]
    lines = [
        "# Sword animation (thesis §5.6, eq. 5.12, fig. 5-7, Table 5-2)", "",
        f"Made by `{res['meta']['command']}` at commit `{res['meta']['git_commit'][:10]}` on {res['meta']['date']} "
        f"({res['meta']['machine']['cpu']}); each run was made by `python benchmarks/sword_animation.py --steps "
        f"{res['schedule']['steps']} --seeds N --models M` (resumable, one torch thread). Protocol (fixed before the "
        "runs): [sword_animation_protocol.md](sword_animation_protocol.md). Code: `gfnn.sword` "
        "([docs/sword.md](../sword.md))." + rebuilt_text(res["meta"]), "",
        f"Data: procedural defence takes (`gfnn.sword.procedural`, generator hash `{res['data']['protocol']['generator_hash']}`, "
        f"protocol hash `{res['data']['protocol_hash']}`): {res['data']['train_frames']} training frames "
        f"({res['data']['protocol']['train_takes']} takes), {res['data']['test_frames']} test frames "
        f"({res['data']['protocol']['test_takes']} takes by fighters and players never seen in training), 30 fps. "
        "The thesis's data are ~15 min of two-actor sword mocap that we do not have: **the columns measure the same "
        "method on different data**; agreement or disagreement in absolute numbers says how our generated "
        "fencers compare with the thesis's actors. The comparisons between models (same data, same protocol) are "
        "the part that can be judged.", "",
        f"Schedule: {res['schedule']['steps']} steps of 32 (the thesis: 300 000; see the protocol), Adam 1e-4, "
        "dropout 0.3, L2 100 (mean reading), eq. 5.11 loss. Seeds: " +
        ", ".join(f"{NAMES[m]} {ms[m]['seeds']}" for m in ms) + ".", "",
        "## Pose difference of free rollouts (eq. 5.12, m²)", "",
        "Each test take is rolled out from its first 7 recorded poses with the recorded player's sword as input; "
        "every predicted frame is compared with the recording. Ours: mean ± sd across training seeds "
        "[95 % t-interval across seeds" + ("; \u2020: the interval reached past 0 (three seeds, wide spread) and is "
                                           "cut there" if _any_clipped(ms) else "") + "].", "",
        "| model | parameters | mean | sd (over frames) | median | one-step mean (teacher forced) | rejected frames |",
        "|---|---|---|---|---|---|---|",
        f"| thesis GFNN | - | {THESIS['pose_difference_mean']} | {THESIS['pose_difference_sd']} | "
        f"{THESIS['pose_difference_median']} | - | - |",
    ]
    for m, row in ms.items():
        lines.append(f"| {NAMES[m]} | {row['parameters']:,} | {_agg_cell(row, 'pose_difference_mean')} | "
                     f"{_agg_cell(row, 'pose_difference_sd')} | {_agg_cell(row, 'pose_difference_median')} | "
                     f"{_agg_cell(row, 'one_step_mean')} | {_agg_cell(row, 'rejected_frames', 0)} |")
    lines += ["", f"![histogram]({Path(res['figures']['histogram']).relative_to('docs/results')})", "",
              "## Table 5-2 side by side", "",
              "Mean pose difference of a bone (m²) and its share of the total; ours: mean over seeds.", "",
              "| bone | thesis | " + " | ".join(NAMES[m] for m in ms) + " |", "|---|---|" + "---|" * len(ms)]
    for b, (tm, tr) in THESIS["bones"].items():
        lines.append(f"| {b} | {tm:.3f} ({tr:.1f} %) | " +
                     " | ".join(f"{ms[m]['bones'][b]['mean']:.3f} ({ms[m]['bones'][b]['ratio_pct']:.1f} %)" for m in ms) + " |")
    tm, tr = THESIS["rest_of_bones_max"]
    lines.append(f"| (rest of bones, max) | <{tm:.3f} (<{tr:.1f} %) | " +
                 " | ".join(f"{ms[m]['rest_of_bones_max']['mean']:.3f} ({ms[m]['rest_of_bones_max']['ratio_pct']:.1f} %)"
                            for m in ms) + " |")
    d = res["defence_reference"]
    lines += ["", "## Blocks", "",
              f"Of the {d['strikes']} player strikes in the test takes, {d['threatening_strikes']} threaten the "
              "character (the recorded defender blocked them or was hit). Block: the two blades come within "
              "6 cm of each other before the player's blade reaches the torso/head capsules (`gfnn.sword.geometry`); "
              "the player's recorded sword does not react to the synthesised one (no physics).", "",
              "| defender | block rate of threatening strikes |", "|---|---|",
              f"| recorded (the generator's defender) | {_f(d['block_rate_recorded'])} |",
              f"| frozen in its first pose (no reaction) | {_f(d['block_rate_frozen'])} |"]
    for m, row in ms.items():
        lines.append(f"| {NAMES[m]} | {_agg_cell(row, 'block_rate')} |")
    lines += ["", "## The statements, checked", "", "| statement | ours | verdict |", "|---|---|---|"]
    for c in res["claims"]:
        ours = c.get("ours") or f"ratio {c['ratio']:.3f} [{c['ci95'][0]:.3f}, {c['ci95'][1]:.3f}] (seeds {c['seeds']})"
        lines.append(f"| {c['claim']} | {ours} | {c['verdict']} |")
    lines += ["", f"![validation]({Path(res['figures']['val_curves']).relative_to('docs/results')})", ""]
    if res["figures"].get("block"):
        lines += ["Three strikes of test take 0 (seed 0 of each GFNN entry), recorded (grey) and synthesised by the "
                  "plain GFNN (orange) and the GFNN with grid smoothness (purple), with the player's sword (red); "
                  "axes clipped to the fighting space (a diverged pose leaves it): "
                  f"![block]({Path(res['figures']['block']).relative_to('docs/results')})", ""]
    if DISCUSSION.exists():
        lines += [DISCUSSION.read_text().rstrip(), ""]
    return "\n".join(lines) + "\n"


def rebuild_from_json(json_path: Path, page_path: Path) -> int:
    """Aggregate the per-run records stored in ``json_path`` again (new aggregation or page code,
    e.g. the cut intervals) without the runs; ``meta.rebuilt`` records the rebuild."""
    res, evals = stored_records(json_path, "per_run")
    res["models"] = aggregate(evals)
    res["claims"] = claims(evals, res["models"])
    res["meta"]["rebuilt"] = metadata(res["meta"].get("seeds"))
    write_json(json_path, res)
    page_path.write_text(page(res))
    print(f"rebuilt {json_path.relative_to(ROOT)} and {page_path.relative_to(ROOT)} from its per-run records")
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=60_000)
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--models", default=",".join(MODELS), help=f"entries: {', '.join(MODELS)}")
    ap.add_argument("--runs", type=Path, default=RUNS)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--worker", default="0/1", help="i/n: run every n-th job starting at the i-th")
    ap.add_argument("--report-only", action="store_true", help="only runs already evaluated")
    ap.add_argument("--reevaluate", action="store_true", help="evaluate finished runs again (new evaluation code)")
    ap.add_argument("--no-page", action="store_true", help="skip the JSON and page (tests)")
    ap.add_argument("--from-json", action="store_true",
                    help="rebuild the tables, claims and page from the committed JSON's per-run records "
                         "(no runs folder needed; the figures are kept)")
    a = ap.parse_args(argv)
    seeds = [int(s) for s in a.seeds.split(",") if s != ""]
    if a.from_json:
        return rebuild_from_json(JSON, PAGE)
    models = [m for m in a.models.split(",") if m]
    bad = [m for m in models if m not in MODELS]
    if bad:
        ap.error(f"unknown model(s) {bad}; choose from {MODELS}")
    wi, wn = worker_share(a.worker)
    data = data_sets()
    jobs = [(m, s) for s in seeds for m in models]
    evals = []
    for k, (m, s) in enumerate(jobs):
        cache = a.runs / m / f"seed{s}" / "eval.json"
        if a.report_only or k % wn != wi:
            if cache.exists() and not (a.reevaluate and k % wn == wi):
                evals.append(json.loads(cache.read_text()))
            continue
        print(f"== {m} seed {s}: {a.steps} steps", flush=True)
        evals.append(run_one(m, s, a.steps, a.runs, a.threads, data, a.reevaluate))
    if not evals:
        print("nothing evaluated yet")
        return 0
    cfg, sets = data
    first = sets["test"][0]
    ref = {k: evals[0][k] for k in ("block_rate_recorded", "block_rate_frozen", "threatening_strikes", "strikes")}
    res = {"meta": metadata(seeds), "schedule": {"steps": a.steps, "batch_size": 32, "thesis_steps": 300_000},
           "data": {"protocol": cfg.to_dict(), "protocol_hash": cfg.hash(),
                    "train_frames": int(sum(t.num_frames for t in sets["train"])),
                    "test_frames": int(sum(t.num_frames for t in sets["test"])), "fps": first.fps},
           "thesis": THESIS, "defence_reference": ref}
    res["models"] = aggregate(evals)
    res["claims"] = claims(evals, res["models"])
    res["per_run"] = [{k: v for k, v in e.items() if k not in ("histogram", "pose_difference_per_take")} for e in evals]
    if a.no_page:
        print(json.dumps({m: {"pose_difference_mean": r["pose_difference_mean"], "block_rate": r["block_rate"]}
                          for m, r in res["models"].items()}))
        return 0
    res["figures"] = figures(evals, data, a.runs)
    write_json(JSON, res)
    PAGE.write_text(page(res))
    print(f"wrote {JSON.relative_to(ROOT)} and {PAGE.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
