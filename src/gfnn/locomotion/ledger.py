"""The run ledger: every evaluated locomotion run's record, kept in the repository.

Run folders (``runs/locomotion/<dataset>/<entry>/seed<k>/``: model files, checkpoints, cached
data) are too large for git and do not outlive the machine that trained them. What the
results page aggregates from a run is small, so every report writes it to
``benchmarks/results/locomotion_runs.json`` and the next report, on any machine, starts from
it::

    {"format": 1, "runs": {"dog/gfnn_cubic_3x3/seed0": {
        "dataset": "dog", "entry": "gfnn_cubic_3x3", "seed": 0, "steps": 300000,
        "val_loss": ..., "val_curve": [[step, loss], ...],
        "generator_config_hash": ..., "data_fingerprint": <sha256>,
        "data_identity": {"examples": <sha256>, "sketch": {...}} | null,   # gfnn.locomotion.fingerprint;
                                                  # null for runs on another run's data (bakes, pruned)
        "recorded": {"commit": ..., "date": ...}, "source": "run folder" | "<how reconstructed>",
        "start_test": {...} | null,
        "settings": {"rolling": <run record>, "idle": ..., "limited": ..., "clamped": ...}}}}

A *run record* is one evaluation setting's entry of ``models[entry]["runs"]`` in
``locomotion.json`` (:func:`setting_record`). A run folder on this machine with an
evaluation replaces the ledger's record of that run as a whole (:func:`merge`: a re-trained
seed is another model, its old settings are not mixed in); a run the ledger holds and this
machine does not is kept, and so is the ``recorded`` stamp of a local run whose record did not
change. Nothing here selects or drops a result.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
from pathlib import Path
from typing import Sequence

import numpy as np

from gfnn.fsutil import json_clean, write_json

__all__ = ["FORMAT", "LEDGER_NAME", "run_key", "setting_record", "local_runs", "merge", "load_ledger",
           "save_ledger", "records"]

FORMAT = 1
#: the ledger's file name, beside ``locomotion.json``
LEDGER_NAME = "locomotion_runs.json"
_RUN_FIELDS = ("dataset", "entry", "seed", "settings")


def run_key(dataset: str, entry: str, seed: int) -> str:
    return f"{dataset}/{entry}/seed{int(seed)}"


def setting_record(run_dir: Path, eval_dir: str, run: dict) -> dict | None:
    """One evaluation setting's run record from ``<run_dir>/<eval_dir>/eval.json`` (None if
    not evaluated): lap errors, the lost-path share, the speed error by requested-speed band
    (:func:`gfnn.locomotion.experiment.speed_by_band`), the lap's and each free rollout's rejected
    frames (the controller's row guard) and divergence,
    motion quality (gliding and contacts re-measured from the lap BVH,
    :func:`gfnn.locomotion.experiment.lap_quality`)."""
    from gfnn.locomotion.experiment import lap_quality, path_lost_fraction, speed_by_band

    ev = run_dir / eval_dir / "eval.json"
    if not ev.is_file():
        return None
    e = json.loads(ev.read_text())
    free = e.get("free_rollouts") or []
    quality = {k: v for k, v in (e.get("quality") or {}).items() if k != "duty_by_speed"}
    if quality:  # one source for every run, also those evaluated before these metrics
        mf = run_dir / "model.json" if (run_dir / "model.json").is_file() else e.get("model_file")
        lq = lap_quality(ev.parent / "evaluation_lap.bvh", mf)
        if lq is not None:
            quality.update({k: v for k, v in lq.items() if k != "duty_by_speed"})
    rej = [f["report"]["rejected"] for f in free if "report" in f]
    return {"seed": int(run_dir.name[4:]), "steps": run.get("steps"), "path": e["path"],
            "path_lost_fraction": path_lost_fraction(ev.parent / "evaluation_lap.npz"),
            "free_rejected": {"mean": float(np.mean(rej)), "n": len(rej), "per_rollout": [int(r) for r in rej]}
            if rej else None,
            "speed": e["speed"], "speed_other_windows": e.get("speed_other_windows"),   # protocol §7's 0.5 s / 2 s check
            "speed_by_band": speed_by_band(ev.parent / "evaluation_lap.npz"),   # descriptive, since 2026-12-22
            "completed": e["completed"], "lap_time_s": e["lap_time_s"],
            "diverged": e["report"]["diverged"], "lap_rejected": e["report"].get("rejected"),
            "free_rollouts_diverged": [f["diverged"] for f in free],
            "quality": quality, "val_loss": run.get("val_loss")}


def local_runs(root: str | os.PathLike, datasets: Sequence[str]) -> dict[str, dict]:
    """Every run folder under ``root`` with at least one evaluated setting, as ledger runs."""
    from gfnn.train.logs import val_curve
    from gfnn.locomotion.experiment import ENTRIES, EVAL_SETTINGS, Job, _git_commit
    from gfnn.locomotion.fingerprint import data_identity

    root = Path(root)
    out: dict[str, dict] = {}
    now = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
    for ds in datasets:
        for entry in ENTRIES:
            for sd in sorted((root / ds / entry).glob("seed*")):
                if not sd.name[4:].isdigit():
                    continue
                run = json.loads((sd / "run.json").read_text()) if (sd / "run.json").is_file() else {}
                settings = {name: r for name, st in EVAL_SETTINGS.items()
                            if (r := setting_record(sd, st.folder, run)) is not None}
                if not settings:
                    continue
                seed = int(sd.name[4:])
                # baked and derived entries have no data of their own: their cubic source's
                src = Job(ds, entry, seed, int(run.get("steps") or 0)).trained_from()
                src_dir = src.folder(root) if src is not None else sd
                src_run = run if src_dir == sd else (
                    json.loads((src_dir / "run.json").read_text()) if (src_dir / "run.json").is_file() else {})
                ev0 = sd / EVAL_SETTINGS["rolling"].folder / "eval.json"
                ident = data_identity(src_dir)
                out[run_key(ds, entry, seed)] = {
                    "dataset": ds, "entry": entry, "seed": seed, "steps": run.get("steps"),
                    "val_loss": run.get("val_loss"), "val_curve": [list(p) for p in val_curve(src_dir)],
                    "generator_config_hash": ((src_run.get("data") or {}).get("source") or {}).get(
                        "generator_config_hash"),
                    "data_fingerprint": ident and ident["sha256"],
                    # kept once, by the run that owns the data (derived runs share its sha256)
                    "data_identity": ident and src_dir == sd and {"examples": ident["examples"],
                                                                   "sketch": ident["sketch"]} or None,
                    "recorded": {"commit": _git_commit(), "date": now}, "source": "run folder",
                    "start_test": json.loads(ev0.read_text()).get("start_test") if ev0.is_file() else None,
                    "settings": settings}
    return out


def merge(ledger: dict[str, dict], local: dict[str, dict]) -> dict[str, dict]:
    """The ledger's runs with every run this machine has replacing its record as a whole;
    sorted by key. A local run whose record is the ledger's apart from ``recorded`` keeps the
    ledger's ``recorded`` (the commit and date it was first recorded at), so a report that
    changes nothing about a run does not rewrite it."""
    out = dict(ledger)
    for key, run in local.items():
        old = ledger.get(key)
        if old is not None and "recorded" in old and _comparable(old) == _comparable(run):
            run = {**run, "recorded": old["recorded"]}
        out[key] = run
    return dict(sorted(out.items()))


def _comparable(run: dict) -> dict:
    """A run as the ledger file stores it (strict JSON, see :func:`gfnn.fsutil.json_clean`),
    without ``recorded``."""
    return json.loads(json.dumps(json_clean({k: v for k, v in run.items() if k != "recorded"})))


def load_ledger(path: str | os.PathLike) -> dict[str, dict]:
    """The runs of a ledger file (empty if the file does not exist); a malformed file raises
    ``ValueError`` naming the file and the run or field."""
    path = Path(path)
    if not path.is_file():
        return {}
    try:
        d = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not JSON (line {exc.lineno}: {exc.msg})") from exc
    if not isinstance(d, dict) or d.get("format") != FORMAT or not isinstance(d.get("runs"), dict):
        raise ValueError(f"{path}: not a run ledger of format {FORMAT} (needs 'format': {FORMAT} and a 'runs' object)")
    from gfnn.locomotion.experiment import ENTRIES, EVAL_SETTINGS

    for key, r in d["runs"].items():
        missing = [f for f in _RUN_FIELDS if f not in r]
        if missing:
            raise ValueError(f"{path}: run {key!r} lacks {', '.join(missing)}")
        if key != run_key(r["dataset"], r["entry"], r["seed"]):
            raise ValueError(f"{path}: run {key!r} records dataset/entry/seed {r['dataset']}/{r['entry']}/{r['seed']}")
        if r["entry"] not in ENTRIES:
            raise ValueError(f"{path}: run {key!r}: unknown entry {r['entry']!r}")
        for name, rec in r["settings"].items():
            if name not in EVAL_SETTINGS:
                raise ValueError(f"{path}: run {key!r}: unknown setting {name!r} (known: {', '.join(EVAL_SETTINGS)})")
            for f in ("path", "speed"):  # null: a non-finite mean, as the JSON writer stores it
                if not isinstance(rec.get(f), dict) or "mean" not in rec[f] or not (
                        rec[f]["mean"] is None or isinstance(rec[f]["mean"], (int, float))):
                    raise ValueError(f"{path}: run {key!r}, setting {name!r}: field {f!r} needs a numeric 'mean'")
    return d["runs"]


def save_ledger(path: str | os.PathLike, runs: dict[str, dict]) -> Path:
    """Write the ledger atomically."""
    return write_json(path, {"format": FORMAT, "about": "gfnn.locomotion.ledger: every evaluated run's record",
                             "runs": dict(sorted(runs.items()))})


def records(runs: dict[str, dict], dataset: str, entry: str, setting: str) -> list[tuple[dict, dict]]:
    """``(run, record)`` of ``entry`` on ``dataset`` evaluated in ``setting``, by seed."""
    out = [(r, r["settings"][setting]) for r in runs.values()
           if r["dataset"] == dataset and r["entry"] == entry and setting in r["settings"]]
    return sorted(out, key=lambda p: p[0]["seed"])

