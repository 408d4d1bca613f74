"""``gfnn sword``: generate sword-fighting takes, train and evaluate the defence animation (§5.6).

    gfnn sword generate OUT --takes 4 --seconds 30 [--bvh]        procedural defence takes (.npz)
    gfnn sword train --out runs/sword --model gfnn [--data DIR] [--steps N] [--resume]
    gfnn sword evaluate runs/sword/model.json [--test DIR] [--json]   eq. 5.12 + block rate
    gfnn sword rollout runs/sword/model.json TAKE.npz OUT.bvh        synthesised defence as BVH

Without ``--data``/``--test`` the commands use the procedural protocol of
:mod:`gfnn.sword.dataset` (the same takes for every command given the same ``--seed``).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Optional

import typer

from gfnn.cliutil import FORCE, loss_text, note_no_validation, output_file, refuse_to_replace
from gfnn.cliutil import fail as _fail
from gfnn.fsutil import json_clean, write_json

app = typer.Typer(no_args_is_help=True, help="Sword-fighting defence animation (thesis §5.6).")


@app.command()
def generate(
    out: Path = typer.Argument(..., help="folder for the takes (.npz)"),
    takes: int = typer.Option(4, min=1, help="takes, one character actor and player each"),
    seconds: float = typer.Option(30.0, min=2.0, help="length of each take"),
    seed: int = typer.Option(0, help="seed of the procedural actors and players"),
    bvh: bool = typer.Option(False, help="also write each take's character as BVH (to view)"),
) -> None:
    """Write procedural defence takes (a 25-joint character blocking a player's strikes, 30 fps)."""
    from gfnn.motion import save_bvh
    from gfnn.sword.procedural import generate_dataset
    from gfnn.sword.take import save_npz, to_motion

    out.mkdir(parents=True, exist_ok=True)
    tk = generate_dataset(seed, takes, seconds)
    for t in tk:
        save_npz(t, out / f"{t.name}.npz")
        if bvh:
            save_bvh(to_motion(t), out / f"{t.name}.bvh")
    n = sum(len(t.strikes) for t in tk)
    typer.echo(f"wrote {len(tk)} takes ({sum(t.num_frames for t in tk)} frames, {n} player strikes) to {out}")


@app.command("from-bvh")
def from_bvh(
    character: Path = typer.Argument(..., help="the character actor's BVH (with the sword as two joints)"),
    out: Path = typer.Argument(..., help="output take (.npz)"),
    player: Optional[Path] = typer.Option(None, help="the player actor's BVH from the same session (needed for "
                                                     "defence takes)"),
    player_hilt: Optional[str] = typer.Option(None, help="the player clip's sword hilt joint"),
    player_tip: Optional[str] = typer.Option(None, help="the player clip's sword tip joint"),
    hilt: str = typer.Option("SwordHilt", help="the character's sword hilt joint"),
    tip: str = typer.Option("SwordTip", help="the character's sword tip joint (a child of the hilt)"),
    chest: str = typer.Option("Spine2", help="the character's chest joint (the sword angles' origin)"),
    joints: str = typer.Option("", help="comma-separated character joints to keep (default: all; among them the "
                                        "hilt, tip, chest and root; the fight's fighter has the thesis's 25)"),
    strikes: Optional[Path] = typer.Option(None, help="CSV of the player's strikes: a header row "
                                                      "label,windup_s,cut_s,end_s, then one row per strike"),
    kind: str = typer.Option("defence", help="defence (training data) or attack (a clip the framework replays)"),
    units: str = typer.Option("cm", help="the BVHs' length unit: cm or m"),
    forward: str = typer.Option("+z", help="without --player: the capture axis the character faces (+z, -z, +x, -x)"),
) -> None:
    """Make a sword take from two-actor mocap (character and player), for training on your own data."""
    from gfnn.motion import load_bvh
    from gfnn.motion.bvh import BVHError
    from gfnn.sword.mocap import height_problem, take_from_motion
    from gfnn.sword.skeleton import JOINTS
    from gfnn.sword.take import SwordTakeError, save_npz

    output_file(out, "--out", ".npz")
    if player is not None and (player_hilt is None or player_tip is None):
        _fail("--player needs --player-hilt and --player-tip: the player clip's sword joints")
    try:
        char = load_bvh(character)
        pl = load_bvh(player) if player is not None else None
        take = take_from_motion(char, pl, player_hilt=player_hilt, player_tip=player_tip, hilt=hilt, tip=tip,
                                chest=chest, joints=[j.strip() for j in joints.split(",") if j.strip()] or None,
                                units=units, strikes=strikes, kind=kind, forward=forward, name=out.stem)
    except (SwordTakeError, BVHError, ValueError, OSError) as exc:
        _fail(str(exc))
    if (problem := height_problem(take, where=str(character))) is not None:
        typer.echo(f"warning: {problem}", err=True)
    save_npz(take, out)
    j = len(take.skeleton)
    cut = ""
    if pl is not None and abs(char.num_frames / char.fps - pl.num_frames / pl.fps) > 1.0 / take.fps:
        cut = (f" (cut to the shorter clip: the character's is {char.num_frames / char.fps:.2f} s, the player's "
               f"{pl.num_frames / pl.fps:.2f} s)")
    typer.echo(f"wrote {out}: {take.num_frames} frames at {take.fps:g} fps{cut}, {j} joints, "
               f"{_count(len(take.strikes), 'strike')}, player sword tracked in {take.player_valid.mean():.0%} of "
               "the frames")
    if list(take.skeleton.names) != list(JOINTS):
        typer.echo(f"note: a model trained on this rig ({j} joints) trains, evaluates and rolls out on its takes; "
                   f"gfnn fight and gfnn serve play the thesis's {len(JOINTS)}-joint fighter and refuse it", err=True)


def _count(n: int, word: str) -> str:
    return f"{n} {word}" + ("" if n == 1 else "s")


def _spec_checked(model_path, rt, takes) -> "SwordSpec":
    """The spec model ``rt`` was trained with, after checking that ``takes`` are of its skeleton
    (exit 2 naming the take and the model otherwise)."""
    from gfnn.sword.features import SwordSpec, sword_meta

    spec = SwordSpec.of_model(rt)
    trained = sword_meta(rt).get("joints")
    for t in takes:
        if len(t.skeleton) != spec.joints or (trained and list(t.skeleton.names) != list(trained)):
            _fail(f"take {t.name!r} ({len(t.skeleton)} joints) is not of the skeleton {model_path} was trained on "
                  f"({spec.joints} joints{': ' + ', '.join(trained[:4]) + ', ...' if trained else ''})")
    return spec


def _data(data: Optional[Path], seed: int, val_fraction: float):
    from gfnn.sword.dataset import SwordDataConfig, load_takes, procedural_split

    if data is None:
        cfg = SwordDataConfig(seed=seed)
        return (procedural_split(cfg, "train"), procedural_split(cfg, "val"),
                {"source": "procedural", "protocol": cfg.to_dict(), "protocol_hash": cfg.hash()})
    takes = load_takes(data)
    n_val = int(round(val_fraction * len(takes)))
    if len(takes) - n_val < 1:
        raise ValueError(f"{data}: {len(takes)} takes leave none for training with --val-fraction {val_fraction}")
    return takes[n_val:], takes[:n_val], {"source": str(data), "takes": len(takes)}


@app.command()
def train(
    out: Path = typer.Option(Path("runs/sword"), help="run folder: checkpoints, log, model.json"),
    model: str = typer.Option("gfnn", help="gfnn (thesis: 4x4x2 grid of 55x2 experts), mlp or mann"),
    data: Optional[Path] = typer.Option(None, help="folder of .npz takes (default: procedural protocol)"),
    steps: int = typer.Option(300_000, min=1, help="training steps of 32 examples (thesis: 300 000)"),
    seed: int = typer.Option(0, help="initialisation, batch and dropout seed (and the procedural protocol's)"),
    resume: bool = typer.Option(False, help="continue from the run folder's latest checkpoint"),
    force: bool = FORCE,
    threads: int = typer.Option(0, min=0, help="torch threads (0 = torch default)"),
    val_fraction: float = typer.Option(0.1, help="with --data: share of takes held out for validation"),
) -> None:
    """Train the defence model with the thesis's settings (Adam 1e-4, dropout 0.3, L2 100, eq. 5.11)."""
    from gfnn.sword.features import SwordSpec
    from gfnn.sword.take import SwordTakeError
    from gfnn.sword.train import SwordTrainConfig, train_sword

    refuse_to_replace(out, resume=resume, force=force)
    if not 0 <= val_fraction < 1:
        _fail(f"--val-fraction must be in [0, 1), got {val_fraction:g}")
    try:
        cfg = SwordTrainConfig(model=model, steps=steps, seed=seed, num_threads=threads,
                               checkpoint_every=min(5000, steps), val_every=min(5000, steps),
                               log_every=min(1000, steps))
        tr, val, info = _data(data, seed, val_fraction)
    except (SwordTakeError, ValueError) as exc:
        _fail(str(exc))
    note_no_validation(val, val_fraction, info.get("takes"))
    spec = SwordSpec(joints=len(tr[0].skeleton))       # the thesis's 25, or your rig's (docs/sword.md)
    try:
        run = train_sword(cfg, tr, out, val, spec=spec, resume=resume, meta={"data": info})
    except (SwordTakeError, ValueError) as exc:      # e.g. a take too short for one example
        _fail(str(exc))
    typer.echo(f"trained {run['steps']} steps (loss {run['loss']:.4f}, val {loss_text(run['val_loss'])}); "
               f"model: {run['model_file']}")


@app.command()
def evaluate(
    model: Path = typer.Argument(..., help="model.json of a trained defence model"),
    test: Optional[Path] = typer.Option(None, help="folder of test takes (default: protocol)"),
    seed: int = typer.Option(0, help="protocol seed (procedural test takes)"),
    as_json: bool = typer.Option(False, "--json", help="print the full JSON"),
    out: Optional[Path] = typer.Option(None, help="also write the JSON here"),
) -> None:
    """Pose difference (eq. 5.12, fig. 5-7, Table 5-2) of free rollouts, and the block rate."""
    from gfnn.io.modelfile import ModelFileError
    from gfnn.runtime import load_runtime
    from gfnn.sword.dataset import SwordDataConfig, load_takes, procedural_split
    from gfnn.sword.evaluate import evaluate_rollouts
    from gfnn.sword.take import SwordTakeError

    if out is not None:
        output_file(out, "--out", ".json")
    try:
        m = load_runtime(model)
        takes = load_takes(test) if test else procedural_split(SwordDataConfig(seed=seed), "test")
    except (SwordTakeError, ModelFileError, ValueError) as exc:
        _fail(str(exc))
    res = evaluate_rollouts(m, takes, spec=_spec_checked(model, m, takes))
    if out:
        write_json(out, res)
    if as_json:
        typer.echo(json.dumps(json_clean(res), indent=1))
        return
    typer.echo(f"pose difference (m^2): mean {res['pose_difference_mean']:.3f} (95% CI "
               f"{res['pose_difference_ci95'][0]:.3f}-{res['pose_difference_ci95'][1]:.3f}), "
               f"sd {res['pose_difference_sd']:.3f}, median {res['pose_difference_median']:.3f}; "
               f"one-step mean {res['one_step_mean']:.3f}  [thesis 0.427 / 0.267 / 0.361]")
    for k, v in res["bones"].items():
        typer.echo(f"  {k:<12} {v['mean']:.3f} m^2  {v['ratio_pct']:5.1f} %")
    f = lambda x: "-" if x is None else f"{x:.3f}"  # noqa: E731
    typer.echo(f"block rate {f(res['block_rate'])} of {res['threatening_strikes']} threatening strikes "
               f"(recorded defender {f(res['block_rate_recorded'])}, frozen guard {f(res['block_rate_frozen'])}); "
               f"rejected frames {res['rejected_frames']}")


@app.command()
def rollout(
    model: Path = typer.Argument(..., help="model.json of a trained defence model"),
    take: Path = typer.Argument(..., help="a take (.npz) whose player sword drives the character"),
    out: Path = typer.Argument(..., help="output BVH of the synthesised defence"),
) -> None:
    """Synthesise the defence against a recorded player and write it as BVH."""
    import numpy as np

    from gfnn.io.modelfile import ModelFileError
    from gfnn.motion import save_bvh
    from gfnn.runtime import load_runtime
    from gfnn.sword.runtime import rollout as run
    from gfnn.sword.take import SwordTake, SwordTakeError, load_npz, to_motion

    output_file(out, "out", ".bvh")
    try:
        m = load_runtime(model)
        tk = load_npz(take)
    except (SwordTakeError, ModelFileError, ValueError) as exc:
        _fail(str(exc))
    if not tk.player_valid.any():
        _fail(f"{take}: the player's sword is never tracked: nothing drives the defence (a {tk.kind} clip?)")
    try:
        res = run(m, [tk], spec=_spec_checked(model, m, [tk]))
    except ValueError as exc:                          # e.g. a take too short to start from
        _fail(f"{take}: {exc}")
    syn = SwordTake(tk.skeleton, res.positions[0], np.asarray(res.rotations[0]), tk.player_hilt, tk.player_tip,
                    tk.player_valid, tk.strikes, tk.kind, tk.fps, f"{tk.name}_synthesised", tk.meta)
    save_bvh(to_motion(syn), out)
    typer.echo(f"wrote {out} ({syn.num_frames} frames; rejected predictions {int(res.rejected[0])})")
