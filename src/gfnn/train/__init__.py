"""Training: a generic Adam trainer with L2, checkpoints, resume, logs and DDP (thesis app. A).

Public API (see ``docs/training.md``)::

    from gfnn.train import TrainConfig, train, resolve_config
    cfg = TrainConfig(steps=300_000, batch_size=32, lr=1e-4, l2=1.0)   # §4.4.3
    result = train(model, {"x": x, "gamma": gamma, "y": y}, cfg,
                   val_data=val, out_dir="runs/dog", resume=True)
"""

from __future__ import annotations

from gfnn.train.checkpoint import CheckpointError, latest_checkpoint, load_checkpoint
from gfnn.train.config import ConfigError, TrainConfig, load_config, resolve_config
from gfnn.train.trainer import (BatchSampler, Callback, TrainResult, default_forward,
                                evaluate, l2_penalty, make_loss, regularised_parameters,
                                restore_model, train)

__all__ = [
    "TrainConfig", "ConfigError", "load_config", "resolve_config",
    "train", "TrainResult", "Callback", "BatchSampler", "evaluate", "default_forward",
    "make_loss", "regularised_parameters", "l2_penalty",
    "CheckpointError", "latest_checkpoint", "load_checkpoint", "restore_model",
]
