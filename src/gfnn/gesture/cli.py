"""``gfnn gesture``: generate takes, train, evaluate, export and inspect recognisers (§5.4).

    gfnn gesture generate OUT --takes 8 --seconds 60 [--idle]      procedural VR takes (.npz)
    gfnn gesture train --out runs/gesture [--data DIR] [--epochs N] [--resume]
    gfnn gesture evaluate runs/gesture/model.json [--test DIR --idle DIR] [--json]
    gfnn gesture export runs/gesture/model.json --onnx gesture.onnx
    gfnn gesture plot runs/gesture/model.json TAKE --out take.png
    gfnn gesture from-bvh clip.bvh take.npz [--segments strikes.csv]   mocap -> tracked take

Without ``--data``/``--test`` the commands use the procedural protocol of
:mod:`gfnn.gesture.dataset` (the same takes for every command given the same ``--seed``).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Optional

import typer

from gfnn.cliutil import FORCE, loss_text, note_no_validation, output_file, raw_export, refuse_to_replace, warnings_as_lines
from gfnn.cliutil import fail as _fail
from gfnn.fsutil import json_clean, write_json

app = typer.Typer(no_args_is_help=True, help="Gesture recognition of VR sword strikes (thesis §5.4).")


@app.command()
def generate(
    out: Path = typer.Argument(..., help="folder for the takes (.npz)"),
    takes: int = typer.Option(8, min=1, help="takes, one player each"),
    seconds: float = typer.Option(60.0, min=1.0, help="length of each take"),
    seed: int = typer.Option(0, help="seed of the procedural players and their strikes"),
    idle: bool = typer.Option(False, help="idle-only takes (no strikes), for false-trigger tests"),
) -> None:
    """Write procedural VR sword-fighting takes (head and hands at 90 Hz, labelled)."""
    from gfnn.gesture.procedural import generate_dataset
    from gfnn.gesture.recording import save_npz

    out.mkdir(parents=True, exist_ok=True)
    recs = generate_dataset(seed, takes, seconds, idle_only=idle, prefix="idle" if idle else "take")
    for r in recs:
        save_npz(r, out / f"{r.name}.npz")
    n = sum(len([s for s in r.segments() if s[0] != 8]) for r in recs)
    typer.echo(f"wrote {len(recs)} takes ({sum(r.seconds for r in recs):.0f} s, {n} strikes) to {out}")


@app.command("from-bvh")
def from_bvh(
    bvh: Path = typer.Argument(..., help="a BVH clip"),
    out: Path = typer.Argument(..., help="output take (.npz)"),
    segments: Optional[Path] = typer.Option(None, help="CSV of the strikes in the clip: a header row start_s,end_s,label, then one row per strike (seconds)"),
    units: str = typer.Option("cm", help="the BVH's length unit: cm or m"),
    head: Optional[str] = typer.Option(None, help="head joint (default: found by name)"),
    left: Optional[str] = typer.Option(None, help="left hand joint"),
    right: Optional[str] = typer.Option(None, help="right hand joint"),
) -> None:
    """Make a tracked take (head and hands at 90 Hz) from a mocap clip, for training on your mocap."""
    from gfnn.gesture.mocap import recording_from_motion
    from gfnn.gesture.recording import RecordingError, save_npz, scale_problem
    from gfnn.motion import load_bvh
    from gfnn.motion.bvh import BVHError

    output_file(out, "out", ".npz")
    try:
        with warnings_as_lines():            # a segment too short to keep, said as it is left out
            rec = recording_from_motion(load_bvh(bvh), head, left, right, units=units, segments=segments)
    except KeyError as exc:   # a --head/--left/--right joint the clip lacks (str() of a KeyError is its repr)
        _fail(f"{bvh}: {exc.args[0] if exc.args else exc} (pick the joints with --head, --left, --right)")
    except (RecordingError, BVHError, ValueError, OSError) as exc:
        _fail(str(exc))
    if (problem := scale_problem(rec, where=str(bvh))) is not None:
        typer.echo(f"warning: {problem}", err=True)
    save_npz(rec, out)
    n = len([s for s in rec.segments() if s[0] != 8])
    typer.echo(f"wrote {out}: {rec.seconds:.1f} s at {rec.fps:.0f} Hz, joints {', '.join(rec.meta['joints'])}, "
               f"{n} gesture{'' if n == 1 else 's'}")


def _data(data: Optional[Path], seed: int, val_fraction: float, label_onset: str = "windup", units: str = "cm"):
    from gfnn.gesture.augment import augment_all
    from gfnn.gesture.dataset import GestureDataConfig, load_takes, procedural_split, split_takes

    if data is None:
        cfg = GestureDataConfig(seed=seed, label_onset=label_onset)
        return (augment_all(procedural_split(cfg, "train"), seed, cfg.augment), procedural_split(cfg, "val"),
                {"source": "procedural", "protocol": cfg.to_dict(), "protocol_hash": cfg.hash()})
    train, val = split_takes(load_takes(data, units=units), val_fraction)
    return augment_all(train, seed), val, {"source": str(data), "takes": len(train) + len(val)}


@app.command()
def train(
    out: Path = typer.Option(Path("runs/gesture"), help="run folder: checkpoints, log, model.json"),
    data: Optional[Path] = typer.Option(None, help="folder of .npz/.csv takes (default: procedural protocol)"),
    epochs: int = typer.Option(200, min=1, help="passes over the training sequences (thesis: 10 000)"),
    seed: int = typer.Option(0, help="initialisation, batch order, augmentation (and the procedural protocol's) seed"),
    resume: bool = typer.Option(False, help="continue from the run folder's latest checkpoint"),
    force: bool = FORCE,
    threads: int = typer.Option(0, min=0, help="torch threads (0 = torch default)"),
    val_fraction: float = typer.Option(0.1, help="with --data: share of takes held out for validation"),
    units: str = typer.Option("cm", help="with --data: length unit of CSV takes, cm or m (.npz takes are cm)"),
    hidden: str = typer.Option("100,100", help="hidden channels per layer (thesis: 100,100)"),
    label_onset: str = typer.Option("windup", help="procedural data: button pressed at the 'windup' (protocol) or the 'cut'"),
    arch: str = typer.Option("dilated", help="'dilated' (the thesis's stack), or the designs it argues against: "
                             "'window' (flat 64-frame window MLP), 'frame' (single-frame MLP)"),
) -> None:
    """Train a recogniser with the thesis's architecture and loss (eq. 5.4-5.8)."""
    from gfnn.gesture.model import GestureNetConfig
    from gfnn.gesture.recording import RecordingError
    from gfnn.gesture.train import GestureTrainConfig, train_gesture

    refuse_to_replace(out, resume=resume, force=force)
    try:
        with warnings_as_lines():
            tr, val, info = _data(data, seed, val_fraction, label_onset, units)
        sizes = tuple(int(h) for h in hidden.split(","))
        net_cfg = GestureNetConfig(hidden=sizes, arch=arch)
        cfg = GestureTrainConfig(epochs=epochs, seed=seed, num_threads=threads)
    except (RecordingError, ValueError) as exc:
        _fail(str(exc))
    note_no_validation(val, val_fraction, info.get("takes"))
    if data is not None:
        _note_missing_classes(tr)
    _, result, path = train_gesture(tr, val, net_cfg, cfg, out_dir=out, resume=resume, meta={"data": info})
    typer.echo(f"trained {result.step} steps (loss {result.loss:.4f}, val {loss_text(result.val_loss)}); model: {path}")


def _note_missing_classes(takes) -> None:
    """Say on stderr which strike directions the training takes never show (the class-weighted
    loss gives them weight 0: the recogniser cannot learn them)."""
    import numpy as np

    from gfnn.gesture.recording import LABELS, NONE

    seen = np.zeros(len(LABELS), dtype=bool)
    for r in takes:
        seen[np.unique(r.labels)] = True
    missing = [LABELS[k] for k in range(len(LABELS)) if k != NONE and not seen[k]]
    if len(missing) == len(LABELS) - 1:
        typer.echo("warning: the training takes hold no strike at all (every frame is No gesture): the recogniser "
                   "will learn nothing but No gesture; check the label/button columns", err=True)
    elif missing:
        typer.echo(f"warning: the training takes show no {', '.join(missing)} strike: the recogniser cannot learn "
                   f"{'it' if len(missing) == 1 else 'them'} (the class-weighted loss gives a missing class weight 0)",
                   err=True)


def _eval_sets(test: Optional[Path], idle: Optional[Path], seed: int, label_onset: str = "windup", units: str = "cm"):
    from gfnn.gesture.dataset import GestureDataConfig, load_takes, procedural_split

    cfg = GestureDataConfig(seed=seed, label_onset=label_onset)
    t = load_takes(test, units=units) if test else procedural_split(cfg, "test")
    i = load_takes(idle, units=units) if idle else ([] if test else procedural_split(cfg, "idle"))
    return t, i


@app.command()
def evaluate(
    model: Path = typer.Argument(..., help="model.json of a trained recogniser"),
    test: Optional[Path] = typer.Option(None, help="folder of labelled test takes (default: protocol)"),
    idle: Optional[Path] = typer.Option(None, help="folder of idle-only takes for false triggers"),
    seed: int = typer.Option(0, help="protocol seed (procedural test takes)"),
    as_json: bool = typer.Option(False, "--json", help="print the full JSON"),
    out: Optional[Path] = typer.Option(None, help="also write the JSON here"),
    label_onset: str = typer.Option("windup", help="procedural data: button pressed at the 'windup' (protocol) or the 'cut'"),
    units: str = typer.Option("cm", help="length unit of CSV takes in --test/--idle, cm or m"),
) -> None:
    """Table 5-1 (precision, recall, most correct per class), progress error, false triggers."""
    from gfnn.gesture.evaluate import evaluate as run
    from gfnn.gesture.recording import RecordingError
    from gfnn.gesture.runtime import load_gesture_model
    from gfnn.io.modelfile import ModelFileError

    if out is not None:
        output_file(out, "--out", ".json")
    try:
        m = load_gesture_model(model)
        with warnings_as_lines():
            t, i = _eval_sets(test, idle, seed, label_onset, units)
    except (RecordingError, ModelFileError, ValueError) as exc:
        _fail(str(exc))
    res = run(m, t, i)
    if out:
        write_json(out, res)
    if as_json:
        typer.echo(json.dumps(json_clean(res), indent=1))
        return
    typer.echo(f"{'class':<12}{'examples':>9}{'precision':>11}{'recall':>8}{'most correct':>14}")
    for k, v in res["classes"].items():
        f = lambda x: "-" if x is None else f"{x:.3f}"  # noqa: E731
        typer.echo(f"{k:<12}{v['examples']:>9}{f(v['precision']):>11}{f(v['recall']):>8}"
                   f"{f(v['most_correct']):>14}")
    ft = res["false_triggers_per_idle_min"]
    typer.echo(f"progress MAE (middle half) {res['progress_mae_mid']:.3f}; false triggers per idle minute "
               + ("not measured (no idle takes: --idle DIR)" if ft is None else f"{ft:.2f}"))


@app.command()
def export(
    model: Path = typer.Argument(..., help="model.json of a trained recogniser"),
    onnx: Path = typer.Option(..., help="output .onnx file"),
    opset: int = typer.Option(15, help="ONNX opset version"),
) -> None:
    """ONNX with normalisation and output heads inside (input: raw feature window)."""
    from gfnn.gesture.export import export_gesture_onnx
    from gfnn.io.modelfile import ModelFileError

    output_file(onnx, "--onnx", ".onnx")
    try:
        p = export_gesture_onnx(model, onnx, opset)
    except (ModelFileError, ValueError) as exc:
        _fail(str(exc))
    typer.echo(f"wrote {p}")


@app.command("export-bin")
def export_bin(
    model: Path = typer.Argument(..., help="model.json of a trained recogniser (or its run folder)"),
    out: Path = typer.Option(..., "--out", help="output folder"),
    float16: bool = typer.Option(False, "--float16", help="also write float16 layer weights"),
) -> None:
    """Raw little-endian .bin tensors + manifest.json, for engines that run the layers by hand."""
    from gfnn.gesture.export import export_gesture_bin

    man = raw_export(export_gesture_bin, model, out, float16)
    typer.echo(f"  {len(man['layers'])} layers; an engine keeps the last {man['receptive_field']} feature frames")


@app.command()
def plot(
    model: Path = typer.Argument(..., help="model.json of a trained recogniser"),
    take: Path = typer.Argument(..., help="a take (.npz or .csv)"),
    out: Path = typer.Option(Path("gesture_take.png"), help="output image (.png, .jpg, .svg or .pdf)"),
    seconds: float = typer.Option(20.0, help="plot the first this many seconds"),
    units: str = typer.Option("cm", help="length unit of a CSV take, cm or m (.npz takes are cm)"),
) -> None:
    """Timeline of true vs recognised gestures and progress for one take."""
    from gfnn.gesture.evaluate import predict_take
    from gfnn.gesture.plots import plot_take
    from gfnn.gesture.recording import RecordingError, load_csv, load_npz, scale_problem
    from gfnn.gesture.runtime import load_gesture_model
    from gfnn.io.modelfile import ModelFileError

    output_file(out, "--out", ".png", ".jpg", ".jpeg", ".svg", ".pdf")
    try:
        m = load_gesture_model(model)
        rec = load_npz(take) if take.suffix == ".npz" else load_csv(take, units=units)
    except (RecordingError, ModelFileError) as exc:
        _fail(str(exc))
    if (problem := scale_problem(rec)) is not None:
        typer.echo(f"warning: {problem}", err=True)
    try:
        pred, _, prog = predict_take(m, rec)
    except ValueError as exc:              # a take at another rate than the model's
        _fail(f"{take}: {exc}")
    plot_take(rec, pred, prog, out, seconds=seconds)
    typer.echo(f"wrote {out}")
