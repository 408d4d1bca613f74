"""Full synthetic benchmark of thesis §3.3 (Tables 3-2 and 3-3), resumable, in parallel.

    .venv/bin/python benchmarks/synthetic.py --workers 2            # full: 100 000 steps, seeds 0 1 2
    .venv/bin/python benchmarks/synthetic.py --steps 2000 --work runs/synth_quick --out /tmp/q
    .venv/bin/python benchmarks/synthetic.py --report                # plots + docs/results/synthetic.md

Every job (one architecture on its problems, gamma mappings and seeds, trained as one
stack) is claimed by one worker process (an O_EXCL claim file), written to
``<work>/jobs/<name>.json`` when it finishes, and folded into ``<out>/synthetic.json``
(atomic, under a lock) right away, so a cut-off run keeps every finished model. Running
the script again skips finished jobs (delete ``<work>`` to start over; stale claims of a
killed run are removed at start-up).
"""

from __future__ import annotations

import argparse
import fcntl
import json
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def parse(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=100_000)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--minmax-seeds", type=int, nargs="*", default=None,
                    help="seeds of the min-max gamma variant on the Table 3-2 problems (default: first seed)")
    ap.add_argument("--revised-minmax-seeds", type=int, nargs="*", default=None,
                    help="seeds of the min-max variant on the revised Ackley (default: first seed)")
    ap.add_argument("--extra-minmax-seeds", type=int, nargs="*", default=[],
                    help="append jobs '<name>_minmax' training the min-max variant on these seeds too")
    ap.add_argument("--problem", nargs="+", default=None)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--work", type=Path, default=ROOT / "runs" / "synthetic")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results")
    ap.add_argument("--data", type=Path, default=ROOT / "benchmarks" / "data" / "synthetic")
    ap.add_argument("--no-compile", action="store_true", help="eager training steps (no torch.compile)")
    ap.add_argument("--take-reserved", action="store_true",
                    help="a worker may take jobs whose claim file says 'reserved' (hand-over from a running run)")
    ap.add_argument("--timing", action="store_true",
                    help="only time one model alone per architecture (eager, 1 thread) into <work>/timing.json")
    ap.add_argument("--report", action="store_true",
                    help="only redraw docs/images/synthetic_*.png and the results part of docs/results/synthetic.md")
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    return ap.parse_args(argv)


def jobs_of(a):
    from gfnn.bench.synthetic import PROBLEMS, default_jobs

    return default_jobs(a.problem or tuple(PROBLEMS), a.steps, a.seeds, a.minmax_seeds, a.revised_minmax_seeds,
                        a.extra_minmax_seeds)


def meta_of(a) -> dict:
    from gfnn.bench.synthetic import git_commit, machine

    argv = [x for x in sys.argv[1:] if x not in ("--worker", "--take-reserved", "--report", "--timing")]
    return {"command": " ".join([".venv/bin/python", "benchmarks/synthetic.py", *argv]),
            "git_commit": git_commit(ROOT), "machine": machine(), "steps": a.steps}


def fold(a, jobs) -> None:
    from gfnn.bench.synthetic import aggregate, write_json_atomic

    lock = a.work / "aggregate.lock"
    with open(lock, "w") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        meta = meta_of(a)
        if (a.work / "timing.json").exists():
            meta["timing_single_model"] = json.loads((a.work / "timing.json").read_text())
        res = aggregate(a.work / "jobs", a.data, jobs, meta)
        write_json_atomic(a.out / "synthetic.json", res)


def _read(p: Path) -> str:
    try:
        return p.read_text().strip()
    except OSError:
        return ""


def worker(a) -> None:
    import torch

    from gfnn.bench.synthetic import run_job, write_json_atomic

    torch.set_num_threads(1)
    jobs = jobs_of(a)
    (a.work / "jobs").mkdir(parents=True, exist_ok=True)
    (a.work / "claims").mkdir(parents=True, exist_ok=True)
    for job in jobs:
        done = a.work / "jobs" / f"{job.name}.json"
        claim = a.work / "claims" / job.name
        if done.exists():
            continue
        try:
            fd = os.open(claim, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            if not (a.take_reserved and _read(claim) == "reserved"):
                continue
            try:  # atomic: only one taker can move the reservation away
                os.rename(claim, claim.with_name(f"{claim.name}.taken{os.getpid()}"))
                fd = os.open(claim, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
            except (FileNotFoundError, FileExistsError):
                continue
        os.write(fd, str(os.getpid()).encode())
        os.close(fd)
        t0 = time.time()
        print(f"[{os.getpid()}] {job.name}: {sum(1 for _ in job.replicas_spec())} replicas, {job.steps} steps", flush=True)

        def progress(step, _n=job.name, _t=t0):
            if step % 10_000 == 0:
                print(f"[{os.getpid()}] {_n}: step {step} ({time.time() - _t:.0f} s)", flush=True)

        rec = run_job(job, a.data, a.work / "pred", progress, compile=not a.no_compile)
        write_json_atomic(done, rec)
        print(f"[{os.getpid()}] {job.name}: done in {time.time() - t0:.0f} s", flush=True)
        fold(a, jobs)


def main(argv=None) -> None:
    a = parse(argv)
    a.work = a.work.resolve()
    a.out = a.out.resolve()
    if a.worker:
        worker(a)
        return
    if a.timing:
        import torch

        from gfnn.bench.synthetic import machine, time_models, write_json_atomic

        torch.set_num_threads(1)
        t = {"machine": machine(), "note": "one model alone, eager, 1 torch thread, batch 32", "models": time_models(data_root=a.data)}
        write_json_atomic(a.work / "timing.json", t)
        for m in t["models"]:
            print(m["grid"], m["hidden"], f"{m['ms_per_step']:.2f} ms/step")
        return
    if a.report:
        from gfnn.bench.synth_report import make_report

        fold(a, jobs_of(a))  # re-fold every finished job with this code
        for im in make_report(a.out / "synthetic.json", a.work, a.data, ROOT / "docs" / "results" / "synthetic.md",
                              ROOT / "docs" / "images"):
            print(im.relative_to(ROOT), f"{im.stat().st_size // 1024} KB")
        return
    (a.work / "claims").mkdir(parents=True, exist_ok=True)
    for c in (a.work / "claims").iterdir():  # claims of a killed run
        if not (a.work / "jobs" / f"{c.name}.json").exists():
            c.unlink()
    from gfnn.bench.synthetic import PROBLEMS, stored_dataset

    for j in jobs_of(a):  # datasets once, before the workers start
        for p, _, s in j.replicas_spec():
            stored_dataset(PROBLEMS[p], s, a.data)
    (a.work / "run.json").write_text(json.dumps({"argv": sys.argv[1:], "started": time.time()}))
    args = [sys.executable, __file__, "--worker", *sys.argv[1:]] if argv is None else [sys.executable, __file__, "--worker", *argv]
    procs = [subprocess.Popen(args) for _ in range(max(1, a.workers))]
    rc = max(p.wait() for p in procs)
    fold(a, jobs_of(a))
    sys.exit(rc)


if __name__ == "__main__":
    main()
