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


# ---------------------------------------------------------------------------------------
# linear grids by cell (the "cells" runtime layout)
# ---------------------------------------------------------------------------------------
def cell_sizes(sizes: Sequence[int], periodic: Sequence[bool]) -> list[int]:
    """Cells per dimension of a linear grid: n - 1 clamped, n periodic (every n >= 2)."""
    bad = [n for n in sizes if int(n) < 2]
    if bad:
        raise ValueError(f"the cell layout needs every grid dimension >= 2 control points, got {list(sizes)}")
    return [int(n) if p else int(n) - 1 for n, p in zip(sizes, periodic)]


def cell_corners(sizes: Sequence[int], periodic: Sequence[bool]):
    """(C, 2^K) int64: the experts at the corners of every cell, corners in C order of the
    offsets (0 = lower, 1 = upper control point of each dimension), cells in C order."""
    import itertools

    import numpy as np

    m = cell_sizes(sizes, periodic)
    cells = np.stack(np.meshgrid(*[np.arange(k) for k in m], indexing="ij"), -1).reshape(-1, len(m))
    offs = np.array(list(itertools.product((0, 1), repeat=len(m))), dtype=np.int64)  # (A, K)
    pts = cells[:, None, :] + offs[None]                                              # (C, A, K)
    n = np.asarray(sizes, dtype=np.int64)
    pts = np.where(np.asarray(periodic, dtype=bool), pts % n, pts)
    return np.ravel_multi_index(tuple(np.moveaxis(pts, -1, 0)), tuple(int(v) for v in n)).astype(np.int64)


def linear_cells(gamma, sizes: Sequence[int], periodic: Sequence[bool]):
    """Batched eq. 3.11 by cell: ``(cells (B,) int64, weights (B, 2^K) float32)`` with the
    weights in the corner order of :func:`cell_corners`. The same weights as
    ``sparse_grid_weights(..., mode="linear")`` (clamp on non-periodic, wrap on periodic
    dimensions), grouped by the cell that holds the row."""
    import numpy as np

    g = np.asarray(gamma, dtype=np.float64)
    if g.ndim != 2 or g.shape[1] != len(sizes):
        raise ValueError(f"gamma must have shape (batch, {len(sizes)}), got {g.shape}")
    ok = np.isfinite(g).all(axis=1)
    if not ok.all():
        r = int(np.flatnonzero(~ok)[0])
        raise ValueError(f"gamma row {r} is not finite (NaN or Inf): {g[r].tolist()}")
    m = cell_sizes(sizes, periodic)
    B = g.shape[0]
    cell = np.zeros(B, dtype=np.int64)
    w = np.ones((B, 1))
    for k, (n, p) in enumerate(zip(sizes, periodic)):
        if p:
            gk = g[:, k] - np.floor(g[:, k])
            beta = gk * n
            f = np.floor(beta)
            a = beta - f
            f = f.astype(np.int64) % n
        else:
            beta = np.clip(g[:, k], 0.0, 1.0) * (n - 1)
            f = np.clip(np.floor(beta), 0, n - 2)
            a = beta - f
            f = f.astype(np.int64)
        cell = cell * m[k] + f
        w = (w[:, :, None] * np.stack([1.0 - a, a], 1)[:, None, :]).reshape(B, -1)
    return cell, w.astype(np.float32)


def linear_cell_row(gamma: Sequence[float], sizes: Sequence[int], periodic: Sequence[bool]):
    """One row of :func:`linear_cells` in plain Python floats: ``(cell, weights list)``."""
    cell = 0
    wts = [1.0]
    for g, n, p in zip(gamma, sizes, periodic):
        if not math.isfinite(g):
            raise ValueError(f"gamma row 0 is not finite (NaN or Inf): {list(gamma)}")
        n = int(n)
        if p:
            beta = (g - math.floor(g)) * n
            f = math.floor(beta)
            a = beta - f
            cell = cell * n + f % n
        else:
            beta = min(max(g, 0.0), 1.0) * (n - 1)
            f = min(max(math.floor(beta), 0), n - 2)
            a = beta - f
            cell = cell * (n - 1) + f
        wts = [w * v for w in wts for v in (1.0 - a, a)]
    return cell, wts
