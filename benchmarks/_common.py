"""Shared helpers for benchmark scripts: metadata, interleaved timing, bootstrap ratios, atomic JSON."""

from __future__ import annotations

import datetime as _dt
import json
import os
import platform
import shlex
import subprocess
import sys
from pathlib import Path

import numpy as np

from gfnn.bench.timing import interleaved_calls

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"


def command() -> str:
    """The command line as one can paste it at the repository root: the script's path relative to
    the root (whatever folder it ran from) and each argument shell-quoted (a ``--note`` sentence
    stays one argument)."""
    script = Path(sys.argv[0])
    try:
        script = script.resolve().relative_to(ROOT)
    except ValueError:
        pass
    return shlex.join(["python", str(script), *sys.argv[1:]])


def metadata(seeds=None) -> dict:
    import torch

    from gfnn.provenance import cpu_name, git_commit

    commit = git_commit(ROOT)
    try:
        dirty = bool(subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=ROOT,
                                    capture_output=True, text=True, timeout=10).stdout.strip())
    except (OSError, subprocess.SubprocessError):
        dirty = None
    dirty = None if commit == "unknown" else dirty

    return {
        "command": command(),
        "git_commit": commit,
        "git_dirty": dirty,
        "date": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "machine": {"cpu": cpu_name(), "cores": os.cpu_count(), "python": platform.python_version(),
                    "torch": torch.__version__, "numpy": np.__version__,
                    "torch_threads": torch.get_num_threads(),
                    "load_avg_at_start": os.getloadavg()},
        "seeds": seeds,
    }


def write_json(path: Path, obj) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(obj, indent=2, default=float) + "\n")
    os.replace(tmp, path)


def interleaved(fns: dict, rounds: int, inner: int, warmup: int = 1) -> dict[str, np.ndarray]:
    """Seconds per call of each callable, one mean per round: ``inner`` timed calls per round,
    alternating between the callables every round (:func:`gfnn.bench.timing.interleaved_calls`).

    On a noisy machine the alternation makes the ratio between two callables measured in the
    same round far more stable than their absolute times.
    """
    t = interleaved_calls(fns, rounds=rounds, calls=inner, warmup=warmup)
    return {k: np.asarray([r.mean() for r in v]) for k, v in t.items()}


def ratio_ci(a: np.ndarray, b: np.ndarray, n_boot: int = 2000, seed: int = 0) -> dict:
    """Median of per-round ratios a/b with a bootstrap 95 % CI (rounds are paired)."""
    r = np.asarray(a) / np.asarray(b)
    rng = np.random.default_rng(seed)
    boots = np.median(rng.choice(r, size=(n_boot, len(r)), replace=True), axis=1)
    return {"ratio": float(np.median(r)), "ci95": [float(np.percentile(boots, 2.5)), float(np.percentile(boots, 97.5))], "rounds": len(r)}


def mean_ci(values, lower: float | None = None, upper: float | None = None) -> dict:
    """Mean, sample sd and a 95 % t-interval of the non-None ``values`` (across seeds).

    ``lower``/``upper``: the range the quantity cannot leave (0 for a mean distance or a count,
    0 and 1 for a rate). With three seeds and a wide spread the symmetric t-interval reaches
    past it; it is then cut at the bound, and ``ci95_clipped`` says so (a page marks the cut
    end), rather than printing a negative distance.
    """
    v = np.asarray([x for x in values if x is not None], float)
    if len(v) == 0:
        return {"mean": None, "sd": None, "ci95": None, "n": 0}
    if len(v) == 1:
        return {"mean": float(v[0]), "sd": None, "ci95": None, "n": 1}
    from scipy import stats

    sd = float(v.std(ddof=1))
    h = float(stats.t.ppf(0.975, len(v) - 1) * sd / np.sqrt(len(v)))
    lo, hi = float(v.mean() - h), float(v.mean() + h)
    out = {"mean": float(v.mean()), "sd": sd, "ci95": [lo, hi], "n": len(v)}
    if lower is not None or upper is not None:
        cut = [lower is not None and lo < lower, upper is not None and hi > upper]
        out["ci95"] = [lower if cut[0] else lo, upper if cut[1] else hi]
        out["ci95_clipped"] = cut
    return out


def ci_text(a: dict, nd: int = 3) -> str:
    """``[lo, hi]`` of a :func:`mean_ci` result, an end cut at the quantity's bound marked with a
    dagger (the page explains it)."""
    cut = a.get("ci95_clipped") or [False, False]
    lo, hi = (f"{x:.{nd}f}" + ("†" if c else "") for x, c in zip(a["ci95"], cut))
    return f"[{lo}, {hi}]"


def stored_records(path: Path, field: str) -> tuple[dict, list]:
    """A results JSON and its stored per-run records (``field``), for a ``--from-json`` rebuild;
    exits naming the file and field when either is missing."""
    if not path.exists():
        raise SystemExit(f"{path}: no results to rebuild from (run the benchmark first)")
    res = json.loads(path.read_text())
    records = res.get(field) or []
    if not records:
        raise SystemExit(f"{path}: field {field!r} is missing or empty")
    return res, records


def rebuild_page(json_path: Path, write, outputs, hint: str = "run the benchmark first") -> None:
    """``--page-only``: ``write(results)`` from the committed JSON ``json_path`` (nothing is
    recomputed and the JSON is not rewritten), then one line naming ``outputs`` (what ``write``
    made); exits naming the file when there is no JSON yet (``hint``: how to make one)."""
    if not json_path.is_file():
        raise SystemExit(f"{json_path}: no results to rebuild from ({hint})")
    write(json.loads(json_path.read_text()))
    print("wrote " + " and ".join(os.path.relpath(p, ROOT) for p in outputs) + f" from {os.path.relpath(json_path, ROOT)}")


def rebuilt_text(meta: dict) -> str:
    """The sentence a page adds after its "Made by" when ``meta.rebuilt`` says its tables were
    aggregated again from the JSON's stored records (``--from-json``), empty otherwise."""
    r = meta.get("rebuilt")
    return "" if not r else (f" The tables and claims were rebuilt from that JSON's stored records by "
                             f"`{r['command']}` at commit `{r['git_commit'][:10]}` on {r['date']}.")


def worker_share(spec: str) -> tuple[int, int]:
    """``"i/n"`` -> ``(i, n)``: a worker runs the jobs ``k`` with ``k % n == i``."""
    try:
        i, n = (int(v) for v in spec.split("/"))
    except ValueError:
        raise SystemExit(f"--worker must be i/n (e.g. 0/2), got {spec!r}") from None
    if not 0 <= i < n:
        raise SystemExit(f"--worker {spec}: need 0 <= i < n")
    return i, n
