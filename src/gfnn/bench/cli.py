"""``gfnn bench ...``: benchmark commands (mounted by :mod:`gfnn.cli`).

Each command lives in its own function below; heavy imports happen inside them.
"""

from __future__ import annotations

import json
from pathlib import Path

import typer

app = typer.Typer(no_args_is_help=True, help="Benchmarks reproducing the thesis's evaluations.")


@app.callback()
def _bench() -> None:
    """Benchmarks reproducing the thesis's evaluations (results under benchmarks/results/)."""


def _split(values: list[str] | None) -> list[str]:
    out: list[str] = []
    for v in values or []:
        out.extend(p for p in v.replace(",", " ").split() if p)
    return out


# --------------------------------------------------------------------------------------
# synthetic (thesis §3.3, Tables 3-2 and 3-3)
# --------------------------------------------------------------------------------------
@app.command("synthetic")
def synthetic(
    problem: list[str] = typer.Option(
        None, "--problem", "-p", metavar="NAME[,NAME...]",
        help="rosenbrock, ackley, ackley_small, ackley_revised (repeat or comma-separate; default all)"),
    steps: int = typer.Option(100_000, "--steps", help="training steps per model (thesis: 100 000)"),
    seeds: list[str] = typer.Option(None, "--seeds", metavar="SEED[,SEED...]", help="seeds (repeat or comma-separate; default 0,1,2)"),
    minmax_seeds: list[str] = typer.Option(
        None, "--minmax-seeds", metavar="SEED[,SEED...]|none", help="seeds of the min-max gamma variant (default: first seed; 'none' to skip)"),
    grids: list[str] = typer.Option(None, "--grids", metavar="SIDE[,SIDE...]", help="only these grid sides, e.g. 1,5 (1 = the MLP; default all)"),
    out: Path = typer.Option(Path("runs/bench/synthetic"), "--out", help="folder for synthetic.json and job records"),
    data: Path = typer.Option(None, "--data", help="stored datasets (default: the repo's benchmarks/data/synthetic)"),
    threads: int = typer.Option(1, "--threads", help="torch threads"),
    compile: bool = typer.Option(False, "--compile/--no-compile",
                                 help="torch.compile the training step (pays off for long runs)"),
) -> None:
    """Train the Table 3-1 / 3-3 models on the synthetic problems and write synthetic.json."""
    import torch
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    from gfnn.bench.synthetic import PROBLEMS, aggregate, default_jobs, git_commit, machine, repo_root, run_job, write_json_atomic

    torch.set_num_threads(threads)
    probs = _split(problem) or list(PROBLEMS)
    bad = [p for p in probs if p not in PROBLEMS]
    if bad:
        raise typer.BadParameter(f"unknown problem(s) {bad}; choose from {sorted(PROBLEMS)}", param_hint="--problem")
    try:
        seed_list = [int(s) for s in _split(seeds)] or [0, 1, 2]
        mm_raw = _split(minmax_seeds)
        mm = [] if mm_raw == ["none"] else ([int(s) for s in mm_raw] if mm_raw else None)
    except ValueError as exc:
        raise typer.BadParameter(f"seeds must be integers ({exc})", param_hint="--seeds") from None
    if steps < 1:
        raise typer.BadParameter("must be >= 1", param_hint="--steps")
    root = repo_root()
    if data is None:
        data = (root / "benchmarks" / "data" / "synthetic") if root else out / "data"
    jobs = default_jobs(probs, steps, seed_list, mm, mm)
    try:
        sides = {int(g) for g in _split(grids)}
    except ValueError:
        raise typer.BadParameter(f"grid sides must be integers, got {' '.join(grids)!r}", param_hint="--grids") from None
    if sides:
        jobs = [j for j in jobs if j.grid[0] in sides]
        if not jobs:
            raise typer.BadParameter(f"no Table 3-1/3-3 model has a grid side in {sorted(sides)}", param_hint="--grids")
    jobs_dir = out / "jobs"
    jobs_dir.mkdir(parents=True, exist_ok=True)
    opts = [*(f"--problem {p}" for p in probs), f"--steps {steps}", f"--seeds {','.join(map(str, seed_list))}"]
    if minmax_seeds:
        opts.append(f"--minmax-seeds {','.join(_split(minmax_seeds))}")
    if sides:
        opts.append(f"--grids {','.join(map(str, sorted(sides)))}")
    opts += [f"--out {out}", f"--threads {threads}"] + (["--compile"] if compile else []) + \
        ([f"--data {data}"] if data != (root / "benchmarks" / "data" / "synthetic" if root else out / "data") else [])
    meta = {"command": "gfnn bench synthetic " + " ".join(opts),
            "git_commit": git_commit(root), "machine": machine(), "steps": steps}
    cols = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(), TimeRemainingColumn())
    with Progress(*cols) as bar:
        total = bar.add_task("all jobs", total=len(jobs))
        for job in jobs:
            rec_path = jobs_dir / f"{job.name}.json"
            if rec_path.exists():
                try:
                    same = json.loads(rec_path.read_text()).get("job") == json.loads(json.dumps(job.to_dict()))
                except (OSError, ValueError):
                    same = False                   # a damaged record: run the job again
                if same:                           # done with these settings: resume past it
                    bar.advance(total)
                    continue
                bar.console.print(f"{job.name}: its record in {jobs_dir} has other settings (steps, seeds): "
                                  "training it again")
            t = bar.add_task(f"{job.name} ({sum(1 for _ in job.replicas_spec())} runs)", total=job.steps)
            rec = run_job(job, data, out / "pred", progress=lambda s, _t=t: bar.update(_t, completed=s), compile=compile)
            write_json_atomic(rec_path, rec)
            write_json_atomic(out / "synthetic.json", aggregate(jobs_dir, data, jobs, meta))
            bar.remove_task(t)
            bar.advance(total)
    res = aggregate(jobs_dir, data, jobs, meta)
    write_json_atomic(out / "synthetic.json", res)
    typer.echo("mean |error| on the held-out test sample, per grid (thesis's value in brackets where it gives one):")
    for name, pe in res["problems"].items():
        typer.echo(f"  {name}: " + ", ".join(
            f"{m['grid'][0]}x{m['grid'][1]} {m['mean']:.4g}" + (f" [{m['thesis']['mean']:.4g}]" if (m.get("thesis") or {}).get("mean") is not None else "")
            for m in pe["models"]))
    typer.echo(f"wrote {out / 'synthetic.json'} (job records in {jobs_dir}, dense-grid predictions in {out / 'pred'}; "
               "docs/results/synthetic.md explains them)")


# --------------------------------------------------------------------------------------
# (room for further benchmark commands, e.g. `core`, each in its own function)
# --------------------------------------------------------------------------------------
