"""Headless fights under the conditions of thesis §5.7 (C, A, D) against every scripted bot.

The thesis evaluates its conditions with people (a questionnaire study and an interactive
study, §5.7.1-5.7.2); we cannot. What a bot fight can measure is what each condition *does*:
how many of the player's strikes the character blocks, how often it attacks and lands a hit,
how many strikes the recogniser passes to the behaviour. Every fight runs `gfnn fight` with the
package's default models (``src/gfnn/interaction/models/README.md`` names them).

    python benchmarks/fight.py --seconds 60 --seeds 0,1,2,3,4 [--worker 0/2]
    python benchmarks/fight.py --report-only
    python benchmarks/fight.py --page-only     # figure and page again from the committed JSON
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from gfnn.fsutil import atomic_write_text

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import RESULTS, ROOT, metadata, rebuild_page, worker_share, write_json  # noqa: E402

RUNS = ROOT / "runs" / "fight_bench"
JSON = RESULTS / "fight.json"
PAGE = ROOT / "docs" / "results" / "fight.md"
FIGURE = ROOT / "docs" / "results" / "fight.png"
DISCUSSION = ROOT / "benchmarks" / "fight_discussion.md"
CONDITIONS = ("C", "A", "D")

#: per-fight quantities aggregated across seeds (per-minute rates from counts)
RATES = {"hits_taken": "hits taken / min", "character_attacks": "character attacks / min",
         "hits_landed": "hits landed / min", "player_strikes_performed": "player strikes / min"}


def run_one(cond: str, bot: str, seed: int, seconds: float) -> dict:
    from gfnn.interaction.cli import DEFAULT_GESTURE, DEFAULT_SWORD
    from gfnn.interaction.fight import FightConfig, run_fight
    from gfnn.runtime.threads import set_blas_threads

    set_blas_threads(1)  # as `gfnn fight` (outcomes unchanged; the timings drop)

    out = RUNS / f"{cond}_{bot}_s{seed}_{seconds:g}.json"
    if out.exists():
        return json.loads(out.read_text())
    cfg = FightConfig(condition=cond, bot=bot, seconds=seconds, seed=seed)
    framework = cond != "C"
    res = run_fight(cfg, DEFAULT_GESTURE if framework else None, DEFAULT_SWORD if framework else None)
    write_json(out, res)
    return res


def _mean_sd(v) -> dict:
    v = np.asarray([x for x in v if x is not None], float)
    if not len(v):
        return {"mean": None, "sd": None, "n": 0}
    return {"mean": float(v.mean()), "sd": float(v.std(ddof=1)) if len(v) > 1 else None, "n": int(len(v))}


def aggregate(fights: list[dict]) -> dict:
    out = {}
    for c in CONDITIONS:
        for bot in sorted({f["bot"] for f in fights}):
            fs = [f for f in fights if f["condition"] == c and f["bot"] == bot]
            if not fs:
                continue
            row = {"seeds": sorted(f["seed"] for f in fs),
                   "blocked_fraction": _mean_sd([f["blocked_fraction"] for f in fs]),
                   "recognised_fraction": _mean_sd([f["player_strikes"] / f["player_strikes_performed"]
                                                    for f in fs if f["player_strikes_performed"]])}
            for k in RATES:
                row[k + "_per_min"] = _mean_sd([60.0 * f[k] / f["seconds"] for f in fs])
            row["counter_share"] = _mean_sd([f["character_attacks_by_reason"].get("counter", 0) / f["character_attacks"]
                                             for f in fs if f["character_attacks"]])
            row["cancelled_share"] = _mean_sd([f["character_attacks_cancelled"] / f["character_attacks"]
                                               for f in fs if f["character_attacks"]])
            row["nan_poses"] = int(sum(f["robustness"]["nan_poses"] for f in fs))
            row["rejected_frames"] = int(sum(f["robustness"]["animator_rejected_frames"] for f in fs))
            row["compute_s_per_simulated_s"] = _mean_sd([f["timings"]["compute_s_per_simulated_s"] for f in fs])
            # the SPEC keys, means across seeds
            row.update({"blocked_fraction_mean": row["blocked_fraction"]["mean"],
                        "player_strikes": float(np.mean([f["player_strikes"] for f in fs])),
                        "character_attacks": float(np.mean([f["character_attacks"] for f in fs])),
                        "hits_taken": float(np.mean([f["hits_taken"] for f in fs])),
                        "hits_landed": float(np.mean([f["hits_landed"] for f in fs]))})
            out.setdefault(c, {})[bot] = row
    return out


def _c(d, nd=2):
    if d["mean"] is None:
        return "-"
    return f"{d['mean']:.{nd}f}" + (f" ± {d['sd']:.{nd}f}" if d["sd"] is not None else "")


def figure(res: dict, path: Path = FIGURE) -> Path:
    """Blocked fraction, hits taken and landed, character attacks: condition x bot, mean +- sd
    across seeds."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from gfnn.fsutil import save_figure

    a = res["conditions"]
    conds = [c for c in CONDITIONS if c in a]
    bots = list(res["bots"])
    panels = [("blocked_fraction", "blocked fraction of threatening strikes"), ("hits_taken_per_min", "hits taken / min"),
              ("character_attacks_per_min", "character attacks / min"), ("hits_landed_per_min", "hits landed / min")]
    fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 3.4))
    x = np.arange(len(bots))
    w = 0.8 / len(conds)
    for ax, (key, title) in zip(axes, panels):
        for i, c in enumerate(conds):
            m = [a[c][b][key]["mean"] if b in a[c] and a[c][b][key]["mean"] is not None else np.nan for b in bots]
            sd = [a[c][b][key]["sd"] or 0.0 if b in a[c] else 0.0 for b in bots]
            ax.bar(x + (i - (len(conds) - 1) / 2) * w, m, w, yerr=sd, capsize=2, label=f"condition {c}")
        ax.set_xticks(x, bots, rotation=20)
        ax.set_title(title, fontsize=10)
    fig.legend(*axes[0].get_legend_handles_labels(), loc="upper right", ncol=len(conds), fontsize=8)
    fig.suptitle(f"Headless fights, {res['seconds']:g} s each, mean ± sd over seeds {res['meta'].get('seeds')}",
                 fontsize=10, x=0.3)
    fig.tight_layout(rect=(0, 0, 1, 0.93))
    return save_figure(fig, path, dpi=100)


def page(res: dict) -> str:
    a = res["conditions"]
    lines = ["# Headless fights: conditions C, A, D of thesis §5.7 against scripted bots", "",
             f"Made by `{res['meta']['command']}` at commit `{res['meta']['git_commit'][:10]}` on {res['meta']['date']} "
             f"({res['meta']['machine']['cpu']}). Each fight: `gfnn fight --condition X --bot B --seconds "
             f"{res['seconds']:g} --seed N` with the package's default models "
             "([src/gfnn/interaction/models/README.md](../../src/gfnn/interaction/models/README.md); their training "
             "settings are in the JSON). Code: "
             "`gfnn.interaction` ([docs/interaction.md](../interaction.md)).", "",
             "The thesis evaluates C, A and D with people (questionnaires and an interactive study, §5.7); "
             "there is nothing in it a bot fight can reproduce. These numbers say what each condition *does* "
             "against the same scripted players (who never react to the character): they are a functional "
             "check of the framework, not a stand-in for the user studies. Mean ± sd across seeds.", "",
             "| condition | bot | blocked fraction | recognised strikes | " + " | ".join(RATES.values()) +
             " | counter share of attacks | cancelled share | rejected frames | compute s / s |",
             "|---|---|---|---|" + "---|" * len(RATES) + "---|---|---|---|"]
    for c, bots in a.items():
        for bot, r in bots.items():
            lines.append(f"| {c} | {bot} | {_c(r['blocked_fraction'])} | {_c(r['recognised_fraction'])} | " +
                         " | ".join(_c(r[k + '_per_min'], 1) for k in RATES) +
                         f" | {_c(r['counter_share'])} | {_c(r['cancelled_share'])} | {r['rejected_frames']} | "
                         f"{_c(r['compute_s_per_simulated_s'], 3)} |")
    lines += ["", "C has no recogniser (its recognised strikes are 0 by construction) and no behaviour machine: "
              "it plays blocking clips chosen by the player's sword position and attacks at random times, "
              "0.3 per second of the time it plays no clip (exponential waits), so 6-10 a minute here.", ""]
    if FIGURE.is_file():
        lines += [f"![blocks, hits and attacks by condition and bot]({FIGURE.name})", ""]
    if DISCUSSION.exists():
        lines += [DISCUSSION.read_text().rstrip(), ""]
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    from gfnn.interaction.bots import BOTS

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--seeds", default="0,1,2,3,4")
    ap.add_argument("--bots", default=",".join(BOTS))
    ap.add_argument("--worker", default="0/1")
    ap.add_argument("--report-only", action="store_true")
    ap.add_argument("--page-only", action="store_true", help="figure and page from the committed JSON (no fights)")
    a = ap.parse_args(argv)
    if a.page_only:
        def write(res):
            figure(res, FIGURE)
            atomic_write_text(PAGE, page(res))
        rebuild_page(JSON, write, (FIGURE, PAGE), "run the fights first")
        return 0
    seeds = [int(s) for s in a.seeds.split(",") if s]
    bots = [b for b in a.bots.split(",") if b]
    wi, wn = worker_share(a.worker)
    RUNS.mkdir(parents=True, exist_ok=True)
    jobs = [(c, b, s) for s in seeds for b in bots for c in CONDITIONS]
    fights = []
    for k, (c, b, s) in enumerate(jobs):
        path = RUNS / f"{c}_{b}_s{s}_{a.seconds:g}.json"
        if a.report_only or k % wn != wi:
            if path.exists():
                fights.append(json.loads(path.read_text()))
            continue
        print(f"== {c} {b} seed {s}", flush=True)
        fights.append(run_one(c, b, s, a.seconds))
    if not fights:
        print("nothing yet")
        return 0
    models = sorted({json.dumps(f.get("models"), sort_keys=True) for f in fights if f["condition"] != "C"})
    res = {"meta": metadata(seeds), "seconds": a.seconds, "bots": bots,
           "models": "; ".join(models) if models else "-", "conditions": aggregate(fights),
           "fights": len(fights)}
    write_json(JSON, res)
    figure(res, FIGURE)
    atomic_write_text(PAGE, page(res))
    print(f"wrote {JSON.relative_to(ROOT)}, {FIGURE.relative_to(ROOT)} and {PAGE.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
