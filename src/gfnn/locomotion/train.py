"""Training the locomotion models of thesis §4.3-4.4 (lines 2127-2327) on the core trainer.

Models (``--model``):

* ``gfnn``: :class:`gfnn.GFNN` 210 -> 351, 3x3 cubic grid over (direction, velocity)
  (eq. 4.1-4.3, gamma ``"locomotion"``), experts 512x2 ReLU, dropout 0.3: 4 956 759
  parameters (Table 4-1). Direction axis clamped by default (:mod:`gfnn.locomotion.gamma`).
* ``mann8`` / ``mann9``: :class:`gfnn.MANN` with 8 / 9 experts of 512x2 and a 32x2 gating
  network on the 17 features of :func:`mann_gating_features`: 4 407 904 / 4 958 688
  parameters (Table 4-1).
* ``mlp``: one 512x2 expert (a sanity baseline, not in the thesis).

Defaults are the thesis's (§4.4): Adam, lr 1e-4, 300 000 steps, batches of 32, dropout
0.3, L2 lambda 1.0 read as ``lambda * mean(theta^2)`` over the expert (and gating) weights
(the trainer's ``l2_reading = "mean"``; ``docs/training.md``), the squared error of eq. 4.6
summed over the output vector (``loss = "sse"``), in normalised space. GFNN trains on the
KDE-restructured data (eq. 4.4-4.5, 30 000 examples), MANN and the MLP on the original
data, as in the thesis; ``restructure`` overrides it.

The 17 MANN gating features. The thesis says only that the gating network takes "a
selection of input features" (§4.5.1); MANN (Zhang et al. 2018) feeds its gating network
the foot velocities plus the desired velocity and action variables. 17 is the number that
gives exactly 4 407 904 parameters for MANN 8 (and 4 958 688 for MANN 9): 8 x 550 751
expert parameters + (17 x 32 + 32) + (32 x 32 + 32) + (32 x 8 + 8). We take

* the velocities ``v^t`` of the four foot end joints (``LeftHandSite``, ``RightHandSite``,
  ``LeftFootSite``, ``RightFootSite``; 3 each, character space): 12 features, and
* the forward component of the five future trajectory points ``r^t_1 .. r^t_5``: 5
  features - the requested speed profile over the next 5/6 s (this dataset has no action
  labels; speed is what selects a gait).

This choice is ours; another 5 (e.g. ``r^t_5`` and ``d^t_5`` plus one) gives the same count.
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import os
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from gfnn.fsutil import atomic_write_text
from gfnn.locomotion.dataset import LocomotionData, build_dataset, data_key, normalization, split_file_of
from gfnn.locomotion.features import (LocomotionSpec, future_columns, input_layout, joint_columns,
                                      output_layout)
from gfnn.locomotion.gamma import VMAX_CM_S, locomotion_gamma

__all__ = ["LocomotionTrainConfig", "MODEL_KINDS", "mann_gating_features", "build_model",
           "train_locomotion", "prepare_training_data", "THESIS_PARAMS", "bake_model_file", "train_seeds",
           "turn_envelope", "acceleration_limit", "rolling_start_example"]

log = logging.getLogger("gfnn.locomotion")

MODEL_KINDS = ("gfnn", "mann8", "mann9", "mlp")
THESIS_PARAMS = {"gfnn": 4_956_759, "mann8": 4_407_904, "mann9": 4_958_688}


def mann_gating_features(spec: LocomotionSpec | None = None) -> list[int]:
    """The 17 input columns of the MANN gating network (module docstring)."""
    s = spec or LocomotionSpec()
    feet = joint_columns("joint_vel", s.feet, s)
    fut = future_columns(s)  # r_0 .. r_{TF-1}, (forward, left) pairs
    forward = [fut[2 * i] for i in range(1, s.future)]
    return feet + forward


@dataclass
class LocomotionTrainConfig:
    """Everything a locomotion training run depends on (recorded in ``run.json``)."""

    model: str = "gfnn"
    data: str = "synthetic"
    minutes: float = 20.0
    test_minutes: float = 3.5
    data_seed: int = 0
    test_fraction: float = 0.15
    mirror: bool = False
    seed: int = 0                       # model initialisation, batches and dropout
    hidden: tuple[int, ...] = (512, 512)
    grid: tuple[int, int] = (3, 3)
    periodic_direction: bool = False
    mode: str = "cubic"
    dropout: float = 0.3
    gating_hidden: tuple[int, ...] = (32, 32)
    v_max: float = VMAX_CM_S
    a_max: float = math.pi              # direction axis span (rad); pi = eq. 4.3
    fit_axes: bool = False              # v_max, a_max from the training data (gamma.fitted_axes)
    fit_envelope: bool = False          # direction span per speed from the data (gamma.fitted_envelope)
    restructure: bool | None = None     # None: GFNN yes, MANN/MLP no (thesis)
    kde_n: int = 30_000
    pooling: str = "block"             # normalisation groups (gfnn.locomotion.dataset)
    steps: int = 300_000
    batch_size: int = 32
    lr: float = 1e-4
    l2: float = 1.0
    l2_reading: str = "mean"
    grid_smoothness: float = 0.0        # ours: lambda_s of gfnn.nn.smooth (GFNN only; entry gfnn_cubic_3x3_smooth)
    loss: str = "sse"
    val_every: int = 5_000
    checkpoint_every: int = 5_000
    log_every: int = 500
    num_threads: int = 1
    progress: bool = True
    device: str = "cpu"                 # torch device of the model and batches ("cuda" untested here)

    def __post_init__(self):
        if self.model not in MODEL_KINDS:
            raise ValueError(f"model must be one of {MODEL_KINDS}, got {self.model!r}")
        from gfnn.locomotion.dataset import POOLINGS

        if self.pooling not in POOLINGS:
            raise ValueError(f"pooling must be one of {POOLINGS}, got {self.pooling!r}")
        self.hidden = tuple(int(h) for h in self.hidden)
        self.grid = tuple(int(g) for g in self.grid)
        self.gating_hidden = tuple(int(h) for h in self.gating_hidden)
        if not 0.0 < float(self.a_max) <= math.pi:
            raise ValueError(f"a_max must be in (0, pi] radians, got {self.a_max}")
        if self.fit_envelope and (self.fit_axes or float(self.a_max) != math.pi):
            raise ValueError("fit_envelope replaces the direction span: it excludes fit_axes and a_max")
        if self.grid_smoothness < 0 or (self.grid_smoothness and self.model != "gfnn"):
            raise ValueError(f"grid_smoothness must be >= 0 and needs the gfnn model (a grid of experts), "
                             f"got {self.grid_smoothness} for {self.model!r}")
        if len(self.grid) != 2 or min(self.grid) < 1:
            raise ValueError(f"grid must be two positive sizes (direction, velocity), got {self.grid}")

    @property
    def use_restructure(self) -> bool:
        return (self.model == "gfnn") if self.restructure is None else bool(self.restructure)

    def train_config(self):
        """The core trainer's config: every :class:`gfnn.train.TrainConfig` field this config
        also declares (with the thesis's defaults here) is passed on by name; the trainer's
        other fields keep its defaults."""
        from dataclasses import fields

        from gfnn.train import TrainConfig

        mine = {f.name for f in fields(self)}
        return TrainConfig(**{f.name: getattr(self, f.name) for f in fields(TrainConfig) if f.name in mine})

    def data_args(self) -> dict:
        return {"source": self.data, "minutes": self.minutes, "test_minutes": self.test_minutes,
                "seed": self.data_seed, "test_fraction": self.test_fraction, "mirror": self.mirror}

    def to_dict(self) -> dict:
        d = asdict(self)
        for k in ("hidden", "grid", "gating_hidden"):
            d[k] = list(d[k])
        return d


def build_model(cfg: LocomotionTrainConfig, spec: LocomotionSpec | None = None):
    """The untrained torch model of ``cfg.model`` (seeded by ``cfg.seed``)."""
    import torch

    from gfnn.nn.models import GFNN, MANN, MLP

    s = spec or LocomotionSpec()
    nin, nout = input_layout(s).size, output_layout(s).size
    torch.manual_seed(cfg.seed)
    if cfg.model == "gfnn":
        return GFNN(nin, nout, cfg.hidden, cfg.grid, periodic=(cfg.periodic_direction, False),
                    mode=cfg.mode, activation="relu", dropout=cfg.dropout)
    if cfg.model in ("mann8", "mann9"):
        return MANN(nin, nout, cfg.hidden, int(cfg.model[-1]), gating_features=mann_gating_features(s),
                    gating_hidden=cfg.gating_hidden, activation="relu", dropout=cfg.dropout)
    return MLP(nin, nout, cfg.hidden, activation="relu", dropout=cfg.dropout)


def turn_envelope(y: np.ndarray, spec: LocomotionSpec, band: float = 25.0, q: float = 95.0,
                  min_count: int = 50) -> dict:
    """The data's turning envelope: per ``band``-wide speed band (root speed ``|m| fps``),
    the ``q``-th percentile of ``|omega| fps`` (rad/s). Bands with fewer than ``min_count``
    examples take the next slower band's value; the envelope is then made non-increasing
    (below the band that turns sharpest, its rate: the slow bands hold few turns on the
    spot, whose root - the Hips behind the trunk centre - sweeps at walking speed; above
    it, faster never turns sharper, which also keeps the facing jitter of a few fast frames
    out). Used by the controller's optional turn limit."""
    lay = output_layout(spec)
    sp = np.linalg.norm(y[:, lay.slice("root_disp")], axis=1) * spec.fps
    w = np.abs(y[:, lay.offset("root_turn")]) * spec.fps
    edges = np.arange(0.0, max(float(sp.max()), band) + band, band)
    centres, rates = [], []
    last = float(np.percentile(w, q)) if len(w) else 0.0
    for lo, hi in zip(edges[:-1], edges[1:]):
        sel = (sp >= lo) & (sp < hi)
        if sel.sum() >= min_count:
            last = float(np.percentile(w[sel], q))
        centres.append(0.5 * (lo + hi))
        rates.append(last)
    r = np.asarray(rates)
    k = int(np.argmax(r))
    r[:k] = r[k]                            # slower than the sharpest band: turning on the spot
    r[k:] = np.minimum.accumulate(r[k:])
    return {"speed_cm_s": [round(c, 2) for c in centres], "max_turn_rad_s": [round(float(v), 5) for v in r],
            "band_cm_s": band, "percentile": q}


def acceleration_limit(data: LocomotionData, q: float = 95.0) -> float:
    """The ``q``-th percentile of |d speed / dt| (cm/s^2) of the training clips: root speed
    ``|m| fps`` of consecutive frames, smoothed over 0.25 s. Used by the controller's
    optional acceleration limit."""
    from scipy.ndimage import uniform_filter1d

    lay = output_layout(data.spec)
    fps = data.spec.fps
    acc = []
    for c in np.unique(data.clip_train):
        sel = np.flatnonzero(data.clip_train == c)
        order = sel[np.argsort(data.frame_train[sel])]
        f = data.frame_train[order]
        sp = np.linalg.norm(data.y_train[order][:, lay.slice("root_disp")], axis=1) * fps
        if len(sp) < 8:
            continue
        sp = uniform_filter1d(sp, size=max(1, int(round(0.25 * fps))), mode="nearest")
        ok = np.diff(f) == 1
        acc.append(np.abs(np.diff(sp))[ok] * fps)
    a = np.concatenate(acc) if acc else np.zeros(1)
    return float(np.percentile(a, q))


def _idle_example(x: np.ndarray, spec: LocomotionSpec) -> np.ndarray:
    """A training input row of the character standing still (lowest speed), to start the
    controller from."""
    gm = locomotion_gamma(spec)
    g = gm.numpy(x.astype(np.float32), None)
    vel = np.abs(x[:, input_layout(spec).slice("joint_vel")]).mean(1)
    order = np.lexsort((vel, g[:, 1]))
    return x[order[0]].astype(np.float64)


def rolling_start_example(x: np.ndarray, spec: LocomotionSpec, speed: float) -> np.ndarray:
    """The input row whose trajectory is closest to straight-line motion at ``speed`` cm/s
    (protocol amendment of 2026-12-13 18:05, setting ``rolling``): minimum of
    ``sum_i |r_i - (speed * i * TS / fps, 0)|^2 + 100^2 sum_i |d_i - (1, 0)|^2`` over the
    ``TP + TF`` trajectory samples (cm; a direction error of 0.1 weighs like 10 cm)."""
    lay = input_layout(spec)
    n = spec.past + spec.future
    r = x[:, lay.slice("traj_pos")].reshape(-1, n, 2)
    d = x[:, lay.slice("traj_dir")].reshape(-1, n, 2)
    i = np.arange(-spec.past, spec.future, dtype=np.float64)
    ideal = np.stack([speed * i * spec.step / spec.fps, np.zeros(n)], axis=-1)
    cost = ((r - ideal) ** 2).sum((1, 2)) + 1e4 * ((d - np.array([1.0, 0.0])) ** 2).sum((1, 2))
    return x[int(np.argmin(cost))].astype(np.float64)


def _model_meta(cfg: LocomotionTrainConfig, train: dict, prep: dict) -> dict:
    """``meta.locomotion`` of a trained model file: everything the controller reads (spec,
    skeleton, start pose, data envelopes, the grid coordinates' support) and provenance."""
    from gfnn.locomotion.gamma import gamma_support

    spec, data_ = prep["spec"], prep["data"]
    support = None
    if cfg.model == "gfnn":
        support = gamma_support(prep["gamma_fn"].numpy(data_.x_train.astype(np.float32), None))
    return {"locomotion": {
        "spec": spec.to_dict(), "skeleton": data_.skeleton, "v_max": prep["axes"]["v_max"],
        "a_max": prep["axes"]["a_max"], "axes_fitted": prep["axes"]["fitted"],
        "a_envelope": prep["axes"].get("a_envelope"),
        "initial_input": _idle_example(data_.x_train, spec).round(5).tolist(),
        "turn_envelope": turn_envelope(data_.y_train, spec),
        "acceleration_limit_cm_s2": acceleration_limit(data_),
        "gamma_support": support,
        "train": train, "data": data_.summary(), "restructure": prep["restructure"],
        "gating_features": mann_gating_features(spec) if cfg.model.startswith("mann") else None,
    }}


def prepare_training_data(cfg: LocomotionTrainConfig, out_dir: str | os.PathLike | None = None,
                          data: LocomotionData | None = None) -> dict[str, Any]:
    """Dataset (cached as ``<out>/data.npz``), gamma, restructuring, normalisation."""
    t0 = time.perf_counter()
    extra = {}
    if cfg.data == "synthetic":   # a changed generator must not reuse a cached dataset
        from gfnn.motion.procedural import config_hash

        extra["generator_config_hash"] = config_hash()
    elif cfg.data != "dog":   # a BVH folder: split by the caller's seed since 2026-12-18
        extra["split_rule"] = 2
        split_file = split_file_of(cfg.data)
        if split_file is not None:   # a convert-dog folder's own split (since 2026-12-21)
            extra["split_file"] = hashlib.sha256(split_file.read_bytes()).hexdigest()
    key = data_key(**cfg.data_args(), **extra)
    cache = Path(out_dir) / "data.npz" if out_dir is not None else None
    if data is None and cache is not None and cache.is_file():
        try:
            d = LocomotionData.load(cache)
        except ValueError as exc:   # a derived file: rebuilt (and rewritten atomically) below
            log.warning("rebuilding the dataset: %s", exc)
            d = None
        if d is not None and d.source.get("key") == key:
            data = d
            log.info("dataset from cache %s", cache)
    if data is None:
        data = build_dataset(**cfg.data_args())
        data.source["key"] = key
        if cache is not None:
            data.save(cache)
    spec = data.spec
    axes = {"v_max": float(cfg.v_max), "a_max": float(cfg.a_max), "fitted": False}
    if cfg.fit_axes:
        from gfnn.locomotion.gamma import fitted_axes

        axes = {**fitted_axes(data.x_train, spec), "fitted": True}
        log.info("grid axes fitted to the training data: VMax %.0f cm/s, A_max %.0f deg",
                 axes["v_max"], math.degrees(axes["a_max"]))
    if cfg.fit_envelope:
        from gfnn.locomotion.gamma import fitted_envelope

        axes["a_envelope"] = fitted_envelope(data.x_train, spec, axes["v_max"])
        log.info("direction envelope fitted to the training data: %s deg",
                 [round(math.degrees(a)) for a in axes["a_envelope"]["a"]])
    gamma_fn = locomotion_gamma(spec, axes["v_max"], axes["a_max"], axes.get("a_envelope"))
    g_train = gamma_fn.numpy(data.x_train, None)
    g_test = gamma_fn.numpy(data.x_test, None) if len(data.x_test) else np.zeros((0, 2), np.float32)
    restructure_info = None
    idx = np.arange(len(data.x_train))
    if cfg.use_restructure:
        from gfnn.locomotion.kde import restructure

        r = restructure(g_train, n=cfg.kde_n, seed=cfg.data_seed)
        idx = r.indices
        restructure_info = r.summary()
    in_stats, out_stats = normalization(data.x_train, data.y_train, spec, cfg.pooling)
    return {"data": data, "spec": spec, "gamma_fn": gamma_fn, "indices": idx,
            "x": data.x_train[idx], "y": data.y_train[idx], "gamma": g_train[idx],
            "x_val": data.x_test, "y_val": data.y_test, "gamma_val": g_test,
            "in_stats": in_stats, "out_stats": out_stats, "restructure": restructure_info, "axes": axes,
            "prepare_s": time.perf_counter() - t0}


def _atomic_json(path: Path, obj) -> None:
    atomic_write_text(path, json.dumps(obj, indent=1, default=str) + "\n")   # default=str: paths


def train_locomotion(cfg: LocomotionTrainConfig, out_dir: str | os.PathLike, resume: bool = False,
                     data: LocomotionData | None = None, callbacks=()) -> dict[str, Any]:
    """Train ``cfg.model`` and save ``<out>/model.json`` + ``.safetensors`` and ``run.json``.

    Checkpoints go to ``<out>/checkpoints`` (the core trainer); ``resume=True`` continues
    from the latest one with bit-identical results (same cached data, same seed).
    """
    import torch

    from gfnn.io import model_paths, save_model
    from gfnn.nn.predictor import Predictor
    from gfnn.train import train

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if cfg.num_threads:
        torch.set_num_threads(cfg.num_threads)
    prep = prepare_training_data(cfg, out, data)
    spec, ins, outs = prep["spec"], prep["in_stats"], prep["out_stats"]
    model = build_model(cfg, spec).to(cfg.device)

    def tensors(x, y, g):
        d = {"x": torch.from_numpy(ins.apply(x)), "y": torch.from_numpy(outs.apply(y))}
        if cfg.model == "gfnn":
            d["gamma"] = torch.from_numpy(np.asarray(g, np.float32))
        return d

    train_data = tensors(prep["x"], prep["y"], prep["gamma"])
    val = tensors(prep["x_val"], prep["y_val"], prep["gamma_val"]) if len(prep["x_val"]) else None
    from gfnn.locomotion.experts import ExpertNormLog
    from gfnn.train.checkpoint import latest_checkpoint

    fresh = not resume or latest_checkpoint(out) is None   # as the trainer decides
    result = train(model, train_data, cfg.train_config(), val_data=val, out_dir=out, resume=resume,
                   callbacks=(*callbacks, ExpertNormLog(model, out, fresh=fresh)))
    model = model.cpu()
    data_ = prep["data"]
    meta = _model_meta(cfg, cfg.to_dict(), prep)
    pred = Predictor(model, ins, outs, prep["gamma_fn"] if cfg.model == "gfnn" else None,
                     input_layout(spec), output_layout(spec), meta=meta)
    from gfnn.train.ddp import is_main

    main = is_main()   # under torchrun every rank gets here; only rank 0 writes (it holds the history)
    model_path = save_model(out / "model", pred) if main else model_paths(out / "model")[0]
    params = int(sum(p.numel() for p in model.parameters()))
    run = {
        "config": cfg.to_dict(), "model_file": str(model_path), "parameters": params,
        "thesis_parameters": THESIS_PARAMS.get(cfg.model), "steps": result.step,
        "start_step": result.start_step, "loss": result.loss, "val_loss": result.val_loss,
        "wall_time_s": result.wall_time, "prepare_s": prep["prepare_s"],
        "data": data_.summary(), "restructure": prep["restructure"], "axes": prep["axes"],
        "train_examples_used": int(len(prep["x"])), "torch_threads": torch.get_num_threads(),
    }
    if main:
        _atomic_json(out / "run.json", run)
    return {**run, "result": result, "predictor": pred}


def bake_model_file(src: str | os.PathLike, sizes: int | tuple[int, int], mode: str,
                    dst: str | os.PathLike) -> Path:
    """Bake a saved cubic locomotion GFNN to a denser linear/constant grid (eq. 3.9-3.10)
    and save it with the same normalisation, gamma, layouts and metadata."""
    from gfnn.io import load_model, save_model
    from gfnn.nn.bake import bake
    from gfnn.nn.predictor import Predictor

    pred = load_model(src)
    if pred.kind != "gfnn":
        raise ValueError(f"{src}: only a GFNN can be baked (this is a {pred.kind})")
    if isinstance(sizes, int):
        sizes = (sizes, sizes)
    baked = bake(pred.model, tuple(sizes), mode)
    meta = dict(pred.meta)
    meta["baked_from"] = {"file": str(src), "grid": list(pred.model.grid_sizes), "sizes": list(sizes),
                          "mode": mode}
    out = Predictor(baked, pred.input_norm.stats(), pred.output_norm.stats(), pred.gamma_spec(),
                    pred.input_layout, pred.output_layout, meta=meta)
    return save_model(dst, out)


def train_seeds(cfg: LocomotionTrainConfig, seeds, out_dir: str | os.PathLike, resume: bool = False,
                data: LocomotionData | None = None) -> dict[str, Any]:
    """Train ``cfg.model`` for several seeds at once (:class:`gfnn.locomotion.ensemble.SeedEnsemble`).

    Checkpoints and the log go to ``<out>/ensemble``; each member is saved as
    ``<out>/seed<k>/model.json`` + ``run.json`` (with ``"ensemble": [seeds]``), like a
    single-seed run of :func:`train_locomotion`. The batch order (and the KDE draw) follow
    ``seeds[0]`` and ``cfg.data_seed``; members differ by initialisation and dropout.
    """
    import torch

    from gfnn.io import model_paths, save_model
    from gfnn.locomotion.ensemble import SeedEnsemble, ensemble_l2, ensemble_loss
    from gfnn.train.ddp import is_main
    from gfnn.nn.predictor import Predictor
    from gfnn.train import train

    seeds = [int(s) for s in seeds]
    if not seeds or len(set(seeds)) != len(seeds):
        raise ValueError(f"seeds must be distinct, got {seeds}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if cfg.num_threads:
        torch.set_num_threads(cfg.num_threads)
    prep = prepare_training_data(cfg, out, data)
    spec, ins, outs = prep["spec"], prep["in_stats"], prep["out_stats"]
    ens = SeedEnsemble([build_model(replace(cfg, seed=s), spec) for s in seeds]).to(cfg.device)

    def tensors(x, y, g):
        d = {"x": torch.from_numpy(ins.apply(x)), "y": torch.from_numpy(outs.apply(y))}
        if cfg.model == "gfnn":
            d["gamma"] = torch.from_numpy(np.asarray(g, np.float32))
        return d

    tcfg = replace(cfg, seed=seeds[0], l2=ensemble_l2(cfg.l2, cfg.l2_reading, len(seeds))).train_config()
    val = tensors(prep["x_val"], prep["y_val"], prep["gamma_val"]) if len(prep["x_val"]) else None
    result = train(ens, tensors(prep["x"], prep["y"], prep["gamma"]), tcfg, loss=ensemble_loss(cfg.loss),
                   val_data=val, out_dir=out / "ensemble", resume=resume)
    ens = ens.cpu()
    data_ = prep["data"]
    runs = []
    for i, s in enumerate(seeds):
        member = ens.member(i)
        c = replace(cfg, seed=s)
        meta = _model_meta(cfg, {**c.to_dict(), "ensemble": seeds}, prep)
        pred = Predictor(member, ins, outs, prep["gamma_fn"] if cfg.model == "gfnn" else None,
                         input_layout(spec), output_layout(spec), meta=meta)
        sd = out / f"seed{s}"
        path = save_model(sd / "model", pred) if is_main() else model_paths(sd / "model")[0]   # rank 0 writes
        val_i = None
        if val is not None:
            with torch.no_grad():
                p = member(val["x"], val["gamma"]) if cfg.model == "gfnn" else member(val["x"])
                val_i = float(((p - val["y"]) ** 2).sum(-1).mean() if cfg.loss == "sse" else ((p - val["y"]) ** 2).mean())
        run = {"config": c.to_dict(), "ensemble": seeds, "model_file": str(path),
               "parameters": int(sum(p.numel() for p in member.parameters())),
               "thesis_parameters": THESIS_PARAMS.get(cfg.model), "steps": result.step,
               "start_step": result.start_step, "val_loss": val_i, "ensemble_loss": result.loss,
               "wall_time_s": result.wall_time, "data": data_.summary(), "restructure": prep["restructure"], "axes": prep["axes"],
               "train_examples_used": int(len(prep["x"])), "torch_threads": torch.get_num_threads()}
        if is_main():
            _atomic_json(sd / "run.json", run)
        runs.append(run)
    return {"seeds": seeds, "runs": runs, "result": result}
