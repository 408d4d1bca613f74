"""Write docs/results/core.md and its plots from benchmarks/results/core{,_training}.json.

    .venv/bin/python benchmarks/core_report.py
"""

from __future__ import annotations

import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
RES = ROOT / "benchmarks" / "results"
DOC = ROOT / "docs" / "results" / "core.md"
IMG = ROOT / "docs" / "images"

THESIS_MS = {"gfnn_cubic_3x3": 7.91, "gfnn_linear_3x3": 3.89, "gfnn_linear_5x5": 3.85, "gfnn_linear_7x7": 3.87,
             "gfnn_linear_9x9": 3.82, "gfnn_linear_11x11": 3.75, "mann8": 5.67, "mann9": 6.13}
THESIS_MEM = {"gfnn_cubic_3x3": 18.9, "gfnn_linear_3x3": 18.9, "gfnn_linear_5x5": 52.5, "gfnn_linear_7x7": 102.9,
              "gfnn_linear_9x9": 170.2, "gfnn_linear_11x11": 254.2, "mann8": 16.8, "mann9": 18.9}


def ci(r):
    return f"{r['ratio']:.2f} [{r['ci95'][0]:.2f}, {r['ci95'][1]:.2f}]"


def cost_section() -> list[str]:
    """Parameters, flops and memory: the thesis's figures under their own conventions, then ours."""
    from gfnn.nn import GFNN, MANN, MLP
    from gfnn.nn.bake import bake
    from gfnn.nn.cost import cost, thesis_flops_table_3, thesis_flops_table_4_1

    L = ["## Cost accounting (`gfnn.nn.cost`)", "",
         "Each thesis figure recomputed under the convention it was printed with (see the module docstring and "
         "SPEC's known slips), then every model under one convention (2 flops per multiply-add, what the library "
         "runs: active experts blended directly with tensor-product weights) beside eq. 3.8's recursion count.", "",
         "| table | model | params (thesis) | flops, thesis convention (printed) | flops, ours | eq. 3.8 + F_MLP | memory MiB |",
         "|---|---|---|---|---|---|---|"]
    t31 = [((1, 1), 100, 10501, 20801), ((2, 2), 48, 10180, 27960), ((3, 3), 31, 10053, 24587), ((4, 4), 23, 10320, 23852),
           ((5, 5), 18, 10375, 15352), ((6, 6), 14, 9612, 9884), ((7, 7), 12, 10045, 7594)]
    t33 = [((1, 1), 250, 63751, 190752), ((7, 7), 33, 61495, 46402), ((10, 10), 22, 59500, 22004), ((14, 14), 15, 58996, 11140),
           ((15, 15), 14, 60075, 9884)]
    for tab, rows in (("3-1", t31), ("3-3", t33)):
        for g, h, p, f in rows:
            m = MLP(2, 1, (h, h)) if g == (1, 1) else GFNN(2, 1, (h, h), g)
            c = cost(m)
            tf = thesis_flops_table_3(g, (h, h), mlp_plus_T=(tab == "3-3" and g == (1, 1)))
            L.append(f"| {tab} | {'MLP' if g == (1, 1) else 'x'.join(map(str, g))} {h},{h} | {c.params:,} ({p:,}) | "
                     f"{tf:,} ({f:,}) | {c.flops:,} | {'' if c.flops_eq_3_8 is None else f'{c.flops_eq_3_8:,}'} | {c.memory_mib:.3f} |")
    base = GFNN(210, 351, (512, 512), (3, 3))
    q = [("GFNN cubic 3x3", base, thesis_flops_table_4_1("cubic"), 12119323, 4956759),
         ("GFNN linear 3x3", bake(base, (3, 3), "linear"), thesis_flops_table_4_1("linear"), 3307237, 4956759),
         ("GFNN linear 11x11", bake(base, (11, 11), "linear"), thesis_flops_table_4_1("linear"), 3307237, 4956759),
         ("MANN 8", MANN(210, 351, (512, 512), 8, list(range(17))), thesis_flops_table_4_1("mann", num_experts=8), 9365492, 4407904),
         ("MANN 9", MANN(210, 351, (512, 512), 9, list(range(17))), thesis_flops_table_4_1("mann", num_experts=9), 10466994, 4958688)]
    for name, m, tf, f, p in q:
        c = cost(m)
        params = p if "linear" in name else c.params  # a baked model keeps the trained model's parameters
        L.append(f"| 4-1 | {name} | {params:,} ({p:,}) | {tf:,} ({f:,}) | {c.flops:,} | "
                 f"{'' if c.flops_eq_3_8 is None else f'{c.flops_eq_3_8:,}'} | {c.memory_mib:.1f} |")
    L += ["", "Under one convention the cubic 3x3 GFNN costs 1.12x MANN 8's flops (9 vs 8 expert evaluations), not the "
          "1.29x that Table 4-1's mixed figures suggest; the baked linear runtimes cost 4 expert evaluations "
          "(about 4.4 M flops, where Table 4-1 prints 3.3 M by counting the 2^K T multiplies of eq. 3.12 without their adds).", ""]
    return L


def _where_run(cmd: str) -> str:
    """A recorded command as one pastes it at the repository root: older runs recorded the script's
    bare name, as run from ``benchmarks/``."""
    if " benchmarks/" in cmd or cmd.startswith("benchmarks/"):
        return f"`{cmd}`"
    return f"in `benchmarks/`: `{cmd}`"


def main():
    core = json.loads((RES / "core.json").read_text())
    tr = json.loads((RES / "core_training.json").read_text()) if (RES / "core_training.json").exists() else None
    L = []
    m = core["meta"]
    L += ["# Core benchmarks (issue 2)", "",
          f"Machine: {m['machine']['cpu']}, {m['machine']['cores']} cores (shared with other jobs while measured: load "
          f"average {m['machine']['load_avg_at_start'][0]:.1f} at the start), torch {m['machine']['torch']}, numpy {m['machine']['numpy']}. "
          f"Commit `{m['git_commit'][:10]}`, {m['date']}. Commands: `cd benchmarks && ../.venv/bin/python core.py` "
          "(latency, crowds, float16) and `../.venv/bin/python core_training.py` (training throughput, strategies); "
          "this page: `../.venv/bin/python core_report.py`."
          + "".join(f" The {sec} section was re-measured alone "
                    f"({_where_run(core[f'meta_{sec}'].get('command', f'python core.py --only {sec}'))}) at commit "
                    f"`{core[f'meta_{sec}']['git_commit'][:10]}`, {core[f'meta_{sec}']['date']}."
                    for sec in ("latency", "crowds") if f"meta_{sec}" in core)
          + " The runs of this page's benchmarks were made with the issue-5 training runs paused (SIGSTOP; "
          "the latency section of session 4 for certain), so the load average at the start reflects them only "
          "as a lagging average.", "",
          "Every timing is a ratio against a baseline measured in the same round (rounds alternate between variants); "
          "the figure is the median over rounds with a bootstrap 95 % CI. Absolute milliseconds are given for scale only: "
          "this 2-core virtual machine was running other jobs, and the thesis's i7-7700K numbers are not comparable in "
          "absolute terms.", ""]
    if tr:
        L += ["## Training throughput (forward + backward + fused Adam), quadruped size", "",
              "\"naive\" blends full weight matrices per sample, then multiplies (the PFNN/MANN reference approach, our "
              "`strategy=\"weights\"`); \"ours\" is the expert-output blending chosen by `strategy=\"auto\"`.", "",
              "| model | batch | ours samples/s | naive samples/s | speed-up (95 % CI) | target |", "|---|---|---|---|---|---|"]
        for r in tr["training"]:
            tgt = ">= 3x" if r["batch"] == 32 else ""
            L.append(f"| {r['model']} | {r['batch']} | {r['samples_per_s']['ours']:.0f} | {r['samples_per_s']['naive']:.0f} | "
                     f"{ci(r['speedup_vs_naive'])} | {tgt} |")
        L += ["", "Strategy timings (forward + backward, 64 -> 128 -> 128 -> 64, ms) behind `choose_strategy`:", "",
              "| grid | batch | outputs_dense | outputs_sparse | weights | fastest | auto picks |", "|---|---|---|---|---|---|---|"]
        for r in tr["strategies"]:
            ms = r["ms"]
            L.append(f"| {r['case']} | {r['batch']} | {ms['outputs_dense']:.2f} | {ms['outputs_sparse']:.2f} | {ms['weights']:.2f} | "
                     f"{r['fastest']} | {', '.join(r['auto_picks'])} |")
        L.append("")
    bw = core["bandwidth_gb_s"]
    L += ["## Per-frame latency (batch 1)", "",
          f"numpy runtime (`gfnn.runtime`, 1 BLAS thread) and torch (1 thread, no_grad), quadruped size "
          f"(210 -> 512 -> 512 -> 351, random weights), {core['protocol'].get('latency_frames', core['protocol']['frames'])} frames x "
          f"{core['protocol'].get('latency_rounds', core['protocol']['rounds'])} rounds. "
          f"Floor = bytes of weights a frame must read / read bandwidth measured on a buffer of the same size "
          f"({bw['weights_sized']:.1f} GB/s; {bw['dram_1gib']:.1f} GB/s on 1 GiB). "
          "Thesis targets of the issue: cubic <= 1.15x MANN 8 and <= 1.05x MANN 9; baked linear <= 0.6x MANN 8 (smooth). "
          "Thesis Table 4-1: cubic 1.40x MANN 8, linear 0.69x. Rows without a suffix run the numpy runtime's default `layout=\"auto\"` "
          "(column `layout`: dense for cubic 3x3 and MANN, `cells` for a baked linear grid whose duplicated weights fit "
          "`CELLS_AUTO_MAX_BYTES` = 64 MiB, i.e. the 3x3 bake, sparse otherwise); rows `:cells` / `:sparse`: the same baked "
          "linear model in the other layout (`cells`: each cell's four corner experts stored side by side, one GEMV "
          "per layer per frame, memory column = the duplicated resident weights; `sparse`: one GEMV per active "
          "expert).", ""]
    gv = core["latency"].get("blas_gemv_9_over_8")
    if gv:
        la = (core.get("meta_latency") or core["meta"]).get("machine", {}).get("load_avg_at_start")
        L += [f"BLAS reference, same run: the three layers as bare GEMVs over 9 against 8 concatenated experts "
              f"cost x{ci(gv)} (bytes alone: 1.125); cubic 3x3 / MANN 8 runs through that kernel, so this is "
              f"its floor on this machine. Load average when the run started: "
              f"{', '.join(f'{v:.2f}' for v in la) if la else 'not recorded'} (1, 5, 15 min).", ""]
    for pattern in ("smooth", "random"):
        rows = core["latency"][pattern]
        L += [f"### gamma: {pattern} {'(a slow trajectory, real use)' if pattern == 'smooth' else '(jumps every frame, worst case)'}", "",
              "| model | layout | params | memory MiB (thesis) | numpy ms | numpy / MANN 8 | numpy / MANN 9 | numpy / floor | torch ms | torch / MANN 8 | thesis ms (/ MANN 8) |",
              "|---|---|---|---|---|---|---|---|---|---|---|"]
        base = [k for k in rows if ":" not in k]
        order = [v for k in base for v in (k, *(c for c in rows if c.startswith(k + ":")))]
        for k in order:
            r = rows[k]
            t = THESIS_MS.get(k)
            th = f"{t:.2f} ({t / THESIS_MS['mann8']:.2f})" if t else ""
            mem = f"{r['memory_mib']:.1f}" + (f" ({THESIS_MEM[k]})" if k in THESIS_MEM else "")
            tcols = (f"{r['torch']['ms_per_frame']:.3f} | {ci(r['torch']['vs_mann8'])}" if "torch" in r else " | ")
            L.append(f"| {k} | {r.get('layout', '')} | {r['params']:,} | {mem} | {r['numpy']['ms_per_frame']:.3f} | {ci(r['numpy']['vs_mann8'])} | "
                     f"{ci(r['numpy']['vs_mann9'])} | {r['numpy']['vs_floor']:.2f} | {tcols} | {th} |")
        L.append("")
    # plot
    fig, ax = plt.subplots(figsize=(8, 3.6))
    names = list(core["latency"]["smooth"])
    for j, pattern in enumerate(("smooth", "random")):
        vals = [core["latency"][pattern][k]["numpy"]["vs_mann8"]["ratio"] for k in names]
        ax.bar([i + 0.38 * j for i in range(len(names))], vals, 0.38, label=f"ours, numpy, {pattern}")
    ax.scatter([i for i, k in enumerate(names) if k in THESIS_MS], [THESIS_MS[k] / THESIS_MS["mann8"] for k in names if k in THESIS_MS],
               color="k", marker="_", s=300, label="thesis Table 4-1", zorder=3)
    ax.axhline(1, color="grey", lw=0.6)
    ax.set_xticks(range(len(names)), [n.replace("gfnn_", "") for n in names], rotation=30, fontsize=7)
    ax.set_ylabel("time per frame / MANN 8")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(IMG / "core_latency.png", dpi=80)
    plt.close(fig)
    L += ["![latency relative to MANN 8](../images/core_latency.png)", ""]
    cr = {k: v for k, v in core["crowds"].items() if k != "threads"}
    g = core.get("gemm_gflop_s_crowd", {})
    g32 = g.get("numpy_float32_2_threads_1000x512x512", core["gemm_gflop_s_1000x512x512"])
    gbf = g.get("torch_bfloat16_2_threads_1000x512x4608")
    L += [f"## Crowds: characters per 60 Hz frame (16.7 ms), {core['crowds'].get('threads', 1)} cores", "",
          "One batched call per frame for N characters. numpy runtime (float32): rows grouped by active expert "
          "(one product per distinct expert over just its rows). `:bf16`: the torch crowd runtime "
          "(`gfnn.nn.crowd.CrowdRuntime`), every expert in one bfloat16 product per layer (AMX / AVX512-BF16 via "
          "oneDNN), then the per-character expert blend as a bfloat16 product accumulated in float32; biases, "
          "normalisation, gamma and gating in float32. Numpy and torch runtimes are timed in separate interleaved "
          "groups (their thread pools spin after each call and would steal each other's cores). "
          f"GEMM rates measured here: numpy float32 {g32:.0f} GFLOP/s (1000 x 512 x 512)"
          + (f", torch float32 {g['torch_float32_2_threads_1000x512x4608']:.0f} and bfloat16 {gbf:.0f} GFLOP/s "
             "(1000 x 512 x 4608)" if gbf else "")
          + f"; at the float32 rate one MLP-sized forward (1.1 MFLOP) per character caps a frame at about "
          f"{g32 * 1e9 * (1 / 60) / 1.1e6:.0f} characters before any blending. "
          "NRMSE: one-step output error on 2 000 held-out frames, against the float32 cubic model for GFNN runtimes and "
          "against the same model in float32 for MANN/MLP, divided by the spread of the reference outputs over those "
          "frames (strict: random-weight networks vary little over them, 0.06-0.4 of the output normalisation std) "
          "and, in the last column, by the model's output normalisation std (random weights: a proxy; the trained locomotion models "
          "are measured in docs/results/locomotion.md when they exist). Target of the issue: 1 000 characters "
          "with NRMSE <= 0.01. Cells: median characters per frame over the rounds [interquartile range].", "",
          "| runtime | " + " | ".join(f"N = {n}" for n in cr) + " | NRMSE | NRMSE normalised |", "|---|" + "---|" * (len(cr) + 2)]
    kinds = list(next(iter(cr.values())))
    for k in kinds:
        first = next(iter(cr.values()))[k]
        nr = first.get("nrmse_vs_cubic", first.get("nrmse_vs_float32"))
        nn_ = first.get("nrmse_normalised_vs_cubic", first.get("nrmse_normalised_vs_float32"))
        def cell(r):
            iqr = r.get("characters_per_frame_iqr")
            return f"{r['characters_per_frame']:.0f}" + (f" [{iqr[0]:.0f}, {iqr[1]:.0f}]" if iqr else "")
        L.append(f"| {k} | " + " | ".join(cell(cr[n][k]) for n in cr) + f" | {'' if nr is None else f'{nr:.4f}'} | {'' if nn_ is None else f'{nn_:.4f}'} |")
    L.append("")
    f16 = core["float16"]
    L += ["## float16 storage of expert weights", "",
          "| model | weights f32 -> f16 (MiB) | max abs err | NRMSE vs f32 | ms f32 | ms f16 |", "|---|---|---|---|---|---|"]
    for k, r in f16.items():
        L.append(f"| {k} | {r['weight_bytes_f32'] / 2**20:.1f} -> {r['weight_bytes_f16'] / 2**20:.1f} | {r['max_abs_err_vs_f32']:.2e} | "
                 f"{r['nrmse_vs_f32']:.4f} | {r['ms_f32']:.3f} | {r['ms_f16']:.3f} |")
    L += ["", "numpy has no float16 matrix product: half storage halves memory but converting blocks to float32 per "
          "frame costs more than the bandwidth it saves, so float16 is a memory option here, not a way past the "
          "bandwidth floor. An engine with native half-precision GEMV (or Sentis) is where it would pay.", ""]
    L += cost_section()
    DOC.parent.mkdir(parents=True, exist_ok=True)
    extra = (ROOT / "benchmarks" / "core_discussion.md")
    if extra.exists():
        L += [extra.read_text()]
    DOC.write_text("\n".join(L) + "\n")
    print(f"wrote {DOC}")


if __name__ == "__main__":
    main()
