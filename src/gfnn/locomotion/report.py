"""The locomotion results page: ``benchmarks/results/locomotion.json`` and
``docs/results/locomotion.md`` (thesis Tables 4-1, 4-2, figs. 4-6a, 4-7) from a run folder.

Everything here reads finished jobs written by :mod:`gfnn.locomotion.experiment`; nothing
selects a model, checkpoint or seed. The rules applied are those of
``docs/results/locomotion_protocol.md``: the schedule S of §4 (:func:`plateau_schedule`)
and the claim verdicts of the 2026-12-13 amendments (both in :mod:`gfnn.locomotion.claims`).

    gfnn locomotion report --root runs/locomotion
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Sequence

import numpy as np

from gfnn.fsutil import atomic_write_text, write_json
from gfnn.locomotion.claims import clamped_claims, extra_claims, judge, plateau_schedule
from gfnn.locomotion.experts import cached_expert_usage
from gfnn.locomotion.ledger import LEDGER_NAME, load_ledger, local_runs, merge, run_key, save_ledger
from gfnn.locomotion.experiment import (ENTRIES, ENTRY_CONFIG, ENTRY_DATASETS, EVAL_SETTINGS, SCHEDULE_WITHDRAWN, THESIS_SEEDS,
                                        aggregate, lap_quality, measure_table_4_1, rolling_start_input)
from gfnn.train.logs import read_log, val_curve

__all__ = ["write_report", "report_markdown", "settings_summary", "crowd_check", "table_4_1", "test_error_by_speed"]

HEADLINE = ("gfnn_cubic_3x3", "mann8")
#: the models of fig. 4-7 (the thesis's four), drawn where their seed-0 laps exist
FIG_4_7 = ("gfnn_cubic_3x3", "gfnn_linear_7", "mann8", "mann9")
#: Table 4-1 of the thesis: ms per frame (i7-7700K, Unity) and memory MiB
THESIS_TABLE_4_1 = {
    "gfnn_cubic_3x3": {"parameters": 4_956_759, "ms": 7.91, "mib": 18.9},
    # as printed: the trained 3x3's count for every bake (its memory column counts the N² experts)
    **{f"gfnn_linear_{n}": {"parameters": 4_956_759, "ms": ms, "mib": mib}
       for n, ms, mib in ((3, 3.89, 18.9), (5, 3.85, 52.5), (7, 3.87, 102.9), (9, 3.82, 170.2), (11, 3.75, 254.2))},
    "mann8": {"parameters": 4_407_904, "ms": 5.67, "mib": 16.8},
    "mann9": {"parameters": 4_958_688, "ms": 6.13, "mib": 18.9},
}

#: the provenance fields of ``locomotion_data.json`` (SPEC), beside its per-dataset entries
DATA_PROVENANCE_KEYS = ("command", "git_commit", "date", "machine", "seeds", "provenance")


# ---------------------------------------------------------------------------------------
# Table 4-1 and figures
# ---------------------------------------------------------------------------------------

def table_4_1(root: Path, dataset: str, repeats: int = 200) -> dict:
    """Measured Table 4-1 on the dataset's trained models (seed 0, else the lowest seed with a
    model file: cost and timing depend on the architecture, not the seed; linear bakes made on
    the fly from the cubic model when their entries are not evaluated yet; a MANN without a
    trained model here as an untrained network of its architecture), one process, one thread."""
    import torch

    from gfnn.locomotion.dataset import build_dataset
    from gfnn.locomotion.train import LocomotionTrainConfig, bake_model_file, train_locomotion
    from gfnn.runtime.threads import get_blas_threads, set_blas_threads

    def first_seed(entry: str) -> Path | None:
        seeds = sorted((int(d.name[4:]), d) for d in (root / dataset / entry).glob("seed*")
                       if d.name[4:].isdigit() and (d / "model.json").is_file())
        return seeds[0][1] / "model.json" if seeds else None

    files: dict[str, str] = {}
    source: dict[str, str] = {}
    threads, blas = torch.get_num_threads(), get_blas_threads()   # before any fallback training
    cubic = first_seed("gfnn_cubic_3x3")
    tiny = None
    with tempfile.TemporaryDirectory() as tmp:
        if cubic is not None:
            files["gfnn_cubic_3x3"] = str(cubic)
            for n in (3, 5, 7, 9, 11):
                f = cubic.parents[2] / f"gfnn_linear_{n}" / cubic.parent.name / "model.json"
                files[f"gfnn_linear_{n}"] = str(f if f.is_file() else bake_model_file(cubic, n, "linear",
                                                                                       Path(tmp) / f"l{n}"))
                files[f"gfnn_linear_{n}:cells"] = files[f"gfnn_linear_{n}"]
            source.update({k: cubic.parent.name for k in files})
        for e in ("mann8", "mann9"):
            f = first_seed(e)
            if f is not None:
                files[e], source[e] = str(f), f.parent.name
            elif files:
                # the architecture's cost without a trained model here: 1 step on 30 s of data,
                # built once for both MANNs
                cfg = LocomotionTrainConfig(model=e, data="synthetic", minutes=0.5, test_minutes=0.25,
                                            steps=1, kde_n=500, val_every=1, checkpoint_every=1, progress=False,
                                            num_threads=0)
                if tiny is None:
                    tiny = build_dataset(**cfg.data_args())
                files[e] = str(train_locomotion(cfg, Path(tmp) / e, data=tiny)["model_file"])
                source[e] = "untrained"
        if not files:
            torch.set_num_threads(threads)
            return {}
        torch.set_num_threads(1)
        set_blas_threads(1)
        try:
            rows = measure_table_4_1(files, repeats=repeats)
        finally:
            torch.set_num_threads(threads)
            if blas:
                set_blas_threads(blas)
    for k, r in rows.items():
        r["model"] = source.get(k)
    ref = rows.get("mann8", {}).get("ms_numpy")
    ref_rounds = rows.get("mann8", {}).get("ms_numpy_rounds")
    for k, r in rows.items():
        r["thesis"] = THESIS_TABLE_4_1.get(k.split(":")[0])
        if ref:
            r["numpy_vs_mann8"] = r["ms_numpy"] / ref
        if ref_rounds and r.get("ms_numpy_rounds"):   # the same round's MANN 8: drift cancels
            r["numpy_vs_mann8_rounds"] = [a / b for a, b in zip(r["ms_numpy_rounds"], ref_rounds)]
    return {"dataset": dataset, "threads": 1, "repeats": repeats, "rows": rows}


def crowd_check(root: Path, dataset: str, n: int = 1000, rounds: int = 7, threads: int = 2,
                max_seconds: float = 285.0) -> dict:
    """The bfloat16 crowd runtime (:mod:`gfnn.nn.crowd`) on the trained seed-0 headline models:
    one-step NRMSE against the float32 numpy runtime on the test split (over the reference
    outputs' spread and over the output normalisation std), characters per 60 Hz frame at
    ``n`` characters on ``threads`` cores, and the evaluation lap driven by it (path/speed
    means beside the float32 model's, headline setting ``rolling``)."""
    import warnings

    import torch

    from gfnn.bench.timing import interleaved_calls
    from gfnn.locomotion.controller import Controller
    from gfnn.locomotion.evaluate import evaluate_path
    from gfnn.nn.crowd import CrowdRuntime
    from gfnn.runtime import load_runtime

    out = {}
    for entry in HEADLINE:
        folder = root / dataset / entry / "seed0"
        if not (folder / "model.json").is_file() or not (folder / "data.npz").is_file():
            continue
        x = np.load(folder / "data.npz")["x_test"][:2000].astype(np.float32)
        fp = load_runtime(folder / "model.json")
        bf = CrowdRuntime.load(folder / "model.json", dtype="bfloat16")
        y32, y16 = fp.predict(x), bf.predict(x)
        sd = fp.output_stats.std.clip(1e-6)
        spread = y32.std(0)
        keep = spread > 1e-3 * sd  # near-constant output columns would divide rounding by ~0
        row = {"nrmse_vs_float32": float(np.sqrt((((y16 - y32)[:, keep] / spread[keep]) ** 2).mean())),
               "nrmse_normalised_vs_float32": float(np.sqrt((((y16 - y32) / sd) ** 2).mean())),
               "columns_in_nrmse": int(keep.sum()), "columns": int(keep.size)}
        old = torch.get_num_threads()
        torch.set_num_threads(threads)
        try:
            xs = x[np.arange(n) % len(x)]
            # 3 warm-up calls: oneDNN/AMX runs the first calls of a shape at half speed here
            ts = interleaved_calls({"bf16": lambda: bf.predict(xs)}, rounds=1, calls=rounds, warmup=3)["bf16"][0]
            row.update({"characters": n, "threads": threads, "ms": float(np.median(ts) * 1e3),
                        "characters_per_frame": float(n * (1000 / 60) / (np.median(ts) * 1e3))})
            torch.set_num_threads(1)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                lap = evaluate_path(Controller(CrowdRuntime.load(folder / "model.json", dtype="bfloat16"),
                                               initial_input=rolling_start_input(folder / "data.npz")),
                                    max_seconds=max_seconds)
        finally:
            torch.set_num_threads(old)
        row["lap_bf16"] = {"path_mean": lap["path"]["mean"], "speed_mean": lap["speed"]["mean"],
                           "completed": lap["completed"], "diverged": lap["report"]["diverged"]}
        ev = folder / "eval" / "eval.json"
        if ev.is_file():
            import json

            e = json.loads(ev.read_text())
            row["lap_float32"] = {"path_mean": e["path"]["mean"], "speed_mean": e["speed"]["mean"]}
        out[entry] = row
    return out


def test_error_by_speed(folder: Path) -> dict | None:
    """One-step test-split error of a trained run (eq. 4.6: squared error summed over the
    normalised outputs, per example), by the speed band of the example's requested future
    trajectory (gamma_2 x VMax of eq. 4.2, same bands as the contact analysis). Training /
    validation data only: no evaluation-path information."""
    from gfnn.locomotion.evaluate import SPEED_BANDS
    from gfnn.locomotion.features import LocomotionSpec
    from gfnn.locomotion.gamma import locomotion_gamma
    from gfnn.runtime import load_runtime

    if not (folder / "model.json").is_file() or not (folder / "data.npz").is_file():
        return None
    rt = load_runtime(folder / "model.json")
    with np.load(folder / "data.npz", allow_pickle=False) as z:
        x, y = z["x_test"].astype(np.float32), z["y_test"].astype(np.float32)
    meta = rt.header["meta"]["locomotion"]
    spec = LocomotionSpec.from_dict(meta["spec"]) if "spec" in meta else LocomotionSpec()
    v_max = float(meta.get("v_max", 300.0))
    speed = locomotion_gamma(spec, v_max).numpy(x, None)[:, 1] * v_max
    err = (((rt.predict(x) - y) / rt.output_stats.std) ** 2).sum(1)
    out = {"all": {"n": int(len(err)), "mean": float(err.mean())}}
    for lo, hi in SPEED_BANDS:
        sel = (speed >= lo) & (speed < hi)
        key = f"{lo:g}-{hi:g}" if hi < 1e8 else f"{lo:g}+"
        out[key] = {"n": int(sel.sum()), "mean": float(err[sel].mean()) if sel.any() else float("nan")}
    return out


def _lap(root: Path, ds: str, entry: str, seed: int = 0) -> dict | None:
    f = root / ds / entry / f"seed{seed}" / "eval" / "evaluation_lap.npz"
    if not f.is_file():
        return None
    z = np.load(f)
    d = {k: z[k] for k in z.files}
    e = np.abs(d["actual_speed"] - d["requested_speed"])
    ok = np.isfinite(e)
    d["speed"] = {"mean": float(e[ok].mean()) if ok.any() else float("nan")}
    d["path"] = {"mean": float(np.nanmean(d["path_error"]))}
    return d


def figures(root: Path, ds: str, images: Path, curves: dict | None = None, laps: bool = True) -> dict[str, str]:
    """fig. 4-7 (requested vs actual speed), fig. 4-6a (path + trajectories) for the seed-0
    models of :data:`FIG_4_7` on this machine, and the headline validation curves (``curves``: entry ->
    ``(step, loss)`` pairs; default: the seed-0 run folders'). ``laps=False``: no lap figures
    (their files are left as they are). Returns name -> file."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from gfnn.fsutil import save_figure
    from gfnn.locomotion.evaluate import plot_path, plot_speed

    out: dict[str, str] = {}
    laps = {e: v for e in FIG_4_7 if (v := _lap(root, ds, e)) is not None} if laps else {}
    if laps:
        out["speed"] = str(plot_speed(images / f"locomotion_{ds}_speed.png", laps))
        out["path"] = str(plot_path(images / f"locomotion_{ds}_path.png",
                                    trajectories={e: v["roots"] for e, v in laps.items()}))
    curves = {e: val_curve(root / ds / e / "seed0") for e in HEADLINE} if curves is None else curves
    curves = {e: c for e, c in curves.items() if c}
    if curves:
        fig, ax = plt.subplots(figsize=(7, 3.2))
        for e, c in curves.items():
            s, v = zip(*c)
            ax.plot(s, v, label=e)
        ax.set_xlabel("step")
        ax.set_ylabel("validation loss (eq. 4.6)")
        ax.set_yscale("log")
        ax.legend(fontsize=8)
        ax.set_title(f"{ds}: headline validation curves (test split, every 5 000 steps)", fontsize=9)
        out["val"] = str(save_figure(fig, images / f"locomotion_{ds}_val.png", dpi=110, bbox_inches="tight"))
    gif = images / f"locomotion_{ds}_side_by_side.gif"  # made by `gfnn locomotion render` (slow: not here)
    if gif.is_file():
        out["gif"] = str(gif)
    return out


# ---------------------------------------------------------------------------------------
# the page
# ---------------------------------------------------------------------------------------
def _f(v, nd=1):
    if isinstance(v, float) and np.isinf(v):  # an unbounded interval (a zero sd in a resample)
        return "inf" if v > 0 else "-inf"
    return "" if v is None or (isinstance(v, float) and not np.isfinite(v)) else f"{v:.{nd}f}"


def _image(path, caption: str, page_dir: Path) -> list[str]:
    return ["", f"![{caption}]({os.path.relpath(path, page_dir)})", "", f"*{caption}.*"]


def settings_summary(root: Path, datasets: Sequence[str], aggregates: dict | None = None,
                     runs: dict | None = None) -> dict:
    """Every evaluation setting (protocol amendment 2026-12-13 18:05) side by side, per
    dataset and entry: seeds, mean path/speed error, laps completed, free rollouts diverged,
    and the standstill start test of the headline setting. ``aggregates`` (setting name ->
    :func:`aggregate` of that setting) reuses aggregations already made; missing ones are made.
    ``runs``: ledger runs (default: the run folders under ``root``)."""
    out: dict = {}
    aggregates = {} if aggregates is None else aggregates
    runs = local_runs(root, datasets) if runs is None else runs
    for name, st in EVAL_SETTINGS.items():
        start, limits = st.start, st.limits
        if name not in aggregates:
            aggregates[name] = aggregate(root, list(datasets), eval_dir=st.folder, runs=runs)
        agg = aggregates[name]
        for ds, d in agg["datasets"].items():
            for e, m in d["models"].items():
                out.setdefault(ds, {}).setdefault(e, {})[name] = {
                    "seeds": m["seeds"], "start": start, "limits": limits,
                    "path_mean": m["path_mean"], "speed_mean": m["speed_mean"],
                    "completed_laps": m["completed_laps"], "runs": len(m["runs"]),
                    "free_rollouts_diverged": [sum(map(bool, r["free_rollouts_diverged"])) for r in m["runs"]],
                    "free_rollouts": [len(r["free_rollouts_diverged"]) for r in m["runs"]]}
    for ds in datasets:
        for e in ENTRIES:
            if st := (runs.get(run_key(ds, e, 0)) or {}).get("start_test"):
                out.setdefault(ds, {}).setdefault(e, {})["start_test_seed0"] = st
    return out


def _claims_at_a_glance(res: dict) -> list[str]:
    """The thesis's claims (a)-(e), one row each, with every dataset's ratio, interval, seeds and
    verdict side by side (the per-dataset claims tables below hold the rest, ours included)."""
    rows: dict[str, dict] = {}
    for ds, d in res["datasets"].items():
        for k, c in (d.get("claims") or {}).items():
            if c.get("claim", "")[:2] in ("a:", "b:", "c:", "d:", "e:", "e ") and "descriptive" not in c["verdict"]:
                rows.setdefault(k, {})[ds] = c
    if not rows:
        return []
    dss = list(res["datasets"])

    def cell(c):
        if c is None:
            return "-"
        if c.get("ratio") is None:
            return c["verdict"]
        extra = ""
        if "size_matched" in c:
            extra = ", size matched" if c["size_matched"] else ", size not matched"
        if c.get("lost_runs"):
            extra += f", {c['lost_runs']} runs lost the path"
        return (f"{_f(c['ratio'], 3)} [{_f(c['ci95'][0], 3)}, {_f(c['ci95'][1], 3)}] ({c['n_a']}, {c['n_b']} seeds): "
                f"**{c['verdict']}**{extra}")

    L = ["## The thesis's claims at a glance", "",
         "Each thesis claim on each dataset: ratio, 95 % bootstrap interval over seeds, seeds a side and the verdict "
         "by the pre-registered rules (protocol §7 and its amendments); the dataset sections below have the details and "
         "our own entries' claims.", "",
         "| claim | thesis ratio | " + " | ".join(f"`{ds}`" for ds in dss) + " |", "|---|---|" + "---|" * len(dss)]
    for k, per in rows.items():
        first = next(iter(per.values()))
        L.append(f"| {first['claim']} | {_f(first.get('thesis'), 3)} | "
                 + " | ".join(cell(per.get(ds)) for ds in dss) + " |")
    if not any(c["claim"].startswith("d:") for per in rows.values() for c in per.values()):
        L.append("| d: restructuring helps GFNN and hurts MANN 8 | | " + " | ".join(
            "no runs yet (`gfnn_cubic_3x3_norestruct`, `mann8_restruct`)" for _ in dss) + " |")
    return L + [""]


def report_markdown(res: dict, page_dir: Path) -> str:
    L = ["# Locomotion results (thesis ch. 4)", "",
         f"Protocol: [`locomotion_protocol.md`](locomotion_protocol.md) (pre-registered; verdict rules and the "
         f"schedule rule in its amendments). Commit `{res['git_commit'][:10]}`, {res['date']}, "
         f"{res['machine']['cpus']} CPUs ({res['machine']['processor'] or res['machine']['platform']}). "
         "Made by `gfnn locomotion experiment --root runs/locomotion ...` (the jobs) and "
         "`gfnn locomotion report --root runs/locomotion` (this page and `benchmarks/results/locomotion.json`).", ""]
    status = res.get("status", [])
    if status:
        L += ["**Status.** " + " ".join(status), ""]
    items = (res.get("carried") or {}).get("items") or {}
    if items:
        L += ["**Carried.** Every run's numbers come from the run ledger (`benchmarks/results/locomotion_runs.json`). "
              "These items need a model file or lap arrays that the machine making this page did not have, and are "
              "kept from the commit that measured them: "
              + "; ".join(f"commit `{(c or 'unknown')[:10]}`: " + ", ".join(
                  f"{'' if ds == 'all' else f'`{ds}` '}{sec} ({', '.join(k for k, ck in v.items() if ck == c)})"
                  for ds, secs in items.items() for sec, v in secs.items() if c in v.values())
                  for c in sorted({ck for secs in items.values() for v in secs.values() for ck in v.values()},
                                  key=str)) + ".", ""]
    L += _claims_at_a_glance(res)
    for ds, d in res["datasets"].items():
        L += [f"## Dataset `{ds}`", ""]
        if d.get("generator_config_hashes"):
            L += [f"Generator config hash: `{', '.join(d['generator_config_hashes'])}`.", ""]
        fps_ = d.get("data_fingerprints") or {}
        if fps_:
            L += [_data_sentence(fps_, d.get("data_classes")), ""]
        for x in d.get("excluded") or []:
            L += [f"Excluded: `{x['run']}` ({x['reason']})."]
        sch = d.get("schedule") or {}
        if sch:
            L += [f"Schedule S (protocol §4): **{sch.get('S') or 'not determined'}** — {sch.get('reason', '')}."
                  + (f" **Withdrawn for this dataset: every run trains {sch['used']:,} steps** ({sch['withdrawn']})."
                     if sch.get("withdrawn") else ""), ""]
        if not d["models"]:
            L += ["No evaluated run yet."]
            if "val" in (d.get("figures") or {}):
                L += _image(d["figures"]["val"], "Validation loss of the headline runs so far", page_dir)
            L.append("")
            continue
        L += ["### Table 4-2: path (cm) and speed (cm/s) errors on the evaluation lap", "",
              "Ours: per run the median, mean and sd over the lap's frames, averaged over seeds; `+-` the sd across "
              "seeds of the per-run mean. Thesis: Table 4-2 (one run each).", "",
              "| model | seeds | steps | path median | path mean | path sd | speed median | speed mean | speed sd "
              "| thesis path (med / mean / sd) | thesis speed (med / mean / sd) | laps completed | free rollouts diverged |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for name, m in d["models"].items():
            th = m.get("thesis")
            sdp = f" +- {m['path_mean_sd_across_seeds']:.1f}" if m.get("path_mean_sd_across_seeds") else ""
            sds = f" +- {m['speed_mean_sd_across_seeds']:.1f}" if m.get("speed_mean_sd_across_seeds") else ""
            div = sum(sum(bool(x) for x in r["free_rollouts_diverged"]) for r in m["runs"])
            nfree = sum(len(r["free_rollouts_diverged"]) for r in m["runs"])
            L.append(f"| {name} | {', '.join(map(str, m['seeds']))} | {sorted(set(s for s in m['steps'] if s))} | "
                     f"{_f(m['path_median'])} | {_f(m['path_mean'])}{sdp} | {_f(m['path_sd'])} | "
                     f"{_f(m['speed_median'])} | {_f(m['speed_mean'])}{sds} | {_f(m['speed_sd'])} | "
                     + (" / ".join(map(str, th["path"])) + " | " + " / ".join(map(str, th["speed"])) if th else " | ")
                     + f" | {m['completed_laps']}/{len(m['runs'])} | {div}/{nfree} |")
        six = (res.get("thesis") or {}).get("seeds") or {}
        if six:
            L += ["", "Thesis, six seeds (§4.5.1, mean of the per-run mean errors +- sd across seeds): "
                  + "; ".join(f"{e} path {v['path'][0]} +- {v['path'][1]} cm, speed {v['speed'][0]} +- {v['speed'][1]} cm/s"
                              for e, v in six.items())
                  + ". Ours: the `path mean` and `speed mean` columns above with their `+-`."]
        sett = (res.get("settings") or {}).get(ds) or {}
        if sett:
            L += ["", "### Evaluation settings side by side", "",
                  "`rolling` (headline, above): the lap starts from the rolling start; `idle`: from the model file's "
                  "start pose (the first evaluation, protocol §5 as first written); `limited`: rolling start with the "
                  "controller's data-envelope turn and acceleration limits (amendment of 2026-12-13 18:05); `clamped` "
                  "(GFNN only): rolling start with the grid coordinate clamped to the data's support (amendment of "
                  "18:12). The rolling start takes the example's joints and future trajectory, its past starts "
                  "standing (amendment of 18:48). Mean over seeds; free rollouts start from the start pose in every "
                  "setting (`idle`'s are the first evaluation's).", "",
                  "| model | setting | seeds | path mean | speed mean | laps completed | free rollouts diverged |",
                  "|---|---|---|---|---|---|---|"]
            for e, by in sett.items():
                for name in EVAL_SETTINGS:
                    r = by.get(name)
                    if r:
                        fr = (f"{sum(r['free_rollouts_diverged'])}/{sum(r['free_rollouts'])}"
                              if sum(r["free_rollouts"]) else "-")
                        L.append(f"| {e} | {name} | {', '.join(map(str, r['seeds']))} | {_f(r['path_mean'])} | "
                                 f"{_f(r['speed_mean'])} | {r['completed_laps']}/{r['runs']} | {fr} |")
            st = {e: by["start_test_seed0"] for e, by in sett.items() if "start_test_seed0" in by}
            if st:
                speeds = list(next(iter(st.values()))["reached_cm_s"])
                L += ["", "**Standstill start test** (seed 0; from the start pose, stick straight ahead for "
                      f"{next(iter(st.values()))['seconds']:g} s; mean root speed over the last "
                      f"{next(iter(st.values()))['tail_s']:g} s, cm/s; in brackets, where measured and non-zero, the share "
                      "of the run's second half that glides, `evaluate.glide_fraction`):", "",
                      "| model | " + " | ".join(f"{v} requested" for v in speeds) + " |",
                      "|---|" + "---|" * len(speeds)]
                for e, t in st.items():
                    gl = t.get("glide_fraction") or {}   # evaluations since 2026-12-14: gliding share in brackets
                    L.append(f"| {e} | " + " | ".join(
                        f"{t['reached_cm_s'][v]:.0f}" + (f" ({100 * gl[v]:.0f} % gliding)" if gl.get(v) else "")
                        for v in speeds) + " |")
        if d.get("claims"):
            L += ["", "### Claims", "",
                  "Ratios GFNN / MANN (or as named) with 95 % percentile bootstrap intervals over seeds; verdict by "
                  "the pre-registered rules. A speed claim with a run that lost the path (more than 10 % of its lap "
                  "over 3 m off it, amendment of 2026-12-14 02:06) is *not interpretable*: its request froze with "
                  "the lap's progress.", "",
                  "| claim | ratio | 95 % CI | seeds (a, b) | thesis ratio | verdict |", "|---|---|---|---|---|---|"]
            for k, c in d["claims"].items():
                extra = ""
                if "size_matched" in c:
                    extra = " (size matched)" if c["size_matched"] else " (size not matched)"
                if c.get("ratio") is None:  # a combined verdict
                    L.append(f"| {c['claim']} | | | | | {c['verdict']} |")
                    continue
                if c.get("lost_runs"):
                    extra += f" ({c['lost_runs']} of {c['n_a'] + c['n_b']} runs lost the path)"
                L.append(f"| {c.get('claim', k)} | {_f(c['ratio'], 3)} | [{_f(c['ci95'][0], 3)}, {_f(c['ci95'][1], 3)}]"
                         f" | {c['n_a']}, {c['n_b']} | {_f(c.get('thesis'), 3)} | {c['verdict']}{extra} |")
        if d.get("claims_clamped"):
            L += ["", "Secondary (amendment of 2026-12-13 18:12): GFNN cubic in the `clamped` setting against MANN 8 "
                  "in the headline setting.", "",
                  "| claim | ratio | 95 % CI | seeds (a, b) | thesis ratio | verdict |", "|---|---|---|---|---|---|"]
            for k, c in d["claims_clamped"].items():
                lost = f" ({c['lost_runs']} of {c['n_a'] + c['n_b']} runs lost the path)" if c.get("lost_runs") else ""
                L.append(f"| {c['claim']} | {_f(c['ratio'], 3)} | [{_f(c['ci95'][0], 3)}, {_f(c['ci95'][1], 3)}]"
                         f" | {c['n_a']}, {c['n_b']} | {_f(c.get('thesis'), 3)} | {c['verdict']}{lost} |")
        q = [(n, r) for n, m in d["models"].items() for r in m["runs"] if r.get("quality")]
        if q:
            L += ["", "### Motion quality on the evaluation lap (stand-in for the §4.5.2 user study)", "",
                  "Gliding: share of the moving frames (root >= 50 cm/s over 1 s) in which the feet move "
                  "relative to the root at under a tenth of the root's speed, i.e. a frozen pose sliding along "
                  "(`gfnn.locomotion.evaluate.glide_fraction` on the lap's BVH; real gaits score 0).", "",
                  "| model | seed | foot sliding in contact (cm/s) | gliding | bone length error mean / max | jerk mean (m/s^3) "
                  "| diverged frames (rejected on the lap) | free rollouts: rejected frames each (or mean) |",
                  "|---|---|---|---|---|---|---|---|"]
            for n, r in q:
                qq = r["quality"]
                gl = qq.get("glide_fraction")
                lap_rej = "" if r.get("lap_rejected") is None else f" ({r['lap_rejected']})"
                fr = r.get("free_rejected") or {}
                free = (", ".join(str(v) for v in fr["per_rollout"]) if "per_rollout" in fr
                        else f"mean {fr['mean']:.0f}" if fr else "-")
                L.append(f"| {n} | {r['seed']} | {_f(qq.get('foot_sliding_mean_cm_s'))} | "
                         f"{'-' if gl is None else f'{100 * gl:.1f} %'} | "
                         f"{_f(qq.get('bone_length_rel_error_mean'), 3)} / {_f(qq.get('bone_length_rel_error_max'), 3)}"
                         f" | {_f((qq.get('jerk_mean_cm_s3') or 0) / 100)} | {'yes' if r['diverged'] else 'no'}{lap_rej}"
                         f" | {free} |")
        te = d.get("test_error_by_speed") or {}
        if te:
            keys = list(next(iter(te.values())))
            L += ["", "### One-step test error by requested speed (seed 0; eq. 4.6 per example, normalised units)", "",
                  "Mean squared error summed over the 351 normalised outputs on the test split, by the speed band of "
                  "the example's future trajectory (gamma_2 x VMax); the validation loss of the training log is the "
                  "`all` column. Number of examples in brackets.", "",
                  "| model | " + " | ".join(f"{k} cm/s" if k != "all" else "all" for k in keys) + " |",
                  "|---|" + "---|" * len(keys)]
            for e, t in te.items():
                L.append(f"| {e} | " + " | ".join(f"{_f(t[k]['mean'])} ({t[k]['n']})" for k in keys) + " |")
        use = d.get("expert_usage") or {}
        if use:
            L += ["", "### Expert usage and weight growth (seed 0; training data only, descriptive)", "",
                  "Per expert of the 3x3 grid (direction column: right = gamma_1 0 (A < 0; -180 deg on the "
                  "thesis's axes), centre, left = gamma_1 1; speed row: slow = gamma_2 0, mid, fast = gamma_2 1): the mean |Catmull-Rom weight| it gets over the examples the run "
                  "trained on, then the Frobenius norm of its output-layer weights (Glorot initial norm in the "
                  "header). `rho` is the Spearman rank correlation of norm against mean weight over the 9 experts, "
                  "per layer (input, hidden, output); `data/L2` is, per expert of the output layer, the norm of the "
                  "mean training-loss gradient (200 batches of 32 from the trained-on draw, dropout on) over the "
                  "norm of the run's L2 gradient 2cW, smallest and largest over the 9 experts: how far the L2 "
                  "term is from holding an expert. `gfnn.locomotion.experts.expert_usage`.", ""]
            any_u = next((u for u in use.values() if u.get("kind", "gfnn") == "gfnn"), next(iter(use.values())))
            last = list(any_u["layers"])[-1]
            init = any_u["layers"][last]["init_norm"]

            def row(name, u):
                rho = ", ".join(f"{v['spearman']:.2f}" for v in u["layers"].values())
                ratio = u["layers"][last].get("data_over_l2_gradient")
                ratio = f"{min(ratio):,.0f}-{max(ratio):,.0f}" if ratio else "-"
                cells = [f"{m:.3f} / {n:.0f}" for m, n in zip(u["mean_weight"], u["layers"][last]["norms"])]
                return f"| {name} | {rho} | {ratio} | " + " | ".join(cells) + " |"

            grids = {n: u for n, u in use.items() if u.get("kind", "gfnn") == "gfnn"}
            mann = {n: u for n, u in use.items() if u.get("kind") == "mann"}
            for title, group, heads in (
                    ("GFNN grids", grids, [f"{c}/{r}" for c in ("right", "centre", "left") for r in ("slow", "mid", "fast")]),
                    ("MANN for comparison (mean weight: the gating softmax's)", mann,
                     [f"expert {i + 1}" for i in range(max((u["experts"] for u in mann.values()), default=0))])):
                if group:
                    L += [f"*{title}* (initial output-layer norm {init:.1f}):", "",
                          "| model | rho (layers) | data/L2 | " + " | ".join(heads) + " |",
                          "|---|---|---|" + "---|" * len(heads), *[row(n, u) for n, u in group.items()], ""]
            signed = {n: u for n, u in grids.items() if "signed_mean_weight" in u}
            if signed:
                heads = [f"{c}/{r}" for c in ("right", "centre", "left") for r in ("slow", "mid", "fast")]
                L += ["*GFNN grids, signed weights*: per expert the mean signed Catmull-Rom weight over the "
                      "trained-on examples / the share of them that give it a negative weight (the spline's "
                      "negative lobes, eq. 3.4) / the largest weight any of them gives it. A property of the data's "
                      "grid coordinates and the axes, not of the training (runs measured before 2026-12-20 did "
                      "not record it).", "",
                      "| model | " + " | ".join(heads) + " |", "|---|" + "---|" * len(heads),
                      *[f"| {n} | " + " | ".join(f"{m:+.4f} / {q:.2f} / {x:.3f}" for m, q, x in zip(
                          u["signed_mean_weight"], u["negative_share"], u["max_weight"])) + " |"
                        for n, u in signed.items()], ""]
        lag = d.get("speed_lag") or {}
        if lag:
            L += ["", "### Speed response lag on the lap (descriptive, not a pre-registered claim)", "",
                  "Delay in [0, 5] s that best aligns the actual with the requested speed (maximum correlation "
                  "of the de-meaned series); the thesis remarks that MANN follows speed changes \"with a noticeable "
                  "delay\".", "", "| model | lag (s) | correlation at that lag |", "|---|---|---|"]
            for name, r in lag.items():
                L.append(f"| {name} | {r['lag_s']:.2f} | {_f(r['correlation'], 3)} |")
        win = d.get("speed_windows") or {}
        if win.get("runs") is not None:
            L += ["", "### Speed-window sensitivity (protocol §7)", "",
                  "Mean speed error on the `rolling` lap with the actual speed measured over a centred 0.5 s, "
                  "1 s (the protocol's) and 2 s window. Recorded in the ledger since 2026-12-21: "
                  f"{len(win['runs'])} of {win['of']} `{ds}` runs have it; the others were evaluated on machines "
                  "whose run folders are gone, and their laps cannot be re-measured."]
            if win["runs"]:
                L += ["", "| run | 0.5 s | 1 s | 2 s |", "|---|---|---|---|",
                      *[f"| {n} | {_f(r['0.5s'])} | {_f(r['1s'])} | {_f(r['2s'])} |" for n, r in win["runs"].items()]]
        sb = d.get("speed_bands") or {}
        if sb.get("runs"):
            keys = {tuple(b["band"]) for bands in sb["runs"].values() for b in bands}
            names = [_band_name(list(k)) for k in sorted(keys, key=lambda k: (k[0], k[1] is None, k[1] or 0))]
            L += ["", "### Speed error by requested-speed band (descriptive, not a pre-registered claim)", "",
                  "The `rolling` lap's frames grouped by the speed the path asks for (cm/s): per band, the mean "
                  "actual speed, the mean speed error, and the band's share of the lap's summed speed error "
                  "(`gfnn.locomotion.experiment.speed_by_band`, from the lap's `evaluation_lap.npz`). Shows "
                  "whether a model's error comes from the fast requests the data covers least. Recorded in the "
                  f"ledger since 2026-12-22: {len(sb['runs'])} of {sb['of']} `{ds}` runs have it (the others' "
                  "laps are gone with their machines).", "",
                  "| run | " + " | ".join(f"{n}: actual / error (share)" for n in names) + " |",
                  "|---|" + "---|" * len(names)]
            for run, bands in sb["runs"].items():
                by = {_band_name(b["band"]): b for b in bands}
                L.append(f"| {run} | " + " | ".join(
                    f"{by[n]['actual']:.0f} / {by[n]['error']:.0f} ({100 * by[n]['error_share']:.0f} %)"
                    if n in by else "" for n in names) + " |")
        duty = d.get("duty") or {}
        if duty.get("models"):
            bands = list(duty["reference"])
            L += ["", "### Foot-contact pattern: duty factor per speed band (mean over the 4 feet)", "",
                  "Fraction of frames each foot is in detected contact, by the root speed (1 s window) of the frame; "
                  "the data's reference is the training takes (`gfnn locomotion data`; each foot's ground at its "
                  "1st-percentile height), the laps' contacts are measured from the controller's ground plane "
                  "(amendment of 2026-12-14 00:35: a foot dipping below the floor moved the percentile ground down and "
                  "hid its contacts). Frames per band in brackets.", "",
                  "| source | " + " | ".join(f"{b} cm/s" for b in bands) + " |", "|---|" + "---|" * len(bands)]

            def cells(db):
                out = []
                for b in bands:
                    r = db.get(b) or {}
                    v = [x for x in r.get("duty", []) if x is not None and np.isfinite(x)]
                    out.append(f"{np.mean(v):.2f} ({r.get('frames', 0)})" if v else f"- ({r.get('frames', 0)})")
                return " | ".join(out)
            L.append(f"| training data | {cells(duty['reference'])} |")
            for name, db in duty["models"].items():
                L.append(f"| {name} (evaluation lap) | {cells(db)} |")
        figs = d.get("figures") or {}
        for key, cap in (("speed", "Requested vs actual speed along the lap (fig. 4-7), seed 0"),
                         ("path", "The evaluation path and the seed-0 root trajectories (fig. 4-6a)"),
                         ("val", "Validation loss of the headline runs (the schedule rule's input)"),
                         ("gif", "GFNN cubic 3x3 and MANN 8 (seed 0) following the evaluation path, side by side")):
            if key in figs:
                L += _image(figs[key], cap, page_dir)
        L.append("")
    crowd = res.get("crowd") or {}
    if crowd.get("rows"):
        L += ["## Crowd runtime on the trained models (issue 2's crowd target)", "",
              f"`gfnn.nn.crowd.CrowdRuntime` (bfloat16 weights, AMX) on the `{crowd['dataset']}` seed-0 models: "
              "one-step NRMSE against the float32 runtime on 2 000 test-split inputs (over the reference outputs' "
              "spread / over the output normalisation std), characters per 60 Hz frame, and the evaluation lap "
              "driven by the bfloat16 runtime beside the float32 model's lap. Target: 1 000 characters, NRMSE <= 0.01, "
              "lap errors within 10 % of cubic's.", "",
              "| model | NRMSE | NRMSE normalised | characters per frame | lap path mean bf16 (f32) | lap speed mean bf16 (f32) |",
              "|---|---|---|---|---|---|"]
        for k, r in crowd["rows"].items():
            f32 = r.get("lap_float32") or {}
            L.append(f"| {k} | {r['nrmse_vs_float32']:.4f} | {r['nrmse_normalised_vs_float32']:.4f} | "
                     f"{r.get('characters_per_frame', 0):.0f} (N = {r.get('characters')}, {r.get('threads')} threads) | "
                     f"{r['lap_bf16']['path_mean']:.1f} ({_f(f32.get('path_mean'))}) | "
                     f"{r['lap_bf16']['speed_mean']:.1f} ({_f(f32.get('speed_mean'))}) |")
        L.append("")
    data = res.get("data") or {}
    if data:
        L += ["## Data: grid coordinates (fig. 4-4) and KDE restructuring (fig. 4-5)", "",
              "From `gfnn locomotion data --data <dataset>` (benchmarks/results/locomotion_data.json). The thesis kept "
              "\"close to 10 000 distinct examples\" of ~28 000.", "",
              "| dataset | original examples | restructured | distinct kept | fraction | max / min probability |",
              "|---|---|---|---|---|---|"]
        for ds, dd in data.items():
            k = dd["kde"]
            L.append(f"| {ds} | {k['n_original']:,} | {k['n_restructured']:,} | {k['n_distinct']:,} | "
                     f"{k['distinct_fraction']:.2f} | {k['max_over_min_probability']:.0f} |")
        for ds in data:
            for kind, cap in (("gamma", "fig. 4-4, grid coordinates of the training examples"),
                              ("density", "fig. 4-5, density before and after restructuring")):
                img = page_dir.parent / "images" / "locomotion_data" / f"{ds}_{kind}.png"
                if img.is_file():
                    L += _image(img, f"{ds}: {cap}", page_dir)
        L.append("")
    t41 = res.get("table_4_1") or {}
    if t41.get("rows"):
        L += ["## Table 4-1, measured", "",
              f"Dataset `{t41['dataset']}` models (column *from*: the run timed; cost and timing depend on the "
              f"architecture only), batch 1, one thread, median of {t41['repeats']} calls after 20 "
              "warm-up calls (protocol §7), interleaved over rounds (every model timed in each round; in "
              "brackets the range over rounds of the ratio to the same round's MANN 8, the measurement's "
              "spread on a shared machine). Thesis: i7-7700K inside Unity; compare ratios, not milliseconds. "
              "`:cells`: the numpy runtime's opt-in cell layout for linear grids (duplicated weights, one GEMV per "
              "layer; docs/model_files.md); a plain linear row is the layout without duplicates. *Parameters*: "
              "those of the file timed, so an N x N bake counts its N² experts (as the thesis's memory column "
              "does; its parameter column prints the trained 3x3's 4,956,759 for every bake). *Flops*: one "
              "convention for every model, 2 per multiply-add of what the runtime computes; the thesis's column "
              "mixes conventions (GFNN cubic 12.1 M, linear 3.3 M, MANN 8 9.4 M printed), recomputed per "
              "convention in [core.md](core.md#cost-accounting-gfnnnncost). *Weights MiB*: the runtime's "
              "weight arrays in memory, not the process's memory.", "",
              "| model | from | parameters | flops | weights MiB (thesis) | numpy ms | numpy / MANN 8 | torch ms | thesis ms (/ MANN 8) |",
              "|---|---|---|---|---|---|---|---|---|"]
        tm = THESIS_TABLE_4_1["mann8"]["ms"]
        for k, r in t41["rows"].items():
            th = r.get("thesis") or {}
            L.append(f"| {k} | {r.get('model') or 'seed0'} | {r['parameters']:,} | {r['flops']:,} | "
                     f"{r['weight_mib']:.1f} ({th.get('mib', '')}) | "
                     f"{r['ms_numpy']:.3f} | {_f(r.get('numpy_vs_mann8'), 2)}"
                     + (f" ({min(rr):.2f}-{max(rr):.2f})" if (rr := r.get("numpy_vs_mann8_rounds")) else "")
                     + f" | {r['ms_torch']:.3f} | "
                     + (f"{th['ms']} ({th['ms'] / tm:.2f})" if th.get("ms") else "") + " |")
        L.append("")
    return "\n".join(L) + "\n"


def speed_windows(runs: dict[str, dict], ds: str) -> dict:
    """Protocol §7's sensitivity check: per ledger run of ``ds`` that recorded it, the
    ``rolling`` lap's mean speed error with the actual speed over 0.5 s, 1 s and 2 s windows."""
    mine = {k: r for k, r in runs.items() if r.get("dataset") == ds}
    out = {}
    for r in mine.values():
        st = (r.get("settings") or {}).get("rolling") or {}
        other = st.get("speed_other_windows") or {}
        if "0.5s" in other and "2s" in other:
            out[f"{r['entry']} seed {r['seed']}"] = {"0.5s": other["0.5s"]["mean"], "1s": st["speed"]["mean"],
                                                     "2s": other["2s"]["mean"]}
    return {"runs": dict(sorted(out.items())), "of": len(mine)}


def speed_bands(runs: dict[str, dict], ds: str) -> dict:
    """Per ledger run of ``ds`` that recorded it, the ``rolling`` lap's speed error by
    requested-speed band (:func:`gfnn.locomotion.experiment.speed_by_band`; descriptive)."""
    mine = {k: r for k, r in runs.items() if r.get("dataset") == ds}
    out = {}
    for r in mine.values():
        bands = ((r.get("settings") or {}).get("rolling") or {}).get("speed_by_band")
        if bands:
            out[f"{r['entry']} seed {r['seed']}"] = bands
    return {"runs": dict(sorted(out.items())), "of": len(mine)}


def _band_name(band: list) -> str:
    lo, hi = band
    return f"{lo:g}-{hi:g}" if hi is not None else f"{lo:g}+"


def _carry(new: dict, old: dict | None, keep) -> tuple[dict, list[str]]:
    """``new`` plus the items of ``old`` (the previous results) it lacks whose key ``keep``
    accepts; returns the merged dict and the keys carried."""
    carried = [k for k in (old or {}) if k not in new and keep(k)]
    return {**new, **{k: old[k] for k in carried}}, carried


def write_report(root: str | os.PathLike, json_out: str | os.PathLike, page: str | os.PathLike,
                 datasets: Sequence[str] = ("synthetic", "dog"), images: str | os.PathLike | None = None,
                 table41: bool = True, discussion: str | os.PathLike | None = None,
                 lap_seconds: float = 285.0, ledger: str | os.PathLike | None = None) -> dict:
    """Aggregate, judge, measure Table 4-1, draw the figures; write the ledger, the JSON and the page.

    The runs are the ledger's (``ledger``, default ``locomotion_runs.json`` beside ``json_out``)
    with this machine's run folders replacing theirs (:mod:`gfnn.locomotion.ledger`). What needs
    a seed-0 model file or lap arrays (figures, test error by speed, expert usage, speed lag,
    duty factors, Table 4-1, the crowd check) is computed where this machine has them and
    otherwise carried from the previous ``json_out``, provided the ledger still holds that run;
    ``carried`` in the JSON lists each such item and the commit it came from."""
    root, page = Path(root), Path(page)
    images = Path(images) if images else page.parent.parent / "images"
    ledger = Path(ledger) if ledger else Path(json_out).parent / LEDGER_NAME
    previous = json.loads(Path(json_out).read_text()) if Path(json_out).is_file() else {}
    prev_commit = previous.get("git_commit")
    local = local_runs(root, datasets)
    runs = merge(load_ledger(ledger), local)
    res = aggregate(root, list(datasets), runs=runs)
    carried: dict[str, dict[str, dict[str, str]]] = {}  # dataset -> section -> item -> commit measured at
    prev_items = (previous.get("carried") or {}).get("items") or {}

    def elsewhere(ds: str, entry: str) -> bool:
        """The ledger holds the entry's seed-0 run and this machine does not: an item needing its
        files may be carried (a run here is another model, or its item could not be computed)."""
        key = run_key(ds, entry, 0)
        return key in runs and key not in local

    def carry(ds: str, section: str, keys: list[str]) -> None:
        if keys:  # an item carried before keeps the commit it was measured at
            carried.setdefault(ds, {})[section] = {k: prev_items.get(ds, {}).get(section, {}).get(k, prev_commit)
                                                   for k in keys}

    status = []
    for ds in datasets:
        d = res["datasets"][ds]
        old = (previous.get("datasets") or {}).get(ds) or {}

        def has_seed0(key: str, ds=ds) -> bool:  # "entry seed 0" or "entry": measured elsewhere only
            return elsewhere(ds, key.split(" ")[0])

        d["claims"] = judge({**d.get("claims", {}), **extra_claims(d["models"])})
        curves = {e: [tuple(p) for p in (runs.get(run_key(ds, e, 0)) or {}).get("val_curve") or []] for e in HEADLINE}
        done = {e: run_key(ds, e, 0) in runs for e in HEADLINE}
        d["schedule"] = {**(plateau_schedule(list(curves.values())) if all(done.values())
                            else {"S": None, "reason": "headline runs not finished"}),
                         "curves": {e: c for e, c in curves.items()}}
        if ds in SCHEDULE_WITHDRAWN:  # the rule's S is reported, and that it no longer applies
            d["schedule"]["used"], d["schedule"]["withdrawn"] = 300_000, SCHEDULE_WITHDRAWN[ds]
        # the lap figures are redrawn only when every seed-0 run of their models in the ledger is here
        here = all(run_key(ds, e, 0) in local for e in FIG_4_7 if run_key(ds, e, 0) in runs)
        figs = figures(root, ds, images, curves, laps=here)
        lap_figs = {k: v for k, v in (old.get("figures") or {}).items() if k in ("speed", "path") and Path(v).is_file()}
        d["figures"], cf = _carry(figs, {} if here else lap_figs, lambda k: True)
        from gfnn.locomotion.evaluate import speed_lag

        sections = {
            "test_error_by_speed": {e: t for e in HEADLINE if (t := test_error_by_speed(root / ds / e / "seed0"))},
            "expert_usage": {f"{e} seed 0": u for e in ENTRIES if ENTRIES[e][2] is None  # not the bakes
                             and (u := cached_expert_usage(root / ds / e / "seed0"))},
            "speed_lag": {f"{e} seed 0": speed_lag(lap["requested_speed"], lap["actual_speed"])
                          for e in ENTRIES if (lap := _lap(root, ds, e)) is not None}}
        d["speed_windows"] = speed_windows(runs, ds)
        d["speed_bands"] = speed_bands(runs, ds)
        carry(ds, "figures", cf)
        for key, new in sections.items():
            d[key], c = _carry(new, old.get(key), has_seed0)
            carry(ds, key, c)
        have = sorted(d["models"])
        missing = [e for e in ENTRIES if e not in d["models"] and ds in ENTRY_DATASETS.get(e, (ds,))]
        training = []
        for e in ENTRIES:
            for sd in sorted((root / ds / e).glob("seed*")):
                rows = read_log(sd / "train_log.csv")
                saved = json.loads((sd / "run.json").read_text()).get("steps", 0) if (sd / "run.json").is_file() else 0
                if rows and (not (sd / "model.json").is_file() or int(saved or 0) < int(rows[-1]["step"])):
                    training.append(f"{e}/{sd.name} at step {rows[-1]['step']:,}")  # (an extended run too)
        status.append(f"`{ds}`: evaluated {', '.join(have) if have else 'nothing yet'}"
                      + (f"; training (resumable): {', '.join(training)}" if training else "")
                      + (f"; not yet evaluated: {', '.join(e for e in missing)}." if missing else "."))
    res["status"] = status
    res["command"] = f"gfnn locomotion report --root {root}" + ("" if table41 else " --no-table41")
    res["jobs_command"] = (f"gfnn locomotion experiment --root {root} ... (one per job; "
                           "benchmarks/locomotion_queue.sh lists them, each run's ledger record names its steps)")
    res["seeds"] = {ds: {e: m["seeds"] for e, m in res["datasets"][ds]["models"].items()} for ds in datasets}
    aggregates = {n: res for n, st in EVAL_SETTINGS.items() if st.folder == "eval"}  # the headline one
    res["settings"] = settings_summary(root, datasets, aggregates, runs)
    clamped = aggregates["clamped"]
    for ds in datasets:
        res["datasets"][ds]["claims_clamped"] = clamped_claims(clamped["datasets"][ds]["models"],
                                                               res["datasets"][ds]["models"])
    res["thesis"]["table_4_1"] = THESIS_TABLE_4_1
    res["thesis"]["seeds"] = THESIS_SEEDS
    if table41:
        for ds in datasets:
            t = table_4_1(root, ds)
            if t:
                res["table_4_1"] = t
                c = crowd_check(root, ds, max_seconds=lap_seconds)
                if c:
                    res["crowd"] = {"dataset": ds, "rows": c}
                break
    for key in ("table_4_1", "crowd"):  # measured on another machine's seed-0 models (or not asked for)
        if key not in res and key in previous and (elsewhere(previous[key].get("dataset", ""), "gfnn_cubic_3x3")
                                                   or not table41):
            res[key] = previous[key]
            carry("all", key, [key])
    data_json = Path(json_out).parent / "locomotion_data.json"
    if data_json.is_file():
        # one entry per dataset, beside the file's provenance (command, commit, date, machine, seeds, ...)
        res["data"] = {k: v for k, v in json.loads(data_json.read_text()).items()
                       if isinstance(v, dict) and k not in DATA_PROVENANCE_KEYS}
        for ds in datasets:
            ref = (res["data"].get(ds) or {}).get("contact_reference")
            if ref:
                models = {}
                for e in HEADLINE:  # from the lap BVH, contacts on the controller's ground (lap_quality)
                    ev = root / ds / e / "seed0" / "eval" / "eval.json"
                    if ev.is_file():
                        q = lap_quality(ev.parent / "evaluation_lap.bvh", json.loads(ev.read_text()).get("model_file"))
                        if q and q.get("duty_by_speed"):
                            models[f"{e} seed 0"] = q["duty_by_speed"]
                old = (((previous.get("datasets") or {}).get(ds) or {}).get("duty") or {}).get("models")
                models, c = _carry(models, old, lambda k, ds=ds: elsewhere(ds, k.split(" ")[0]))
                carry(ds, "duty", c)
                res["datasets"][ds]["duty"] = {"reference": ref, "models": models}
    if carried:
        res["carried"] = {"about": "computed on another machine (its model files are not here); item -> commit",
                          "items": carried}
    save_ledger(ledger, runs)
    write_json(json_out, res)
    text = report_markdown(res, page.parent)
    if discussion and Path(discussion).is_file():
        text += "\n" + Path(discussion).read_text()
    atomic_write_text(page, text)
    return res


def _data_sentence(prints: dict[str, list[str]], classes: list[dict] | None) -> str:
    """The results page's sentence on the data the runs of a dataset saw: their sha256
    fingerprints, and whether those differ by more than float rounding (``classes``:
    :func:`gfnn.locomotion.fingerprint.rounding_classes`; None for results made before it)."""
    # entries trained on mirrored takes see other data by design (amendment 2026-12-13 21:57)
    mirrored = {e for e, c in ENTRY_CONFIG.items() if c.get("mirror")}

    def only_mirrored(k):
        return all(r.split("/")[0] in mirrored for r in prints.get(k, []))

    own = [k for k in prints if not only_mirrored(k)]
    s = ("Data fingerprints (sha256 of the runs' training and test arrays): "
         + "; ".join(f"`{k[:16]}` ({len(v)} run{'s' if len(v) != 1 else ''}"
                     + (", mirrored takes" if only_mirrored(k) else "") + ")" for k, v in prints.items()))
    tail = " (the mirrored entries their mirrored takes)" if len(prints) > len(own) else ""
    if len(own) <= 1:
        return s + " — every run saw the same data" + tail + "."
    if classes is None:
        return s + " — **more than one: the runs of this dataset did not all see the same data**."
    cls = [c for c in classes if any(k in own for k in c["fingerprints"])]
    known = [c for c in cls if c["sketched"]]
    blind = [k for c in cls if not c["sketched"] for k in c["fingerprints"]]
    if len(known) > 1:
        return s + (" — **the runs of this dataset did not all see the same data**: more than float rounding "
                    "separates " + " from ".join("/".join(f"`{k[:8]}`" for k in c["fingerprints"]) for c in known)
                    + " (data sketch, `gfnn.locomotion.fingerprint`).")
    if not blind:
        return s + (" — not bit-identical, but every run saw the same examples with values equal up to float "
                    "rounding (data sketch, `gfnn.locomotion.fingerprint`: BLAS kernels round differently on "
                    "other CPUs)" + tail + ".")
    return s + (" — " + ", ".join(f"`{k[:8]}`" for k in blind) + " recorded before data sketches existed: "
                "whether " + ("it differs" if len(blind) == 1 else "they differ")
                + (" from the others" if known else " from each other")
                + " by more than float rounding cannot be read from the ledger"
                + ("; the others saw the same examples up to float rounding" if known and len(
                    known[0]["fingerprints"]) > 1 else "") + " (see the discussion).")
