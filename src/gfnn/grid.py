"""Expert-grid interpolation weights (thesis §2.6.2 and §3.2).

One function computes, for a batch of grid coordinates gamma, the weight every expert of a
K-dimensional grid receives:

* ``cubic``: Catmull-Rom spline weights, eq. 2.4, over four neighbouring control points per
  dimension; periodic dimensions wrap (eq. 2.5 / eq. 3.4 first case), non-periodic ones
  clamp the neighbour indices at the ends (eq. 3.4 second case). Control points sit at
  ``c(g) = g / N`` (periodic) or ``g / (N - 1)`` (clamped), eq. 3.3 (0-based here).
* ``linear``: piecewise-linear weights over the two neighbours per dimension, eq. 3.11.
* ``constant``: nearest control point, eq. 3.13.

The K-dimensional weight of expert ``(g_1, ..., g_K)`` is the product of its per-dimension
weights. That is exactly the recursion of eq. 3.6 (spline interpolation is linear in the
control values, so interpolating dimension by dimension in any order, footnote of §3.2.1,
gives the same tensor-product weights); the tests check it against a literal recursion.

Two forms:

* :func:`sparse_grid_weights` -> ``(indices, weights)`` of the at most
  ``prod(min(N_k, 4))`` (cubic), ``prod(min(N_k, 2))`` (linear) or 1 (constant) active
  experts. Per dimension, neighbour indices that coincide (periodic dimensions with N < 4,
  clamped ends) are merged by scatter-add, so indices in a row are always distinct.
* :func:`grid_weights` -> dense ``(B, prod(N))`` weights in C (row-major) expert order,
  the public contract of SPEC.md.

Both accept numpy arrays or torch tensors and return the same kind; torch results are
differentiable with respect to gamma (and the module imports torch only when handed a
tensor, so the numpy runtime stays torch-free). Gamma on non-periodic dimensions is clamped
to [0, 1]; on periodic ones it wraps. NaN/Inf raises ``ValueError`` naming the row.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

MODES = ("cubic", "linear", "constant")


# --------------------------------------------------------------------------------------
# helpers: a tiny backend shim so one implementation serves numpy and torch
# --------------------------------------------------------------------------------------
def _is_torch(a: Any) -> bool:
    return type(a).__module__.startswith("torch")


class _Numpy:
    name = "numpy"

    @staticmethod
    def floor(a):
        return np.floor(a)

    @staticmethod
    def clip(a, lo, hi):
        return np.clip(a, lo, hi)

    @staticmethod
    def stack(xs, axis):
        return np.stack(xs, axis=axis)

    @staticmethod
    def to_int(a):
        return a.astype(np.int64)

    @staticmethod
    def zeros(shape, like):
        return np.zeros(shape, dtype=like.dtype)

    @staticmethod
    def ones(shape, like):
        return np.ones(shape, dtype=like.dtype)

    @staticmethod
    def int_zeros(shape, like):
        return np.zeros(shape, dtype=np.int64)

    @staticmethod
    def arange(n, like):
        return np.arange(n, dtype=np.int64)

    @staticmethod
    def merge(idx, vals, m):
        # sum_j vals[:, j] * onehot(idx[:, j], m): a scatter-add written as a one-hot
        # contraction (no scatter op: vectorised, deterministic, ONNX-exportable)
        hit = idx[:, :, None] == np.arange(m)[None, None, :]
        return np.einsum("bj,bjm->bm", vals, hit.astype(vals.dtype))

    @staticmethod
    def isfinite_rows(a):
        return np.isfinite(a).all(axis=1)


class _Torch:
    name = "torch"

    def __init__(self):
        import torch

        self.t = torch

    def floor(self, a):
        return self.t.floor(a)

    def clip(self, a, lo, hi):
        return self.t.clamp(a, lo, hi)

    def stack(self, xs, axis):
        return self.t.stack(xs, dim=axis)

    def to_int(self, a):
        return a.to(self.t.int64)

    def zeros(self, shape, like):
        return self.t.zeros(shape, dtype=like.dtype, device=like.device)

    def ones(self, shape, like):
        return self.t.ones(shape, dtype=like.dtype, device=like.device)

    def int_zeros(self, shape, like):
        return self.t.zeros(shape, dtype=self.t.int64, device=like.device)

    def arange(self, n, like):
        return self.t.arange(n, dtype=self.t.int64, device=like.device)

    def merge(self, idx, vals, m):
        hit = idx[:, :, None] == self.t.arange(m, device=idx.device)[None, None, :]
        return self.t.einsum("bj,bjm->bm", vals, hit.to(vals.dtype))

    def isfinite_rows(self, a):
        return self.t.isfinite(a).all(dim=1)


_NP = _Numpy()
_TORCH: _Torch | None = None


def _backend(a):
    global _TORCH
    if _is_torch(a):
        if _TORCH is None:
            _TORCH = _Torch()
        return _TORCH
    return _NP


# --------------------------------------------------------------------------------------
# argument validation
# --------------------------------------------------------------------------------------
def normalize_grid_spec(
    sizes: Sequence[int] | int, periodic: Sequence[bool] | bool
) -> tuple[tuple[int, ...], tuple[bool, ...]]:
    """Validate grid sizes and periodicity flags; broadcast a single bool to every dim."""
    if isinstance(sizes, (int, np.integer)):
        sizes = (sizes,)
    if isinstance(sizes, (str, bytes)) or not hasattr(sizes, "__iter__"):
        raise ValueError(f"grid sizes must be a sequence of whole numbers, got {sizes!r}")
    sizes = tuple(sizes)
    for k, n in enumerate(sizes):   # 2.5 is no grid size (int() would truncate it); True is no count
        if isinstance(n, (bool, np.bool_)) or not isinstance(n, (int, np.integer)):
            raise ValueError(f"grid size of dimension {k} must be a whole number, got {n!r}")
    sizes = tuple(int(n) for n in sizes)
    if len(sizes) == 0:
        raise ValueError("grid sizes must name at least one dimension")
    for k, n in enumerate(sizes):
        if n < 1:
            raise ValueError(f"grid size of dimension {k} must be >= 1, got {n}")
    if isinstance(periodic, (bool, np.bool_)):
        periodic = (bool(periodic),) * len(sizes)
    if isinstance(periodic, (str, bytes)) or not hasattr(periodic, "__iter__"):
        raise ValueError(f"periodic must be a bool or one bool per dimension, got {periodic!r}")
    periodic = tuple(periodic)
    for k, p in enumerate(periodic):
        if not (isinstance(p, (bool, np.bool_)) or (isinstance(p, (int, np.integer)) and p in (0, 1))):
            raise ValueError(f"periodic flag of dimension {k} must be True or False, got {p!r}")
    periodic = tuple(bool(p) for p in periodic)
    if len(periodic) != len(sizes):
        raise ValueError(
            f"periodic has {len(periodic)} flags but the grid has {len(sizes)} dimensions"
        )
    return sizes, periodic


def _check_gamma(gamma, K: int, xp):
    if not hasattr(gamma, "shape"):
        gamma = np.asarray(gamma, dtype=np.float64)
    if gamma.ndim != 2 or gamma.shape[1] != K:
        raise ValueError(
            f"gamma must have shape (batch, {K}) for a {K}-dimensional grid, "
            f"got shape {tuple(gamma.shape)}"
        )
    if xp is _NP:
        if not np.issubdtype(gamma.dtype, np.floating):
            gamma = gamma.astype(np.float64)
    else:
        if not gamma.is_floating_point():
            gamma = gamma.to(xp.t.get_default_dtype())
    ok = xp.isfinite_rows(gamma)
    if not bool(ok.all()):
        bad = int((~ok).nonzero()[0][0]) if xp is _NP else int((~ok).nonzero()[0, 0])
        raise ValueError(f"gamma row {bad} is not finite (NaN or Inf): {gamma[bad].tolist()}")
    return gamma


# --------------------------------------------------------------------------------------
# per-dimension weights
# --------------------------------------------------------------------------------------
def catmull_rom(alpha, xp=None):
    """Catmull-Rom weights of the four control points t1..t4 at ``alpha`` in [0, 1] (eq. 2.4).

    Returns shape ``alpha.shape + (4,)``; the weights sum to 1 and equal (0, 1, 0, 0) at
    alpha = 0 and (0, 0, 1, 0) at alpha = 1.
    """
    xp = xp or _backend(alpha)
    a = alpha
    a2 = a * a
    a3 = a2 * a
    return xp.stack(
        [
            -0.5 * a + a2 - 0.5 * a3,
            1.0 - 2.5 * a2 + 1.5 * a3,
            0.5 * a + 2.0 * a2 - 1.5 * a3,
            -0.5 * a2 + 0.5 * a3,
        ],
        -1,
    )


def axis_weights(g, n: int, periodic: bool, mode: str, xp=None):
    """Active control points of one grid dimension.

    ``g``: (B,) coordinates. Returns ``(start, w)``: ``w`` has shape (B, m) with
    ``m = min(n, 4)`` (cubic), ``min(n, 2)`` (linear) or 1 (constant), and slot ``j`` belongs
    to control point ``(start + j) mod n``. Slots are distinct points; coinciding
    neighbours have been merged by scatter-add.
    """
    xp = xp or _backend(g)
    B = g.shape[0]
    if n == 1:
        return xp.int_zeros((B,), g), xp.ones((B, 1), g)
    if periodic:
        g = g - xp.floor(g)  # wrap to [0, 1)
        beta = g * n
    else:
        g = xp.clip(g, 0.0, 1.0)
        beta = g * (n - 1)

    if mode == "constant":
        idx = xp.to_int(xp.floor(beta + 0.5))
        idx = idx % n if periodic else xp.clip(idx, 0, n - 1)
        return idx, xp.ones((B, 1), g)

    f = xp.floor(beta)
    if mode == "linear":
        if not periodic:
            f = xp.clip(f, 0.0, float(n - 2))  # gamma = 1 -> last segment, alpha = 1
        a = beta - f
        fi = xp.to_int(f)
        w = xp.stack([1.0 - a, a], -1)
        if periodic:
            return fi % n, w  # n >= 2: the two points are distinct
        return fi, w

    if mode != "cubic":
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    a = beta - f
    fi = xp.to_int(f)
    w4 = catmull_rom(a, xp)  # (B, 4) for points f-1, f, f+1, f+2
    offs = xp.arange(4, like=g) - 1  # (4,)
    raw = fi[:, None] + offs[None, :]
    if periodic:
        if n >= 4:
            return (fi - 1) % n, w4
        pos = raw % n
        return xp.int_zeros((B,), g), xp.merge(pos, w4, n)
    raw = xp.clip(raw, 0, n - 1)
    if n <= 4:
        return xp.int_zeros((B,), g), xp.merge(raw, w4, n)
    start = xp.clip(fi - 1, 0, n - 4)
    return start, xp.merge(raw - start[:, None], w4, 4)


def active_count(sizes: Sequence[int], mode: str = "cubic") -> int:
    """Number of experts with (possibly) non-zero weight per sample: prod(min(N_k, m))."""
    m = {"cubic": 4, "linear": 2, "constant": 1}[mode]
    out = 1
    for n in sizes:
        out *= min(int(n), m)
    return out


# --------------------------------------------------------------------------------------
# K-dimensional weights
# --------------------------------------------------------------------------------------
def sparse_grid_weights(gamma, sizes, periodic, mode: str = "cubic"):
    """Indices and weights of the active experts, shape (B, A) each (A = :func:`active_count`).

    Indices are flat C-order expert indices, distinct within a row; weights sum to 1.
    """
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    sizes, periodic = normalize_grid_spec(sizes, periodic)
    xp = _backend(gamma)
    gamma = _check_gamma(gamma, len(sizes), xp)
    B = gamma.shape[0]
    idx = xp.int_zeros((B, 1), gamma)
    w = xp.ones((B, 1), gamma)
    for k, (n, p) in enumerate(zip(sizes, periodic)):
        start, wk = axis_weights(gamma[:, k], n, p, mode, xp)
        m = wk.shape[1]
        ik = start[:, None] + xp.arange(m, like=gamma)[None, :]
        if p:
            ik = ik % n
        A = idx.shape[1] * ik.shape[1]   # explicit: reshape(0, -1) is ambiguous for an empty batch
        idx = (idx[:, :, None] * n + ik[:, None, :]).reshape(B, A)
        w = (w[:, :, None] * wk[:, None, :]).reshape(B, A)
    return idx, w


def grid_weights(gamma, sizes, periodic, mode: str = "cubic"):
    """Dense per-expert weights, shape (B, prod(sizes)), experts in C (row-major) order.

    Public contract (SPEC.md): ``gamma`` (B, K) numpy array or torch tensor; the result is
    of the same kind. Non-periodic gamma is clamped to [0, 1]; periodic gamma wraps; NaN or
    Inf raises ``ValueError`` naming the row.
    """
    sizes, periodic = normalize_grid_spec(sizes, periodic)
    xp = _backend(gamma)
    idx, w = sparse_grid_weights(gamma, sizes, periodic, mode)
    return xp.merge(idx, w, int(np.prod(sizes)))


def knots(sizes, periodic):
    """Coordinates c(g) of every control point, shape (prod(sizes), K), C order (eq. 3.3/3.9)."""
    sizes, periodic = normalize_grid_spec(sizes, periodic)
    axes = []
    for n, p in zip(sizes, periodic):
        if p:
            axes.append(np.arange(n) / n)
        else:
            axes.append(np.arange(n) / max(n - 1, 1))
    mesh = np.meshgrid(*axes, indexing="ij")
    return np.stack([m.reshape(-1) for m in mesh], axis=1)
