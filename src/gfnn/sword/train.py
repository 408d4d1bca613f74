"""Training the sword animation model (thesis §5.6.4-5.6.5, lines 3772-3853) on the core trainer.

Models (``model``):

* ``gfnn`` (the thesis's): :class:`gfnn.GFNN` 197 -> 300 on a 4 x 4 x 2 clamped cubic grid
  over the player's sword tip in the box of eq. 5.10, experts of two hidden layers of 55 ReLU
  units: 32 x 30 770 = 984 640 parameters.
* ``mlp``: one network, two hidden layers of 774 ReLU units (985 602 parameters): the
  thesis's capacity with neither grid nor experts (ours; the thesis has no baseline).
* ``mann``: :class:`gfnn.MANN` with the GFNN's 32 experts of 55 x 2 and a 32 x 2 gating
  network on the player's sword (``player_tip`` and ``player_dir`` at the three sampled
  frames, 18 features; 987 360 parameters): the same experts, blended by a learned gate instead of the fixed
  spatial grid (ours).

Defaults are §5.6.5's: 300 000 steps of batches of 32, Adam lr 1e-4, dropout 0.3, L2 100
read as ``lambda * mean(theta^2)`` over the expert (and gating) weights (the trainer's
``l2_reading = "mean"``, docs/training.md; SPEC notes that a sum cannot be meant), loss eq.
5.11 (squared error summed over the output vector, ``loss = "sse"``) in normalised space.
``grid_smoothness`` (ours, GFNN only, default off) adds the trainer's penalty on neighbouring
experts' weight differences (:mod:`gfnn.nn.smooth`; ch. 4's ``smooth1e4`` entry).
Inputs and outputs are normalised per component by the training data's mean and std ("each
component", §5.6.5: no pooling within blocks, unlike ch. 4).
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

from gfnn.fsutil import write_json
from gfnn.sword.features import (SwordSpec, build_examples, input_layout, output_layout, sword_gamma)
from gfnn.sword.take import SwordTake, check_take_rate

__all__ = ["SwordTrainConfig", "MODEL_KINDS", "build_model", "train_sword", "mann_gating_features",
           "parameter_count"]

MODEL_KINDS = ("gfnn", "mlp", "mann")


@dataclass(frozen=True)
class SwordTrainConfig:
    """One training run (thesis §5.6.5 defaults)."""

    model: str = "gfnn"
    hidden: tuple[int, ...] = (55, 55)
    mlp_hidden: tuple[int, ...] = (774, 774)
    grid: tuple[int, int, int] = (4, 4, 2)
    mode: str = "cubic"
    gating_hidden: tuple[int, ...] = (32, 32)
    steps: int = 300_000
    batch_size: int = 32
    lr: float = 1e-4
    dropout: float = 0.3
    l2: float = 100.0
    l2_reading: str = "mean"
    grid_smoothness: float = 0.0
    loss: str = "sse"
    seed: int = 0
    log_every: int = 1000
    val_every: int = 5000
    checkpoint_every: int = 5000
    progress: bool = True
    num_threads: int = 0

    def __post_init__(self) -> None:
        if self.model not in MODEL_KINDS:
            raise ValueError(f"SwordTrainConfig.model must be one of {MODEL_KINDS}, got {self.model!r}")
        if self.steps < 1 or self.batch_size < 1:
            raise ValueError("SwordTrainConfig: steps and batch_size must be >= 1")
        if self.grid_smoothness and self.model != "gfnn":
            raise ValueError("SwordTrainConfig.grid_smoothness applies to model 'gfnn' only")
        if len(self.grid) != 3 or min(self.grid) < 2:
            raise ValueError(f"SwordTrainConfig.grid needs three sizes >= 2, got {self.grid}")

    def train_config(self):
        """The core trainer's config (fields both declare are passed by name)."""
        from gfnn.train import TrainConfig

        mine = {f.name for f in fields(self)}
        return TrainConfig(**{f.name: getattr(self, f.name) for f in fields(TrainConfig) if f.name in mine})

    def to_dict(self) -> dict:
        d = asdict(self)
        for k in ("hidden", "mlp_hidden", "grid", "gating_hidden"):
            d[k] = list(d[k])
        return d


def mann_gating_features(spec: SwordSpec = SwordSpec()) -> list[int]:
    """The MANN gate's inputs: the player's sword tip and direction at ``t - 2S, t - S, t``."""
    lay = input_layout(spec)
    return list(range(*lay.slice("player_tip").indices(lay.size))) + \
        list(range(*lay.slice("player_dir").indices(lay.size)))


def build_model(cfg: SwordTrainConfig, spec: SwordSpec = SwordSpec()):
    """The untrained torch model of ``cfg.model`` (seeded by ``cfg.seed``)."""
    import torch

    from gfnn.nn.models import GFNN, MANN, MLP

    nin, nout = input_layout(spec).size, output_layout(spec).size
    torch.manual_seed(cfg.seed)
    if cfg.model == "gfnn":
        return GFNN(nin, nout, cfg.hidden, cfg.grid, periodic=(False, False, False), mode=cfg.mode,
                    activation="relu", dropout=cfg.dropout)
    if cfg.model == "mann":
        n = int(np.prod(cfg.grid))
        return MANN(nin, nout, cfg.hidden, n, gating_features=mann_gating_features(spec),
                    gating_hidden=cfg.gating_hidden, activation="relu", dropout=cfg.dropout)
    return MLP(nin, nout, cfg.mlp_hidden, activation="relu", dropout=cfg.dropout)


def parameter_count(cfg: SwordTrainConfig, spec: SwordSpec = SwordSpec()) -> int:
    return int(sum(p.numel() for p in build_model(cfg, spec).parameters()))


def train_sword(cfg: SwordTrainConfig, train_takes: list[SwordTake], out_dir: str | Path,
                val_takes: list[SwordTake] | None = None, spec: SwordSpec = SwordSpec(),
                resume: bool = False, meta: dict | None = None, callbacks=()) -> dict[str, Any]:
    """Train and save ``<out>/model.json`` + ``.safetensors`` (a :class:`gfnn.nn.Predictor`
    with the eq. 5.10 gamma) and ``<out>/run.json``; checkpoints in ``<out>/checkpoints``
    (``resume=True`` continues bit-identically)."""
    import torch

    from gfnn.io import model_paths, save_model
    from gfnn.nn.predictor import Predictor
    from gfnn.runtime.normalize import compute_stats
    from gfnn.train import train

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if cfg.num_threads:
        torch.set_num_threads(cfg.num_threads)
    t0 = time.perf_counter()
    joints = list(train_takes[0].skeleton.names) if train_takes else []
    for t in [*train_takes, *(val_takes or [])]:
        check_take_rate(t)
        if list(t.skeleton.names) != joints:
            raise ValueError(f"take {t.name!r}: its joints ({', '.join(t.skeleton.names)}) are not those of take "
                             f"{train_takes[0].name!r} ({', '.join(joints)}): one model animates one skeleton")
    x, y = build_examples(train_takes, spec)
    ins, outs = compute_stats(x), compute_stats(y)
    gamma_fn = sword_gamma(spec)
    model = build_model(cfg, spec)

    def tensors(xr, yr):
        d = {"x": torch.from_numpy(ins.apply(xr)), "y": torch.from_numpy(outs.apply(yr))}
        if cfg.model == "gfnn":
            d["gamma"] = torch.from_numpy(gamma_fn.numpy(xr, ins.apply(xr)).astype(np.float32))
        return d

    data = tensors(x, y)
    val = None
    if val_takes:
        xv, yv = build_examples(val_takes, spec)
        val = tensors(xv, yv)
    prep_s = time.perf_counter() - t0
    result = train(model, data, cfg.train_config(), val_data=val, out_dir=out, resume=resume, callbacks=callbacks)
    model.eval()
    info = {"sword": {"spec": spec.to_dict(), "train": cfg.to_dict(), "train_examples": int(len(x)),
                      "train_takes": [t.name for t in train_takes], "joints": joints, **(meta or {})}}
    pred = Predictor(model, ins, outs, gamma_fn if cfg.model == "gfnn" else None,
                     input_layout(spec), output_layout(spec), meta=info)
    from gfnn.train.ddp import is_main

    main = is_main()   # under torchrun only rank 0 writes (it holds the loss history)
    model_path = save_model(out / "model", pred) if main else model_paths(out / "model")[0]
    run = {"config": cfg.to_dict(), "spec": spec.to_dict(), "model_file": str(model_path),
           "parameters": int(sum(p.numel() for p in model.parameters())), "steps": result.step,
           "start_step": result.start_step, "loss": result.loss, "val_loss": result.val_loss,
           "wall_time_s": result.wall_time, "prepare_s": prep_s, "train_examples": int(len(x)),
           "val_examples": int(len(val["x"])) if val else 0, "torch_threads": torch.get_num_threads(),
           **({"meta": meta} if meta else {})}
    if main:
        write_json(out / "run.json", run)
    return {**run, "result": result, "predictor": pred}
