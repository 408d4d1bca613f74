"""Grid weights of ONE sample in plain Python floats: the batch-1 fast path of the runtime.

Same mathematics as :func:`gfnn.grid.sparse_grid_weights` (Catmull-Rom eq. 2.4 with
periodic wrap / clamped ends eq. 3.3-3.4, linear eq. 3.11, nearest eq. 3.13, tensor
product eq. 3.6), written for a single gamma row: at batch 1 the vectorised numpy
version spends tens of microseconds in array overhead for a handful of numbers, while
this costs a few. Computed in float64 (the batched version computes in the input's
dtype); the tests check both agree to float32 precision.
"""

from __future__ import annotations

import math
from collections.abc import Sequence


def axis_row(g: float, n: int, periodic: bool, mode: str) -> dict[int, float]:
    """Control point -> weight for one dimension (coinciding points merged)."""
    if n == 1:
        return {0: 1.0}
    if periodic:
        g = g - math.floor(g)
        beta = g * n
    else:
        g = min(max(g, 0.0), 1.0)
        beta = g * (n - 1)
    if mode == "constant":
        i = math.floor(beta + 0.5)
        return {i % n if periodic else min(max(i, 0), n - 1): 1.0}
    f = math.floor(beta)
    if mode == "linear":
        if not periodic:
            f = min(max(f, 0), n - 2)
        a = beta - f
        if periodic:
            return {f % n: 1.0 - a, (f + 1) % n: a}
        return {f: 1.0 - a, f + 1: a}
    if mode != "cubic":
        raise ValueError(f"unknown grid mode {mode!r}")
    a = beta - f
    a2 = a * a
    a3 = a2 * a
    ws = (-0.5 * a + a2 - 0.5 * a3, 1.0 - 2.5 * a2 + 1.5 * a3, 0.5 * a + 2.0 * a2 - 1.5 * a3, -0.5 * a2 + 0.5 * a3)
    out: dict[int, float] = {}
    for j, w in enumerate(ws):
        i = f - 1 + j
        i = i % n if periodic else min(max(i, 0), n - 1)
        out[i] = out.get(i, 0.0) + w
    return out


def grid_row(gamma: Sequence[float], sizes: Sequence[int], periodic: Sequence[bool], mode: str):
    """``(indices, weights)`` lists of the active experts (C order) for one gamma row."""
    idx = [0]
    wts = [1.0]
    for g, n, p in zip(gamma, sizes, periodic):
        if not math.isfinite(g):
            raise ValueError(f"gamma row 0 is not finite (NaN or Inf): {list(gamma)}")
        ax = axis_row(float(g), int(n), bool(p), mode)
        idx = [i * n + j for i in idx for j in ax]
        wts = [w * v for w in wts for v in ax.values()]
    return idx, wts
