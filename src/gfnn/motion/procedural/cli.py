"""CLI of the procedural dog: ``gfnn motion generate`` (mounted by ``gfnn.motion.cli``).

``app`` also holds ``report`` (generated-vs-real gait statistics, plots, JSON) for a lead
to mount where wanted. Heavy imports stay inside the commands.
"""

from __future__ import annotations

import time
from pathlib import Path

import typer

app = typer.Typer(no_args_is_help=True, add_completion=False,
                  help="Procedural dog motion: generate the default dataset, gait report.")


def generate(
    out: Path = typer.Option(..., "--out", "-o", help="output folder"),
    minutes: float = typer.Option(25.0, help="minutes of motion at 24 fps"),
    seed: int = typer.Option(0, help="random seed (output is deterministic by seed)"),
    bvh: bool = typer.Option(True, help="also write the BVH file"),
    stem: str = typer.Option("procedural_dog", help="file name stem"),
    stats: bool = typer.Option(False, help="also compute gait statistics (JSON)"),
) -> None:
    """Generate procedural dog locomotion: BVH, per-frame labels (npz) and metadata (json)."""
    import json

    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from gfnn.cliutil import fail
    from gfnn.motion.procedural.generator import generate as _gen

    if not minutes > 0:
        raise typer.BadParameter(f"must be > 0, got {minutes:g}", param_hint="--minutes")
    if out.exists() and not out.is_dir():
        fail(f"--out {out}: a file, not a folder (the BVH, labels and metadata go into the folder)")
    t0 = time.perf_counter()
    with Progress(TextColumn("{task.description}"), BarColumn(), TimeElapsedColumn()) as prog:
        task = prog.add_task("generating", total=1.0)

        def cb(stage: str, frac: float) -> None:
            prog.update(task, completed=frac * 0.7, description=stage)

        res = _gen(minutes=minutes, seed=seed, progress=cb)
        prog.update(task, completed=0.7, description="writing" + (" BVH" if bvh else ""))
        paths = res.save(out, stem=stem, bvh=bvh)
        if stats:
            from gfnn.fsutil import atomic_write_text
            from gfnn.motion.procedural.reference import compare
            from gfnn.motion.procedural.stats import motion_stats

            prog.update(task, completed=0.85, description="gait statistics")
            st = motion_stats(res.motion)
            p = Path(out) / f"{stem}_gait_stats.json"
            atomic_write_text(p, json.dumps({"config_hash": res.config_hash, "seed": seed,
                                             "stats": st, "checks": compare(st)}, indent=1))
            paths["stats"] = p
        prog.update(task, completed=1.0, description="done")
    dt = time.perf_counter() - t0
    typer.echo(f"{res.motion.num_frames} frames ({minutes:g} min at {res.motion.fps:g} fps), "
               f"seed {seed}, config {res.config_hash[:12]} in {dt:.1f} s")
    for k, p in paths.items():
        typer.echo(f"  {k}: {p}")


app.command("generate")(generate)


@app.command("report")
def report(
    minutes: float = typer.Option(25.0, help="minutes of generated motion"),
    seed: int = typer.Option(0),
    docs: Path = typer.Option(Path("docs"), help="docs folder (results/ and images/ inside)"),
    json_out: Path = typer.Option(Path("benchmarks/results/gait_stats.json")),
) -> None:
    """Generated-vs-real gait statistics: docs/results/gait_stats.md, plots, JSON."""
    from gfnn.motion.procedural.report import write_report

    paths = write_report(minutes=minutes, seed=seed, docs=docs, json_out=json_out)
    for p in paths:
        typer.echo(f"wrote {p}")


if __name__ == "__main__":  # python -m gfnn.motion.procedural.cli report
    app()
