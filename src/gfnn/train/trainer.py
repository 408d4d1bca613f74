"""Generic supervised trainer (thesis app. A: Adam eq. A.3, L2 eq. A.10, dropout eq. A.11).

:func:`train` fits any :class:`torch.nn.Module` to a dict of equally long tensors with Adam
on random mini-batches, the way every model of the thesis is trained (§4.4: 100 000 steps of
32; §4.4.3 and §5.6.5: 300 000 steps of 32, lr 1e-4, dropout 0.3, L2 1.0 / 100).

* Batches: a ``torch.Generator`` seeded with ``config.seed`` draws the global batch indices,
  with replacement (``sampling="replacement"``, default) or from successive epoch
  permutations (``"permutation"``; a batch may straddle two epochs).
* Objective: data loss (``"mse"``: mean over batch and outputs; ``"sse"``: sum over outputs,
  mean over the batch, eq. 4.6 / 5.11) plus the L2 term ``l2 * mean(theta^2)`` over the
  regularised parameters (``l2_reading="mean"``, default) or ``l2 * sum(theta^2)``
  (``"sum"``, eq. A.10 taken literally). See :func:`regularised_parameters`.
  The L2 gradient ``2 * c * theta`` is added to the data gradient (identical to
  differentiating the sum, without building a graph over every parameter); it enters
  Adam's moments, i.e. this is L2 regularisation of eq. A.10, not decoupled weight decay.
  Without gradient clipping the addition is Adam's own ``weight_decay = 2 c`` on a param
  group of the regularised parameters (the same ``grad + wd * theta`` inside the fused
  kernel: bit-identical parameters, tested, and one pass over the weights less per step,
  ~9 % of a GFNN 3x3 step on the CPU); with clipping it is added before the clip.
  ``grid_smoothness = lambda_s > 0`` (ours, GFNN only) adds the term
  ``lambda_s * model.grid_smoothness()``, the mean squared difference of neighbouring experts'
  weights (:mod:`gfnn.nn.smooth`): its gradient ``2 lambda_s / (P N) * L W`` is added to the
  data gradient after ``backward`` (``model.add_grid_smoothness_grad_``, one matrix product per
  layer), before clipping; the logged ``loss`` stays the data loss, the term has its own column
  (``smooth``).
* Optimizer: ``torch.optim.Adam(fused=True)`` (works on CPU in torch 2.13); if construction
  fails the non-fused Adam is used and the reason logged.
* Determinism: same seed, data, model initialisation and thread count give bit-identical
  parameters, also across a kill + ``resume=True`` (checkpoints hold the model, Adam's
  ``exp_avg``/``exp_avg_sq``/``step``, the batch generator state and the global torch RNG
  state that dropout draws from).
* Distributed: under torchrun (``WORLD_SIZE > 1``) the model is wrapped in
  DistributedDataParallel (gloo); see :mod:`gfnn.train.ddp`.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import torch
from torch import nn

from gfnn.train import ddp
from gfnn.train.checkpoint import (CheckpointError, clear_checkpoints, latest_checkpoint,
                                   load_checkpoint, pack_optimizer, regroup_optimizer,
                                   save_checkpoint, unpack_optimizer)
from gfnn.train.config import ConfigError, TrainConfig
from gfnn.train.logs import CsvLog, ProgressBar, TensorBoardLog
from gfnn.train.memory import retain_freed_memory

__all__ = ["train", "TrainResult", "Callback", "BatchSampler", "regularised_parameters",
           "l2_penalty", "default_forward", "make_loss", "make_adam", "evaluate", "restore_model"]

log = logging.getLogger("gfnn.train")

Batch = dict[str, torch.Tensor]
ForwardFn = Callable[[nn.Module, Batch], torch.Tensor]
LossFn = Callable[[torch.Tensor, Batch], torch.Tensor]

LOG_CSV = "train_log.csv"
# Fields that change the optimisation trajectory: a resume must not change them.
TRAJECTORY_FIELDS = ("batch_size", "lr", "betas", "eps", "fused", "l2", "l2_reading",
                     "l2_biases", "grid_smoothness", "loss", "grad_clip", "sampling", "seed")
# trajectory fields newer than the first checkpoints (2026-12-20): a checkpoint without one
# trained as its default does (off)
ADDED_TRAJECTORY_FIELDS = ("grid_smoothness",)


class Callback:
    """Hooks called by :func:`train` on every rank; override what you need."""

    def on_step(self, step: int, loss: float) -> None:
        """After optimizer step ``step`` (1-based) with that step's data loss on this rank."""

    def on_log(self, row: dict[str, Any]) -> None:
        """After a log row (the CSV columns) is complete."""

    def on_checkpoint(self, step: int, path: Path) -> None:
        """After rank 0 wrote a checkpoint."""

    def on_end(self, result: "TrainResult") -> None:
        """Once, before :func:`train` returns."""


@dataclass
class TrainResult:
    """What :func:`train` returns. ``model`` is the (unwrapped) trained module itself."""

    model: nn.Module
    step: int
    start_step: int
    loss: float | None
    val_loss: float | None
    history: list[dict[str, Any]] = field(default_factory=list)
    out_dir: Path | None = None
    checkpoint: Path | None = None
    optimizer: str = "adam-fused"
    world_size: int = 1
    wall_time: float = 0.0
    l2_parameters: int = 0


# -- pieces ----------------------------------------------------------------------------------

def default_forward(model: nn.Module, batch: Batch) -> torch.Tensor:
    """``model(x, gamma)`` when the batch has ``"gamma"`` (GFNN), else ``model(x)``. A model
    whose class says ``takes_gamma = False`` (MANN, MLP) is called as ``model(x)`` either way,
    so one data dict serves GFNN and its baselines."""
    inner = getattr(model, "module", model)   # the model inside a DDP wrapper
    takes = getattr(inner, "takes_gamma", None)
    if "gamma" in batch and takes is not False:
        return model(batch["x"], batch["gamma"])
    if takes is True:   # a GFNN without its grid coordinates
        raise ValueError(f"{type(inner).__name__} needs the grid coordinates: the data has no 'gamma' "
                         f"(add data['gamma'], shape (N, K)); it holds {sorted(batch)}")
    return model(batch["x"])


def _check_shapes(pred: torch.Tensor, y: torch.Tensor) -> None:
    if pred.shape != y.shape:   # broadcasting (B, 1) against (B,) would train on a (B, B) mean
        raise ValueError(f"the prediction has shape {tuple(pred.shape)} but the target batch['y'] {tuple(y.shape)}: "
                         f"give y one row per example and one column per model output, e.g. y.reshape(-1, "
                         f"{pred.shape[-1] if pred.ndim > 1 else 1})")


def make_loss(name: str) -> LossFn:
    """``"mse"``: mean squared error over batch and outputs; ``"sse"``: squared error summed
    over the output vector (eq. 4.6, 5.11), averaged over the batch. Target: ``batch["y"]``."""
    if name == "mse":
        def mse(pred, batch):
            _check_shapes(pred, batch["y"])
            return torch.mean((pred - batch["y"]) ** 2)
        return mse
    if name == "sse":
        def sse(pred, batch):
            _check_shapes(pred, batch["y"])
            return ((pred - batch["y"]) ** 2).flatten(1).sum(1).mean()
        return sse
    raise ConfigError(f"TrainConfig.loss: unknown loss {name!r}")


def regularised_parameters(model: nn.Module, include_biases: bool = False
                           ) -> list[tuple[str, nn.Parameter]]:
    """The (name, parameter) pairs the L2 term covers.

    A model may define ``l2_parameters() -> iterable of (name, param)`` to decide itself.
    Otherwise: every trainable parameter, minus biases unless ``include_biases`` — a bias is
    a parameter whose last name component contains ``"bias"`` or that has fewer than two
    dimensions (so per-expert bias tables named ``bias`` of shape (experts, out) count as
    biases, and per-expert weight tensors of shape (experts, out, in) as weights).
    """
    own = getattr(model, "l2_parameters", None)
    if callable(own):
        return [(n, p) for n, p in own() if p.requires_grad]
    out = []
    for name, p in model.named_parameters():
        if not p.requires_grad:
            continue
        is_bias = "bias" in name.rsplit(".", 1)[-1].lower() or p.ndim < 2
        if include_biases or not is_bias:
            out.append((name, p))
    return out


def l2_coefficient(config: TrainConfig, n_elements: int) -> float:
    """``c`` such that the L2 term is ``c * sum(theta^2)``: ``l2 / T`` (mean) or ``l2``."""
    if config.l2 == 0 or n_elements == 0:
        return 0.0
    return config.l2 / n_elements if config.l2_reading == "mean" else config.l2


def l2_penalty(params: Sequence[torch.Tensor], coefficient: float) -> torch.Tensor:
    """``coefficient * sum(theta^2)`` (float64 accumulation, for logging and tests)."""
    if not params:
        return torch.zeros((), dtype=torch.float64)
    s = torch.stack([p.detach().double().pow(2).sum() for p in params]).sum()
    return coefficient * s


def make_adam(params, config: TrainConfig) -> tuple[torch.optim.Adam, str]:
    """Adam with the config's lr/betas/eps, fused if asked and possible. ``params``: the
    parameters, or param groups (dicts, e.g. with their own ``weight_decay``).

    Returns the optimizer and ``"adam-fused"`` or ``"adam"`` (with the fallback reason
    logged as a warning)."""
    kw = dict(lr=config.lr, betas=config.betas, eps=config.eps)
    if config.fused:
        try:
            return torch.optim.Adam(params, fused=True, **kw), "adam-fused"
        except (RuntimeError, ValueError, TypeError) as exc:
            log.warning("fused Adam unavailable (%s); using the default Adam", exc)
    return torch.optim.Adam(params, **kw), "adam"


class BatchSampler:
    """Global batch indices from a seeded ``torch.Generator``; state is checkpointable."""

    def __init__(self, n: int, batch_size: int, mode: str, seed: int):
        if n < 1:
            raise ValueError("training data is empty")
        self.n, self.batch_size, self.mode = n, batch_size, mode
        self.generator = torch.Generator()
        self.generator.manual_seed(seed)
        self.perm: torch.Tensor | None = None
        self.pos = 0

    def next(self) -> torch.Tensor:
        if self.mode == "replacement":
            return torch.randint(0, self.n, (self.batch_size,), generator=self.generator)
        parts, need = [], self.batch_size
        while need:
            if self.perm is None or self.pos >= self.n:
                self.perm = torch.randperm(self.n, generator=self.generator)
                self.pos = 0
            take = min(need, self.n - self.pos)
            parts.append(self.perm[self.pos:self.pos + take])
            self.pos += take
            need -= take
        return torch.cat(parts)

    def state(self) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
        tensors = {"rng/batch": self.generator.get_state()}
        if self.perm is not None:
            tensors["sampler/perm"] = self.perm
        return tensors, {"n": self.n, "pos": self.pos, "mode": self.mode}

    def load(self, tensors: Mapping[str, torch.Tensor], meta: Mapping[str, Any]) -> None:
        if meta["n"] != self.n or meta["mode"] != self.mode:
            raise CheckpointError(
                f"sampler mismatch: checkpoint has n={meta['n']} mode={meta['mode']!r}, "
                f"this run n={self.n} mode={self.mode!r} (different training data?)")
        self.generator.set_state(tensors["rng/batch"].clone())
        self.perm = tensors["sampler/perm"].clone() if "sampler/perm" in tensors else None
        self.pos = int(meta["pos"])


def _as_tensors(data: Mapping[str, Any], what: str) -> Batch:
    if not isinstance(data, Mapping) or not data:
        raise TypeError(f"{what} must be a non-empty dict of tensors, got {type(data).__name__}")
    out: Batch = {}
    n = None
    for k, v in data.items():
        t = v if isinstance(v, torch.Tensor) else torch.as_tensor(v)
        if t.ndim == 0:
            raise ValueError(f"{what}[{k!r}] is a scalar; expected one row per example")
        if n is None:
            n = t.shape[0]
        elif t.shape[0] != n:
            raise ValueError(f"{what}[{k!r}] has {t.shape[0]} rows, others {n}")
        out[k] = t
    return out


def _prepare(tensors: Batch, model: nn.Module, what: str, need_y: bool) -> Batch:
    """Floating tensors in the model's dtype (numpy's float64 default would fail in the first
    matrix product); ``x``, ``gamma`` and ``y`` finite, else a ValueError naming the row; ``y``
    present when the default loss needs it."""
    if need_y and "y" not in tensors:
        raise ValueError(f"{what} has no 'y' (the default loss compares the prediction with {what}['y']); "
                         f"it holds {sorted(tensors)}")
    dtype = next((p.dtype for p in model.parameters() if p.is_floating_point()), None)
    out: Batch = {}
    for k, t in tensors.items():
        if dtype is not None and t.is_floating_point() and t.dtype != dtype:
            t = t.to(dtype)
        if k in ("x", "gamma", "y") and t.is_floating_point():
            ok = torch.isfinite(t.reshape(len(t), -1)).all(1)
            if not bool(ok.all()):
                i = int((~ok).nonzero()[0, 0])
                raise ValueError(f"{what}[{k!r}] row {i} is not finite (NaN or Inf): fix or drop that example "
                                 f"({int((~ok).sum())} such row(s))")
        out[k] = t
    return out


def _take(data: Batch, idx: torch.Tensor, device: torch.device) -> Batch:
    return {k: v[idx].to(device, non_blocking=True) for k, v in data.items()}


@torch.no_grad()
def evaluate(model: nn.Module, data: Mapping[str, Any], *, forward: ForwardFn | None = None,
             loss: LossFn | str = "mse", batch_size: int = 4096) -> float:
    """Mean per-row data loss of ``model`` (in eval mode) on ``data``; under DDP each rank
    evaluates its shard and the result is the global mean. Restores the previous mode."""
    forward = forward or default_forward
    loss_fn = make_loss(loss) if isinstance(loss, str) else loss
    tensors = _prepare(_as_tensors(data, "val_data"), model, "val_data", isinstance(loss, str))
    n = next(iter(tensors.values())).shape[0]
    device = next(model.parameters()).device
    was_training = model.training
    model.eval()
    r, w = ddp.rank(), ddp.world_size()
    lo, hi = n * r // w, n * (r + 1) // w
    total = 0.0
    try:
        for a in range(lo, hi, batch_size):
            b = min(a + batch_size, hi)
            chunk = {k: v[a:b].to(device) for k, v in tensors.items()}
            total += float(loss_fn(forward(model, chunk), chunk)) * (b - a)
    finally:
        model.train(was_training)
    return ddp.all_reduce_sum([total])[0] / n


def _dropout_seed(seed: int, rank: int) -> int:
    return (seed * 1_000_003 + 7_919 * (rank + 1)) % (2**63 - 1)


# -- the loop --------------------------------------------------------------------------------

def train(model: nn.Module, data: Mapping[str, Any], config: TrainConfig | None = None, *,
          forward: ForwardFn | None = None, loss: LossFn | None = None,
          val_data: Mapping[str, Any] | None = None, out_dir: str | Path | None = None,
          resume: bool = False, callbacks: Sequence[Callback] = ()) -> TrainResult:
    """Train ``model`` in place on ``data`` and return a :class:`TrainResult`.

    Args:
        model: any ``nn.Module``; dropout inside it is active during steps (``train()``) and
            off during validation (``eval()``). Seed its initialisation yourself.
        data: dict of equally long tensors (or arrays), e.g. ``{"x", "gamma", "y"}``.
        config: :class:`TrainConfig` (defaults if ``None``).
        forward: ``forward(model, batch) -> prediction``; default :func:`default_forward`.
            Under DDP it must call ``model(...)`` (the wrapper) for gradients to be reduced.
        loss: ``loss(prediction, batch) -> scalar`` mean over the batch rows; default
            ``config.loss`` against ``batch["y"]``. The L2 term is added by the trainer.
        val_data: optional dict like ``data``; its mean loss is logged every
            ``config.val_every`` steps and at the end.
        out_dir: where ``train_log.csv``, ``checkpoints/`` and ``tensorboard/`` go; ``None``
            keeps everything in memory (no checkpoints).
        resume: continue from ``out_dir``'s latest checkpoint (a fresh start if none).
        callbacks: :class:`Callback` instances.
    """
    cfg = config or TrainConfig()
    forward = forward or default_forward
    default_loss = loss is None
    loss_fn = loss or make_loss(cfg.loss)
    out = Path(out_dir) if out_dir is not None else None
    if resume and out is None:
        raise ValueError("resume=True needs out_dir")
    if cfg.num_threads:
        torch.set_num_threads(cfg.num_threads)
    if cfg.retain_memory:
        retain_freed_memory()

    owns_group = ddp.init_distributed()
    try:
        return _train(model, data, cfg, forward, loss_fn, val_data, out, resume, callbacks, default_loss)
    finally:
        if owns_group:
            ddp.leave()


def _train(model, data, cfg, forward, loss_fn, val_data, out, resume, callbacks, default_loss=True) -> TrainResult:
    rank, world = ddp.rank(), ddp.world_size()
    main = rank == 0
    if cfg.batch_size % world:
        raise ConfigError(f"TrainConfig.batch_size: {cfg.batch_size} is not divisible by the "
                          f"{world} processes (the global batch is split evenly)")
    shard = slice(rank * cfg.batch_size // world, (rank + 1) * cfg.batch_size // world)
    tensors = _prepare(_as_tensors(data, "data"), model, "data", default_loss)
    n = next(iter(tensors.values())).shape[0]
    if val_data is not None:
        val_data = _prepare(_as_tensors(val_data, "val_data"), model, "val_data", default_loss)
    device = next(model.parameters()).device

    params = [p for p in model.parameters() if p.requires_grad]
    names = [n_ for n_, p in model.named_parameters() if p.requires_grad]
    smooth = _smoothness_term(model, cfg)
    reg = regularised_parameters(model, cfg.l2_biases)
    reg_params = [p for _, p in reg]
    coef = l2_coefficient(cfg, sum(p.numel() for p in reg_params))
    # the L2 gradient inside Adam (weight_decay on the regularised group) unless clipping
    # must see it first; param groups by name, so a checkpoint grouped otherwise regroups
    l2_in_adam = bool(coef) and not cfg.grad_clip and bool(reg_params)
    if l2_in_adam:
        reg_ids = {id(p) for p in reg_params}
        group_names = [[n_ for n_, p in zip(names, params) if id(p) in reg_ids],
                       [n_ for n_, p in zip(names, params) if id(p) not in reg_ids]]
        by_name = dict(zip(names, params))
        groups = [{"params": [by_name[n_] for n_ in gn], "weight_decay": wd}
                  for gn, wd in zip(group_names, (2.0 * coef, 0.0)) if gn]
        group_names = [gn for gn in group_names if gn]
        optimizer, opt_name = make_adam(groups, cfg)
    else:
        group_names = [list(names)]
        optimizer, opt_name = make_adam(params, cfg)
    sampler = BatchSampler(n, cfg.batch_size, cfg.sampling, cfg.seed)

    step, wall0, history = 0, 0.0, []
    win_loss, win_steps = 0.0, 0.0  # data-loss sum and step count since the last log row
    csv_log = CsvLog(out / LOG_CSV) if (out is not None and main) else None
    ck_path = latest_checkpoint(out) if (resume and out is not None) else None
    if ck_path is not None:
        ck = load_checkpoint(ck_path)
        _check_resume(ck.meta, cfg, names, world, _model_config(model))
        _restore_model(model, ck.tensors)
        opt_tensors, opt_meta = ck.tensors, ck.meta["optimizer"]
        saved_groups = opt_meta.get("group_names") or [list(ck.meta["param_names"])]  # older: one group
        # older checkpoints also carry weight_decay 0 (the L2 was added outside Adam): regroup
        # them always, which takes the current groups' hyper-parameters
        if saved_groups != group_names or "group_names" not in opt_meta:
            opt_tensors, opt_meta = regroup_optimizer(opt_tensors, opt_meta, saved_groups, group_names,
                                                      optimizer.state_dict()["param_groups"])
            log.info("optimizer state regrouped from %d to %d param groups (L2 %s)", len(saved_groups),
                     len(group_names), "inside Adam" if l2_in_adam else "added to the gradient")
        unpack_optimizer(optimizer, opt_tensors, opt_meta)
        sampler.load(ck.tensors, ck.meta["sampler"])
        key = f"rng/torch/rank{rank}"
        if key in ck.tensors:
            torch.set_rng_state(ck.tensors[key].clone())
        else:
            log.warning("checkpoint has no RNG state for rank %d (world size changed); "
                        "dropout masks will differ from an uninterrupted run", rank)
            torch.manual_seed(_dropout_seed(cfg.seed + ck.step, rank))
        if device.type == "cuda" and f"rng/cuda/rank{rank}" in ck.tensors:
            torch.cuda.set_rng_state(ck.tensors[f"rng/cuda/rank{rank}"].clone(), device)
        step = ck.step
        wall0 = float(ck.meta.get("wall_time", 0.0))
        if rank == 0:  # the window sums were saved summed over the ranks
            win_loss = float(ck.meta.get("window", {}).get("loss", 0.0))
            win_steps = float(ck.meta.get("window", {}).get("steps", 0.0))
        if csv_log is not None:
            history = csv_log.truncate_to(step)
            want = (ck.meta.get("log") or {}).get("rows")
            if isinstance(want, int) and len(history) < want:   # the CSV is flushed, not fsynced
                log.warning("%s has %d rows up to step %d where the checkpoint counted %d (a crash lost "
                            "the end of the log?); the missing rows stay missing", csv_log.path, len(history),
                            step, want)
        log.info("resumed from %s at step %d", ck.path, step)
    else:
        if resume:
            log.info("resume requested but no checkpoint in %s: starting fresh", out)
        torch.manual_seed(_dropout_seed(cfg.seed, rank))
        if csv_log is not None:
            out.mkdir(parents=True, exist_ok=True)
            csv_log.start_fresh()
            stale = clear_checkpoints(out)
            if stale:
                log.warning("fresh start in %s: removed %d checkpoint files of an earlier run "
                            "(resume it instead: --resume, or resume=True)", out, stale)
    start_step = step

    net: nn.Module = model
    if world > 1:
        from torch.nn.parallel import DistributedDataParallel as DDP

        net = DDP(model, find_unused_parameters=False)

    tb = TensorBoardLog(out / "tensorboard", cfg.tensorboard and main and out is not None, start_step) \
        if out is not None else TensorBoardLog(".", False)
    bar = ProgressBar(cfg.steps, min(step, cfg.steps), cfg.progress and main)
    last_loss = history[-1]["loss"] if history else None
    last_val = next((r["val_loss"] for r in reversed(history) if r.get("val_loss") is not None),
                    None)
    last_ckpt: Path | None = None
    session_t0 = time.perf_counter()
    win_t0 = session_t0
    win_samples = 0

    def checkpoint(at: int) -> None:
        nonlocal last_ckpt
        rng_all = ddp.all_gather_tensor(torch.get_rng_state())
        window = ddp.all_reduce_sum([win_loss, float(win_steps)])
        cuda_all = (ddp.all_gather_tensor(torch.cuda.get_rng_state(device))
                    if device.type == "cuda" else [])
        if not main or out is None:
            return
        ten: dict[str, torch.Tensor] = {f"model/{k}": v for k, v in model.state_dict().items()}
        opt_t, opt_meta = pack_optimizer(optimizer)
        ten.update(opt_t)
        s_t, s_meta = sampler.state()
        ten.update(s_t)
        for r, st in enumerate(rng_all):
            ten[f"rng/torch/rank{r}"] = st
        for r, st in enumerate(cuda_all):  # dropout on a CUDA model draws from this one
            ten[f"rng/cuda/rank{r}"] = st
        meta = {
            "config": cfg.to_dict(),
            "model_config": _model_config(model),
            "world_size": world,
            "param_names": names,
            "optimizer": {"name": opt_name, **opt_meta, "group_names": group_names,
                          "l2_in_adam": l2_in_adam},
            "sampler": s_meta,
            "wall_time": wall0 + time.perf_counter() - session_t0,
            "window": {"loss": window[0], "steps": window[1]},
            "log": {"csv": LOG_CSV, "rows": len(history), "last_step": at},
            "l2": {"reading": cfg.l2_reading, "lambda": cfg.l2, "coefficient": coef,
                   "parameters": [n_ for n_, _ in reg]},
        }
        last_ckpt = save_checkpoint(out, at, ten, meta, keep=cfg.keep_checkpoints)
        for cb in callbacks:
            cb.on_checkpoint(at, last_ckpt)

    model.train()
    try:
        while step < cfg.steps:
            idx = sampler.next()[shard]
            batch = _take(tensors, idx, device)
            optimizer.zero_grad(set_to_none=True)
            data_loss = loss_fn(forward(net, batch), batch)
            data_loss.backward()
            if l2_in_adam:
                for p in reg_params:  # Adam skips a parameter without a gradient; the L2 term still acts
                    if p.grad is None:
                        p.grad = torch.zeros_like(p)
            elif coef:
                with torch.no_grad():
                    for p in reg_params:
                        if p.grad is None:
                            p.grad = (2.0 * coef) * p.detach().clone()
                        else:
                            p.grad.add_(p, alpha=2.0 * coef)
            if smooth is not None:   # its gradient, added like the L2's (identical on every rank)
                model.add_grid_smoothness_grad_(cfg.grid_smoothness)
            gnorm = torch.nn.utils.clip_grad_norm_(params, cfg.grad_clip) if cfg.grad_clip else None
            lval = float(data_loss.detach())
            # checked before the step (the model keeps its last finite weights) and on every rank alike:
            # one rank's Inf loss poisons the averaged gradients of all, but only that rank sees it
            bad = not math.isfinite(lval) or (gnorm is not None and not math.isfinite(float(gnorm)))
            if world > 1:
                bad = ddp.all_reduce_sum([float(bad)])[0] > 0
            if bad:
                where = (f"; {last_ckpt.name} holds the weights of the last checkpoint before it "
                         f"(gfnn.train.restore_model)" if last_ckpt is not None else "")
                what = f"training loss is {lval}" if not math.isfinite(lval) else (
                    f"the gradient is not finite (norm {float(gnorm)}, loss {lval})"
                    if gnorm is not None else f"training loss is {lval} on another rank")
                raise FloatingPointError(f"{what} at step {step + 1}: the data are finite (checked), so the "
                                         f"optimisation diverged (try a lower lr, or grad_clip); the model holds the "
                                         f"weights before that step{where}")
            optimizer.step()
            step += 1
            win_loss += lval
            win_steps += 1
            win_samples += cfg.batch_size
            for cb in callbacks:
                cb.on_step(step, lval)

            final = step == cfg.steps
            do_val = val_data is not None and (final or (cfg.val_every and step % cfg.val_every == 0))
            do_log = final or do_val or (cfg.log_every and step % cfg.log_every == 0)
            if do_log:
                tot_loss, tot_steps = ddp.all_reduce_sum([win_loss, float(win_steps)])
                val = (evaluate(model, val_data, forward=forward, loss=loss_fn,
                                batch_size=cfg.val_batch_size) if do_val else None)
                now = time.perf_counter()
                row = {
                    "step": step,
                    "loss": tot_loss / max(tot_steps, 1.0),
                    "l2": float(l2_penalty(reg_params, coef)),
                    "smooth": _smooth_value(smooth, cfg),
                    "val_loss": val,
                    "lr": optimizer.param_groups[0]["lr"],
                    "samples_per_s": win_samples / max(now - win_t0, 1e-9),
                    "wall_time": wall0 + now - session_t0,
                }
                win_loss, win_steps, win_samples, win_t0 = 0.0, 0.0, 0, now
                last_loss = row["loss"]
                if val is not None:
                    last_val = val
                history.append(row)
                if csv_log is not None:
                    csv_log.write(row)
                tb.write(row)
                for cb in callbacks:
                    cb.on_log(row)
                bar.update(step, (("loss", last_loss), ("val", last_val)))
            elif main and cfg.progress and step % 10 == 0:
                bar.update(step)
            if out is not None and (final or (cfg.checkpoint_every and step % cfg.checkpoint_every == 0)):
                checkpoint(step)
        if out is not None and main and last_ckpt is None and step > 0:
            existing = latest_checkpoint(out)
            last_ckpt = existing.with_suffix(".safetensors") if existing else None
    finally:
        bar.close()
        tb.close()
        if csv_log is not None:
            csv_log.close()
    ddp.barrier()
    model.eval()
    result = TrainResult(
        model=model, step=step, start_step=start_step, loss=last_loss, val_loss=last_val,
        history=history, out_dir=out, checkpoint=last_ckpt, optimizer=opt_name,
        world_size=world, wall_time=wall0 + time.perf_counter() - session_t0,
        l2_parameters=sum(p.numel() for p in reg_params),
    )
    for cb in callbacks:
        cb.on_end(result)
    return result


def _smoothness_term(model: nn.Module, cfg: TrainConfig) -> Callable[[], torch.Tensor] | None:
    """The model's ``grid_smoothness`` (its value, without the lambda) when
    ``cfg.grid_smoothness`` asks for it, else None; a model without a grid of experts (no
    ``grid_smoothness`` and ``add_grid_smoothness_grad_``) is a configuration error."""
    if not cfg.grid_smoothness:
        return None
    fn = getattr(model, "grid_smoothness", None)
    if not callable(fn) or not callable(getattr(model, "add_grid_smoothness_grad_", None)):
        raise ConfigError(f"TrainConfig.grid_smoothness: needs a model with a grid of experts (GFNN, PFNN); "
                          f"{type(model).__name__} has none (set it to 0)")
    try:   # a container of models (a seed ensemble) may hold models without a grid
        fn()
    except TypeError as exc:
        raise ConfigError(f"TrainConfig.grid_smoothness: {exc} (set it to 0)") from None
    return fn


def _smooth_value(smooth: Callable[[], torch.Tensor] | None, cfg: TrainConfig) -> float | None:
    if smooth is None:
        return None
    with torch.no_grad():
        return float(cfg.grid_smoothness * smooth())


def _model_config(model: nn.Module) -> dict | None:
    """The model's ``config()`` (GFNN, MANN, MLP and the other gfnn models have one) as JSON
    data, or None: what a resume checks beside the parameter shapes."""
    fn = getattr(model, "config", None)
    if not callable(fn):
        return None
    try:
        import json

        return json.loads(json.dumps(fn()))
    except (TypeError, ValueError):   # a user's config() that is not JSON data: not checked
        return None


def _config_diff(saved: dict | None, now: dict | None) -> str | None:
    """``"key: checkpoint A vs now B, ..."`` where two model configs differ; None where they
    agree or one is unknown (a checkpoint written before configs were recorded)."""
    if saved is None or now is None or saved == now:
        return None
    keys = [k for k in sorted(set(saved) | set(now), key=str) if saved.get(k) != now.get(k)]
    return ", ".join(f"{k}: checkpoint {saved.get(k)!r} vs now {now.get(k)!r}" for k in keys[:6])


def _check_resume(meta: Mapping[str, Any], cfg: TrainConfig, names: list[str], world: int,
                  model_config: dict | None = None) -> None:
    if (detail := _config_diff(meta.get("model_config"), model_config)) is not None:
        raise CheckpointError(f"cannot resume: the model is configured otherwise than the checkpoint's ({detail})")
    saved = meta.get("config", {})
    now = cfg.to_dict()
    # a field added after a checkpoint was written: that run trained as the field's value below
    default = {k: v for k, v in TrainConfig().to_dict().items() if k in ADDED_TRAJECTORY_FIELDS}
    diff = [k for k in TRAJECTORY_FIELDS if saved.get(k, default.get(k)) != now.get(k)]
    if diff:
        detail = ", ".join(f"{k}: checkpoint {saved.get(k, default.get(k))!r} vs now {now.get(k)!r}" for k in diff)
        raise ConfigError(f"cannot resume: training options changed ({detail})")
    if meta.get("param_names") != names:
        raise CheckpointError("cannot resume: the model's parameters differ from the checkpoint's")
    if meta.get("world_size", 1) != world:
        log.warning("resuming a %s-process checkpoint with %d processes: batches are the same, "
                    "float summation order is not", meta.get("world_size"), world)


def restore_model(model: nn.Module, checkpoint) -> int:
    """Load a checkpoint's model weights into ``model`` (built as it was for the training) and
    return the checkpoint's step: the way to use a run's weights before (or without) its
    final model file. ``checkpoint``: anything :func:`~gfnn.train.checkpoint.load_checkpoint`
    takes (a run folder: its latest checkpoint) or a loaded ``Checkpoint``. A model of other
    shapes, or configured otherwise (``config()``), raises :class:`CheckpointError`."""
    from gfnn.train.checkpoint import Checkpoint

    ck = checkpoint if isinstance(checkpoint, Checkpoint) else load_checkpoint(checkpoint)
    if (detail := _config_diff(ck.meta.get("model_config"), _model_config(model))) is not None:
        raise CheckpointError(f"{ck.path}: the model is configured otherwise than the checkpoint's ({detail})")
    _restore_model(model, ck.tensors)
    return ck.step


def _restore_model(model: nn.Module, tensors: Mapping[str, torch.Tensor]) -> None:
    state = {k[len("model/"):]: v for k, v in tensors.items() if k.startswith("model/")}
    own = model.state_dict()
    missing = sorted(set(own) - set(state))
    extra = sorted(set(state) - set(own))
    bad = [k for k in own if k in state and tuple(own[k].shape) != tuple(state[k].shape)]
    if missing or extra or bad:
        raise CheckpointError(
            f"checkpoint does not match the model (missing {missing[:5]}, unexpected "
            f"{extra[:5]}, shape mismatch {bad[:5]})")
    model.load_state_dict(state, strict=True)
