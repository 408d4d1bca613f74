"""Training the gesture recogniser (thesis §5.4.5, lines 3250-3378) on the core trainer.

The thesis trains with Adam "for 10 000 epochs ... on batches containing 25 sequences of up
to 2 000 frames per sequence", dropout 0.5, eq. 5.8's class-weighted loss. Here a take's
frames are cut into sequences of ``sequence_frames`` scored frames, each preceded by the
``R - 1`` frames of context the first scored frame needs (``R = K^(H+1)``; before a take's
first frame the first frame is repeated, as in the runtime); a short last sequence is padded
and masked. Sequences are the trainer's rows (:func:`gfnn.train.train`: fused Adam,
checkpoints, exact resume, progress bar, logs); an epoch is one pass over all sequences
(``sampling="permutation"``). The learning rate is not in the thesis; we use Adam's usual
1e-3. The schedule (epochs) is a parameter: the thesis's 10 000 epochs of ~365 000 frames are
far beyond a CPU session, so every result records the epochs it used.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch

from gfnn.gesture.body import TAU_THESIS
from gfnn.gesture.features import IDENTITY, recording_features, reference_rotation, seam_fraction
from gfnn.gesture.model import GestureNet, GestureNetConfig, class_weights, gesture_loss
from gfnn.gesture.recording import NONE, Recording
from gfnn.gesture.runtime import save_gesture_model
from gfnn.train import TrainConfig, train


@dataclass(frozen=True)
class GestureTrainConfig:
    """Training settings (thesis values where it gives them)."""

    epochs: int = 10_000
    batch_sequences: int = 25
    sequence_frames: int = 2_000
    lr: float = 1e-3
    eta_q: float = 50.0
    beta: float = 0.7
    seed: int = 0
    tau: float = TAU_THESIS
    rotation: str = "yaw"
    val_every_epochs: int = 10
    checkpoint_every_epochs: int = 10
    num_threads: int = 0
    progress: bool = True

    def __post_init__(self) -> None:
        for name in ("epochs", "batch_sequences", "sequence_frames"):
            if getattr(self, name) < 1:
                raise ValueError(f"GestureTrainConfig.{name} must be >= 1, got {getattr(self, name)}")
        if self.lr <= 0 or self.eta_q < 0 or self.beta < 0:
            raise ValueError("GestureTrainConfig: lr must be > 0, eta_q and beta >= 0")


def take_arrays(recs: list[Recording], tau: float = TAU_THESIS, rotation: str = "yaw", q_ref=IDENTITY
                ) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """``(features (T, 12), labels (T,), progress (T,))`` per take."""
    return [(recording_features(r, tau, rotation, q_ref), r.labels, r.progress) for r in recs]


def sequences(takes, length: int, context: int) -> dict[str, np.ndarray]:
    """Cut takes into rows: ``x (N, length + context, D)``, ``labels``/``progress``/``mask``
    ``(N, length)``. Context frames before a take's start repeat its first frame."""
    xs, ls, ps, ms = [], [], [], []
    for f, lab, prog in takes:
        fp = np.concatenate([np.repeat(f[:1], context, 0), f])
        for a in range(0, len(f), length):  # one row per sequence, not per frame
            b = min(a + length, len(f))
            n = b - a
            x = fp[a: a + context + n]
            pad = length - n
            xs.append(np.concatenate([x, np.repeat(x[-1:], pad, 0)]) if pad else x)
            ls.append(np.concatenate([lab[a:b], np.full(pad, NONE)]))
            ps.append(np.concatenate([prog[a:b], np.zeros(pad)]))
            ms.append(np.concatenate([np.ones(n, bool), np.zeros(pad, bool)]))
    return {"x": np.stack(xs).astype(np.float32), "labels": np.stack(ls).astype(np.int64),
            "progress": np.stack(ps).astype(np.float32), "mask": np.stack(ms)}


def net_tensors(net: GestureNet) -> dict[str, np.ndarray]:
    """The model file's tensors of a trained network."""
    out = {"input.mean": net.mean.numpy(), "input.std": net.std.numpy()}
    for i, (w, b) in enumerate(zip(net.weights, net.biases)):
        out[f"layer{i}.weight"] = w.detach().numpy()
        out[f"layer{i}.bias"] = b.detach().numpy()
    return out


def train_gesture(train_recs: list[Recording], val_recs: list[Recording] | None = None,
                  net_cfg: GestureNetConfig = GestureNetConfig(), cfg: GestureTrainConfig = GestureTrainConfig(),
                  out_dir: str | Path | None = None, resume: bool = False, meta: dict | None = None):
    """Train a recogniser; returns ``(net, TrainResult, model_path or None)``.

    ``train_recs`` are the (already augmented) training takes, ``val_recs`` held-out takes
    for the logged validation loss. With ``out_dir``: checkpoints, ``train_log.csv`` and the
    model file ``model.json`` + ``model.safetensors`` go there; ``resume`` continues.
    """
    if not train_recs:
        raise ValueError("train_gesture: no training takes")
    recs = train_recs + list(val_recs or [])
    rates = [r.fps for r in recs]
    if max(rates) - min(rates) > 1e-3 * min(rates):
        by_rate: dict[float, list[str]] = {}
        for r in recs:
            by_rate.setdefault(round(r.fps, 3), []).append(str(r.meta.get("source", r.name)))
        raise ValueError("train_gesture: all takes need one frame rate, got " + ", ".join(
            f"{f:g} Hz ({names[0]}{', ...' if len(names) > 1 else ''})" for f, names in sorted(by_rate.items()))
            + "; resample the takes to one rate")
    fps = {rates[0]}
    torch.manual_seed(cfg.seed)
    net = GestureNet(net_cfg)
    ctx = net_cfg.receptive_field - 1
    q_ref = reference_rotation(train_recs, cfg.tau, cfg.rotation)
    takes = take_arrays(train_recs, cfg.tau, cfg.rotation, q_ref)
    frames = np.concatenate([f for f, _, _ in takes])
    net.set_normalisation(frames.mean(0), frames.std(0))
    counts = np.bincount(np.concatenate([lab for _, lab, _ in takes]), minlength=len(net_cfg.labels))
    weights = class_weights(counts, cfg.beta)
    net.class_weights.copy_(torch.as_tensor(weights, dtype=torch.float32))
    data = sequences(takes, cfg.sequence_frames, ctx)
    val = sequences(take_arrays(val_recs, cfg.tau, cfg.rotation, q_ref), cfg.sequence_frames, ctx) if val_recs else None
    n = len(data["x"])
    per_epoch = math.ceil(n / cfg.batch_sequences)
    tcfg = TrainConfig(steps=cfg.epochs * per_epoch, batch_size=cfg.batch_sequences, lr=cfg.lr, l2=0.0,
                       sampling="permutation", seed=cfg.seed, log_every=per_epoch,
                       val_every=cfg.val_every_epochs * per_epoch if val is not None else 0,
                       val_batch_size=cfg.batch_sequences, checkpoint_every=cfg.checkpoint_every_epochs * per_epoch,
                       progress=cfg.progress, num_threads=cfg.num_threads)

    def forward(model, batch):
        return model(batch["x"])

    def loss(pred, batch):
        return gesture_loss(pred, batch["labels"], batch["progress"], batch["mask"], net.class_weights, cfg.eta_q)

    result = train(net, data, tcfg, forward=forward, loss=loss, val_data=val, out_dir=out_dir, resume=resume)
    net.eval()
    path = None
    if out_dir is not None:
        config = {**net_cfg.to_dict(), "body": {"fps": float(fps.pop()), "tau": cfg.tau, "rotation": cfg.rotation,
                                                "q_ref": [float(v) for v in q_ref]}}
        info = {"train": asdict(cfg), "steps": tcfg.steps, "steps_per_epoch": per_epoch, "sequences": n,
                "seam_fraction": seam_fraction(frames),
                "train_frames": int(len(frames)), "class_counts": counts.tolist(),
                "class_weights": weights.tolist(), **(meta or {})}
        from gfnn.io.modelfile import model_paths
        from gfnn.train.ddp import is_main

        if is_main():   # under torchrun only rank 0 writes
            path = save_gesture_model(Path(out_dir) / "model", config, net_tensors(net), info)
        else:
            path = model_paths(Path(out_dir) / "model")[0]
    return net, result, path
