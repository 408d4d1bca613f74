"""Mean/std normalisation as a torch module (thesis §3.3), twin of
:class:`gfnn.runtime.normalize.NormStats` (numpy).

:class:`Normalizer` keeps ``mean`` and ``std`` as float32 *buffers* (not parameters), so
they travel in the module's ``state_dict``, in model files and inside an exported ONNX
graph (the AI4Animation idea: a self-contained network). Statistics are computed with
:func:`compute_stats` (numpy, per column, optionally pooled within named layout blocks;
constant columns get std 1 - see :mod:`gfnn.runtime.normalize`).
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from gfnn.runtime.normalize import NormStats, compute_stats

__all__ = ["Normalizer", "NormStats", "compute_stats"]


class Normalizer(nn.Module):
    """``forward(x) = (x - mean) / std``; ``inverse(y) = y * std + mean``."""

    def __init__(self, stats: NormStats | int):
        super().__init__()
        if isinstance(stats, (int, np.integer)):
            stats = NormStats.identity(int(stats))
        self.pooled = list(stats.pooled)
        self.register_buffer("mean", torch.from_numpy(stats.mean.copy()))
        self.register_buffer("std", torch.from_numpy(stats.std.copy()))
        self.register_buffer("constant", torch.from_numpy(stats.constant.copy()), persistent=False)

    @property
    def size(self) -> int:
        return int(self.mean.shape[0])

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.mean.to(x.dtype)) / self.std.to(x.dtype)

    def inverse(self, y: torch.Tensor) -> torch.Tensor:
        return y * self.std.to(y.dtype) + self.mean.to(y.dtype)

    def stats(self) -> NormStats:
        return NormStats(
            self.mean.detach().cpu().numpy().copy(),
            self.std.detach().cpu().numpy().copy(),
            list(self.pooled),
            self.constant.detach().cpu().numpy().copy(),
        )

    def extra_repr(self) -> str:
        return f"size={self.size}, pooled={self.pooled}"
