"""Replacing a GFNN's unsupported experts by supported neighbours (ours; no thesis equation).

A grid expert whose blend weight (eq. 3.6) is small for every training example is trained
only through those small weights and can end far larger than the rest (the locomotion
results page measures it). :func:`nearest_supported` maps each unsupported expert to the
nearest supported one along one grid axis, other coordinates fixed; :func:`replace_experts`
returns a copy of the model whose experts are overwritten by that mapping (every layer's
weights and biases). The blend of eq. 3.7 is unchanged: wherever only supported experts
carry weight, the copy computes exactly what the original does (tested).
"""

from __future__ import annotations

import copy
from collections.abc import Mapping, Sequence

import numpy as np
import torch

from gfnn.nn.models import GFNN

__all__ = ["nearest_supported", "replace_experts"]


def nearest_supported(sizes: Sequence[int], supported: Sequence[bool], axis: int = 0) -> dict[int, int]:
    """``{unsupported expert: source expert}`` for a grid of ``sizes`` (experts in C order,
    as :func:`gfnn.grid.grid_weights`): the nearest supported expert along ``axis`` with the
    other coordinates equal, the lower index on a tie. An unsupported expert with no
    supported one on its line is left out (nothing to copy)."""
    sizes = tuple(int(s) for s in sizes)
    sup = np.asarray(supported, dtype=bool)
    if sup.shape != (int(np.prod(sizes)),):
        raise ValueError(f"supported has {sup.size} entries, the grid {sizes} has {int(np.prod(sizes))} experts")
    if not 0 <= axis < len(sizes):
        raise ValueError(f"axis {axis} is not a dimension of the grid {sizes}")
    grid = sup.reshape(sizes)
    out: dict[int, int] = {}
    for e in np.flatnonzero(~sup):
        at = list(np.unravel_index(e, sizes))
        cands = [i for i in range(sizes[axis]) if grid[tuple(at[:axis] + [i] + at[axis + 1:])]]
        if cands:
            best = min(cands, key=lambda i: (abs(i - at[axis]), i))
            out[int(e)] = int(np.ravel_multi_index(tuple(at[:axis] + [best] + at[axis + 1:]), sizes))
    return out


def replace_experts(model: GFNN, mapping: Mapping[int, int]) -> GFNN:
    """A copy of ``model`` whose expert ``e`` has expert ``mapping[e]``'s parameters (every
    layer's weight and bias), read from the original (so chains do not compound)."""
    if not isinstance(model, GFNN):
        raise TypeError(f"replace_experts needs a GFNN, got {type(model).__name__}")
    n = model.num_experts
    for e, s in mapping.items():
        if not (0 <= int(e) < n and 0 <= int(s) < n):
            raise ValueError(f"expert mapping {e} -> {s} is outside the grid's {n} experts")
    out = copy.deepcopy(model)
    with torch.no_grad():
        for src_layer, layer in zip(model.layers, out.layers):
            for e, s in mapping.items():
                layer.weight[int(e)].copy_(src_layer.weight[int(s)])
                layer.bias[int(e)].copy_(src_layer.bias[int(s)])
    return out
