"""Starting from rest: the controller's start assist against none, on the trained models here.

The results page's standstill start test shows both GFNN and MANN standing still when a
still character is asked for 40-100 cm/s, while 150 cm/s starts every model (the thesis's
features have no gait or intent input; the discussion of the first evaluation). The
controller's optional start assist (:class:`gfnn.locomotion.controller.ControllerConfig`
``start_assist``) requests ``start_assist`` cm/s for ``start_assist_s`` seconds when a still
character is asked to move, then the user's speed. Its values are fixed from that committed
table, not from this script: 150 cm/s (the lowest tested request that started every seed-0
model, 126-142 cm/s reached) for 0.5 s, still below 10 cm/s. One probe came before this
script, on three of the models below (dog GFNN cubic and MANN 8 seed 2, synthetic GFNN cubic
seed 1; 0.5 s and 1 s kicks): a 1 s kick overshot 100 cm/s to 140 on the dog GFNN, so 0.5 s.

Scenarios, from the model file's start pose:

* ``start``: :func:`gfnn.locomotion.evaluate.start_test` at 40, 60, 100, 150 cm/s (6 s each,
  mean root speed over the last 2 s, glide share of the second half);
* ``stop_and_go``: three cycles of "go at v for 5 s, then stop (request 0) for 3 s", v = 40,
  60, 100 cm/s: per go, the mean root speed over its last 2 s; a go *started* when that is at
  least half of v and the root does not glide; the share of stops that came to rest (root
  slower than 10 cm/s over the stop's last second); rejected frames.

Each with the assist off, on, and on with the controller's turn and acceleration limits.

Run (about 2 minutes on one core; the models are the run folders with a model file under
``--root`` of the entries in ``--entries``: GFNN cubic, pruned, linear 7 and MANN 8)::

    .venv/bin/python benchmarks/locomotion_start_assist.py --root runs/locomotion

Writes ``benchmarks/results/locomotion_start_assist.json``, ``docs/results/locomotion_start_assist.md``
(with ``benchmarks/locomotion_start_assist_discussion.md``, hand-written, appended) and
``docs/results/locomotion_start_assist.png`` (atomically).
"""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import RESULTS, ROOT, metadata, write_json  # noqa: E402

ASSIST = {"start_assist": 150.0, "start_assist_s": 0.5, "still_speed": 10.0}
START_SPEEDS = (40.0, 60.0, 100.0, 150.0)
GO_SPEEDS = (40.0, 60.0, 100.0)
GO_S, STOP_S, CYCLES = 5.0, 3.0, 3


ENTRIES = ("gfnn_cubic_3x3", "gfnn_cubic_3x3_pruned", "gfnn_linear_7", "mann8")


def _models(root: Path, entries=ENTRIES) -> list[Path]:
    return sorted(p for p in root.glob("*/*/seed*/model.json") if p.parent.name[4:].isdigit() and p.parts[-3] in entries)


def _label(mf: Path) -> str:
    return f"{mf.parts[-4]} {mf.parts[-3]} seed {mf.parent.name[4:]}"


def stop_and_go(c, v: float) -> dict:
    """Three cycles of go (``v``) / stop from the start pose; see the module docstring."""
    from gfnn.locomotion.controller import Stick
    from gfnn.locomotion.evaluate import glide_fraction, step_speeds

    fps = c.spec.fps
    if c.skeleton is None or not all(f in c.skeleton["names"] for f in c.spec.feet):
        raise ValueError("the model file has no skeleton with the spec's feet in meta.locomotion")
    names = list(c.skeleton["names"])
    feet = [names.index(f) for f in c.spec.feet]
    go, stop, tail = int(round(GO_S * fps)), int(round(STOP_S * fps)), int(round(2 * fps))
    c.reset()
    stick = Stick(c.yaw, 0.0)
    roots, phases = [c.root.copy()], []
    for _ in range(CYCLES):
        for speed, n in ((v, go), (0.0, stop)):
            stick.speed = speed
            fr = c.rollout(stick, n)
            phases.append((speed, len(roots), [f.joint_positions for f in fr]))
            roots += [f.root for f in fr]
    r = np.stack(roots)
    sp = step_speeds(r, fps)   # sp[i]: frame i's step, request i
    reached, started, rested = [], [], []
    for speed, start, P in phases:
        seg = sp[start - 1:start - 1 + len(P)]
        if speed > 0:
            glide = glide_fraction(np.stack(P[len(P) // 2:]), feet, fps)["glide_fraction"]
            reached.append(float(seg[-tail:].mean()))
            started.append(bool(reached[-1] >= 0.5 * v and glide < 0.5))
        else:
            rested.append(bool(seg[-int(round(fps)):].mean() < ASSIST["still_speed"]))
    return {"reached_cm_s": reached, "started": started, "rested": rested, "fps": fps,
            "rejected": c.report.rejected, "start_assists": c.report.start_assists,
            "speed_trace": np.round(sp, 1).tolist()}


def measure(mf: Path) -> dict:
    from gfnn.locomotion.controller import ControllerConfig, load_controller
    from gfnn.locomotion.evaluate import start_test

    out = {}
    for name, cfg in (("off", ControllerConfig()), ("on", ControllerConfig(**ASSIST)),
                      ("on, limited", ControllerConfig(**ASSIST, limit_turn=True, limit_accel=True))):
        c = load_controller(mf, config=cfg, blas_threads=1)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            st = start_test(c, speeds=START_SPEEDS)
            sg = {f"{v:g}": stop_and_go(c, v) for v in GO_SPEEDS}
        out[name] = {"start": st, "stop_and_go": sg}
    return out


def _fmt_start(st: dict) -> str:
    return " / ".join(f"{st['reached_cm_s'][f'{v:g}']:.0f}" for v in START_SPEEDS)


def write_page(res: dict, page: Path, png: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = []
    for label, r in res["models"].items():
        for name in r:
            m = r[name]
            sg = m["stop_and_go"]
            starts = sum(sum(x["started"]) for x in sg.values())
            n = sum(len(x["started"]) for x in sg.values())
            rest = sum(sum(x["rested"]) for x in sg.values())
            go = " / ".join(f"{np.mean(sg[f'{v:g}']['reached_cm_s']):.0f}" for v in GO_SPEEDS)
            rej = sum(x["rejected"] for x in sg.values())
            kicks = sum(x["start_assists"] for x in sg.values())
            rows.append(f"| {label} | {name} | {_fmt_start(m['start'])} | {starts}/{n} | {go} | {rest}/{n} | {rej} | {kicks} |")
    meta = res["meta"]
    text = [
        "# Starting from rest: the controller's start assist",
        "",
        f"Made by `{meta['command']}` at commit `{meta['git_commit'][:10]}`, {meta['date']} "
        f"(models: the run folders of {', '.join(f'`{e}`' for e in res['entries'])} with a model file under "
        f"`{res['root']}`). Not a pre-registered "
        "comparison: a runtime option, measured on the models this machine had; no evaluation-path "
        "result uses it. The assist's values were fixed beforehand (see `benchmarks/locomotion_start_assist.py`): "
        f"{ASSIST['start_assist']:g} cm/s for {ASSIST['start_assist_s']:g} s when the root is slower than "
        f"{ASSIST['still_speed']:g} cm/s over 0.5 s. `on, limited` adds the controller's data-envelope "
        "turn and acceleration limits (the kick passes the acceleration limit, which then brings the request "
        "down to the user's).",
        "",
        "Columns: the standstill start test (cm/s reached over the last 2 s when asked for "
        + ", ".join(f"{v:g}" for v in START_SPEEDS) + " cm/s from the start pose); stop-and-go "
        f"({CYCLES} cycles of {GO_S:g} s go / {STOP_S:g} s stop at each of " + ", ".join(f"{v:g}" for v in GO_SPEEDS)
        + " cm/s): gos started (root at least half the request over the go's last 2 s, not gliding), "
        "the mean speed reached per requested speed, stops that came to rest, rejected frames, kicks given.",
        "",
        "| model | assist | start test 40 / 60 / 100 / 150 | gos started | go speed 40 / 60 / 100 | stops at rest | rejected | kicks |",
        "|---|---|---|---|---|---|---|---|",
        *rows,
        "",
        f"![root speed during stop-and-go at 60 cm/s, assist off and on]({png.name})",
        "",
    ]
    labels = list(res["models"])
    fig, axes = plt.subplots(len(labels), 1, figsize=(9, 1.9 * len(labels)), sharex=True, squeeze=False)
    for ax, label in zip(axes[:, 0], labels):
        fps = res["models"][label]["off"]["stop_and_go"]["60"]["fps"]
        for name, col in (("off", "tab:gray"), ("on", "tab:blue")):
            tr = res["models"][label][name]["stop_and_go"]["60"]["speed_trace"]
            ax.plot(np.arange(len(tr)) / fps, tr, color=col, lw=1, label=f"assist {name}")
        req = np.concatenate([np.r_[np.full(int(GO_S * fps), 60.0), np.zeros(int(STOP_S * fps))]] * CYCLES)
        ax.plot(np.arange(len(req)) / fps, req, "k--", lw=0.8, label="requested")
        ax.set_ylabel("cm/s")
        ax.set_title(label, fontsize=9)
    axes[0, 0].legend(fontsize=8, loc="upper right")
    axes[-1, 0].set_xlabel("s")
    fig.tight_layout()
    tmp = png.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=80)
    plt.close(fig)
    tmp.replace(png)
    disc = Path(__file__).with_name("locomotion_start_assist_discussion.md")   # hand-written, appended
    if disc.is_file():
        text += ["", disc.read_text().rstrip(), ""]
    tmp = page.with_suffix(".tmp")
    tmp.write_text("\n".join(text))
    tmp.replace(page)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--root", type=Path, default=ROOT / "runs" / "locomotion")
    ap.add_argument("--entries", default=",".join(ENTRIES), help="entries whose run folders to measure")
    ap.add_argument("--json", type=Path, default=RESULTS / "locomotion_start_assist.json")
    ap.add_argument("--page", type=Path, default=ROOT / "docs" / "results" / "locomotion_start_assist.md")
    args = ap.parse_args(argv)
    models = _models(args.root, tuple(e for e in args.entries.split(",") if e))
    if not models:
        raise SystemExit(f"{args.root}: no run folder with a model.json")
    res = {"meta": metadata(), "root": str(args.root.relative_to(ROOT) if args.root.is_relative_to(ROOT) else args.root),
           "entries": [e for e in args.entries.split(",") if e], "assist": ASSIST, "models": {}}
    for mf in models:
        res["models"][_label(mf)] = measure(mf)
        print(_label(mf), "done", flush=True)
    write_json(args.json, res)
    write_page(res, args.page, args.page.with_suffix(".png"))
    print(args.json, args.page)


if __name__ == "__main__":
    main()
