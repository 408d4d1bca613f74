"""Synthetic evaluation of GFNN against an MLP of equal size (thesis §3.3, Tables 3-1 to 3-3).

Public API (SPEC.md): :func:`run_problem` trains one model on any 2-D function and returns
its absolute-error statistics. The full benchmark (``benchmarks/synthetic.py``, or
``gfnn bench synthetic``) runs *jobs*: one architecture of Table 3-1 or 3-3 on a set of
problems x gamma mappings x seeds, trained together by :func:`gfnn.bench.synth_stack.train_stack`
(each replica an independent run). Each finished job is written to its own JSON file
(atomic), and :func:`aggregate` folds all finished jobs into ``synthetic.json``, so a run
that is cut off still leaves every finished model on disk.

Protocol (thesis §3.3): 200 uniform points per region, 80/20 split (revised Ackley:
stratified eq. 3.16, 10 x 10 cells, 12 + 3 points per cell); inputs and outputs normalised
with the training mean/std; gamma = sigmoid(normalised input) on a non-periodic 2-D grid;
ReLU hidden layers, linear output; Adam lr 1e-3, batch 32, 100 000 steps, MSE, no
regularisation. Errors are absolute errors in the function's own units.
"""

from __future__ import annotations

import json
import math
import os
import platform
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from gfnn.fsutil import atomic_path, atomic_write_text
from gfnn.provenance import cpu_name, git_commit  # git_commit: re-exported for the bench CLI and scripts
from gfnn.bench.synth_problems import (
    PROBLEMS,
    Problem,
    check_region,
    dense_grid,
    make_dataset,
    stored_dataset,
)

# Table 3-1 (problems of Table 3-2) and Table 3-3 (revised Ackley): (grid, hidden)
MODELS_T31: list[tuple[tuple[int, int], tuple[int, int]]] = [
    ((1, 1), (100, 100)), ((2, 2), (48, 48)), ((3, 3), (31, 31)), ((4, 4), (23, 23)),
    ((5, 5), (18, 18)), ((6, 6), (14, 14)), ((7, 7), (12, 12)),
]
MODELS_T33: list[tuple[tuple[int, int], tuple[int, int]]] = [
    ((1, 1), (250, 250)), ((7, 7), (33, 33)), ((8, 8), (29, 29)), ((9, 9), (25, 25)),
    ((10, 10), (22, 22)), ((11, 11), (20, 20)), ((12, 12), (18, 18)), ((13, 13), (17, 17)),
    ((14, 14), (15, 15)), ((15, 15), (14, 14)),
]
T32_PROBLEMS = ("rosenbrock", "ackley", "ackley_small")

# Thesis numbers (median, mean, sd of the absolute test error), keyed by grid side.
THESIS_T32 = {
    "rosenbrock": {1: (145.1, 266.5, 368.3), 2: (11.5, 32.4, 68.6), 3: (7.7, 20.6, 50.6),
                   4: (7.8, 18.2, 36.7), 5: (4.5, 15.9, 30.9), 6: (8.1, 26.0, 59.7),
                   7: (13.5, 43.6, 120.0)},
    "ackley": {1: (1.723, 1.776, 1.083), 2: (0.491, 0.586, 0.418), 3: (0.479, 0.581, 0.402),
               4: (0.411, 0.582, 0.428), 5: (0.492, 0.689, 0.573), 6: (0.557, 0.734, 0.625),
               7: (0.411, 0.615, 0.492)},
    "ackley_small": {1: (0.393, 0.424, 0.228), 2: (0.073, 0.125, 0.187), 3: (0.028, 0.068, 0.151),
                     4: (0.030, 0.079, 0.164), 5: (0.018, 0.052, 0.110), 6: (0.035, 0.079, 0.112),
                     7: (0.020, 0.057, 0.106)},
}
THESIS_T31_PARAMS = {1: 10_501, 2: 10_180, 3: 10_053, 4: 10_320, 5: 10_375, 6: 9_612, 7: 10_045}
THESIS_T33 = {  # side: (params, median, mean, sd)
    1: (63_751, 1.556, 1.597, 0.918), 7: (61_495, 0.303, 0.380, 0.316), 8: (63_168, 0.308, 0.383, 0.307),
    9: (60_831, 0.244, 0.329, 0.283), 10: (59_500, 0.194, 0.289, 0.264), 11: (60_621, 0.178, 0.256, 0.257),
    12: (59_760, 0.172, 0.256, 0.268), 13: (63_375, 0.143, 0.233, 0.246), 14: (58_996, 0.148, 0.225, 0.233),
    15: (60_075, 0.158, 0.248, 0.258),
}
THESIS_T33_INTERP = {"linear_interp_data": (0.174, 0.248, 0.238), "linear_interp_grid15": (0.446, 0.529, 0.435)}

DENSE_N = 200
BOOTSTRAP = 2000


# --------------------------------------------------------------------------------------
# statistics
# --------------------------------------------------------------------------------------
def abs_error_stats(err: np.ndarray) -> dict:
    """median, mean, sd (sample SD, ddof=1) and max of absolute errors."""
    err = np.asarray(err, dtype=np.float64)
    return {
        "median": float(np.median(err)),
        "mean": float(err.mean()),
        "sd": float(err.std(ddof=1)) if err.size > 1 else 0.0,
        "max": float(err.max()),
        "n": int(err.size),
    }


def bootstrap_mean_ci(errs: Sequence[np.ndarray], n_boot: int = BOOTSTRAP, seed: int = 0) -> list[float]:
    """95 % percentile bootstrap CI of the seed-averaged mean absolute error.

    Test points are resampled with replacement within each seed's test set; the statistic
    is the mean over seeds of each seed's mean. (It reflects the test-set sampling noise
    for these seeds, not the variation between seeds, which ``seed_spread`` reports.)
    """
    rng = np.random.default_rng(seed)
    acc = np.zeros(n_boot)
    for e in errs:
        e = np.asarray(e, dtype=np.float64)
        idx = rng.integers(0, e.size, size=(n_boot, e.size))
        acc += e[idx].mean(axis=1)
    acc /= len(errs)
    lo, hi = np.percentile(acc, [2.5, 97.5])
    return [float(lo), float(hi)]


# --------------------------------------------------------------------------------------
# evaluation of one trained replica
# --------------------------------------------------------------------------------------
def evaluate_replica(model, replica, problem: Problem, data: dict, dense_n: int = DENSE_N,
                     bake_factor: int | None = 2, keep_dense: bool = False) -> dict:
    """Test and dense-grid absolute errors of one trained model (and its baked variants)."""
    from gfnn.bench.synth_stack import predict
    from gfnn.nn.models import GFNN, count_parameters

    norm, gmap = replica.norm, replica.gamma_map
    err = np.abs(predict(model, data["x_test"], norm, gmap) - data["y_test"])
    xs, ys, pts = dense_grid(problem.region, dense_n)
    y_dense = problem.fn(pts[:, 0], pts[:, 1])
    p_dense = predict(model, pts, norm, gmap)
    out = {
        "params": int(count_parameters(model)),
        "test": abs_error_stats(err),
        "dense": abs_error_stats(np.abs(p_dense - y_dense)),
        "test_abs_errors": [round(float(v), 6) for v in err],
    }
    if keep_dense:
        out["_dense_pred"] = p_dense.reshape(dense_n, dense_n).astype(np.float32)
    if bake_factor and isinstance(model, GFNN):
        from gfnn.nn.bake import bake

        dense_sizes = tuple(bake_factor * n for n in model.grid_sizes)
        out["baked"] = {}
        for mode in ("linear", "constant"):
            bm = bake(model, dense_sizes, mode)
            e_t = np.abs(predict(bm, data["x_test"], norm, gmap) - data["y_test"])
            e_d = np.abs(predict(bm, pts, norm, gmap) - y_dense)
            out["baked"][mode] = {"grid": list(dense_sizes), "test": abs_error_stats(e_t),
                                  "dense": abs_error_stats(e_d)}
    return out


# --------------------------------------------------------------------------------------
# public API: any 2-D function
# --------------------------------------------------------------------------------------
def run_problem(
    fn: Callable,
    region,
    grid_sizes: Sequence[int],
    hidden: Sequence[int],
    n_samples: int = 200,
    steps: int = 100_000,
    seed: int = 0,
    *,
    gamma_map: str = "sigmoid",
    train_fraction: float = 0.8,
    batch: int = 32,
    lr: float = 1e-3,
    dense_n: int = DENSE_N,
    bake_factor: int | None = 2,
    progress: Callable[[int], None] | None = None,
) -> dict:
    """Train one GFNN (or the MLP when ``grid_sizes`` is (1, 1)) on ``fn`` over ``region``.

    ``fn(x, y)`` takes numpy arrays; ``n_samples`` points are drawn uniformly in ``region``
    = ((x_min, x_max), (y_min, y_max)) from ``seed`` (which also seeds the initialisation
    and the batches), ``train_fraction`` of them for training. Returns ``median``, ``mean``,
    ``sd`` of the absolute test error, ``params``, ``steps``, ``seconds``, ``dense`` (error
    statistics on a ``dense_n`` x ``dense_n`` grid over the region), ``ci95_mean``
    (bootstrap), ``baked`` (linear/constant variants on a ``bake_factor`` x denser grid,
    GFNN only), and ``model`` (the trained torch module; use with
    :func:`gfnn.bench.synth_stack.predict` and ``result["normaliser"]``).
    """
    from gfnn.bench.synth_stack import Replica, train_stack

    region = check_region(region)
    if n_samples < 2:
        raise ValueError(f"n_samples must be >= 2, got {n_samples}")
    problem = Problem("custom", fn, region, n_samples=int(n_samples), train_fraction=float(train_fraction))
    data = make_dataset(problem, seed)
    if data["x_train"].shape[0] < batch:
        raise ValueError(f"{data['x_train'].shape[0]} training points is fewer than the batch size {batch}")
    rep = Replica(data["x_train"], data["y_train"], gamma_map, init_seed=seed, batch_seed=seed)
    models, info = train_stack([rep], grid_sizes, hidden, steps, batch=batch, lr=lr, progress=progress)
    ev = evaluate_replica(models[0], rep, problem, data, dense_n, bake_factor)
    res = {
        **{k: ev["test"][k] for k in ("median", "mean", "sd")},
        "params": ev["params"],
        "steps": int(steps),
        "seed": int(seed),
        "grid": [int(g) for g in grid_sizes],
        "hidden": [int(h) for h in hidden],
        "gamma_map": gamma_map,
        "seconds": info["seconds"],
        "final_train_mse": info["final_train_mse"][0],
        "dense": ev["dense"],
        "ci95_mean": bootstrap_mean_ci([np.asarray(ev["test_abs_errors"])]),
        "test_abs_errors": ev["test_abs_errors"],
        "model": models[0],
        "normaliser": rep.norm,
    }
    if "baked" in ev:
        res["baked"] = ev["baked"]
    return res


# --------------------------------------------------------------------------------------
# jobs: one architecture x problems x gamma mappings x seeds, trained as one stack
# --------------------------------------------------------------------------------------
@dataclass
class Job:
    name: str
    problems: tuple[str, ...]
    grid: tuple[int, int]
    hidden: tuple[int, int]
    seeds: tuple[int, ...]
    steps: int
    gammas: dict[str, tuple[int, ...]] = field(default_factory=dict)  # mapping -> seeds

    def replicas_spec(self):
        for p in self.problems:
            for g, seeds in self.gammas.items():
                for s in seeds:
                    yield p, g, s

    def to_dict(self) -> dict:
        return {"name": self.name, "problems": list(self.problems), "grid": list(self.grid),
                "hidden": list(self.hidden), "steps": self.steps,
                "gammas": {g: list(s) for g, s in self.gammas.items()}}


def default_jobs(problems: Sequence[str] = tuple(PROBLEMS), steps: int = 100_000,
                 seeds: Sequence[int] = (0, 1, 2), minmax_seeds: Sequence[int] | None = None,
                 revised_minmax_seeds: Sequence[int] | None = None,
                 extra_minmax_seeds: Sequence[int] = ()) -> list[Job]:
    """The benchmark's jobs, most informative first.

    Table 3-2 problems share one stack per architecture (all three problems have 160
    training points). ``minmax_seeds`` (default: ``seeds``) and ``revised_minmax_seeds``
    (default: the first seed) choose the runs of the alternative gamma mapping.
    """
    seeds = tuple(int(s) for s in seeds)
    mm = tuple(seeds[:1] if minmax_seeds is None else minmax_seeds)
    rmm = tuple(seeds[:1] if revised_minmax_seeds is None else revised_minmax_seeds)
    t32, t33 = [], []
    p32 = tuple(p for p in T32_PROBLEMS if p in problems)
    if p32:
        for grid, hidden in MODELS_T31:
            g = {"sigmoid": seeds, **({"minmax": mm} if mm and grid != (1, 1) else {})}
            t32.append(Job(f"t32_{grid[0]}x{grid[1]}", p32, grid, hidden, seeds, steps, g))
    if "ackley_revised" in problems:
        for grid, hidden in MODELS_T33:
            g = {"sigmoid": seeds, **({"minmax": rmm} if rmm and grid != (1, 1) else {})}
            t33.append(Job(f"t33_{grid[0]}x{grid[1]}", ("ackley_revised",), grid, hidden, seeds, steps, g))
    # most informative first, so a run cut short still answers the main questions
    order = ["t32_1x1", "t32_5x5", "t33_1x1", "t33_14x14", "t32_3x3", "t32_2x2", "t33_7x7",
             "t33_10x10", "t32_4x4", "t32_7x7", "t32_6x6", "t33_12x12", "t33_15x15", "t33_9x9",
             "t33_11x11", "t33_13x13", "t33_8x8"]
    jobs = sorted(t32 + t33, key=lambda j: order.index(j.name) if j.name in order else len(order))
    extra = tuple(int(x) for x in extra_minmax_seeds)
    if extra:  # more seeds of the min-max variant, after everything else
        jobs += [Job(f"{j.name}_minmax", j.problems, j.grid, j.hidden, extra, steps, {"minmax": extra})
                 for j in jobs if j.grid != (1, 1)]
    unknown = set(problems) - set(PROBLEMS)
    if unknown:
        raise ValueError(f"unknown problems {sorted(unknown)}; known: {sorted(PROBLEMS)}")
    return jobs


def run_job(job: Job, data_root: Path | str | None, pred_dir: Path | str | None = None,
            progress: Callable[[int], None] | None = None, compile: bool = False) -> dict:
    """Train and evaluate every replica of a job; returns the job record (JSON-able)."""
    import torch

    from gfnn.bench.synth_stack import Replica, train_stack

    reps, datas = [], []
    for p, g, s in job.replicas_spec():
        data = stored_dataset(PROBLEMS[p], s, data_root)
        reps.append(Replica(data["x_train"], data["y_train"], g, init_seed=s, batch_seed=s,
                            tag={"problem": p, "gamma": g, "seed": s}))
        datas.append(data)
    models, info = train_stack(reps, job.grid, job.hidden, job.steps, progress=progress, compile=compile)
    records = []
    for m, r, d, mse in zip(models, reps, datas, info["final_train_mse"]):
        keep = pred_dir is not None and r.tag["seed"] == min(job.gammas[r.tag["gamma"]])
        ev = evaluate_replica(m, r, PROBLEMS[r.tag["problem"]], d, keep_dense=keep)
        if keep:
            pred_dir = Path(pred_dir)
            pred_dir.mkdir(parents=True, exist_ok=True)
            f = pred_dir / f"{r.tag['problem']}__{r.tag['gamma']}__{job.grid[0]}x{job.grid[1]}__seed{r.tag['seed']}.npy"
            with atomic_path(f, suffix=".npy") as tmp:
                np.save(tmp, ev.pop("_dense_pred"))
        records.append({**r.tag, "final_train_mse": mse, **ev})
    return {"job": job.to_dict(), "seconds": info["seconds"], "replicas": info["replicas"],
            "torch_threads": torch.get_num_threads(), "compiled": bool(compile), "finished": _now(), "records": records}


# --------------------------------------------------------------------------------------
# baselines (Table 3-3): scipy linear interpolation
# --------------------------------------------------------------------------------------
def interp_baselines(problem: Problem, data: dict, grid_n: int = 15) -> dict:
    """Linear interpolation over the training data (Delaunay, scipy ``LinearNDInterpolator``;
    points outside the hull take the nearest training value) and over a ``grid_n`` x
    ``grid_n`` regular grid whose values are themselves interpolated from the training data
    (then bilinear, ``RegularGridInterpolator``). Returns test and dense-grid statistics."""
    from scipy.interpolate import LinearNDInterpolator, NearestNDInterpolator, RegularGridInterpolator

    lin = LinearNDInterpolator(data["x_train"], data["y_train"])
    near = NearestNDInterpolator(data["x_train"], data["y_train"])

    def f_data(p):
        v = lin(p)
        bad = np.isnan(v)
        v[bad] = near(p[bad])
        return v

    (x0, x1), (y0, y1) = problem.region
    gx, gy = np.linspace(x0, x1, grid_n), np.linspace(y0, y1, grid_n)
    mesh = np.stack(np.meshgrid(gx, gy, indexing="ij"), -1).reshape(-1, 2)
    rgi = RegularGridInterpolator((gx, gy), f_data(mesh).reshape(grid_n, grid_n))

    def f_grid(p):
        return rgi(np.clip(p, [x0, y0], [x1, y1]))

    _, _, pts = dense_grid(problem.region, DENSE_N)
    y_dense = problem.fn(pts[:, 0], pts[:, 1])
    out = {}
    for name, f in (("linear_interp_data", f_data), (f"linear_interp_grid{grid_n}", f_grid)):
        e = np.abs(f(data["x_test"]) - data["y_test"])
        out[name] = {"test": abs_error_stats(e), "dense": abs_error_stats(np.abs(f(pts) - y_dense)),
                     "test_abs_errors": e.tolist()}
    return out


# --------------------------------------------------------------------------------------
# aggregation into synthetic.json
# --------------------------------------------------------------------------------------
def _now() -> str:
    return datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")


def machine() -> str:
    return (f"{cpu_name()}; {os.cpu_count()} logical CPUs; {platform.system()} {platform.release()}; "
            f"python {platform.python_version()}")


def _model_entry(pairs: list[tuple[dict, dict]]) -> dict:
    """One model's entry from its (replica record, job record) pairs, possibly from several jobs."""
    pairs = sorted(pairs, key=lambda p: p[0]["seed"])
    recs = [r for r, _ in pairs]
    job = pairs[0][1]["job"]
    keys = ("median", "mean", "sd")
    per_seed = [{"seed": r["seed"], **{k: r["test"][k] for k in keys},
                 "dense_mean": r["dense"]["mean"], "final_train_mse": r["final_train_mse"]} for r in recs]
    jobs_used = {jr["job"]["name"]: jr for _, jr in pairs}
    e = {
        "grid": job["grid"],
        "hidden": job["hidden"],
        "params": recs[0]["params"],
        "steps": job["steps"],
        "seeds": [r["seed"] for r in recs],
        **{k: float(np.mean([r["test"][k] for r in recs])) for k in keys},
        "seed_spread": {k: float(np.std([r["test"][k] for r in recs], ddof=1)) if len(recs) > 1 else 0.0
                        for k in keys},
        "ci95_mean": bootstrap_mean_ci([np.asarray(r["test_abs_errors"]) for r in recs]),
        "pooled": abs_error_stats(np.concatenate([r["test_abs_errors"] for r in recs])),
        "dense": {k: float(np.mean([r["dense"][k] for r in recs])) for k in (*keys, "max")},
        "dense_seed_spread": {"mean": float(np.std([r["dense"]["mean"] for r in recs], ddof=1))
                              if len(recs) > 1 else 0.0},
        "final_train_mse": float(np.mean([r["final_train_mse"] for r in recs])),
        "per_seed": per_seed,
        "train_seconds": float(np.mean([jr["seconds"] / jr["replicas"] for _, jr in pairs])),
        "stack_seconds": {n: jr["seconds"] for n, jr in jobs_used.items()},
        "stack_replicas": {n: jr["replicas"] for n, jr in jobs_used.items()},
        "compiled_step": {n: bool(jr.get("compiled", False)) for n, jr in jobs_used.items()},
    }
    if "baked" in recs[0]:
        e["baked"] = {
            mode: {
                "grid": recs[0]["baked"][mode]["grid"],
                **{k: float(np.mean([r["baked"][mode]["test"][k] for r in recs])) for k in keys},
                "dense_mean": float(np.mean([r["baked"][mode]["dense"]["mean"] for r in recs])),
            }
            for mode in recs[0]["baked"]
        }
    return e


def _thesis_for(problem: str, side: int):
    if problem in THESIS_T32 and side in THESIS_T32[problem]:
        m, mu, sd = THESIS_T32[problem][side]
        return {"median": m, "mean": mu, "sd": sd, "params": THESIS_T31_PARAMS[side]}
    if problem == "ackley_revised" and side in THESIS_T33:
        p, m, mu, sd = THESIS_T33[side]
        return {"median": m, "mean": mu, "sd": sd, "params": p}
    return None


def aggregate(job_dir: Path | str, data_root: Path | str | None, expected: Sequence[Job] = (),
              meta: dict | None = None) -> dict:
    """Fold every finished job file in ``job_dir`` into the ``synthetic.json`` structure."""
    job_dir = Path(job_dir)
    job_recs = []
    for f in sorted(job_dir.glob("*.json")):
        try:
            job_recs.append(json.loads(f.read_text()))
        except (OSError, json.JSONDecodeError) as exc:
            raise ValueError(f"{f}: unreadable job record ({exc})") from exc
    problems: dict[str, dict] = {}
    groups: dict[tuple, list] = {}
    for jr in job_recs:
        j = jr["job"]
        for r in jr["records"]:
            key = (r["problem"], r["gamma"], tuple(j["grid"]), tuple(j["hidden"]), j["steps"])
            groups.setdefault(key, []).append((r, jr))
    for (p, g, *_), pairs in sorted(groups.items()):
        seeds = [r["seed"] for r, _ in pairs]
        if len(seeds) != len(set(seeds)):
            raise ValueError(f"{p}/{g}: seed trained twice across job files {sorted({jr['job']['name'] for _, jr in pairs})}")
        pe = problems.setdefault(p, {"models": [], "variants": {}})
        entry = _model_entry(pairs)
        th = _thesis_for(p, entry["grid"][0])
        if th is not None:
            entry["thesis"] = th
        if g == "sigmoid":
            pe["models"].append(entry)
        else:
            pe["variants"].setdefault(f"gamma_{g}", {"models": []})["models"].append(entry)
    seeds_all = set()
    for p, pe in problems.items():
        prob = PROBLEMS[p]
        pe["models"].sort(key=lambda e: e["grid"][0])
        for v in pe["variants"].values():
            v["models"].sort(key=lambda e: e["grid"][0])
        seeds = sorted({s for e in pe["models"] for s in e["seeds"]})
        seeds_all |= set(seeds)
        pe.update({
            "function": prob.formula,
            "region": [list(prob.region[0]), list(prob.region[1])],
            "sampling": prob.sampling,
            "n_train": None, "n_test": None,
        })
        base: dict[str, list] = {}
        for s in seeds:
            d = stored_dataset(prob, s, data_root)
            pe["n_train"], pe["n_test"] = int(d["x_train"].shape[0]), int(d["x_test"].shape[0])
            for name, st in interp_baselines(prob, d).items():
                base.setdefault(name, []).append(st)
        pe["baselines"] = {
            name: {
                "seeds": seeds,
                **{k: float(np.mean([b["test"][k] for b in lst])) for k in ("median", "mean", "sd")},
                "ci95_mean": bootstrap_mean_ci([np.asarray(b["test_abs_errors"]) for b in lst]),
                "dense": {"mean": float(np.mean([b["dense"]["mean"] for b in lst]))},
                **({"thesis": dict(zip(("median", "mean", "sd"), THESIS_T33_INTERP[name]))}
                   if p == "ackley_revised" and name in THESIS_T33_INTERP else {}),
            }
            for name, lst in base.items()
        }
    done = {jr["job"]["name"] for jr in job_recs}
    out = {
        **(meta or {}),
        "date": _now(),
        "seeds": sorted(seeds_all),
        "protocol": {
            "optimizer": "Adam", "lr": 1e-3, "batch": 32, "loss": "MSE (normalised output)",
            "normalisation": "training mean/std (inputs and output)",
            "gamma": "sigmoid(normalised input), non-periodic cubic Catmull-Rom grid",
            "gamma_variants": {"minmax": "(x - train min) / (train max - train min)"},
            "hidden_activation": "relu", "output": "linear", "init": "Glorot uniform, zero bias (gfnn.nn.models)",
            "errors": "absolute error in function units; statistics of each seed, then mean over seeds",
            "dense_grid": f"{DENSE_N} x {DENSE_N} points over the region, edges included",
            "bootstrap": f"{BOOTSTRAP} resamples of the test points within each seed, percentile 95 % CI of the seed-averaged mean",
            "baked": "gfnn.nn.bake.bake to a 2x denser grid (linear / constant), no retraining",
            "train_seconds": "wall time of the stacked run divided by its replicas (shared 2-core machine, 1 torch thread per process)",
        },
        "problems": problems,
        "missing_jobs": [j.name for j in expected if j.name not in done],
    }
    return out


def time_models(steps: int = 1500, warmup: int = 100, data_root=None) -> list[dict]:
    """Wall time of one model trained alone (eager, batch 32) for every Table 3-1 / 3-3
    architecture: seconds per step and the implied time of a 100 000-step run."""
    from gfnn.bench.synth_stack import Replica, train_stack

    out = []
    for table, problem, models in (("3-1", "rosenbrock", MODELS_T31), ("3-3", "ackley_revised", MODELS_T33)):
        d = stored_dataset(PROBLEMS[problem], 0, data_root)
        rep = Replica(d["x_train"], d["y_train"], "sigmoid", 0, 0)
        for grid, hidden in models:
            _, w = train_stack([rep], grid, hidden, warmup)
            _, info = train_stack([rep], grid, hidden, steps)
            per = info["seconds"] / steps
            out.append({"table": table, "grid": list(grid), "hidden": list(hidden), "steps_timed": steps,
                        "ms_per_step": per * 1e3, "seconds_per_100k_steps": per * 1e5})
    return out


def write_json_atomic(path: Path | str, obj) -> None:
    """``obj`` as indented JSON, atomically (:func:`gfnn.fsutil.atomic_write_text`; NaN kept)."""
    atomic_write_text(path, json.dumps(obj, indent=1, sort_keys=False) + "\n")


def repo_root() -> Path | None:
    here = Path(__file__).resolve()
    for p in here.parents:
        if (p / "pyproject.toml").exists() and (p / "benchmarks").is_dir():
            return p
    return None
