"""The gesture recogniser: a stack of causal dilated convolutions (thesis §5.4.4-5.4.5).

Eq. 5.4-5.5 (lines 3197-3239; the printed ``0 < i <= H + 1`` read as ``i = 0 .. H``): layer ``i + 1`` computes its output at frame
``t`` from ``K`` outputs of layer ``i`` spaced ``K^i`` frames apart,

    z_{i+1}^t = A_{i+1}( sum_k z_i^{t - (K - k) K^i} W_{i+1}[k] + b_{i+1} ),  k = 1 .. K,

with kernels ``W (K, D_i, D_{i+1})`` stored in the thesis's layout (``k = K`` multiplies the
current frame), so the output sees the latest ``K^{H+1}`` frames (64 for ``K = 4, H = 2``).
Hidden layers: 100 channels, tanh; dropout 0.5 on hidden outputs in training (line 3377).
``GestureNetConfig.arch`` also builds the two designs the thesis argues against, a flat window
MLP and a single-frame MLP, as the same stack with other taps (:mod:`gfnn.gesture.arch`).

Output (lines 3262-3285): eight independent sigmoid units ``c`` for the strikes, *No gesture*
as ``1 - max(c)`` (so it wins only when no strike reaches 0.5), and one sigmoid progress unit.
The network returns logits; :func:`probabilities` makes the nine class scores.

Loss (eq. 5.6-5.8): sigmoid cross-entropy over the nine class scores, plus
``G(y) eta_Q (Q - Q_hat)^2`` on gesture frames (``eta_Q = 50``), averaged over the frames of a
batch with class weights ``W(c) = sum_c' N(c')^beta / (|C| N(c)^beta)`` (``beta = 0.7``).
The No-gesture score's cross-entropy is computed from the largest strike logit ``m``:
``-log(1 - sigmoid(m)) = softplus(m)`` and ``-log(sigmoid(m)) = softplus(-m)`` (stable).

Input frames are normalised inside the module (mean/std buffers, clipped to +-``clip``
standard deviations so an absurd tracking sample cannot push the network far outside the
data); the same arithmetic is repeated in numpy by :mod:`gfnn.gesture.runtime`.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from gfnn.behaviour.directions import LABELS, STRIKES
from gfnn.gesture.arch import ARCHITECTURES, layer_geometry, receptive_field
from gfnn.gesture.features import LAYOUT

N_STRIKES = len(STRIKES)
N_CLASSES = len(LABELS)


@dataclass(frozen=True)
class GestureNetConfig:
    """Architecture (thesis §5.4.5 defaults)."""

    in_features: int = LAYOUT.size
    hidden: tuple[int, ...] = (100, 100)
    kernel: int = 4
    dropout: float = 0.5
    clip: float = 10.0
    labels: tuple[str, ...] = field(default=LABELS)
    arch: str = "dilated"       # or "window" / "frame" (gfnn.gesture.arch), the thesis's alternatives

    def __post_init__(self) -> None:
        if self.arch not in ARCHITECTURES:
            raise ValueError(f"GestureNetConfig.arch must be one of {', '.join(ARCHITECTURES)}, got {self.arch!r}")
        object.__setattr__(self, "hidden", tuple(int(h) for h in self.hidden))
        object.__setattr__(self, "labels", tuple(self.labels))
        if self.kernel < 2:
            raise ValueError(f"GestureNetConfig.kernel must be >= 2, got {self.kernel}")
        if not self.hidden or min(self.hidden) < 1:
            raise ValueError(f"GestureNetConfig.hidden needs positive sizes, got {self.hidden}")
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError(f"GestureNetConfig.dropout must be in [0, 1), got {self.dropout}")
        if self.clip <= 0:
            raise ValueError(f"GestureNetConfig.clip must be > 0, got {self.clip}")
        if len(self.labels) < 2:
            raise ValueError("GestureNetConfig.labels: need at least one strike and 'none'")

    @property
    def out_features(self) -> int:
        return len(self.labels) - 1 + 1  # strikes + progress

    @property
    def taps(self) -> tuple[int, ...]:
        """Taps per layer (``K`` each for the dilated stack)."""
        return layer_geometry(self.arch, self.kernel, len(self.hidden) + 1)[0]

    @property
    def dilations(self) -> tuple[int, ...]:
        return layer_geometry(self.arch, self.kernel, len(self.hidden) + 1)[1]

    @property
    def receptive_field(self) -> int:
        """Frames each output sees: ``K^(H+1)`` (dilated, window), 1 (frame)."""
        return receptive_field(self.taps, self.dilations)

    def parameters_count(self) -> int:
        sizes = [self.in_features, *self.hidden, self.out_features]
        return sum(k * a * b + b for k, a, b in zip(self.taps, sizes[:-1], sizes[1:]))

    def to_dict(self) -> dict:
        d = asdict(self)
        d["hidden"], d["labels"] = list(self.hidden), list(self.labels)
        return d


class GestureNet(nn.Module):
    """``forward(x)``: raw features ``(B, T + R - 1, D)`` -> logits ``(B, T, S + 1)`` for the
    frames that have a full receptive field ``R`` (the first ``R - 1`` frames are context)."""

    def __init__(self, cfg: GestureNetConfig = GestureNetConfig()):
        super().__init__()
        self.cfg = cfg
        sizes = [cfg.in_features, *cfg.hidden, cfg.out_features]
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for k, d_in, d_out in zip(cfg.taps, sizes[:-1], sizes[1:]):
            bound = 1.0 / np.sqrt(k * d_in)
            self.weights.append(nn.Parameter(torch.empty(k, d_in, d_out).uniform_(-bound, bound)))
            self.biases.append(nn.Parameter(torch.zeros(d_out)))
        self.register_buffer("mean", torch.zeros(cfg.in_features))
        self.register_buffer("std", torch.ones(cfg.in_features))
        self.register_buffer("class_weights", torch.ones(len(cfg.labels)))

    def set_normalisation(self, mean, std) -> None:
        std = np.where(np.asarray(std) > 1e-6, std, 1.0)  # a constant feature carries no scale
        self.mean.copy_(torch.as_tensor(np.asarray(mean), dtype=self.mean.dtype))
        self.std.copy_(torch.as_tensor(std, dtype=self.std.dtype))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h = torch.clamp((x - self.mean) / self.std, -self.cfg.clip, self.cfg.clip).transpose(1, 2)  # (B, D, T)
        n = len(self.weights)
        for i, (w, b, dil) in enumerate(zip(self.weights, self.biases, self.cfg.dilations)):
            h = F.conv1d(h, w.permute(2, 1, 0), b, dilation=dil)  # valid conv: length - (K-1) dil
            if i < n - 1:
                h = torch.tanh(h)
                if self.cfg.dropout > 0:
                    h = F.dropout(h, self.cfg.dropout, self.training)
        return h.transpose(1, 2)


def probabilities(logits: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``(class scores (..., S + 1), progress (...))``: strike sigmoids, then ``1 - max``."""
    c = torch.sigmoid(logits[..., :-1])
    return torch.cat([c, 1.0 - c.max(-1, keepdim=True).values], -1), torch.sigmoid(logits[..., -1])


def class_weights(counts, beta: float = 0.7) -> np.ndarray:
    """Eq. 5.7: ``W(c) = sum_c' N(c')^beta / (|C| N(c)^beta)``; a class with no examples gets 0."""
    n = np.asarray(counts, dtype=np.float64)
    nb = np.where(n > 0, n, 1.0) ** beta
    w = np.sum(np.where(n > 0, nb, 0.0)) / (len(n) * nb)
    return np.where(n > 0, w, 0.0)


def gesture_loss(logits: torch.Tensor, labels: torch.Tensor, progress: torch.Tensor,
                 mask: torch.Tensor, weights: torch.Tensor, eta_q: float = 50.0) -> torch.Tensor:
    """Eq. 5.8: class-weighted mean over frames of eq. 5.6. ``labels`` (B, T) int, ``progress``
    (B, T), ``mask`` (B, T) (0 for padding), ``weights`` (S + 1,) from :func:`class_weights`."""
    s = logits.shape[-1] - 1
    none = labels == s
    y = F.one_hot(labels.clamp(0, s), s + 1)[..., :s].to(logits.dtype)
    strike_ce = F.binary_cross_entropy_with_logits(logits[..., :s], y, reduction="none").sum(-1)
    m = logits[..., :s].max(-1).values
    none_ce = torch.where(none, F.softplus(m), F.softplus(-m))
    prog = torch.where(none, torch.zeros_like(m), eta_q * (progress - torch.sigmoid(logits[..., s])) ** 2)
    w = weights[labels.clamp(0, s)] * mask.to(logits.dtype)
    return (w * (strike_ce + none_ce + prog)).sum() / w.sum().clamp_min(1e-12)
