"""``gfnn locomotion``: train, bake, roll out and evaluate quadruped controllers (thesis ch. 4).

    gfnn locomotion train --model {gfnn,mann8,mann9,mlp} --data {synthetic,dog,PATH} \\
        --steps N --out DIR [--resume]
    gfnn locomotion bake DIR/model.json --sizes 7 --mode linear --out DIR/linear7
    gfnn locomotion rollout DIR/model.json --seconds 20 --direction 0.5 --speed 150 --bvh out.bvh
    gfnn locomotion evaluate DIR/model.json --out DIR/eval [--free-minutes 10]
    gfnn locomotion data --data synthetic --out DIR/data_plots     # figs. 4-4, 4-5, KDE summary
    gfnn locomotion features | path --out path.png
    gfnn locomotion play DIR/model.json [DIR2/model.json ...]      # drive them in the browser

Defaults are the thesis's (Adam lr 1e-4, 300 000 steps, batch 32, dropout 0.3, L2 1.0,
3x3 grid, 512x2 experts, MANN gating 32x2 on 17 features); see ``docs/locomotion.md``.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
from pathlib import Path
from typing import Optional

import typer

from gfnn.cliutil import FORCE, fail, int_list, listen_error, output_file, refuse_to_replace
from gfnn.fsutil import atomic_write_text
from gfnn.fsutil import json_clean as _clean
from gfnn.fsutil import write_json as _write_json

app = typer.Typer(no_args_is_help=True, help="Quadruped locomotion controller (thesis ch. 4).")

# the controller options that `rollout` and `stream` share (ControllerConfig fields, gfnn.locomotion.controller)
LIMIT_TURN = typer.Option(False, help="turn at most at the data's rate (model file envelope)")
LIMIT_ACCEL = typer.Option(False, help="change speed at most at the data's acceleration")
CLAMP_GAMMA = typer.Option(False, help="GFNN: clamp the grid coordinate into the data's support "
                                       "(model file's gamma_support; recommended for live use)")
START_ASSIST = typer.Option(0.0, min=0.0, help="cm/s requested for 0.5 s when a still character is asked to move "
                            "slower than this (0: off; 150 started the dog models and the synthetic GFNNs tried, "
                            "not the synthetic MANN 8: docs/results/locomotion_start_assist.md)")
BLAS_THREADS = typer.Option(1, min=0, help="OpenBLAS threads for the per-frame inference (1 is fastest frame by "
                                           "frame; 0: leave the library's default)")


@app.command()
def train(
    model: str = typer.Option("gfnn", help="gfnn, mann8, mann9 or mlp"),
    data: str = typer.Option("synthetic", help="synthetic, dog, a dataset TOML or a BVH folder"),
    steps: int = typer.Option(300_000, min=1, help="optimizer steps (thesis: 300 000)"),
    out: Path = typer.Option(..., help="output folder (checkpoints, logs, model file)"),
    resume: bool = typer.Option(False, help="continue from the latest checkpoint in --out"),
    force: bool = FORCE,
    seed: int = typer.Option(0, help="model initialisation / batch / dropout seed"),
    seeds: str = typer.Option("", help="several seeds trained at once (e.g. 0,1,2): OUT/seed<k>/model.json"),
    data_seed: int = typer.Option(0, help="generator seed (synthetic) or split seed; KDE seed"),
    test_fraction: Optional[float] = typer.Option(None, help="dog or a bare BVH folder: fraction of whole takes held "
                                                             "out (default 0.15; a TOML's split table and a convert-dog "
                                                             "folder's split.json win)"),
    minutes: float = typer.Option(20.0, help="synthetic training minutes"),
    test_minutes: float = typer.Option(3.5, help="synthetic test minutes"),
    batch_size: int = typer.Option(32, min=1, help="examples per step (thesis: 32)"),
    lr: float = typer.Option(1e-4, help="Adam learning rate (thesis: 1e-4)"),
    l2: float = typer.Option(1.0, help="L2 lambda (mean reading: lambda * mean(theta^2))"),
    grid_smoothness: float = typer.Option(0.0, help="GFNN: lambda_s of the penalty on neighbouring experts' weight "
                                                    "differences (ours, mean reading; 0: off; docs/training.md)"),
    dropout: float = typer.Option(0.3, help="dropout rate of the expert layers (thesis: 0.3)"),
    hidden: str = typer.Option("512,512", help="expert hidden layers"),
    grid: str = typer.Option("3,3", help="GFNN grid (direction, velocity)"),
    periodic_direction: bool = typer.Option(False, help="periodic direction axis (default clamped)"),
    v_max: float = typer.Option(300.0, help="VMax of eq. 4.3 (cm/s)"),
    a_max_deg: float = typer.Option(180.0, "--a-max", help="direction axis span +-A_max (degrees; 180 = eq. 4.3)"),
    fit_axes: bool = typer.Option(False, help="VMax and A_max from the training data (99th percentiles)"),
    fit_envelope: bool = typer.Option(False, help="direction span per speed band from the training data "
                                                  "(99th percentile of |A| per tenth of VMax; replaces A_max)"),
    restructure: Optional[bool] = typer.Option(None, "--restructure/--no-restructure",
                                               help="KDE restructuring (default: GFNN yes, MANN/MLP no)"),
    kde_n: int = typer.Option(30_000, help="restructured dataset size"),
    pooling: str = typer.Option("block", help="std pooling: block (PFNN), component or none"),
    mirror: bool = typer.Option(False, help="add mirrored training takes"),
    val_every: int = typer.Option(5_000, help="steps between validation losses (train_log.csv)"),
    checkpoint_every: int = typer.Option(5_000, help="steps between checkpoints (what --resume continues from)"),
    log_every: int = typer.Option(500, help="steps between training-loss rows in train_log.csv"),
    threads: int = typer.Option(0, min=0, help="torch threads (0: torch's default, every core; 1 for trainings "
                                "side by side, as locomotion experiment runs them)"),
    progress: bool = typer.Option(True, help="progress bar"),
    device: str = typer.Option("cpu", help="torch device (cpu, cuda)"),
):
    """Train a locomotion model and save OUT/model.json + .safetensors and OUT/run.json."""
    from gfnn.locomotion.dataset import split_decided_by
    from gfnn.locomotion.train import LocomotionTrainConfig, train_locomotion

    if test_fraction is not None and (decider := split_decided_by(data)) is not None:
        _say(f"note: --test-fraction {test_fraction:g} is not used: {decider} decides the split "
             "(run.json's data.source records the split used)")
    test_fraction = 0.15 if test_fraction is None else test_fraction
    if fit_axes and a_max_deg != 180.0:
        raise typer.BadParameter("--a-max and --fit-axes exclude each other (--fit-axes takes A_max from the data)")
    if fit_envelope and (fit_axes or a_max_deg != 180.0):
        raise typer.BadParameter("--fit-envelope replaces the direction span: it excludes --fit-axes and --a-max")
    try:
        cfg = LocomotionTrainConfig(
            model=model, data=data, steps=steps, seed=seed, data_seed=data_seed, test_fraction=test_fraction,
            minutes=minutes,
            test_minutes=test_minutes, batch_size=batch_size, lr=lr, l2=l2, grid_smoothness=grid_smoothness,
            dropout=dropout,
            hidden=int_list(hidden, "--hidden"), grid=int_list(grid, "--grid"), periodic_direction=periodic_direction,
            v_max=v_max, a_max=math.pi if a_max_deg == 180.0 else math.radians(a_max_deg), fit_axes=fit_axes, fit_envelope=fit_envelope,
            restructure=restructure, kde_n=kde_n, pooling=pooling, mirror=mirror,
            val_every=val_every, checkpoint_every=checkpoint_every, log_every=log_every,
            num_threads=threads, progress=progress, device=device)
    except ValueError as exc:
        raise typer.BadParameter(str(exc)) from None
    seed_list = _ints_or_zero(seeds, "--seeds") if seeds else None
    refuse_to_replace(*([out / f"seed{s}" for s in seed_list] if seed_list else [out]), resume=resume, force=force)
    _say(f"preparing the {data} data (features, grid coordinates{', KDE restructuring' if cfg.use_restructure else ''};"
         f" cached in {out / 'data.npz'})...")
    with _cleanup_if_failed(out):
        if seed_list:
            from gfnn.locomotion.train import train_seeds

            r = _or_fail("cannot train", lambda: train_seeds(cfg, seed_list, out, resume=resume))
            typer.echo(json.dumps(_clean([{k: run[k] for k in ("model_file", "parameters", "steps", "val_loss")}
                                          for run in r["runs"]]), indent=1))
            return
        r = _or_fail("cannot train", lambda: train_locomotion(cfg, out, resume=resume))
    typer.echo(json.dumps(_clean({k: r[k] for k in ("model_file", "parameters", "steps", "loss", "val_loss",
                                                    "wall_time_s", "restructure")}), indent=1))


# what a user's data, model file or folder gets wrong: reported as one line, exit 2 (any other
# exception still shows its traceback; GFNN_TRACEBACK=1 shows it for these too)
_USER_ERRORS = (ValueError, FileNotFoundError, NotADirectoryError, PermissionError, IsADirectoryError)


def _say(msg: str) -> None:
    """A progress line on stderr (stdout carries the command's JSON)."""
    typer.echo(msg, err=True)


def _or_fail(what: str, job):
    """``job()``, with the errors of :data:`_USER_ERRORS` as ``what: message`` and exit code 2."""
    try:
        return job()
    except _USER_ERRORS as exc:
        if os.environ.get("GFNN_TRACEBACK"):
            raise
        fail(f"{what}: {exc}")


@contextlib.contextmanager
def _cleanup_if_failed(out: Path):
    """Remove ``out`` again if this command created it and leaves it empty (a failed start)."""
    existed = out.exists()
    try:
        yield
    finally:
        if not existed and out.is_dir() and not any(out.iterdir()):
            out.rmdir()


@app.command()
def bake(
    model_file: Path = typer.Argument(..., help="a cubic GFNN locomotion model file"),
    sizes: str = typer.Option("7", help="dense grid, e.g. 7 or 7,7"),
    mode: str = typer.Option("linear", help="linear or constant"),
    out: Path = typer.Option(..., help="output model path (without suffix)"),
):
    """Bake a cubic GFNN to a denser linear/constant grid (eq. 3.9-3.10)."""
    from gfnn.locomotion.train import bake_model_file

    s = int_list(sizes, "--sizes")
    p = bake_model_file(model_file, s[0] if len(s) == 1 else s, mode, out)
    typer.echo(str(p))


@app.command()
def prune(
    run_dir: Path = typer.Argument(..., help="a trained GFNN run folder (model.json, data.npz, run.json)"),
    out: Path = typer.Option(..., help="output model path (without suffix)"),
    threshold: float = typer.Option(0.01, help="an expert whose mean |blend weight| over the trained-on "
                                               "draw is below this is replaced"),
):
    """Replace a GFNN's unsupported experts by the nearest supported one along the direction
    axis (entry gfnn_cubic_3x3_pruned; gfnn.locomotion.experts.prune_model_file)."""
    from gfnn.locomotion.experts import prune_model_file

    if not 0.0 <= threshold <= 1.0:
        raise typer.BadParameter(f"--threshold is a blend weight in [0, 1], got {threshold}")
    try:
        p, mapping = prune_model_file(run_dir, out, threshold)
    except (ValueError, FileNotFoundError) as exc:
        raise typer.BadParameter(str(exc)) from None
    typer.echo(json.dumps({"model_file": str(p), "replaced": {str(e): v for e, v in mapping.items()}}))


@app.command()
def rollout(
    model_file: Path = typer.Argument(..., help="a locomotion model file (gfnn locomotion train)"),
    seconds: float = typer.Option(20.0, min=0.0, help="length of the rollout"),
    direction: float = typer.Option(0.0, help="requested world direction (rad, 0 = +z)"),
    speed: float = typer.Option(100.0, help="requested speed (cm/s)"),
    random_seed: Optional[int] = typer.Option(None, help="random stick control with this seed instead"),
    bvh: Optional[Path] = typer.Option(None, help="write the rollout as BVH"),
    json_out: bool = typer.Option(False, "--json", help="print the report as one line of JSON (default: indented)"),
    limit_turn: bool = LIMIT_TURN,
    limit_accel: bool = LIMIT_ACCEL,
    clamp_gamma: bool = CLAMP_GAMMA,
    start_assist: float = START_ASSIST,
    blas_threads: int = BLAS_THREADS,
):
    """Run the controller with a constant stick (or random control) and report."""
    import numpy as np

    from gfnn.locomotion.controller import ControllerConfig, RandomStick, Stick, save_rollout_bvh
    from gfnn.locomotion.evaluate import actual_speed

    c = _controller(model_file, _controller_config(ControllerConfig, limit_turn=limit_turn, limit_accel=limit_accel,
                                                   clamp_gamma=clamp_gamma, start_assist=start_assist), blas_threads)
    ctrl = RandomStick(random_seed, fps=c.spec.fps) if random_seed is not None else Stick(direction, speed)
    frames = c.rollout(ctrl, int(round(seconds * c.spec.fps)))
    roots = np.stack([f.root for f in frames])
    rep = {**c.report.to_dict(), "final_root": roots[-1].tolist(), "final_yaw": c.yaw,
           "speed_median_1s": float(np.median(actual_speed(roots, c.spec.fps)))}
    if bvh is not None:
        if c.skeleton is None:
            raise typer.BadParameter("the model file has no skeleton in meta.locomotion; cannot write BVH")
        rep["bvh"] = str(save_rollout_bvh(frames, c.skeleton, bvh, c.spec.fps))
    typer.echo(json.dumps(_clean(rep), indent=None if json_out else 1))


@app.command()
def evaluate(
    model_file: Path = typer.Argument(..., help="a locomotion model file (gfnn locomotion train)"),
    out: Path = typer.Option(..., help="output folder: eval.json, plots, BVH"),
    free_minutes: float = typer.Option(10.0, min=0.0, help="minutes of each free rollout (0: skip)"),
    free_seeds: str = typer.Option("0,1,2", help="random-control seeds of the free rollouts"),
    bvh: bool = typer.Option(True, help="write the evaluation lap as BVH"),
    name: str = typer.Option("", help="model name in plots/JSON (default: the file stem's folder)"),
    rolling_start: Optional[Path] = typer.Option(
        None, help="a run's data.npz: start the lap from its rolling start (the training example closest to "
                   "straight-line motion at 60 cm/s; protocol setting 'rolling') instead of the start pose"),
    limits: bool = typer.Option(False, help="controller turn-rate and acceleration limits from the data (setting 'limited')"),
    start_test: bool = typer.Option(False, help="also run the standstill start test"),
    clamp_gamma: bool = typer.Option(False, help="GFNN: clamp the grid coordinate into the data's support "
                                                 "(setting 'clamped'; support from the model file, else from "
                                                 "--rolling-start's data file)"),
):
    """Evaluation lap (Table 4-2 statistics, fig. 4-7) + motion quality + free rollouts."""
    from gfnn.io.modelfile import read_header
    from gfnn.locomotion.experiment import data_gamma_support, evaluate_job, rolling_start_input, setting_name

    if rolling_start is not None and not rolling_start.is_file():
        raise typer.BadParameter(f"{rolling_start}: no such data file (expected a run's data.npz)")
    try:
        x0 = rolling_start_input(rolling_start) if rolling_start is not None else None
    except ValueError as exc:   # not a run's data.npz: named by LocomotionData.load
        raise typer.BadParameter(f"--rolling-start: {exc}") from None
    support = None
    if clamp_gamma:
        meta = (read_header(model_file)[0].get("meta") or {}).get("locomotion") or {}
        if not meta.get("gamma_support") and rolling_start is None:
            raise typer.BadParameter("--clamp-gamma: the model file has no gamma_support; pass --rolling-start DATA.npz")
        support = data_gamma_support(rolling_start, model_file)
    setting = setting_name("rolling" if x0 is not None else "idle", limits, clamp_gamma)
    res = _or_fail("cannot evaluate", lambda: evaluate_job(
        model_file, out, free_minutes, _ints_or_zero(free_seeds), name=name, bvh=bvh, start_input=x0, limits=limits,
        start_test_too=start_test, setting=setting, gamma_support=support, say=_say))
    typer.echo(json.dumps(_clean({k: res[k] for k in ("path", "speed", "completed", "lap_time_s")}), indent=1))


def _controller_config(cls, **fields):
    """A ControllerConfig from CLI options, its validation errors as CLI errors."""
    try:
        return cls(**fields)
    except ValueError as exc:
        hint = "--start-assist" if str(exc).startswith("start_assist") else None
        raise typer.BadParameter(str(exc), param_hint=hint) from None


def _controller(model_file: Path, config, blas_threads: int = 0):
    """A controller on the model file, with the config's requirements reported as CLI errors;
    ``blas_threads`` > 0 sets OpenBLAS's thread count (0 leaves it)."""
    from gfnn.locomotion.controller import load_controller

    try:
        return load_controller(model_file, config=config, blas_threads=blas_threads or None)
    except ValueError as exc:
        raise typer.BadParameter(str(exc)) from None


def _ints_or_zero(text: str, what: str = "seeds") -> list[int]:
    """Comma-separated seeds (``""``: none)."""
    return list(int_list(text, what, positive=False, sizes=False)) if text.strip() else []


@app.command("data")
def data_cmd(
    data: str = typer.Option("synthetic", help="synthetic, dog, a dataset TOML or a BVH folder (as train's --data)"),
    out: Path = typer.Option(..., help="folder for gamma.png (fig. 4-4), density.png (fig. 4-5), kde.json"),
    minutes: float = typer.Option(20.0, help="synthetic: minutes of training data"),
    seed: int = typer.Option(0, help="generator (synthetic) or split seed, and the KDE draw's"),
    kde_n: int = typer.Option(30_000, help="restructured dataset size (eq. 4.4-4.5)"),
    v_max: float = typer.Option(300.0, help="VMax of eq. 4.3 (cm/s)"),
    axes_from: Optional[Path] = typer.Option(None, exists=True, dir_okay=False, help="a GFNN model file: its grid coordinates (fitted axes, "
                                                        "--a-max, the direction envelope) instead of eq. 4.1-4.3 "
                                                        "with --v-max"),
):
    """Grid-coordinate plots of a dataset (fig. 4-4: all examples, then one panel per gait of
    the procedural data or per take of a real one), its KDE restructuring (fig. 4-5, summary)
    and the duty factors per speed band (the contact-pattern reference for rollouts)."""
    import numpy as np

    from gfnn.locomotion.dataset import build_dataset
    from gfnn.locomotion.evaluate import plot_density, plot_gamma
    from gfnn.locomotion.gamma import locomotion_gamma
    from gfnn.locomotion.kde import restructure

    gfn = None
    if axes_from is not None:   # checked before the (slow) dataset is built
        from gfnn.runtime import load_runtime

        gfn = getattr(load_runtime(axes_from), "gamma_fn", None)
        if gfn is None or getattr(gfn, "external", False):
            raise typer.BadParameter(f"{axes_from}: not a GFNN model file with a built-in grid coordinate")
    _say(f"building the {data} dataset...")
    d = _or_fail("cannot read the data", lambda: build_dataset(data, minutes=minutes, seed=seed))
    if gfn is not None:
        g = np.asarray(gfn.numpy(d.x_train.astype(np.float32), None), dtype=np.float64)
    else:
        g = locomotion_gamma(d.spec, v_max).numpy(d.x_train, None)
    groups = {"all": g}
    if data == "synthetic":   # one panel per gait, as fig. 4-4 has one per action
        from gfnn.motion.procedural import GeneratorConfig, generate

        lab = generate(minutes=minutes, seed=seed, config=GeneratorConfig(fps=d.spec.fps)).labels
        gait = lab.gait[d.frame_train]
        for k, name in enumerate(lab.gait_names):
            if np.any(gait == k):
                groups[name] = g[gait == k]
    for i, n in enumerate(d.clips_train):
        if len(d.clips_train) > 1 and i < 8:
            groups[n] = g[d.clip_train == i]
    r = restructure(g, kde_n, seed)
    plot_gamma(out / "gamma.png", groups)
    plot_density(out / "density.png", g, g[r.indices])
    from gfnn.locomotion.evaluate import dataset_contact_profile

    contacts = dataset_contact_profile(data, minutes=minutes, seed=seed)
    _write_json(out / "kde.json", {"data": d.summary(), "kde": r.summary(),
                                   "gamma_mean": g.mean(0).tolist(), "gamma_sd": g.std(0).tolist(),
                                   "contact_reference": contacts["duty_by_speed"]})
    typer.echo(json.dumps(_clean(r.summary()), indent=1))


@app.command()
def features():
    """Print the input/output layouts (blocks, sizes, offsets) and the MANN gating columns."""
    from gfnn.locomotion.features import input_layout, output_layout
    from gfnn.locomotion.train import mann_gating_features

    for title, lay in (("input", input_layout()), ("output", output_layout())):
        typer.echo(f"{title}: {lay.size} columns")
        for b in lay.blocks:
            typer.echo(f"  {b.name:10s} offset {b.offset:4d} size {b.size:4d}")
    typer.echo(f"MANN gating features (17): {mann_gating_features()}")


@app.command()
def path(out: Path = typer.Option(Path("path.png"), help="PNG of the evaluation path (fig. 4-6a)")):
    """Plot the fixed evaluation path with progress marks and requested speed."""
    from gfnn.locomotion.evaluate import plot_path

    output_file(out, "--out", ".png", ".jpg", ".jpeg", ".svg", ".pdf")
    typer.echo(str(plot_path(out)))


@app.command()
def experiment(
    root: Path = typer.Option(Path("runs/locomotion"), help="folder of the jobs (resumable)"),
    datasets: str = typer.Option("synthetic,dog", help="comma-separated datasets of the protocol"),
    entries: str = typer.Option("", help="comma-separated entries (default: all of the protocol)"),
    seeds: str = typer.Option("", help="seeds for every entry (default: protocol: 0-2, 0-5 headline)"),
    steps: int = typer.Option(300_000, help="schedule (record shorter ones in the results)"),
    free_minutes: float = typer.Option(10.0, min=0.0, help="minutes of each free rollout (protocol: 10)"),
    dry_run: bool = typer.Option(False, help="print the job list with each job's state only"),
    ensemble: bool = typer.Option(False, help="train all seeds of an entry in one process first (waits for "
                                  "busy members, whatever --skip-busy says)"),
    threads: int = typer.Option(1, min=1, help="torch threads per training (1: one job per core side by side)"),
    settings: str = typer.Option("", help="evaluation settings in the order to run them (default: all: "
                                 "rolling,idle,limited,clamped); a second process given another order "
                                 "shares the evaluations (each setting is locked while evaluated)"),
    skip_recorded: bool = typer.Option(False, help="skip jobs the run ledger already holds, and jobs whose "
                                       "recorded model is not here (they would train a new model of a "
                                       "recorded seed)"),
    skip_busy: bool = typer.Option(False, help="skip a job another process is training (and a setting it is "
                                   "evaluating) instead of waiting: N processes with --threads 1 then "
                                   "share one queue, one per core"),
    ledger: Path = typer.Option(Path("benchmarks/results/locomotion_runs.json"),
                                help="the run ledger --skip-recorded and --dry-run read (default: the gfnn "
                                     "checkout's, relative to the current folder)"),
):
    """Run the pre-registered matrix job by job (docs/results/locomotion_protocol.md).

    --dry-run prints each job's state (done, recorded, lost, busy, to do). Several workers
    on one machine: start this command once per core with --threads 1 --skip-busy (and
    --skip-recorded to leave the ledger's runs alone)."""
    from gfnn.locomotion.experiment import (ENTRIES, EVAL_SETTINGS, Busy, check_settings, job_status, plan,
                                            run_job, train_groups)
    from gfnn.locomotion.ledger import load_ledger

    ents = [e for e in entries.split(",") if e] or list(ENTRIES)
    sds = tuple(_ints_or_zero(seeds)) if seeds else None
    jobs = plan([d for d in datasets.split(",") if d], ents, sds, steps)
    try:
        order = check_settings(tuple(x for x in settings.split(",") if x) or tuple(EVAL_SETTINGS))
    except ValueError as e:
        raise typer.BadParameter(str(e), param_hint="--settings") from None
    if skip_recorded and not ledger.is_file():
        raise typer.BadParameter(f"{ledger}: no such file (run from the repository root or pass --ledger); without "
                                 "it every recorded run would be trained again", param_hint="--ledger")
    try:
        runs = load_ledger(ledger) if (skip_recorded or dry_run) else {}
    except ValueError as e:
        raise typer.BadParameter(str(e), param_hint="--ledger") from None
    if skip_recorded:
        jobs = [j for j in jobs if job_status(j, root, runs, order)[0] not in ("recorded", "lost")]
    if ensemble and not dry_run:
        for ds, entry, group in train_groups(jobs, root, num_threads=threads):
            typer.echo(f"trained {ds} {entry} seeds {group} together")
    for j in jobs:
        head = f"{j.dataset:9s} {j.entry:26s} seed {j.seed} steps {j.steps} -> {j.folder(root)}"
        if dry_run:
            state, detail = job_status(j, root, runs, order)
            typer.echo(f"{head}  [{state}: {detail}]")
            continue
        typer.echo(head)
        try:
            r = run_job(j, root, free_minutes, settings=order, num_threads=threads, wait=not skip_busy)
        except Busy as e:
            typer.echo(f"   skipped: {e}")
            continue
        if r:
            typer.echo(f"   path mean {r['path']['mean']:.1f} cm, speed mean {r['speed']['mean']:.1f} cm/s")


@app.command()
def report(
    root: Path = typer.Option(Path("runs/locomotion"), help="folder of the experiment's jobs"),
    json_out: Path = typer.Option(Path("benchmarks/results/locomotion.json"), "--json",
                                  help="results JSON to write (SPEC keys; the default is the gfnn checkout's, "
                                       "relative to the current folder: point it elsewhere for your own runs)"),
    page: Path = typer.Option(Path("docs/results/locomotion.md"), help="results page to write (as --json: the "
                              "checkout's by default)"),
    datasets: str = typer.Option("synthetic,dog", help="comma-separated datasets to report"),
    table41: bool = typer.Option(True, help="measure Table 4-1 on the seed-0 models, else the lowest trained seed's (about a minute)"),
    discussion: Path = typer.Option(Path("benchmarks/locomotion_discussion.md"),
                                    help="hand-written discussion appended to the page (if it exists)"),
):
    """Aggregate finished jobs into locomotion.json (SPEC keys), judge the claims by the
    protocol's rules, measure Table 4-1, draw figs. 4-6a/4-7, and write the results page."""
    from gfnn.locomotion.report import write_report

    write_report(root, json_out, page, [d for d in datasets.split(",") if d], table41=table41,
                 discussion=discussion)
    typer.echo(f"{json_out}\n{page}")


@app.command("table41")
def table41(
    models: list[str] = typer.Argument(..., help="NAME=MODEL_FILE pairs"),
    repeats: int = typer.Option(200, min=1, help="timed frames per model and runtime"),
    threads: int = typer.Option(1, help="torch threads"),
):
    """Table 4-1: parameters, flops, ms per frame (numpy, torch), memory, in one process."""
    import torch

    from gfnn.locomotion.experiment import measure_table_4_1

    torch.set_num_threads(threads)
    pairs = {}
    for m in models:
        if "=" not in m:
            raise typer.BadParameter(f"expected NAME=MODEL_FILE, got {m!r}")
        k, v = m.split("=", 1)
        pairs[k] = v
    from gfnn.io.modelfile import ModelFileError

    try:
        res = measure_table_4_1(pairs, repeats)
    except (ModelFileError, ValueError) as exc:
        fail(f"cannot measure: {exc}")
    typer.echo(json.dumps(_clean(res), indent=1))


@app.command()
def render(
    bvh_files: list[Path] = typer.Argument(..., help="rollout BVH files (e.g. DIR/eval/evaluation_lap.bvh)"),
    out: Path = typer.Option(..., help="GIF (or MP4) path"),
    names: str = typer.Option("", help="comma-separated labels (default: the part of each path that differs, "
                                       "e.g. the entry of runs/.../<entry>/seed0/eval/evaluation_lap.bvh)"),
    seconds: float = typer.Option(20.0, help="length of the video"),
    start: float = typer.Option(0.0, help="first second of the rollouts drawn"),
    fps: float = typer.Option(12.0, help="output frame rate (frame skipping; playback stays real time)"),
):
    """Render rollouts side by side, one panel and camera each (e.g. GFNN and MANN on the
    evaluation path)."""
    from gfnn.locomotion.dataset import skeleton_dict
    from gfnn.locomotion.evaluate import render_side_by_side
    from gfnn.motion import load_bvh
    from gfnn.motion.bvh import BVHError

    labels = [n for n in names.split(",") if n] or distinct_labels(bvh_files)
    if len(labels) != len(bvh_files):
        raise typer.BadParameter("give one name per BVH file")
    output_file(out, "--out", ".gif", ".mp4")
    try:
        motions = [load_bvh(p) for p in bvh_files]
    except (BVHError, OSError) as exc:
        fail(f"cannot render: {exc}")
    empty = [str(p) for p, m in zip(bvh_files, motions) if m.num_frames == 0]
    if empty:
        fail(f"cannot render: {empty[0]} has no frames")
    pos = {lab: m.global_positions() for lab, m in zip(labels, motions)}
    typer.echo(str(render_side_by_side(pos, skeleton_dict(motions[0].skeleton), out, motions[0].fps, seconds,
                                       start, fps)))


def distinct_labels(paths: list[Path]) -> list[str]:
    """Labels for files from the part of their paths that differs: the folders and name left
    when the parts all share at the end and at the start are dropped (``.../gfnn_cubic_3x3/
    seed0/eval/evaluation_lap.bvh`` and ``.../mann8/seed0/eval/...`` give ``gfnn_cubic_3x3``
    and ``mann8``); one file: its run folder's name; the same path twice: numbered."""
    if len(paths) == 1:
        p = Path(paths[0])
        return [p.parent.parent.name or p.stem]
    parts = [list(Path(p).resolve().with_suffix("").parts) for p in paths]
    while all(len(q) > 1 for q in parts) and len({q[-1] for q in parts}) == 1:
        for q in parts:
            q.pop()
    while all(len(q) > 1 for q in parts) and len({q[0] for q in parts}) == 1:
        for q in parts:
            q.pop(0)
    labels = ["/".join(q) for q in parts]
    if len(set(labels)) < len(labels):   # the same file more than once
        labels = [f"{Path(p).stem} ({i + 1})" for i, p in enumerate(paths)]
    return labels


#: warnings of each kind that ``stream`` prints in full before only counting them
STREAM_WARNINGS_SHOWN = 3


@app.command()
def stream(
    model_file: Path = typer.Argument(..., help="a locomotion model file (gfnn locomotion train)"),
    frames: int = typer.Option(0, help="frames to emit (0: one per control line / until stdin closes)"),
    realtime: bool = typer.Option(False, help="live mode: emit at the model's frame rate, control read as it comes"),
    precision: int = typer.Option(2, help="decimals of the positions (cm)"),
    limit_turn: bool = LIMIT_TURN,
    limit_accel: bool = LIMIT_ACCEL,
    clamp_gamma: bool = CLAMP_GAMMA,
    start_assist: float = START_ASSIST,
    blas_threads: int = BLAS_THREADS,
):
    """Pose stream as JSON lines: control ``{"direction": rad, "speed": cm/s}`` lines on stdin,
    one frame per line on stdout (index, root, yaw, joint positions and rotations, diverged).

    Batch mode (default): control line k drives frame k (the last control holds if
    ``--frames`` asks for more). ``--realtime``: a reader thread applies each control line
    from the next frame on while frames are emitted at 24 fps, until ``--frames`` or the end
    of stdin. Unparsable lines are reported on stderr and skipped; NaN or absurd values go
    to the controller, which ignores or clamps them. Its warnings (ignored or clamped control,
    rejected frames of a diverging rollout) go to stderr, the first few of each kind in full,
    and a last stderr line ``report {...}`` counts everything (frames, rejected, first
    divergence, control ignored / clamped, warnings by kind).
    """
    import sys
    import threading
    import time
    import warnings

    import numpy as np

    from gfnn.locomotion.controller import Control, ControllerConfig

    c = _controller(model_file, _controller_config(ControllerConfig, limit_turn=limit_turn, limit_accel=limit_accel,
                                                   clamp_gamma=clamp_gamma, start_assist=start_assist), blas_threads)

    def parse(line: str):
        line = line.strip()
        if not line:
            return None
        try:
            d = json.loads(line)
            return Control(float(d["direction"]), float(d["speed"]))
        except (ValueError, KeyError, TypeError) as exc:
            typer.echo(f"ignored control line {line[:80]!r}: {exc}", err=True)
            return None

    def emit(f):
        rec = {"frame": f.index, "root": [round(v, precision) for v in f.root.tolist()],
               "yaw": round(float(f.yaw), 5), "joints": np.round(f.joint_positions, precision).tolist(),
               "rotations": np.round(f.joint_rotations, 5).tolist(), "diverged": bool(f.diverged)}
        sys.stdout.write(json.dumps(rec) + "\n")
        sys.stdout.flush()
        upcoming[0] = f.index + 1

    seen: dict[str, int] = {}
    upcoming = [1]  # the frame being made: the one a warning belongs to

    def show(message, category, *_args, **_kw):
        # warnings (ignored or clamped control, rejected frames) go to stderr, the first few
        # of each kind in full; the final report counts them all
        n = seen[category.__name__] = seen.get(category.__name__, 0) + 1
        if n <= STREAM_WARNINGS_SHOWN:
            typer.echo(f"warning ({category.__name__}, frame {upcoming[0]}): {message}", err=True)
        elif n == STREAM_WARNINGS_SHOWN + 1:
            typer.echo(f"further {category.__name__} warnings are counted in the final report", err=True)

    def run():
        if not realtime:
            ctrl = Control(0.0, 0.0)
            n = 0
            for line in sys.stdin:
                k = parse(line)
                if k is None:
                    continue
                ctrl = k
                if frames and n >= frames:
                    break
                emit(c.step(ctrl))
                n += 1
            while frames and n < frames:
                emit(c.step(ctrl))
                n += 1
            return
        state = {"control": Control(0.0, 0.0), "eof": False}
        lock = threading.Lock()

        def reader():
            for line in sys.stdin:
                k = parse(line)
                if k is not None:
                    with lock:
                        state["control"] = k
            state["eof"] = True

        threading.Thread(target=reader, daemon=True).start()
        t0, n = time.perf_counter(), 0
        while (frames == 0 and not state["eof"]) or (frames and n < frames):
            with lock:
                ctrl = state["control"]
            emit(c.step(ctrl))
            n += 1
            wait = t0 + n / c.spec.fps - time.perf_counter()
            if wait > 0:
                time.sleep(wait)

    with warnings.catch_warnings():
        warnings.simplefilter("always")
        warnings.showwarning = show
        try:
            run()
        finally:  # also on Ctrl-C or a closed stdout: what happened to the stream
            typer.echo("report " + json.dumps(_clean({**c.report.to_dict(), "warnings": seen})), err=True)


def _play_name(path: Path) -> str:
    """A label for a model file: ``DIR/model.json`` -> the last two folder names
    (``gfnn_cubic_3x3/seed3``), any other file its stem."""
    p = path.resolve()
    if p.stem == "model":
        return "/".join(p.parent.parts[-2:])
    return p.stem


@app.command()
def play(
    model_files: list[Path] = typer.Argument(..., help="one or more locomotion model files (model.json), "
                                                        "driven side by side by the same stick"),
    host: str = typer.Option("127.0.0.1", help="address to bind (0.0.0.0 exposes the server to your network)"),
    port: int = typer.Option(8767, help="TCP port"),
    name: Optional[list[str]] = typer.Option(None, "--name", help="a label per model file, in order "
                                                                   "(default: the file's folders)"),
    spacing: float = typer.Option(250.0, help="cm between the characters' lanes (side by side along x)"),
    max_sessions: int = typer.Option(2, help="browser sessions served at once"),
    limit_turn: bool = LIMIT_TURN,
    limit_accel: bool = LIMIT_ACCEL,
    clamp_gamma: bool = CLAMP_GAMMA,
    start_assist: float = START_ASSIST,
    blas_threads: int = BLAS_THREADS,
):
    """Drive trained models in the browser: a gamepad or the keyboard steers every model at
    once, or each follows the evaluation path (docs/locomotion_play.md). Needs the web extra."""
    try:
        from gfnn.web.play import run_play
    except ModuleNotFoundError as exc:
        if exc.name and exc.name.startswith("aiohttp"):
            fail("gfnn locomotion play needs the web extra: pip install 'gfnn[web]'")
        raise
    from gfnn.locomotion.controller import Controller, ControllerConfig
    from gfnn.locomotion.play import PlaySession

    if not 0 < port < 65536:
        fail(f"--port must be in 1-65535, got {port}")
    if max_sessions < 1:
        fail(f"--max-sessions must be >= 1, got {max_sessions}")
    if not (math.isfinite(spacing) and spacing >= 0):
        fail(f"--spacing must be a finite number of cm >= 0, got {spacing}")
    names = list(name or [])
    if names and len(names) != len(model_files):
        fail(f"--name given {len(names)} time(s) for {len(model_files)} model file(s): give one per file or none")
    cfg = _controller_config(ControllerConfig, limit_turn=limit_turn, limit_accel=limit_accel,
                             clamp_gamma=clamp_gamma, start_assist=start_assist)
    base = []
    for f in model_files:
        if not f.exists():
            fail(f"{f}: no such model file (train one with `gfnn locomotion train`)")
        try:
            base.append(_controller(f, cfg, blas_threads))
        except typer.BadParameter as exc:
            fail(f"cannot play {f}: {exc.message}")
        except (OSError, ValueError) as exc:
            fail(f"cannot load {f}: {exc}")
    names = names or [_play_name(f) for f in model_files]

    def factory() -> PlaySession:   # new controllers (their state) on the loaded runtimes
        return PlaySession([Controller(c.model, config=cfg) for c in base], names, spacing_cm=spacing)

    try:
        factory()
    except ValueError as exc:
        fail(str(exc))
    try:
        run_play(factory, host, port, max_sessions=max_sessions, print_fn=typer.echo)
    except OSError as exc:
        fail(listen_error(host, port, exc))
