"""Baked (augmented) grids for cheap runtimes, thesis eq. 3.9-3.10.

``bake(model, dense_sizes, mode)`` evaluates the cubic interpolation of a trained GFNN at
every point of a denser grid G' (control points c'(g) of eq. 3.9) and stores those
parameter sets as the experts of a new GFNN that interpolates them linearly (eq. 3.11) or
takes the nearest one (eq. 3.13). Because spline interpolation is linear in the experts,
each baked expert is an exact weighted sum of the original ones (eq. 3.10), so the baked
model evaluated at its own grid points equals the cubic model there exactly; between
them it is an approximation whose error :func:`bake_error` measures.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from gfnn.grid import grid_weights, knots, normalize_grid_spec
from gfnn.nn.models import GFNN


def bake(model: GFNN, dense_sizes: Sequence[int] | int, mode: str = "linear") -> GFNN:
    """Return a GFNN with ``dense_sizes`` experts baked from ``model`` (cubic), in ``mode``.

    ``dense_sizes`` is usually at least the model's grid in every dimension (eq. 3.9's
    premise, ``N' >= N``); a coarser grid is accepted and is then a plain resampling of the
    cubic model that no longer holds its experts.
    """
    if not isinstance(model, GFNN):
        raise TypeError(f"bake needs a GFNN, got {type(model).__name__}")
    if model.mode != "cubic":
        raise ValueError(f"bake starts from a cubic GFNN, this one is {model.mode!r}")
    if mode not in ("linear", "constant", "cubic"):
        raise ValueError(f"mode must be 'linear', 'constant' or 'cubic', got {mode!r}")
    if isinstance(dense_sizes, int):
        dense_sizes = (dense_sizes,) * len(model.grid_sizes)
    if hasattr(dense_sizes, "__len__") and len(dense_sizes) != len(model.grid_sizes):
        raise ValueError(f"dense grid {tuple(dense_sizes)} has {len(dense_sizes)} dimensions, the model's grid "
                         f"{model.grid_sizes} has {len(model.grid_sizes)} (or give one size for every dimension)")
    sizes, periodic = normalize_grid_spec(dense_sizes, model.periodic)
    ref = model.layers[0].weight
    c = torch.as_tensor(knots(sizes, periodic), dtype=torch.float64)
    # (E', E) exact cubic weights of each baked point; computed in float64
    wd = grid_weights(c, model.grid_sizes, periodic, "cubic")
    out = GFNN(
        model.in_features,
        model.out_features,
        model.hidden,
        sizes,
        periodic,
        model.activation,
        model.dropout,
        mode=mode,
        strategy=model.strategy,
        dtype=ref.dtype,
    ).to(ref.device)
    with torch.no_grad():
        for src, dst in zip(model.layers, out.layers):
            E, I, O = src.weight.shape
            W = (wd @ src.weight.detach().double().reshape(E, I * O)).reshape(-1, I, O)
            dst.weight.copy_(W.to(ref.dtype))
            dst.bias.copy_((wd @ src.bias.detach().double()).to(ref.dtype))
    out.train(model.training)
    return out


@torch.no_grad()
def bake_error(model: GFNN, baked: GFNN, x: torch.Tensor, gamma: torch.Tensor) -> dict:
    """Accuracy loss of a baked model against the cubic one on inputs ``x (B, D)`` and
    ``gamma (B, K)``, both in eval mode (dropout off; each model's mode is restored)."""
    modes = model.training, baked.training
    model.eval()
    baked.eval()
    try:
        y0 = model(x, gamma)
        y1 = baked(x, gamma)
    finally:
        model.train(modes[0])
        baked.train(modes[1])
    d = (y1 - y0).abs()
    scale = y0.std(dim=0).clamp_min(1e-12)
    return {
        "max_abs": float(d.max()),
        "mean_abs": float(d.mean()),
        "rmse": float(torch.sqrt((d**2).mean())),
        "nrmse": float(torch.sqrt(((d / scale) ** 2).mean())),
        "n": int(x.shape[0]),
    }


def baked_memory_mib(model: GFNN, dense_sizes: Sequence[int], bytes_per_param: int = 4) -> float:
    """Memory of a baked model's weights, ``T * prod(N')`` parameters (§3.2.2, thesis lines 1210-1212)."""
    T = sum(p[0].numel() for p in model.parameters())  # parameters of one expert set
    return T * int(np.prod(dense_sizes)) * bytes_per_param / 2**20
