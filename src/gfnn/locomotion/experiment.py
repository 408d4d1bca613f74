"""The pre-registered locomotion experiment: plan, run (resumable), aggregate, report.

Implements ``docs/results/locomotion_protocol.md``: the entries of §1 on the datasets of §3,
seeds per entry, each trained with :func:`gfnn.locomotion.train.train_locomotion` (or baked
from its cubic GFNN), evaluated on the fixed path (§6-7) and on free rollouts, then
aggregated into the ``locomotion.json`` contract of SPEC.md::

    {"datasets": {"synthetic"|"dog": {"models": {"gfnn_cubic_3x3"|"mann8"|...:
        {"path_mean": cm, "speed_mean": cm/s, ...}}}}}

Every job lives in ``<root>/<dataset>/<entry>/seed<k>/`` (checkpoints, ``model.json``,
``run.json``, ``eval/eval.json``), so an interrupted run resumes job by job and inside a
training run from its last checkpoint. Nothing here chooses anything from evaluation
results.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import functools
import inspect
import json
import math
import os
import platform
import time
import warnings
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from gfnn.fsutil import atomic_path
from gfnn.fsutil import json_clean as _clean
from gfnn.fsutil import write_json as _write_json
from gfnn.locomotion.train import LocomotionTrainConfig
from gfnn.provenance import cpu_name, git_commit

__all__ = ["ENTRIES", "ENTRY_DERIVED", "FROZEN_GENERATOR_HASH", "data_fingerprint", "THESIS_TABLE_4_2", "THESIS_SEEDS", "Job", "plan", "run_job", "evaluate_job",
           "aggregate", "measure_table_4_1", "timing_input", "train_groups", "Busy", "job_status", "settings_needed",
           "EVAL_SETTINGS", "EvalSetting", "setting_name", "rolling_start_input", "ROLLING_START_SPEED", "data_gamma_support",
           "SPEED_BANDS_CM_S", "speed_by_band"]

#: entry -> (model kind, restructure, bake grid or None); protocol §1
ENTRIES: dict[str, tuple[str, bool, int | None]] = {
    "gfnn_cubic_3x3": ("gfnn", True, None),
    "gfnn_cubic_3x3_norestruct": ("gfnn", False, None),
    **{f"gfnn_linear_{n}": ("gfnn", True, n) for n in (3, 5, 7, 9, 11)},
    "gfnn_cubic_3x3_fit": ("gfnn", True, None),
    "gfnn_cubic_3x3_env": ("gfnn", True, None),
    "gfnn_cubic_3x3_env_mirror": ("gfnn", True, None),
    "gfnn_cubic_3x3_l2x100": ("gfnn", True, None),
    "gfnn_cubic_3x3_pruned": ("gfnn", True, None),
    "gfnn_cubic_3x3_smooth": ("gfnn", True, None),
    "gfnn_cubic_3x3_smooth1e4": ("gfnn", True, None),
    "mann8": ("mann8", False, None),
    "mann8_mirror": ("mann8", False, None),
    "mann8_restruct": ("mann8", True, None),
    "mann9": ("mann9", False, None),
    "mann9_restruct": ("mann9", True, None),
    "mann8_l2x100": ("mann8", False, None),
}

#: training-config overrides of an entry (amendments 2026-12-13 18:38, 21:11, 21:57, 2026-12-14
#: 03:20, 2026-12-20 08:39 and 11:34): ours, not the thesis's
ENTRY_CONFIG: dict[str, dict[str, Any]] = {"gfnn_cubic_3x3_fit": {"fit_axes": True},
                                           "gfnn_cubic_3x3_env": {"fit_envelope": True},
                                           "gfnn_cubic_3x3_env_mirror": {"fit_envelope": True, "mirror": True},
                                           "mann8_mirror": {"mirror": True},
                                           "gfnn_cubic_3x3_l2x100": {"l2": 100.0},
                                           "mann8_l2x100": {"l2": 100.0},
                                           "gfnn_cubic_3x3_smooth": {"grid_smoothness": 100.0},
                                           "gfnn_cubic_3x3_smooth1e4": {"grid_smoothness": 10_000.0}}
#: entries derived from the cubic GFNN of the same dataset, seed and schedule without training,
#: besides the linear bakes: entry -> how (amendment 2026-12-14 03:45:
#: :func:`gfnn.locomotion.experts.prune_model_file`)
ENTRY_DERIVED: dict[str, str] = {"gfnn_cubic_3x3_pruned": "prune"}
#: entries run on some datasets only (amendment 2026-12-13 21:57): the mirrored pair is for `dog`
ENTRY_DATASETS: dict[str, tuple[str, ...]] = {"gfnn_cubic_3x3_env_mirror": ("dog",), "mann8_mirror": ("dog",)}

#: datasets whose §4 schedule rule was withdrawn (every run trains the full 300 000 steps)
SCHEDULE_WITHDRAWN: dict[str, str] = {
    "dog": "amendment of 2026-12-13 22:31: at 50 000 steps the GFNNs freeze into a gliding pose at "
           "200-300 cm/s; the validation loss the rule reads is one unseen take and plateaus long before"}

#: Table 4-2 (path cm, speed cm/s): median, mean, sd
THESIS_TABLE_4_2: dict[str, dict[str, tuple[float, float, float]]] = {
    "gfnn_cubic_3x3": {"path": (5.7, 8.8, 8.7), "speed": (22.5, 32.2, 29.9)},
    "gfnn_cubic_3x3_norestruct": {"path": (7.7, 9.6, 7.6), "speed": (23.6, 40.3, 41.9)},
    "gfnn_linear_3": {"path": (5.0, 10.6, 11.6), "speed": (23.9, 45.0, 51.8)},
    "gfnn_linear_5": {"path": (6.5, 11.9, 11.5), "speed": (21.1, 42.0, 48.0)},
    "gfnn_linear_7": {"path": (6.0, 10.3, 10.4), "speed": (21.2, 39.3, 43.9)},
    "gfnn_linear_9": {"path": (6.2, 9.5, 9.4), "speed": (21.5, 37.0, 40.0)},
    "gfnn_linear_11": {"path": (6.0, 9.2, 9.1), "speed": (22.1, 35.7, 37.6)},
    "mann8": {"path": (6.6, 8.4, 8.0), "speed": (41.3, 67.6, 63.0)},
    "mann8_restruct": {"path": (51.3, 46.9, 32.9), "speed": (77.7, 82.9, 51.3)},
    "mann9": {"path": (7.7, 10.0, 7.8), "speed": (47.0, 65.3, 53.9)},
    "mann9_restruct": {"path": (38.5, 41.1, 28.6), "speed": (73.5, 83.9, 55.2)},
}
#: six-seed figures of §4.5.1: mean of the mean errors +- sd across seeds
THESIS_SEEDS = {"mann8": {"path": (8.5, 1.3), "speed": (64.9, 13.9)},
                "gfnn_cubic_3x3": {"path": (9.5, 0.9), "speed": (32.0, 1.4)}}

#: pre-registered seeds a derived entry's claims may use (amendment 2026-12-14 03:45: the pruning
#: rule was found on seed 0, which is not part of the entry even when run)
JUDGED_SEEDS = {"gfnn_cubic_3x3_pruned": (1, 2, 3, 4, 5)}
DEFAULT_SEEDS = {"gfnn_cubic_3x3": (0, 1, 2, 3, 4, 5), "mann8": (0, 1, 2, 3, 4, 5), **JUDGED_SEEDS}

#: protocol §3 as amended 2026-12-13 16:05: the default GeneratorConfig of the reported runs
FROZEN_GENERATOR_HASH = "e729c9a4950880ee2e525bfce731bfc20a295dbc0e898481968e4555e8af267c"


def data_fingerprint(folder: str | os.PathLike) -> str | None:
    """sha256 over the training and test arrays of a run's ``data.npz`` (None if absent):
    pins the data where a generator *configuration* hash cannot pin generator code. Bit-level:
    see :func:`gfnn.locomotion.fingerprint.data_identity` for the comparison up to rounding."""
    from gfnn.locomotion.fingerprint import data_identity

    ident = data_identity(folder)
    return None if ident is None else ident["sha256"]


@dataclass(frozen=True)
class Job:
    dataset: str
    entry: str
    seed: int
    steps: int

    @property
    def kind(self) -> str:
        return ENTRIES[self.entry][0]

    @property
    def restructure(self) -> bool:
        return ENTRIES[self.entry][1]

    @property
    def bake(self) -> int | None:
        return ENTRIES[self.entry][2]

    def folder(self, root: Path) -> Path:
        return Path(root) / self.dataset / self.entry / f"seed{self.seed}"

    @property
    def derived(self) -> str | None:
        """How a derived entry (:data:`ENTRY_DERIVED`, not the bakes) is made from its source."""
        return ENTRY_DERIVED.get(self.entry)

    def trained_from(self) -> Job | None:
        """A baked or derived entry comes from the cubic GFNN of the same dataset, seed and schedule."""
        return replace(self, entry="gfnn_cubic_3x3") if (self.bake or self.derived) else None

    def config(self, **overrides) -> LocomotionTrainConfig:
        return LocomotionTrainConfig(model=self.kind, data=self.dataset, seed=self.seed, steps=self.steps,
                                     restructure=self.restructure, **{**ENTRY_CONFIG.get(self.entry, {}), **overrides})


def plan(datasets=("synthetic", "dog"), entries=None, seeds: dict | tuple | None = None,
         steps: int | dict = 300_000) -> list[Job]:
    """Jobs in protocol order: headline runs first (cubic GFNN, MANN 8; seed 0), then the
    rest by seed. ``seeds``: tuple for every entry or dict entry -> tuple (default: 0-2,
    0-5 for GFNN cubic and MANN 8); ``steps``: int or dict entry -> int."""
    entries = list(entries or ENTRIES)
    unknown = [e for e in entries if e not in ENTRIES]
    if unknown:
        raise ValueError(f"unknown entries {unknown}; known: {list(ENTRIES)}")

    def seeds_of(e):
        if isinstance(seeds, dict):
            return tuple(seeds.get(e, (0, 1, 2)))
        if seeds is not None:
            return tuple(seeds)
        return DEFAULT_SEEDS.get(e, (0, 1, 2))

    def steps_of(e):
        return int(steps.get(e, 300_000)) if isinstance(steps, dict) else int(steps)

    datasets = list(datasets)
    jobs = [Job(d, e, s, steps_of(e)) for d in datasets for e in entries for s in seeds_of(e)
            if d in ENTRY_DATASETS.get(e, (d,))]
    head = {"gfnn_cubic_3x3", "mann8"}
    return sorted(jobs, key=lambda j: (j.seed != 0 or j.entry not in head, j.seed, list(ENTRIES).index(j.entry),
                                       datasets.index(j.dataset)))


def _git_commit() -> str:
    """The commit of the checkout this module runs from (``"unknown"`` outside one)."""
    return git_commit(Path(__file__).parent)


class EvalSetting(NamedTuple):
    folder: str          # <run>/<folder>/eval.json
    start: str           # lap start: "rolling" or "idle" (the model file's start pose)
    limits: bool         # controller turn-rate and acceleration limits
    free: bool           # free rollouts (from the start pose) and, for the headline, the start test
    clamp: bool = False  # GFNN grid coordinate clamped to the data's support (GFNN entries only)


#: evaluation settings (protocol amendments 2026-12-13 18:05 and 18:12). ``rolling`` is the
#: headline; free rollouts and the standstill start test start from the model file's start pose.
EVAL_SETTINGS: dict[str, EvalSetting] = {
    "rolling": EvalSetting("eval", "rolling", False, True),
    "idle": EvalSetting("eval_idle", "idle", False, False),
    "limited": EvalSetting("eval_limited", "rolling", True, True),
    "clamped": EvalSetting("eval_clamped", "rolling", False, True, clamp=True),
}


def check_settings(settings) -> tuple[str, ...]:
    """``settings`` as a tuple, or ValueError naming the unknown ones and the known."""
    unknown = [n for n in settings if n not in EVAL_SETTINGS]
    if unknown:
        raise ValueError(f"unknown evaluation setting(s) {', '.join(unknown)}; choose from {', '.join(EVAL_SETTINGS)}")
    return tuple(settings)


def setting_name(start: str, limits: bool, clamp: bool) -> str:
    """The :data:`EVAL_SETTINGS` name of an evaluation's (start, limits, clamp) combination,
    else a descriptive ``start+limits+clamped`` label for combinations the protocol lacks."""
    for name, st in EVAL_SETTINGS.items():
        if (st.start, st.limits, st.clamp) == (start, limits, clamp):
            return name
    return "+".join(k for k, on in ((start, True), ("limits", limits), ("clamped", clamp)) if on)


#: the rolling start's speed: the evaluation profile at progress 0 (cm/s)
ROLLING_START_SPEED = 60.0


def rolling_start_input(data_file: str | os.PathLike, speed: float = ROLLING_START_SPEED) -> np.ndarray:
    """The rolling start of a dataset: :func:`gfnn.locomotion.train.rolling_start_example`
    on the original training split cached in a run's ``data.npz``."""
    from gfnn.locomotion.dataset import LocomotionData
    from gfnn.locomotion.train import rolling_start_example

    d = LocomotionData.load(data_file)
    return rolling_start_example(d.x_train, d.spec, speed)


def data_gamma_support(data_file: str | os.PathLike, model_file: str | os.PathLike) -> dict:
    """The model file's ``meta.locomotion.gamma_support``, or (models trained before it was
    written) the same computed from the original training split in ``data_file`` with the
    model's VMax (:func:`gfnn.locomotion.gamma.gamma_support`)."""
    from gfnn.io.modelfile import read_header
    from gfnn.locomotion.dataset import LocomotionData
    from gfnn.locomotion.gamma import gamma_support, locomotion_gamma

    meta = (read_header(model_file)[0].get("meta") or {}).get("locomotion") or {}
    if meta.get("gamma_support"):
        return meta["gamma_support"]
    d = LocomotionData.load(data_file)
    g = locomotion_gamma(d.spec, float(meta.get("v_max", 300.0)), float(meta.get("a_max", math.pi)),
                         meta.get("a_envelope")).numpy(
        d.x_train.astype(np.float32), None)
    return gamma_support(g)


#: the quality fields :func:`lap_quality` recomputes from the lap BVH for every run
LAP_QUALITY_KEYS = ("glide_fraction", "contact_fraction", "foot_sliding_cm_s", "foot_sliding_mean_cm_s",
                    "duty_by_speed")


def lap_quality(bvh: str | os.PathLike, model_file: str | os.PathLike | None) -> dict | None:
    """The lap's gliding (:func:`gfnn.locomotion.evaluate.glide_fraction`) and foot contacts
    (contact fraction, sliding, duty per speed band; measured from the controller's ground
    plane, :data:`gfnn.locomotion.evaluate.CONTROLLER_GROUND`, protocol amendment of
    2026-12-14) from an evaluation lap's BVH: the one source the results use for every run,
    whenever it was evaluated. None without the BVH or the model's feet. Kept beside the BVH in
    ``lap_quality.json`` while the two files' versions and the measuring code are unchanged
    (:func:`gfnn.fsutil.cached_json`): the report aggregates every setting of every run.
    Non-finite values come back as None (JSON)."""
    from gfnn.fsutil import cached_json, versions_key

    bvh = Path(bvh)
    if not bvh.is_file():
        return None
    mf = Path(model_file) if model_file else None
    key = versions_key([bvh] + ([mf] if mf else []), str(mf), _lap_quality_code())
    return cached_json(bvh.parent / LAP_QUALITY_CACHE, key, lambda: _lap_quality(bvh, mf))


#: the file :func:`lap_quality` keeps beside an evaluation lap
LAP_QUALITY_CACHE = "lap_quality.json"


def path_lost_fraction(lap_npz: str | os.PathLike) -> float | None:
    """The share of an evaluation lap's frames more than :data:`gfnn.locomotion.claims.LOST_CM`
    from the path (a NaN root counts as lost; the lost-path rule of the amendment of 2026-12-14
    02:06), from the lap's ``evaluation_lap.npz``; None without it or with no frames. Read
    each time: one small array, milliseconds."""
    from gfnn.locomotion.claims import LOST_CM

    f = Path(lap_npz)
    if not f.is_file():
        return None
    with np.load(f, allow_pickle=False) as z:
        pe = np.asarray(z["path_error"], dtype=np.float64)
    return float(np.mean(~(pe <= LOST_CM))) if pe.size else None


#: requested-speed bands (cm/s) of :func:`speed_by_band`: [lo, hi), the last one open above
SPEED_BANDS_CM_S = (0.0, 100.0, 150.0, 200.0, 250.0)


def speed_by_band(lap_npz: str | os.PathLike, edges: tuple[float, ...] = SPEED_BANDS_CM_S) -> list[dict] | None:
    """An evaluation lap's speed error by requested-speed band, from its ``evaluation_lap.npz``
    (descriptive, not a registered metric): where the lap's speed error comes from, e.g. fast
    requests the data barely covers. One entry per band that has frames, in order::

        {"band": [lo, hi | None], "frames": share of the frames, "requested": mean cm/s,
         "actual": mean cm/s, "error": mean |actual - requested|, "error_share": band's share of
         the lap's summed error}

    Shares are of the frames in some band (with ``edges`` starting at 0, every frame): frames
    whose actual or requested speed is not finite (a NaN root), or whose request lies below
    ``edges[0]``, are left out. None without the file or without such a frame; ValueError, naming
    the file, for arrays that are not two equally long series, or edges not increasing. Read
    each time: two small arrays."""
    e = np.asarray(edges, dtype=np.float64)
    if e.ndim != 1 or not len(e) or not np.all(np.isfinite(e)) or np.any(np.diff(e) <= 0):
        raise ValueError(f"speed_by_band: edges must be finite and increasing, got {edges!r}")
    f = Path(lap_npz)
    if not f.is_file():
        return None
    with np.load(f, allow_pickle=False) as z:
        req = np.asarray(z["requested_speed"], dtype=np.float64)
        act = np.asarray(z["actual_speed"], dtype=np.float64)
    if req.ndim != 1 or req.shape != act.shape:
        raise ValueError(f"{f}: requested_speed {req.shape} and actual_speed {act.shape} must be two "
                         "series of one length")
    band = np.searchsorted(e, req, side="right") - 1
    ok = np.isfinite(req) & np.isfinite(act) & (band >= 0)
    if not ok.any():
        return None
    req, act, band = req[ok], act[ok], band[ok]
    err = np.abs(act - req)
    total = float(err.sum())
    out = []
    for b in range(len(edges)):
        m = band == b
        if not m.any():
            continue
        out.append({"band": [float(edges[b]), float(edges[b + 1]) if b + 1 < len(edges) else None],
                    "frames": float(m.mean()), "requested": float(req[m].mean()),
                    "actual": float(act[m].mean()), "error": float(err[m].mean()),
                    "error_share": float(err[m].sum() / total) if total > 0 else 0.0})
    return out


def _lap_quality(bvh: Path, model_file: Path | None) -> dict | None:
    from gfnn.io.modelfile import read_header
    from gfnn.locomotion.evaluate import CONTROLLER_GROUND, contact_profile, glide_fraction
    from gfnn.locomotion.features import LocomotionSpec
    from gfnn.motion import load_bvh

    try:
        meta = (read_header(model_file)[0].get("meta") or {}).get("locomotion") or {} if model_file else {}
        spec = LocomotionSpec.from_dict(meta["spec"]) if meta.get("spec") else LocomotionSpec()
        m = load_bvh(bvh)
        names = list(m.skeleton.names)
        feet = [names.index(f) for f in spec.feet]
    except (OSError, ValueError, KeyError):
        return None
    P = m.global_positions()
    skel = {"names": names, "parents": m.skeleton.parents, "offsets": m.skeleton.offsets}
    cp = contact_profile(P, skel, spec.feet, m.fps, ground=CONTROLLER_GROUND)
    return {"glide_fraction": glide_fraction(P, feet, m.fps)["glide_fraction"],
            "contact_fraction": cp["contact_fraction"], "foot_sliding_cm_s": cp["sliding_cm_s"],
            "foot_sliding_mean_cm_s": cp["sliding_mean_cm_s"], "duty_by_speed": cp["duty_by_speed"]}


#: the measuring function's own source, part of :func:`lap_quality`'s cache key
_LAP_QUALITY_CODE = inspect.getsource(_lap_quality)


@functools.cache
def _lap_quality_code() -> str:
    """A digest of the code :func:`lap_quality` measures with (its own and
    ``gfnn.locomotion.evaluate``'s source), read once per process."""
    import hashlib

    from gfnn.locomotion import evaluate

    return hashlib.sha256((Path(evaluate.__file__).read_text() + _LAP_QUALITY_CODE).encode()).hexdigest()


def _data_file(root: Path, job: Job) -> Path:
    """The cached original dataset of a job: its (or its bake source's) run folder, else the
    entry folder (seeds trained together), else any run of the same dataset (all share one
    data fingerprint, protocol §3)."""
    src = (job.trained_from() or job).folder(root)
    for f in (src / "data.npz", src.parent / "data.npz", *sorted((root / job.dataset).glob("*/seed*/data.npz")),
              *sorted((root / job.dataset).glob("*/data.npz"))):
        if f.is_file():
            return f
    raise FileNotFoundError(f"no data.npz for {job.dataset}/{job.entry}/seed{job.seed} under {root}")


def run_job(job: Job, root: str | os.PathLike, free_minutes: float = 10.0, free_seeds=(0, 1, 2),
            evaluate: bool = True, max_seconds: float = 285.0, settings=tuple(EVAL_SETTINGS), wait: bool = True,
            **overrides) -> dict:
    """Train (resuming) or bake the job's model, then evaluate it in each of ``settings``
    (each skipped when its ``eval.json`` exists). Returns the headline evaluation ({} when
    it is not there yet).

    ``wait=False`` (workers sharing one queue, ``experiment --skip-busy``): a training that
    another process holds raises :class:`Busy` instead of waiting for it, and a setting another
    process is evaluating is left to that process."""
    from gfnn.locomotion.train import bake_model_file, train_locomotion

    root = Path(root)
    out = job.folder(root)
    model = out / "model.json"
    if job.trained_from() is not None:
        src = job.trained_from()
        src_model = src.folder(root) / "model.json"
        if _derived_current(out, src.steps):
            pass          # made from its source at this schedule: the source is not needed again
        elif not src_model.is_file() or not _finished(src.folder(root), src.steps):
            run_job(src, root, free_minutes, free_seeds, evaluate=False, max_seconds=max_seconds, wait=wait,
                    **overrides)
        with _training_lock(out, wait):  # two workers never make (or retire) one derived model at once
            _retire_stale_derived(out, src.steps)
            if not model.is_file():  # one record for every derived model: its source and how it was made
                if job.bake:
                    bake_model_file(src_model, job.bake, "linear", out / "model")
                    how = {"how": "bake", "grid": job.bake, "mode": "linear"}
                else:
                    from gfnn.locomotion.experts import SUPPORT_THRESHOLD, prune_model_file

                    _, mapping = prune_model_file(src.folder(root), out / "model")
                    how = {"how": job.derived, "threshold": SUPPORT_THRESHOLD,
                           "replaced": {str(e): v for e, v in mapping.items()}}
                _write_json(out / "run.json", {"derived_from": {"model": str(src_model), **how}, "steps": src.steps,
                                               "config": job.config(**overrides).to_dict()})
    elif not _finished(out, job.steps):
        with _training_lock(out, wait):  # another process training this folder: wait for it, then re-check
            if not _finished(out, job.steps):
                _retire_before_extending(out)
                train_locomotion(job.config(**overrides), out, resume=True)
    if not evaluate:
        return {}
    cache: dict[str, object] = {}  # the dataset is loaded at most once per job

    def cached(key, make):
        if key not in cache:
            cache[key] = make()
        return cache[key]

    check_settings(settings)
    for name in settings:
        st = EVAL_SETTINGS[name]
        if (out / st.folder / "eval.json").is_file() or (st.clamp and job.kind != "gfnn"):
            continue
        # another process evaluating this setting (workers taking the settings in other orders):
        # wait for it, then re-check (or, not waiting, leave it to that process)
        with contextlib.ExitStack() as stack:
            try:
                stack.enter_context(_folder_lock(out / st.folder, ".eval.lock", wait))
            except Busy:
                continue
            if (out / st.folder / "eval.json").is_file():
                continue
            data_file = cached("file", lambda: _data_file(root, job)) if (st.start == "rolling" or st.clamp) else None
            x0 = cached("x0", lambda: rolling_start_input(data_file)) if st.start == "rolling" else None
            support = cached("support", lambda: data_gamma_support(data_file, model)) if st.clamp else None
            evaluate_job(model, out / st.folder, free_minutes if st.free else 0.0, free_seeds, max_seconds,
                         name=f"{job.entry} seed {job.seed}", start_input=x0, limits=st.limits, setting=name,
                         start_test_too=(name == "rolling"), gamma_support=support)
    return _headline(out, settings)


def _headline(out: Path, settings) -> dict:
    head = out / EVAL_SETTINGS["rolling"].folder / "eval.json"
    return json.loads(head.read_text()) if "rolling" in settings and head.is_file() else {}


def _run_steps(out: Path) -> int | None:
    """The schedule a run folder's model was made at (``run.json``'s steps); None without a
    model file and its record."""
    rec = out / "run.json"
    if not (out / "model.json").is_file() or not rec.is_file():
        return None
    return json.loads(rec.read_text()).get("steps")


def _derived_current(out: Path, src_steps: int) -> bool:
    """A baked or derived model made from its source at ``src_steps`` (see :func:`_retire_stale_derived`)."""
    return _run_steps(out) == src_steps


#: non-blocking attempts (0.05 s apart) before a lock counts as held by a worker
_BUSY_TRIES = 5


class Busy(RuntimeError):
    """Another process holds the lock a job needs (``run_job(wait=False)``)."""


@contextlib.contextmanager
def _folder_lock(folder: Path, name: str, wait: bool = True):
    """An exclusive lock on ``<folder>/<name>`` for as long as this process works there
    (``fcntl.flock``: released by the kernel if the process dies). ``wait=False``: raise
    :class:`Busy` at once if another process holds it."""
    import fcntl

    folder.mkdir(parents=True, exist_ok=True)
    with open(folder / name, "a") as f:
        for attempt in range(1 if wait else _BUSY_TRIES):  # a status probe holds a lock for microseconds
            try:
                fcntl.flock(f, fcntl.LOCK_EX | (0 if wait else fcntl.LOCK_NB))
                break
            except BlockingIOError:
                if attempt == _BUSY_TRIES - 1:
                    raise Busy(f"{folder}: another process holds {name}") from None
                time.sleep(0.05)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def _training_lock(folder: Path, wait: bool = True):
    """The lock on ``<folder>/.train.lock`` held while this process trains there: two jobs that
    need the same run (a bake or a derived entry and its source, or two workers) never train
    it at once."""
    return _folder_lock(folder, ".train.lock", wait)


def _locked(folder: Path, name: str) -> bool:
    """Whether another process holds ``<folder>/<name>`` now (a probe; creates nothing)."""
    if not (folder / name).is_file():
        return False
    try:
        with _folder_lock(folder, name, wait=False):
            return False
    except Busy:
        return True


def settings_needed(job: Job, settings=tuple(EVAL_SETTINGS)) -> tuple[str, ...]:
    """The evaluation settings that apply to ``job`` (``clamped`` is for GFNN grids only)."""
    return tuple(s for s in settings if not (EVAL_SETTINGS[s].clamp and job.kind != "gfnn"))


def job_status(job: Job, root: str | os.PathLike, ledger: dict[str, dict] | None = None,
               settings=tuple(EVAL_SETTINGS)) -> tuple[str, str]:
    """Where a job stands, as ``(state, detail)``, without touching it. States:

    * ``"done"``: trained to the job's schedule (a derived job: made from its source at that
      schedule) and every applicable setting evaluated here;
    * ``"recorded"``: not here, but the run ledger holds it at this schedule in every setting;
    * ``"lost"``: the ledger holds this run (or a derived job's source) but its model is not
      here, so running the job would train a *new* model of a recorded seed (the ledger would
      then take the new one, :func:`gfnn.locomotion.ledger.merge`);
    * ``"busy"``: another process holds its (or its source's) training lock;
    * ``"to do"``: anything else (detail: the checkpoint step reached, or what is left).
    """
    from gfnn.locomotion.ledger import run_key

    root, ledger = Path(root), ledger or {}
    need = settings_needed(job, settings)
    out = job.folder(root)
    left = [s for s in need if not (out / EVAL_SETTINGS[s].folder / "eval.json").is_file()]
    src = job.trained_from() or job
    src_out = src.folder(root)
    made = _derived_current(out, src.steps) if src is not job else _finished(out, job.steps)
    if made and not left:
        return "done", "evaluated here"
    if src is not job and made:
        return "to do", "evaluate " + ", ".join(left)
    rec = ledger.get(run_key(job.dataset, job.entry, job.seed))
    here = (src_out / "model.json").is_file() or (src_out / "checkpoints").is_dir()  # what training would resume
    if not here and rec is not None and rec.get("steps") == job.steps and all(s in rec["settings"] for s in need):
        return "recorded", "in the run ledger"
    src_rec = ledger.get(run_key(src.dataset, src.entry, src.seed))
    if not here and (rec is not None or src_rec is not None):
        what = "this run" if rec is not None else f"its source {src.entry} seed {src.seed}"
        return "lost", (f"the ledger holds {what}, whose model is not here: running it would train a new "
                        "model (copy the run folder here to evaluate it, or run without --skip-recorded to retrain)")
    if _locked(src_out, ".train.lock"):
        return "busy", f"{src.entry} seed {src.seed} is training in another process"
    if src is not job and _locked(out, ".train.lock"):
        return "busy", f"{job.entry} seed {job.seed} is being made from its source in another process"
    if not _finished(src_out, src.steps):
        ck = src_out / "checkpoints" / "latest.json"
        ens = src_out.parent / "ensemble" / "checkpoints" / "latest.json"   # seeds trained together
        where = ""
        if not ck.is_file() and ens.is_file():
            where = (f" (an ensemble checkpoint at step {json.loads(ens.read_text()).get('step', 0):,} "
                     "resumes only with --ensemble)")
        step = json.loads(ck.read_text()).get("step", 0) if ck.is_file() else 0
        return "to do", f"train {src.entry} seed {src.seed} from step {step:,}{where}" + (
            ", then evaluate" if left else "")
    if src is not job:
        return "to do", ("make it from its source, then evaluate " + ", ".join(left)) if left else \
            "make it again from its source (its record is stale)"
    return "to do", "evaluate " + ", ".join(left)


def _retire_stale_derived(out: Path, src_steps: int) -> None:
    """A baked or derived model whose ``run.json`` is missing (interrupted between the two
    writes) or records another source schedule than ``src_steps`` (its source was extended)
    is made again: its model file is removed and its evaluations are kept beside, renamed
    ``<setting folder>.stale-<steps>``."""
    model, rec = out / "model.json", out / "run.json"
    if not model.is_file() or _derived_current(out, src_steps):
        return
    steps = _run_steps(out)
    _retire_evaluations(out, steps)
    model.unlink()
    rec.unlink(missing_ok=True)


def _retire_evaluations(out: Path, steps) -> None:
    """Keep a run's evaluations of an older model beside, as ``<setting folder>.stale-<steps>``
    (the ledger and the report read only the setting folders themselves)."""
    for d in sorted(out.glob("eval*")):
        if d.is_dir() and ".stale-" not in d.name:
            target = out / f"{d.name}.stale-{steps}"
            k = 1
            while target.exists():   # retired twice at one schedule: keep both
                target, k = out / f"{d.name}.stale-{steps}-{k}", k + 1
            d.rename(target)


def _retire_before_extending(out: Path) -> None:
    """A trained run about to be trained further (a longer schedule) is another model: its
    evaluations are retired first, so a kill during the training cannot leave them standing for
    the new model."""
    steps = _run_steps(out)
    if steps is not None:
        _retire_evaluations(out, steps)


def train_groups(jobs: list[Job], root: str | os.PathLike, **overrides) -> list[tuple[str, str, list[int]]]:
    """Train the unfinished seeds of each (dataset, entry) together with
    :func:`gfnn.locomotion.train.train_seeds` (baked entries excluded: they come from the
    cubic GFNN's seeds). The members land in the same ``seed<k>`` folders as single jobs,
    so :func:`run_job` then only evaluates them. Each member's training lock is held meanwhile
    (:func:`_training_lock`), like a single job's. Returns the groups trained."""
    from gfnn.locomotion.train import train_seeds

    root = Path(root)
    groups: dict[tuple[str, str, int], list[int]] = {}
    for j in jobs:
        src = j.trained_from() or j
        if not _finished(src.folder(root), src.steps):
            groups.setdefault((src.dataset, src.entry, src.steps), [])
            if src.seed not in groups[(src.dataset, src.entry, src.steps)]:
                groups[(src.dataset, src.entry, src.steps)].append(src.seed)
    done = []
    for (ds, entry, steps), seeds in groups.items():
        job = Job(ds, entry, seeds[0], steps)
        with contextlib.ExitStack() as stack:  # every member's folder, in seed order (no lock cycle)
            for s in sorted(seeds):
                stack.enter_context(_training_lock(replace(job, seed=s).folder(root)))
            todo = sorted(s for s in seeds if not _finished(replace(job, seed=s).folder(root), steps))
            if todo:  # another process may have trained some while this one waited
                for s in todo:
                    _retire_before_extending(replace(job, seed=s).folder(root))
                train_seeds(job.config(**overrides), todo, root / ds / entry, resume=True)
                done.append((ds, entry, todo))
    return done


def _finished(folder: Path, steps: int) -> bool:
    done = _run_steps(folder)
    return done is not None and int(done) >= steps


def evaluate_job(model_file: str | os.PathLike, out: str | os.PathLike, free_minutes: float = 10.0,
                 free_seeds=(0, 1, 2), max_seconds: float = 285.0, name: str = "", plots: bool = True,
                 bvh: bool = True, start_input=None, limits: bool = False, setting: str = "",
                 start_test_too: bool = False, gamma_support: dict | None = None,
                 blas_threads: int | None = 1, say=None) -> dict:
    """Evaluation lap + motion quality + free rollouts of one model file -> ``out/eval.json``
    (+ ``evaluation_lap.npz``/``.bvh``, ``path.png`` (fig. 4-6a) and ``speed.png`` (fig. 4-7)).

    ``start_input``: the lap's start pose (default: the model file's start pose); the free
    rollouts and the standstill start test (``start_test_too``) always start from the
    model file's. ``limits``: the controller's data-envelope limits (turn rate and
    acceleration) on, for the lap and the free rollouts. ``gamma_support``: clamp the GFNN's
    grid coordinate into it (lap and free rollouts; setting ``clamped``). ``blas_threads``:
    OpenBLAS threads meanwhile, restored afterwards (:func:`gfnn.runtime.set_blas_threads`;
    None: left as it is). One frame is a few GEMVs that more threads barely speed up; beside a
    training, two threads made the numpy runtime 2.6 times slower per frame here (12.4
    against 4.7 ms, GFNN 3x3). ``say``: called with a line as each stage starts (the CLI prints
    them; a lap and three 10-minute free rollouts take minutes)."""
    from gfnn.runtime.threads import get_blas_threads, set_blas_threads

    before = get_blas_threads() if blas_threads is not None else None
    if blas_threads is not None:
        set_blas_threads(blas_threads)
    try:
        return _evaluate_job(model_file, out, free_minutes, free_seeds, max_seconds, name, plots, bvh, start_input,
                             limits, setting, start_test_too, gamma_support, say or (lambda _msg: None))
    finally:
        if before is not None:
            set_blas_threads(before)


def _evaluate_job(model_file, out, free_minutes, free_seeds, max_seconds, name, plots, bvh, start_input, limits,
                  setting, start_test_too, gamma_support, say) -> dict:
    from gfnn.locomotion.controller import Controller, ControllerConfig, load_locomotion_runtime, save_rollout_bvh
    from gfnn.locomotion.evaluate import (CONTROLLER_GROUND, evaluate_path, free_rollout, motion_quality, plot_path,
                                          plot_speed, start_test)

    out = Path(out)
    name = name or Path(model_file).parent.name or Path(model_file).stem
    cfg = ControllerConfig(limit_turn=limits, limit_accel=limits, clamp_gamma=gamma_support is not None)
    rt = load_locomotion_runtime(model_file)
    c = Controller(rt, initial_input=start_input, config=cfg, gamma_support=gamma_support)
    t0 = time.perf_counter()
    say(f"evaluation lap of {name} (at most {max_seconds:g} s at {c.spec.fps:g} fps)...")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        r = evaluate_path(c, max_seconds=max_seconds)
    frames = r.pop("frames_list")
    P = np.stack([f.joint_positions for f in frames])
    res: dict[str, Any] = {"model_file": str(model_file), "name": name, "path": r["path"], "speed": r["speed"],
                           "speed_other_windows": r["speed_other_windows"], "completed": r["completed"],
                           "lap_time_s": r["lap_time_s"], "report": r["report"], "lap_eval_s": time.perf_counter() - t0,
                           "setting": setting, "limits": bool(limits), "gamma_support": gamma_support,
                           "start": "model file start pose" if start_input is None else "given start input",
                           "start_input": None if start_input is None else np.asarray(start_input).round(5).tolist()}
    out.mkdir(parents=True, exist_ok=True)
    if c.skeleton is not None:
        res["quality"] = motion_quality(P, c.skeleton, c.spec.feet, c.spec.fps, ground=CONTROLLER_GROUND)
        if bvh:
            res["bvh"] = str(save_rollout_bvh(frames, c.skeleton, out / "evaluation_lap.bvh", c.spec.fps))
    if plots:
        plot_path(out / "path.png", trajectories={name: np.stack([f.root for f in frames])})
        plot_speed(out / "speed.png", {name: r})
    with atomic_path(out / "evaluation_lap.npz", suffix=".npz") as tmp:
        np.savez(tmp, progress=r["progress"], path_error=r["path_error"],
                 requested_speed=r["requested_speed"], actual_speed=r["actual_speed"],
                 roots=np.stack([f.root for f in frames]))
    c_free = Controller(rt, config=cfg, gamma_support=gamma_support) if free_minutes > 0 else None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        if free_minutes > 0:
            res["free_rollouts"] = []
            for i, s in enumerate(free_seeds):
                say(f"free rollout {i + 1}/{len(free_seeds)}: {free_minutes:g} min of random control (seed {s})...")
                res["free_rollouts"].append(free_rollout(c_free, free_minutes, s))
        if start_test_too:
            res["start_test"] = start_test(Controller(rt))
    _write_json(out / "eval.json", res)
    return res


# ---------------------------------------------------------------------------------------
# aggregation
# ---------------------------------------------------------------------------------------
def aggregate(root: str | os.PathLike | None, datasets=("synthetic", "dog"), bootstrap_seed: int = 0,
              frozen_hash: str | None = FROZEN_GENERATOR_HASH, eval_dir: str = "eval",
              runs: dict[str, dict] | None = None) -> dict:
    """Collect every evaluated run into the ``locomotion.json`` structure, for the evaluation
    setting whose folder is ``eval_dir`` (by default the headline one, see :data:`EVAL_SETTINGS`).
    ``runs``: ledger runs (:mod:`gfnn.locomotion.ledger`; default: the run folders under ``root``).
    Synthetic runs whose generator configuration hash is not ``frozen_hash`` are excluded
    (listed under ``excluded``); every run's data fingerprint is listed, and the fingerprints'
    classes of data equal up to float rounding (``data_classes``,
    :func:`gfnn.locomotion.fingerprint.rounding_classes`)."""
    from gfnn.locomotion.claims import headline_claims
    from gfnn.locomotion.fingerprint import rounding_classes
    from gfnn.locomotion.ledger import local_runs, records

    if runs is None:
        runs = local_runs(root, datasets)
    setting = next(n for n, st in EVAL_SETTINGS.items() if st.folder == eval_dir)
    out: dict[str, Any] = {
        "protocol": "docs/results/locomotion_protocol.md", "git_commit": _git_commit(),
        "date": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "machine": {"platform": platform.platform(), "processor": cpu_name(),
                    "cpus": os.cpu_count()},
        "thesis": {"table_4_2": THESIS_TABLE_4_2, "seeds": THESIS_SEEDS},
        "datasets": {},
    }
    for ds in datasets:
        models: dict[str, Any] = {}
        hashes = set()
        prints: dict[str, list[str]] = {}
        idents: dict[str, dict | None] = {}
        excluded = []
        for entry in ENTRIES:
            kept = []
            for run, rec in records(runs, ds, entry, setting):
                name = f"{entry}/seed{run['seed']}"
                gh = run.get("generator_config_hash")
                if gh:
                    hashes.add(gh)
                if ds == "synthetic" and gh and frozen_hash and gh != frozen_hash:
                    excluded.append({"run": name, "reason": f"generator config hash {gh[:12]}... "
                                                            f"is not the frozen {frozen_hash[:12]}..."})
                    continue
                if run.get("data_fingerprint"):
                    prints.setdefault(run["data_fingerprint"], []).append(name)
                    if run.get("data_identity") or run["data_fingerprint"] not in idents:
                        idents[run["data_fingerprint"]] = run.get("data_identity")
                kept.append(rec)
            if kept:
                models[entry] = _summary(kept, entry)
        claims = headline_claims(models, models, bootstrap_seed)
        out["datasets"][ds] = {"models": models, "claims": claims, "generator_config_hashes": sorted(hashes),
                               "data_fingerprints": prints, "data_classes": rounding_classes(idents),
                               "excluded": excluded}
    return out


def _summary(runs: list[dict], entry: str) -> dict:
    """An entry's Table 4-2 row from its run records: each per-frame statistic averaged over the
    runs that have it (records reconstructed from summaries hold the means only), the sd
    across seeds of the per-run means, laps completed."""
    def nan(v):  # a non-finite mean comes back from the ledger as null
        return np.nan if v is None else v

    pm = np.array([nan(r["path"]["mean"]) for r in runs], dtype=np.float64)
    sm = np.array([nan(r["speed"]["mean"]) for r in runs], dtype=np.float64)
    stat: dict[str, Any] = {}
    for k in ("path", "speed"):
        for q in ("median", "mean", "sd"):
            if q == "mean":  # every record has one (a null one makes the entry's NaN)
                stat[f"{k}_{q}"] = float(np.mean(pm if k == "path" else sm))
                continue
            v = [r[k][q] for r in runs if r[k].get(q) is not None]
            stat[f"{k}_{q}"] = float(np.mean(v)) if v else None
    stat.update({
        "seeds": [r["seed"] for r in runs], "steps": [r["steps"] for r in runs],
        "path_mean_sd_across_seeds": float(pm.std(ddof=1)) if len(pm) > 1 else None,
        "speed_mean_sd_across_seeds": float(sm.std(ddof=1)) if len(sm) > 1 else None,
        "completed_laps": int(sum(bool(r["completed"]) for r in runs)), "runs": runs,
        "thesis": THESIS_TABLE_4_2.get(entry),
    })
    return stat


# ---------------------------------------------------------------------------------------
# Table 4-1
# ---------------------------------------------------------------------------------------
def timing_input(rt) -> np.ndarray:
    """A (1, 210) input for timing: the model's start pose with a future trajectory at 130
    cm/s towards 20 deg left, so gamma = (0.556, 0.433) lies off every knot of the 3..11
    grids (at a knot a baked linear grid blends a single expert and times unfairly fast)."""
    from gfnn.locomotion.features import LocomotionSpec, future_columns

    meta = rt.header["meta"]["locomotion"]
    spec = LocomotionSpec.from_dict(meta["spec"]) if "spec" in meta else LocomotionSpec()
    x = np.asarray(meta["initial_input"], np.float32).copy()
    a = np.radians(20.0)
    d = np.arange(spec.future) * spec.step / spec.fps * 130.0
    x[future_columns(spec)] = np.stack([d * np.cos(a), d * np.sin(a)], 1).ravel()
    return x[None]


def measure_table_4_1(model_files: dict[str, str | os.PathLike], repeats: int = 200, warmup: int = 20,
                      rounds: int = 5) -> dict:
    """Parameters, flops (``gfnn.nn.cost``, one convention), ms per frame at batch 1 on the
    numpy runtime and the torch Predictor, and expert-weight memory, in one process
    (input: :func:`timing_input`).

    Timing is interleaved (:func:`gfnn.bench.timing.interleaved_calls`): ``rounds`` rounds,
    each timing every model in turn (the order reversed every other round) for
    ``repeats / rounds`` calls after ``warmup / rounds`` untimed ones, so a drift of the
    machine's speed (another process, frequency) falls on every model alike; ``ms_*`` is the
    median over all calls, ``ms_*_rounds`` each round's median (their spread is the
    measurement's). Thread counts are whatever the process has (set ``OMP_NUM_THREADS``/
    ``torch.set_num_threads`` before calling; the results record them)."""
    import torch

    from gfnn.bench.timing import interleaved_calls
    from gfnn.io import load_model
    from gfnn.nn.cost import cost
    from gfnn.runtime import load_runtime

    calls: dict[str, Any] = {}
    rows = {}
    preds: dict[str, Any] = {}   # one torch model per file (a plain and a ":cells" row share it)
    for name, f in model_files.items():
        # a name ending in ":cells" times the numpy runtime's opt-in cell layout (linear grids);
        # a plain name the layout without duplicated weights (where "auto" would pick cells)
        rt = load_runtime(f, layout="cells" if name.endswith(":cells") else "auto")
        if rt.layout == "cells" and not name.endswith(":cells"):
            rt = load_runtime(f, layout="sparse")
        pred = preds[str(f)] = preds.get(str(f)) or load_model(f)
        x = timing_input(rt)
        xt = torch.from_numpy(x)

        def t_np(rt=rt, x=x):
            rt.predict(x)

        def t_torch(pred=pred, xt=xt):
            with torch.no_grad():
                pred(xt)

        calls[name] = {"numpy": t_np, "torch": t_torch}
        c = cost(pred.model)
        rows[name] = {"parameters": int(sum(p.numel() for p in pred.model.parameters())),
                      "flops": int(c.flops), "cost": _clean(c.to_dict()),
                      "weight_mib": rt.weight_bytes / 2 ** 20, "torch_threads": torch.get_num_threads()}
    times = interleaved_calls({(name, key): fn for name, fns in calls.items() for key, fn in fns.items()},
                              rounds=rounds, calls=max(1, repeats // rounds), warmup=0,
                              rewarm=max(1, warmup // rounds))
    for (name, key), rs in times.items():
        rows[name][f"ms_{key}"] = float(np.median(np.concatenate(rs)) * 1e3)
        rows[name][f"ms_{key}_rounds"] = [float(np.median(r) * 1e3) for r in rs]
    return rows
