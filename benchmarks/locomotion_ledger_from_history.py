"""Rebuild the locomotion run ledger from committed results, for runs whose folders are gone.

The runs reported up to commit e363f00 were trained on a machine whose ``runs/`` folder did not
survive; ``locomotion.json`` at that commit holds every run's full record for the headline
setting (``models[entry]["runs"]``) but, for the other settings (``idle``, ``limited``,
``clamped``), only per-entry summaries: the mean over seeds of the per-run path and speed means,
laps completed, and free rollouts diverged per run. A run added to an entry between two
commits is recovered from the difference of the two summaries (mean x seeds - the earlier
seeds' sum); the check that the earlier seeds did not change in between is the headline record,
which both commits hold per run. Whether a ``clamped`` GFNN cubic run lost the path comes from
the ``lost_runs`` count of the clamped claims (the MANN 8 side's headline runs are known).
Everything else a full record holds (medians, sds, motion quality, free-rollout rejections) is
absent in a reconstructed record, which says so in its ``reconstructed`` field.

    python benchmarks/locomotion_ledger_from_history.py 330bff0 e363f00

(commits oldest first; the last one is the source of the headline records; writes
``benchmarks/results/locomotion_runs.json`` and refuses to overwrite runs already there.)
"""

from __future__ import annotations

import argparse
import json
import subprocess
from pathlib import Path

from gfnn.locomotion.claims import LOST_FRACTION
from gfnn.locomotion.ledger import LEDGER_NAME, load_ledger, run_key, save_ledger

RESULTS = Path(__file__).parent / "results"
OTHER = ("idle", "limited", "clamped")


def committed(commit: str) -> dict:
    txt = subprocess.run(["git", "show", f"{commit}:benchmarks/results/locomotion.json"], check=True,
                         capture_output=True, text=True, cwd=Path(__file__).parent).stdout
    return json.loads(txt)


def headline_runs(res: dict, commit: str) -> dict[str, dict]:
    out = {}
    for ds, d in res["datasets"].items():
        gh = d.get("generator_config_hashes") or []
        prints = {name: fp for fp, names in (d.get("data_fingerprints") or {}).items() for name in names}
        curves = (d.get("schedule") or {}).get("curves") or {}
        for entry, m in d["models"].items():
            for r in m["runs"]:
                seed = int(r["seed"])
                out[run_key(ds, entry, seed)] = {
                    "dataset": ds, "entry": entry, "seed": seed, "steps": r.get("steps"), "val_loss": r.get("val_loss"),
                    "val_curve": curves.get(entry, []) if seed == 0 else [],
                    "generator_config_hash": gh[0] if len(gh) == 1 else None,
                    "data_fingerprint": prints.get(f"{entry}/seed{seed}"),
                    "recorded": {"commit": commit, "date": res["date"]},
                    "source": f"reconstructed from benchmarks/results/locomotion.json at {commit} (run folder lost)",
                    "start_test": ((res["settings"].get(ds) or {}).get(entry) or {}).get("start_test_seed0")
                    if seed == 0 else None,
                    "settings": {"rolling": r}}
    return out


def _lost_of(models: dict, entry: str) -> int:
    return sum(1 for r in models.get(entry, {}).get("runs", []) if (r.get("path_lost_fraction") or 0) > LOST_FRACTION)


def other_settings(history: list[tuple[str, dict]], runs: dict[str, dict]) -> None:
    """Per-run records of the non-headline settings, by differencing consecutive summaries."""
    known: dict[tuple, dict] = {}  # (ds, entry, setting, seed) -> record
    for commit, res in history:
        for ds, by_entry in res["settings"].items():
            for entry, by_setting in by_entry.items():
                for setting in OTHER:
                    s = by_setting.get(setting)
                    if not s:
                        continue
                    seeds = [int(x) for x in s["seeds"]]
                    new = [x for x in seeds if (ds, entry, setting, x) not in known]
                    if not new:
                        continue
                    if len(new) > 1:
                        raise SystemExit(f"{commit}: {ds}/{entry}/{setting}: seeds {new} added at once; "
                                         "give an intermediate commit")
                    x, n = new[0], len(seeds)
                    old = [known[(ds, entry, setting, k)] for k in seeds if k != x]
                    rec = {"seed": x, "path": {"mean": s["path_mean"] * n - sum(r["path"]["mean"] for r in old)},
                           "speed": {"mean": s["speed_mean"] * n - sum(r["speed"]["mean"] for r in old)},
                           "completed": bool(s["completed_laps"] - sum(r["completed"] for r in old)),
                           "free_rollouts_diverged": [i < s["free_rollouts_diverged"][seeds.index(x)]
                                                      for i in range(s["free_rollouts"][seeds.index(x)])],
                           "path_lost_fraction": None, "free_rejected": None,
                           "reconstructed": f"from the settings summaries of locomotion.json at "
                                            f"{' and '.join(c for c, _ in history)}: path and speed means, lap "
                                            "completion, free rollouts diverged (no medians, sds, quality, rejections)"}
                    if setting == "clamped" and entry == "gfnn_cubic_3x3":
                        claim = (res["datasets"][ds].get("claims_clamped") or {}).get("speed_mean_ratio_gfnn_over_mann8")
                        if claim is not None:
                            lost = claim.get("lost_runs", 0) - _lost_of(res["datasets"][ds]["models"], "mann8")
                            rec["path_lost"] = bool(lost - sum(bool(r.get("path_lost")) for r in old))
                    key = run_key(ds, entry, x)
                    rolling = (runs.get(key) or {}).get("settings", {}).get("rolling")
                    if rolling is None:
                        raise SystemExit(f"{commit}: {key} has a {setting} summary but no headline record")
                    rec["steps"] = rolling.get("steps")
                    known[(ds, entry, setting, x)] = rec
        # earlier seeds unchanged since: their headline records agree with the final commit's
        for ds, d in res["datasets"].items():
            for entry, m in d["models"].items():
                for r in m["runs"]:
                    final = runs[run_key(ds, entry, int(r["seed"]))]["settings"]["rolling"]
                    if abs(final["speed"]["mean"] - r["speed"]["mean"]) > 1e-9:
                        raise SystemExit(f"{commit}: {ds}/{entry}/seed{r['seed']} was re-evaluated later")
    for (ds, entry, setting, x), rec in known.items():
        runs[run_key(ds, entry, x)]["settings"][setting] = rec


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("commits", nargs="+", help="commits, oldest first; the last holds the headline records")
    ap.add_argument("--out", type=Path, default=RESULTS / LEDGER_NAME)
    a = ap.parse_args()
    history = [(c, committed(c)) for c in a.commits]
    runs = headline_runs(history[-1][1], history[-1][0])
    other_settings(history, runs)
    have = load_ledger(a.out)
    clash = sorted(set(have) & set(runs))
    if clash:
        raise SystemExit(f"{a.out} already holds {', '.join(clash)}: not overwritten")
    save_ledger(a.out, {**have, **runs})
    print(f"{a.out}: {len(runs)} runs reconstructed")


if __name__ == "__main__":
    main()
