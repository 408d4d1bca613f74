"""``gfnn fight``: a headless bot fight through the whole framework (thesis §5.2, §5.7).

    gfnn fight --condition {C,A,D} --bot NAME --seconds S --seed N --json
               [--gesture-model M.json] [--sword-model M.json] [--bvh OUT.bvh] [--take OUT.npz] [--trace OUT.csv|.json]

Contract (SPEC.md): the JSON has at least ``player_strikes`` (recognised), ``blocked_fraction``,
``character_attacks``, ``hits_taken``, ``hits_landed``. Models default to the files shipped in
``gfnn/interaction/models/``. Errors exit with code 2 and say what to fix.
"""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path
from typing import Optional

import typer

from gfnn.cliutil import fail as _fail
from gfnn.cliutil import load_machine_or_fail, output_file
from gfnn.fsutil import atomic_write_text, json_clean

MODELS_DIR = Path(__file__).resolve().parent / "models"
DEFAULT_GESTURE = MODELS_DIR / "gesture.json"
DEFAULT_SWORD = MODELS_DIR / "sword.json"


def load_fight_models(gesture_model: Optional[Path], sword_model: Optional[Path], *,
                      missing: Optional[str] = None):
    """Load the gesture recogniser and the defence model for ``gfnn fight`` and ``gfnn serve``.

    A path given is loaded or the command fails (exit 2) naming the option and the file. A path not
    given falls back to the shipped model; when that is not installed, ``missing`` (a sentence
    start) makes it an error, and ``missing=None`` makes it a warning and the model ``None`` (only
    condition C can then run). Returns ``(gesture, sword)``.
    """
    from gfnn.gesture.runtime import load_gesture_model
    from gfnn.interaction.session import VR_FPS
    from gfnn.io.modelfile import ModelFileError
    from gfnn.runtime import load_runtime
    from gfnn.sword.runtime import check_sword_runtime
    from gfnn.sword.skeleton import JOINTS

    def sword_loader(path):
        rt = load_runtime(path)
        check_sword_runtime(rt, joints=JOINTS)   # at start, not as every fight's internal error
        return rt

    def gesture_loader(path):
        m = load_gesture_model(path)
        fps = m.fps
        if abs(fps - VR_FPS) > 1e-6:
            typer.echo(f"warning: --gesture-model {path} was trained on takes at {fps:g} Hz; the fight tracks at "
                       f"{VR_FPS:g} Hz, so its speed and acceleration features are off (retrain on {VR_FPS:g} Hz takes)",
                       err=True)
        return m

    models = []
    for opt, given, default, loader, train in (
            ("--gesture-model", gesture_model, DEFAULT_GESTURE, gesture_loader, "gfnn gesture train"),
            ("--sword-model", sword_model, DEFAULT_SWORD, sword_loader, "gfnn sword train")):
        path = given if given is not None else default
        if given is None and not path.exists():
            if missing is not None:
                _fail(f"{missing} no default model is installed at {path}; "
                      f"pass {opt} PATH/model.json (train one with `{train}`)")
            typer.echo(f"note: no default model at {path}: only condition C can be played "
                       f"(pass {opt}; train one with `{train}`)", err=True)
            models.append(None)
            continue
        try:
            models.append(loader(path))
        except (ModelFileError, OSError, ValueError) as exc:
            _fail(f"{opt}: cannot load {path}: {exc}\n(pass a model written by `{train}`)")
    return models[0], models[1]


MACHINE = typer.Option("sword_fighting", "--machine",
                       help="behaviour machine: a shipped name or your .toml/.json (it needs presets A and D: "
                            "docs/behaviour.md)")
MAX_FIGHT_SECONDS = 86_400.0   # a simulated day: longer is a typo, not a fight


def load_fight_machine(machine: str, conditions):
    """Validate the behaviour machine a fight will run (exit 2 naming what is wrong): it loads,
    and it has a preset for every framework condition in ``conditions`` (A and D: the
    parameters of §5.7). Returns the loaded :class:`~gfnn.behaviour.Machine`, which the fight
    runs (the file is not read again)."""
    m = load_machine_or_fail(machine, "--machine: ")
    missing = [c for c in conditions if c != "C" and c not in m.presets]
    if missing:
        _fail(f"--machine {machine}: no preset {', '.join(missing)} (condition {', '.join(missing)} runs the machine "
              f"with that preset's parameters; presets here: {', '.join(sorted(m.presets)) or 'none'}): add "
              f"[presets.{missing[0]}] (docs/behaviour.md)")
    return m


def _write_trace(path: Path, rows: list[dict]) -> None:
    if path.suffix.lower() == ".json":
        atomic_write_text(path, json.dumps(json_clean(rows)) + "\n")
        return
    buf = io.StringIO()
    if rows:
        w = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
        w.writeheader()
        for r in rows:
            w.writerow({k: "" if v is None else v for k, v in r.items()})
    atomic_write_text(path, buf.getvalue())


def _summary_text(s: dict) -> str:
    bf = s["blocked_fraction"]
    lines = [
        f"fight: condition {s['condition']}, bot {s['bot']}, seed {s['seed']}, {s['seconds']:g} s",
        f"  player strikes: {s['player_strikes_performed']} performed, {s['player_strikes']} recognised "
        f"({s['player_strikes_recognised_any_direction']} with any direction), "
        f"{s['player_strikes_threatening']} threatening",
        f"  blocked fraction {('-' if bf is None else f'{bf:.2f}')} "
        f"(blocked {s['threatening_outcomes']['blocked']}, hit {s['threatening_outcomes']['hit']}); "
        f"hits taken {s['hits_taken']}",
        f"  character attacks {s['character_attacks']} {s['character_attacks_by_reason']}, "
        f"landed {s['hits_landed']}, cancelled {s['character_attacks_cancelled']}",
        f"  compute {s['timings']['compute_s_per_simulated_s']:.3f} s per simulated s",
    ]
    return "\n".join(lines)


def fight(
    condition: str = typer.Option("A", help="evaluation condition (thesis §5.7): C control, A aggressive & "
                                            "unskilled, D defensive & skilled"),
    bot: str = typer.Option("steady", help="scripted player: steady, aggressive, cautious, feinter"),
    seconds: float = typer.Option(60.0, help="simulated seconds"),
    seed: int = typer.Option(0, min=0, help="seed of the bot, the behaviour and the clip choice"),
    as_json: bool = typer.Option(False, "--json", help="print the full JSON"),
    gesture_model: Optional[Path] = typer.Option(None, "--gesture-model",
                                                 help="gesture recogniser (.json); default: the shipped model"),
    sword_model: Optional[Path] = typer.Option(None, "--sword-model",
                                               help="defence animation model (.json); default: the shipped model"),
    bvh: Optional[Path] = typer.Option(None, "--bvh", help="write the character's animation (30 fps) as BVH"),
    take: Optional[Path] = typer.Option(None, "--take", help="write the fight as a sword take (.npz: the character "
                                                            "and the player's sword, 30 fps; gfnn view shows both)"),
    trace: Optional[Path] = typer.Option(None, "--trace", help="write a per-tick (90 Hz) trace: .json or .csv"),
    out: Optional[Path] = typer.Option(None, "--out", help="also write the JSON here"),
    machine: str = MACHINE,
) -> None:
    """Run a headless sword fight of a scripted bot against the character and report it."""
    from gfnn.runtime.threads import set_blas_threads

    set_blas_threads(1)  # per-frame inference: one BLAS thread (gfnn.runtime.threads; results unchanged)
    from gfnn.interaction.bots import BOTS
    from gfnn.interaction.fight import CONDITIONS, FightConfig, simulate_fight

    cond = condition.strip().upper()
    if cond not in CONDITIONS:
        _fail(f"--condition must be one of {', '.join(CONDITIONS)} (thesis §5.7), got {condition!r}")
    if bot not in BOTS:
        _fail(f"--bot: unknown bot {bot!r}; choose one of: {', '.join(BOTS)}")
    if not 0 < seconds <= MAX_FIGHT_SECONDS:
        _fail(f"--seconds must be in (0, {MAX_FIGHT_SECONDS:g}], got {seconds}")
    output_file(bvh, "--bvh")
    output_file(take, "--take", ".npz")                 # a sword take
    output_file(trace, "--trace", ".json", ".csv")      # the suffix picks the trace's format
    output_file(out, "--out")
    gm = sm = m = None
    if cond != "C":
        m = load_fight_machine(machine, [cond])
        gm, sm = load_fight_models(gesture_model, sword_model,
                                   missing=f"condition {cond} needs a trained model, and")
    elif gesture_model is not None or sword_model is not None or machine != "sword_fighting":
        typer.echo("note: condition C runs no recogniser, machine or defence model: --gesture-model, "
                   "--sword-model and --machine are not used", err=True)
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    try:
        cfg = FightConfig(condition=cond, bot=bot, seconds=seconds, seed=seed, keep_trace=trace is not None,
                          machine=machine)
        # on stderr (stdout keeps the JSON); a terminal sees the bar, a pipe or a log nothing
        with Progress(TextColumn("{task.description}"), BarColumn(), TextColumn("{task.fields[shown]}"),
                      TimeElapsedColumn(), TimeRemainingColumn(), console=Console(stderr=True),
                      transient=True) as bar:
            task = bar.add_task(f"fight {cond} vs {bot}: building the bot and the clips", total=None, shown="")

            def tick(done: int, total: int) -> None:
                bar.update(task, description=f"fight {cond} vs {bot}", completed=done, total=total,
                           shown=f"{done / 90:.0f}/{total / 90:.0f} simulated s")

            res = simulate_fight(cfg, gm, sm, machine=m, progress=tick)
    except ValueError as exc:
        _fail(str(exc))
    s = res.summary
    s["command"] = (f"gfnn fight --condition {cond} --bot {bot} --seconds {seconds:g} --seed {seed}"
                    + (f" --machine {machine}" if machine != "sword_fighting" else "")
                    + (f" --gesture-model {gesture_model}" if gesture_model is not None else "")
                    + (f" --sword-model {sword_model}" if sword_model is not None else "")
                    + (" --json" if as_json else ""))
    if bvh is not None:
        from gfnn.motion import save_bvh
        from gfnn.sword.take import to_motion

        save_bvh(to_motion(res.to_take()), bvh)
    if take is not None:
        from gfnn.sword.take import save_npz

        save_npz(res.to_take(), take)
    if trace is not None:
        _write_trace(trace, res.trace)
    text = json.dumps(json_clean(s), indent=1)
    if out is not None:
        atomic_write_text(out, text + "\n")
    typer.echo(text if as_json else _summary_text(s))
