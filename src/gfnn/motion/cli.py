"""``gfnn motion ...``: render clips, plot foot contacts, convert the real dog data.

Clips may be BVH files (kept in the file's units), dog npz takes or dog
``*_joint_pos.txt`` clips (both converted to cm, 24 fps). Heavy imports stay inside the
commands so that ``gfnn --help`` is fast.
"""

from __future__ import annotations

from pathlib import Path

import typer

app = typer.Typer(no_args_is_help=True, add_completion=False,
                  help="Motion data: render clips, foot-contact timelines, dog conversion, procedural generation.")

_FOOT_WORDS = ("foot", "toe", "ankle")


def load_clip(path: Path, fps: float | None = None):
    """A :class:`~gfnn.motion.Motion` from a BVH, dog npz or dog joint_pos text file."""
    from gfnn.motion import dog
    from gfnn.motion.bvh import load_bvh

    p = Path(path)
    if not p.exists():
        raise typer.BadParameter(f"{p} does not exist")
    if p.is_dir():
        raise typer.BadParameter(f"{p} is a folder: give one clip file (gfnn view plays a folder)")
    name = p.name.lower()
    try:
        if name.endswith(".bvh"):
            m = load_bvh(p)
            return m.resample(fps) if fps else m
        if name.endswith(".npz"):
            return dog.load_npz(p, fps=fps or 24.0)
        if name.endswith(".txt"):
            return dog.load_joint_pos(p, fps=fps or 24.0)
    except ValueError as exc:  # BVHError included: it names the file and line
        raise typer.BadParameter(str(exc)) from None
    except OSError as exc:
        raise typer.BadParameter(f"{p}: cannot read ({exc.strerror or exc})") from None
    raise typer.BadParameter(f"{p}: expected .bvh, .npz (dog take) or *_joint_pos.txt")


def guess_feet(names: list[str]) -> list[str]:
    """Dog feet when the skeleton is the dog's; else the deepest joint of each chain whose
    name contains foot/toe/ankle."""
    from gfnn.motion.dog import DOG_FEET

    if all(f in names for f in DOG_FEET):
        return list(DOG_FEET)
    cand = [n for n in names if any(w in n.lower() for w in _FOOT_WORDS)]
    # keep the most distal per side: drop a candidate when another contains it as prefix
    out = [n for n in cand if not any(o != n and o.startswith(n) for o in cand)]
    toes = [n for n in out if "toe" in n.lower()]
    return toes if len(toes) >= 2 else out


def _feet_option(feet: str | None, names: list[str]) -> list[str]:
    if feet:
        out = [f.strip() for f in feet.split(",") if f.strip()]
    else:
        out = guess_feet(names)
    missing = [f for f in out if f not in names]
    if missing or not out:
        raise typer.BadParameter(f"feet {missing or out} not in the skeleton; joints: {names}")
    return out


def _window(m, start: float, seconds: float) -> tuple[int, int]:
    """Frames ``[a, b)`` of ``start`` and ``seconds`` in clip ``m``; a usage error (exit 2) when
    the window is empty or the numbers are not usable."""
    if not (start >= 0 and seconds > 0):
        raise typer.BadParameter(f"--start must be >= 0 and --seconds > 0, got {start:g} and {seconds:g}")
    a = int(round(start * m.fps))
    if a >= m.num_frames:
        raise typer.BadParameter(f"--start {start:g} s is at or past the end of {m.name or 'the clip'} "
                                 f"({m.num_frames} frames, {m.num_frames / m.fps:.2f} s)")
    return a, min(m.num_frames, a + max(1, int(round(seconds * m.fps))))


def _labels(feet: list[str]) -> list[str]:
    from gfnn.motion.dog import DOG_FEET, DOG_FOOT_LABELS

    if feet == list(DOG_FEET):
        return list(DOG_FOOT_LABELS)
    return feet


@app.command()
def render(
    clip: Path = typer.Argument(..., help="BVH, dog npz or dog *_joint_pos.txt"),
    out: Path = typer.Option(..., "--out", "-o", help="output .gif (or .mp4 with ffmpeg)"),
    fps: float = typer.Option(12.0, help="output frame rate (frames are skipped)"),
    seconds: float = typer.Option(8.0, help="render at most this many seconds"),
    start: float = typer.Option(0.0, help="start time in seconds"),
    size: float = typer.Option(4.0, help="figure size in inches"),
    dpi: int = typer.Option(60, min=10, help="resolution of the frames (dots per inch of the figure)"),
    feet: str = typer.Option(None, help="comma-separated foot joints to mark contacts"),
    units_per_cm: float = typer.Option(1.0, help="file units per cm (0.01 for metres)"),
) -> None:
    """Render CLIP as an animated stick figure (camera follows the root)."""
    import shutil

    from gfnn.motion.render import foot_contacts, render_clip

    from gfnn.cliutil import output_file

    output_file(out, "--out", ".gif", ".mp4")
    if out.suffix.lower() == ".mp4" and shutil.which("ffmpeg") is None:
        raise typer.BadParameter(f"{out}: MP4 needs ffmpeg on PATH; write a .gif instead", param_hint="--out")
    if not (fps > 0 and units_per_cm > 0):
        raise typer.BadParameter(f"--fps and --units-per-cm must be > 0, got {fps:g} and {units_per_cm:g}")
    m = load_clip(clip)
    m = m.trim(_window(m, start, seconds)[0])
    names = m.skeleton.names
    try:
        f = _feet_option(feet, names)
        c = foot_contacts(m, f, units_per_cm=units_per_cm)
        idx = m.skeleton.indices(f)
    except typer.BadParameter:
        if feet:
            raise
        c, idx = None, None
    path = render_clip(m, out, fps=fps, max_seconds=seconds, size=size, dpi=dpi,
                       contacts=c, feet=idx, time_offset=start)
    typer.echo(f"wrote {path} ({path.stat().st_size / 1024:.0f} KiB)")


@app.command()
def contacts(
    clip: Path = typer.Argument(..., help="BVH, dog npz or dog *_joint_pos.txt"),
    out: Path = typer.Option(..., "--out", "-o", help="output PNG"),
    feet: str = typer.Option(None, help="comma-separated foot joints (default: guessed)"),
    start: float = typer.Option(0.0, help="start time in seconds"),
    seconds: float = typer.Option(6.0, help="plot at most this many seconds"),
    units_per_cm: float = typer.Option(1.0, help="file units per cm (0.01 for metres)"),
    heights: bool = typer.Option(True, help="add a panel with the foot heights"),
) -> None:
    """Foot-contact timeline of CLIP (like thesis fig. 4-1) to a PNG."""
    from gfnn.motion.render import foot_contacts, plot_contacts

    if not units_per_cm > 0:
        raise typer.BadParameter(f"must be > 0 (0.01 for metres), got {units_per_cm:g}", param_hint="--units-per-cm")
    m = load_clip(clip)
    a, b = _window(m, start, seconds)
    f = _feet_option(feet, m.skeleton.names)
    c = foot_contacts(m, f, units_per_cm=units_per_cm)
    h = m.global_positions()[a:b][:, m.skeleton.indices(f), 1] if heights else None
    duty = c[a:b].mean(0)
    unit = "file units" if clip.name.lower().endswith(".bvh") else "cm"
    plot_contacts(c[a:b], m.fps, _labels(f), out=out, heights=h,
                  height_label=f"foot height ({unit})",
                  title=f"{m.name}: foot contacts (t0 = {start:g} s)")
    typer.echo(f"wrote {out}; contact fraction " +
               ", ".join(f"{lab} {d:.2f}" for lab, d in zip(_labels(f), duty)))


@app.command("convert-dog")
def convert_dog_cmd(
    out: Path = typer.Option(..., "--out", "-o", help="output folder for BVH files"),
    data: Path = typer.Option(None, help="dog folder (default $GFNN_DATA/dog or "
                                         "<repo>/../shared/data/dog)"),
    fps: float = typer.Option(24.0, help="output frame rate"),
    test_fraction: float = typer.Option(0.2, help="fraction of whole takes in split.json's test list"),
    seed: int = typer.Option(0, help="seed of the take split"),
) -> None:
    """Convert the real dog clips (deduplicated) to BVH (cm, y up) with a take split."""
    from gfnn.cliutil import fail
    from gfnn.motion.dog import convert_dog

    if not 0 <= test_fraction < 1:
        raise typer.BadParameter(f"must be in [0, 1), got {test_fraction:g}", param_hint="--test-fraction")
    if not fps > 0:
        raise typer.BadParameter(f"must be > 0, got {fps:g}", param_hint="--fps")
    if data is not None and not data.is_dir():
        fail(f"--data {data}: no such folder (the dog data: joint_pos/ and npz/ inside)")
    if out.exists() and not out.is_dir():
        fail(f"--out {out}: a file, not a folder")
    typer.echo(f"reading and converting the dog clips to {fps:g} fps BVH...", err=True)
    existed = out.exists()
    try:
        paths = convert_dog(out, data, fps=fps, test_fraction=test_fraction, seed=seed)
    except (FileNotFoundError, ValueError) as exc:
        if not existed and out.is_dir() and not any(out.iterdir()):
            out.rmdir()                          # no empty folder left behind
        fail(str(exc))
    typer.echo(f"wrote {len(paths)} BVH files and split.json to {out}")


try:  # the procedural generator (part B) mounts here once it exists
    from gfnn.motion.procedural.cli import generate as _generate
except ModuleNotFoundError as _exc:  # pragma: no cover - depends on the other part
    if _exc.name not in ("gfnn.motion.procedural.cli", "gfnn.motion.procedural"):
        raise
else:
    app.command("generate")(_generate)
