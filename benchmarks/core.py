"""Core benchmarks of issue 2: per-frame latency, crowds and float16 storage of the runtimes.

    .venv/bin/python benchmarks/core.py [--rounds 9] [--frames 60] [--quick]

All models are quadruped size (thesis Table 4-1: 210 -> 512 -> 512 -> 351) with random
weights (`gfnn.io.examples.example_predictor`, gamma = sigmoid of two input columns):
latency does not depend on what the weights learned. Every variant runs through the same
numpy kernel (`gfnn.runtime`), one BLAS thread, and through torch (one thread, no_grad).
Ratios are taken round by round against MANN 8 measured in the same round (noisy shared
machine), reported as the median with a bootstrap 95 % CI. The memory-bandwidth floor is
the bytes of weights one frame must read (`gfnn.nn.cost`) over the read bandwidth measured
here on a buffer of the same size. Training throughput lives in benchmarks/core_training.py.
Writes benchmarks/results/core.json; docs/results/core.md is written by hand from it.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import torch

from _common import RESULTS, interleaved, metadata, ratio_ci, write_json
from gfnn.io.examples import example_predictor
from gfnn.nn.cost import cost
from gfnn.runtime.model import RuntimeModel
from gfnn.runtime.threads import set_blas_threads

FRAME_MS = 1000 / 60


def models():
    out = {"gfnn_cubic_3x3": example_predictor("cubic", grid=(3, 3), periodic=(False, False), quadruped=True)}
    for n in (3, 5, 7, 9, 11):
        out[f"gfnn_linear_{n}x{n}"] = example_predictor("linear", grid=(3, 3), periodic=(False, False), baked=(n, n), quadruped=True)
    out["gfnn_constant_11x11"] = example_predictor("constant", grid=(3, 3), periodic=(False, False), baked=(11, 11), quadruped=True)
    out["mann8"] = example_predictor("mann", experts=8, quadruped=True)
    out["mann9"] = example_predictor("mann", experts=9, quadruped=True)
    out["mlp"] = example_predictor("mlp", quadruped=True)
    return out


def inputs(pred, T: int, pattern: str, seed: int = 0) -> np.ndarray:
    """T frames of raw inputs; the two gamma columns follow a smooth path or jump at random."""
    rng = np.random.default_rng(seed)
    mean = pred.input_norm.mean.double().numpy()
    std = pred.input_norm.std.double().numpy()
    x = mean + std * rng.normal(0, 1, (T, mean.shape[0]))
    t = np.arange(T)
    if pattern == "smooth":
        z = np.stack([2.5 * np.sin(2 * np.pi * t / 480), 2.5 * np.cos(2 * np.pi * t / 300)], 1)
        x = mean + std * (0.02 * rng.normal(0, 1, x.shape))  # slowly varying state too
        x[:, :2] = mean[:2] + std[:2] * z
    else:
        x[:, :2] = mean[:2] + std[:2] * rng.normal(0, 2.0, (T, 2))
    return x.astype(np.float32)


def bandwidth(nbytes: int, reps: int = 20) -> float:
    """Read bandwidth (bytes/s) over a float32 buffer of ``nbytes``: the best of a plain
    sum and a BLAS matrix-vector product over the same bytes (the faster streaming read)."""
    n = max(nbytes // 4 // 512, 1)
    a = np.ones((n, 512), np.float32)
    v = np.ones(n, np.float32)
    best = np.inf
    for f in (a.sum, lambda: v @ a):
        f()
        for _ in range(reps):
            t = time.perf_counter()
            f()
            best = min(best, time.perf_counter() - t)
    return a.nbytes / best


def blas_gemv_ratio(rounds: int, frames: int, seed: int = 0) -> dict:
    """The BLAS's own cost of 9 experts against 8: the three quadruped-size layers as plain
    GEMVs over concatenated expert weights (210 -> E*512, 512 -> E*512, 512 -> E*351), no
    model code around them. The cubic 3x3 / MANN 8 latency ratio cannot beat this (both use
    that one-GEMV-per-layer kernel at batch 1); 9/8 = 1.125 is the bytes-only floor."""
    rng = np.random.default_rng(seed)
    shapes = [(210, 512), (512, 512), (512, 351)]
    mats = {E: [rng.standard_normal((i, E * o), dtype=np.float32) * 0.01 for i, o in shapes] for E in (8, 9)}
    hs = [rng.standard_normal(i, dtype=np.float32) for i, _ in shapes]

    def run(E):
        for _ in range(frames):
            for h, W in zip(hs, mats[E]):
                h @ W

    t = interleaved({"9": lambda: run(9), "8": lambda: run(8)}, rounds=rounds, inner=1)
    return {**ratio_ci(t["9"], t["8"]), "ms_per_frame_9": float(np.median(t["9"]) / frames * 1e3),
            "ms_per_frame_8": float(np.median(t["8"]) / frames * 1e3), "bytes_floor": 9 / 8}


def latency(preds, rounds: int, frames: int) -> dict:
    res = {"blas_gemv_9_over_8": blas_gemv_ratio(rounds, frames)}
    g = res["blas_gemv_9_over_8"]
    print(f"[blas] 9 vs 8 expert GEMVs: x{g['ratio']:.3f} [{g['ci95'][0]:.3f}, {g['ci95'][1]:.3f}] (bytes floor 1.125)")
    rts = {k: RuntimeModel.from_predictor(p) for k, p in preds.items()}  # layout "auto": what users get
    # baked linear grids also in the layout "auto" did not pick ("cells": one GEMV per layer over
    # duplicated weights, auto's choice within CELLS_AUTO_MAX_BYTES; "sparse": one GEMV per expert)
    variants = {f"{k}:{other}": RuntimeModel.from_predictor(p, layout=other) for k, p in preds.items()
                if "_linear_" in k for other in [("sparse" if rts[k].layout == "cells" else "cells")]}
    for pattern in ("smooth", "random"):
        xs = {k: inputs(p, frames, pattern) for k, p in preds.items()}
        fns = {}
        for ck, rt in variants.items():
            x = xs[ck.split(":")[0]]
            fns[f"numpy:{ck}"] = (lambda rt=rt, x=x: [rt.predict(x[t : t + 1]) for t in range(len(x))])
        for k in preds:
            rt, x = rts[k], xs[k]
            fns[f"numpy:{k}"] = (lambda rt=rt, x=x: [rt.predict(x[t : t + 1]) for t in range(len(x))])
            p, xt = preds[k], torch.from_numpy(xs[k])

            def run_torch(p=p, xt=xt):
                with torch.no_grad():
                    for t in range(len(xt)):
                        p(xt[t : t + 1])

            fns[f"torch:{k}"] = run_torch
        t = interleaved(fns, rounds=rounds, inner=1)
        rows = {}
        for key, v in t.items():
            backend, k = key.split(":", 1)
            ref = t[f"{backend}:mann8"]
            c = cost(preds[k.split(":")[0]].model)
            ms = v / frames * 1e3
            floor_ms = c.bytes_touched / BW * 1e3
            rows.setdefault(k, {})[backend] = {
                "ms_per_frame": float(np.median(ms)),
                "ms_per_frame_iqr": [float(np.percentile(ms, 25)), float(np.percentile(ms, 75))],
                "vs_mann8": ratio_ci(v, ref),
                "vs_mann9": ratio_ci(v, t[f"{backend}:mann9"]),
                "vs_floor": float(np.median(ms) / floor_ms),
            }
        for k in rows:
            c = cost(preds[k.split(":")[0]].model)
            rows[k]["bytes_touched"] = c.bytes_touched
            rows[k]["floor_ms"] = c.bytes_touched / BW * 1e3
            rows[k]["params"], rows[k]["flops"], rows[k]["memory_mib"] = c.params, c.flops, c.memory_mib
            rt_k = variants.get(k) or rts[k]  # resident weights of the layout timed
            rows[k]["layout"] = rt_k.layout
            if rt_k.layout == "cells":
                rows[k]["memory_mib"] = rt_k.weight_bytes / 2 ** 20
        res[pattern] = rows
        for k, r in rows.items():
            tr = f"  torch {r['torch']['ms_per_frame']:7.3f} ms (x{r['torch']['vs_mann8']['ratio']:.2f})" if "torch" in r else ""
            print(f"[{pattern}] {k:26s} numpy {r['numpy']['ms_per_frame']:7.3f} ms (x{r['numpy']['vs_mann8']['ratio']:.2f} MANN8)"
                  f"{tr}  floor {r['floor_ms']:.3f} ms")
    return res


CROWD_THREADS = 2  # "on the 2 cores" (issue 2): numpy BLAS and torch both get every core


def crowds(preds, rounds: int, sizes=(250, 1000, 2000)) -> dict:
    """Characters per 60 Hz frame, one batched call per frame on both cores: the numpy
    runtime (float32, rows grouped by active expert) and the torch crowd runtime
    (:class:`gfnn.nn.crowd.CrowdRuntime`, bfloat16 weights: AMX/AVX512-BF16 GEMMs)."""
    from gfnn.nn.crowd import CrowdRuntime

    set_blas_threads(CROWD_THREADS)
    torch.set_num_threads(CROWD_THREADS)
    res = {}
    kinds = ["gfnn_cubic_3x3", "gfnn_linear_5x5", "gfnn_linear_11x11", "gfnn_constant_11x11", "mann8", "mlp"]
    rts = {k: RuntimeModel.from_predictor(preds[k]) for k in kinds}
    for k in ("gfnn_cubic_3x3", "mann8", "mlp"):
        rts[f"{k}:bf16"] = CrowdRuntime(preds[k], dtype="bfloat16")
    held = inputs(preds["gfnn_cubic_3x3"], 2000, "smooth", seed=7)  # held-out frames
    ref = rts["gfnn_cubic_3x3"].predict(held)
    scale = ref.std(axis=0).clip(1e-6)
    for N in sizes:
        x = inputs(preds["gfnn_cubic_3x3"], N, "random", seed=N)
        # numpy (OpenBLAS threads) and torch (OpenMP threads) are timed in separate groups:
        # each pool's threads spin for a while after a call and would steal the cores from
        # the other's next call if the two were interleaved.
        t = {}
        for group in ([k for k in rts if ":" not in k], [k for k in rts if ":" in k]):
            fns = {k: (lambda rt=rts[k], x=x: rt.predict(x)) for k in group}
            t.update(interleaved(fns, rounds=rounds, inner=1))
            time.sleep(0.5)
        res[N] = {}
        for k in rts:
            sec = float(np.median(t[k]))
            q1, q3 = np.percentile(t[k], [25, 75])
            res[N][k] = {"ms": sec * 1e3, "characters_per_frame": float(N * FRAME_MS / (sec * 1e3)),
                         "characters_per_frame_iqr": [float(N * FRAME_MS / (q3 * 1e3)), float(N * FRAME_MS / (q1 * 1e3))],
                         "rounds": len(t[k])}
    for k in rts:
        base = k.split(":")[0]
        y = rts[k].predict(held)
        # NRMSE over the held-out outputs' own spread (strict: random-weight nets vary little
        # over these inputs) and over the model's output normalisation std ("normalised")
        norm_sd = preds[base].output_norm.std.numpy().clip(1e-6)
        if base.startswith("gfnn"):  # one-step error against the float32 cubic model
            err = {"nrmse_vs_cubic": float(np.sqrt((((y - ref) / scale) ** 2).mean())),
                   "nrmse_normalised_vs_cubic": float(np.sqrt((((y - ref) / norm_sd) ** 2).mean()))}
        else:  # reduced precision against the same model in float32
            y32 = rts[base].predict(held)
            sc = y32.std(axis=0).clip(1e-6)
            err = {"nrmse_vs_float32": float(np.sqrt((((y - y32) / sc) ** 2).mean())),
                   "nrmse_normalised_vs_float32": float(np.sqrt((((y - y32) / norm_sd) ** 2).mean()))}
        for N in sizes:
            res[N][k].update(err)
    for N in sizes:
        print(f"[crowd N={N}] " + "  ".join(f"{k} {v['characters_per_frame']:.0f}/frame" for k, v in res[N].items()))
    set_blas_threads(1)
    torch.set_num_threads(1)
    return {"threads": CROWD_THREADS, **{str(k): v for k, v in res.items()}}


def _best_rate(product, flops: float, reps: int) -> float:
    """Best-of-``reps`` flop rate of ``product()`` after one warm-up call."""
    product()
    best = np.inf
    for _ in range(reps):
        t = time.perf_counter()
        product()
        best = min(best, time.perf_counter() - t)
    return flops / best


def gemm_rate(threads: int = 1) -> float:
    """float32 GEMM flop rate of this machine at the crowd shape (1000 x 512 x 512), numpy."""
    set_blas_threads(threads)
    a = np.random.rand(1000, 512).astype(np.float32)
    b = np.random.rand(512, 512).astype(np.float32)
    rate = _best_rate(lambda: a @ b, 2 * 1000 * 512 * 512, 20)
    set_blas_threads(1)
    return rate


def torch_gemm_rate(dtype, threads: int) -> float:
    """torch GEMM flop rate at the cubic crowd layer shape (1000 x 512 x 9*512)."""
    torch.set_num_threads(threads)
    a = torch.rand(1000, 512).to(dtype)
    b = torch.rand(512, 9 * 512).to(dtype)
    rate = _best_rate(lambda: a @ b, 2 * 1000 * 512 * 9 * 512, 10)
    torch.set_num_threads(1)
    return rate


def float16(rounds: int, frames: int) -> dict:
    out = {}
    for kind, kw in (("gfnn_cubic_3x3", dict(kind="cubic", grid=(3, 3), periodic=(False, False))), ("mann8", dict(kind="mann", experts=8))):
        p = example_predictor(quadruped=True, **kw)
        r32 = RuntimeModel.from_predictor(p)
        r16 = RuntimeModel.from_predictor(p, weights_dtype="float16")
        x = inputs(p, frames, "smooth")
        y32, y16 = r32.predict(x), r16.predict(x)
        t = interleaved({"f32": lambda: [r32.predict(x[i : i + 1]) for i in range(frames)],
                         "f16": lambda: [r16.predict(x[i : i + 1]) for i in range(frames)]}, rounds=max(3, rounds // 3), inner=1)
        out[kind] = {
            "max_abs_err_vs_f32": float(np.abs(y16 - y32).max()),
            "nrmse_vs_f32": float(np.sqrt((((y16 - y32) / y32.std(0).clip(1e-6)) ** 2).mean())),
            "ms_f32": float(np.median(t["f32"]) / frames * 1e3),
            "ms_f16": float(np.median(t["f16"]) / frames * 1e3),
            "weight_bytes_f32": int(sum(L.nbytes for L in r32.layers)),
            "weight_bytes_f16": int(sum(L.nbytes for L in r16.layers)),
        }
        print(f"[float16] {kind}: {out[kind]}")
    return out


def main(argv=None):
    global BW
    ap = argparse.ArgumentParser()
    ap.add_argument("--rounds", type=int, default=9)
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--quick", action="store_true", help="fewer rounds/frames (smoke run)")
    ap.add_argument("--only", choices=("crowds", "latency"), help="re-measure one section, keep the rest of core.json")
    a = ap.parse_args(argv)
    if a.quick:
        a.rounds, a.frames = 3, 10
    torch.set_num_threads(1)
    set_blas_threads(1)
    preds = models()
    if a.only:
        out = json.loads((RESULTS / "core.json").read_text())
        out[f"meta_{a.only}"] = metadata(seeds=[0])
        out.setdefault("protocol", {})[f"{a.only}_rounds"] = a.rounds
        out["protocol"][f"{a.only}_frames"] = a.frames
        if a.only == "latency":
            BW = out["bandwidth_gb_s"]["weights_sized"] * 1e9
            out["latency"] = latency(preds, a.rounds, a.frames)
        else:
            out["crowds"] = crowds(preds, a.rounds)
        write_json(RESULTS / "core.json", out)
        print(json.dumps({"written": str(RESULTS / "core.json"), "section": a.only}))
        return
    BW = bandwidth(cost(preds["gfnn_cubic_3x3"].model).bytes_touched)
    bw_dram = bandwidth(1 << 30, reps=3)
    print(f"read bandwidth: {BW / 1e9:.1f} GB/s (weights-sized buffer), {bw_dram / 1e9:.1f} GB/s (1 GiB)")
    out = {
        "meta": metadata(seeds=[0]),
        "protocol": {"rounds": a.rounds, "frames": a.frames, "blas_threads": 1, "torch_threads": 1,
                     "weights": "random (example_predictor); latency does not depend on trained values"},
        "bandwidth_gb_s": {"weights_sized": BW / 1e9, "dram_1gib": bw_dram / 1e9},
        "gemm_gflop_s_1000x512x512": gemm_rate() / 1e9,
        "gemm_gflop_s_crowd": {"numpy_float32_2_threads_1000x512x512": gemm_rate(CROWD_THREADS) / 1e9,
                               "torch_float32_2_threads_1000x512x4608": torch_gemm_rate(torch.float32, CROWD_THREADS) / 1e9,
                               "torch_bfloat16_2_threads_1000x512x4608": torch_gemm_rate(torch.bfloat16, CROWD_THREADS) / 1e9},
    }
    out["latency"] = latency(preds, a.rounds, a.frames)
    write_json(RESULTS / "core.json", out)
    out["crowds"] = crowds(preds, a.rounds)
    write_json(RESULTS / "core.json", out)
    out["float16"] = float16(a.rounds, a.frames)
    write_json(RESULTS / "core.json", out)
    print(json.dumps({"written": str(RESULTS / "core.json")}))


BW = 1.0

if __name__ == "__main__":
    main()
