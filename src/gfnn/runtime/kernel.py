"""The numpy expert-blending kernel: one layer ``y = sum_g w_g (h W_g + b_g)`` (thesis
eq. 3.7; eq. 2.6 for PFNN, eq. 3.2 for MANN). Every runtime path (GFNN cubic, baked
linear/constant, MANN, MLP) and the latency benchmarks call exactly these functions.

Layer storage (:class:`ExpertLayer`) is chosen once, at load time, for the access pattern:

* ``dense`` - every expert is active on every row (cubic grids with N_k <= 4, MANN): the
  weights are kept as one matrix ``Wcat`` (I, E*O), ``Wcat[i, e*O + o] = W[e, i, o]``, so a
  layer is ONE matrix product ``h @ Wcat`` (one BLAS call over contiguous memory, for batch
  1 a single GEMV reading every weight once) followed by the weighted sum over experts.
* ``sparse`` - few of the experts are active (baked grids, large cubic grids): the
  weights stay expert-major (E, I, O) so each expert is one contiguous block; for batch 1
  the kernel loops over the <= 2^K (linear) / 4^K (cubic) / 1 (constant) active experts
  with non-zero weight, accumulating ``w * (h @ W[e])``; for batches rows are grouped by
  active expert (the crowd case: many characters, few distinct experts), one product per
  distinct expert over just its rows, no weight gathers.

* ``cells`` - baked *linear* grids only, opt-in: every cell of the grid stores its 2^K
  corner experts side by side, ``Wcell[c]`` (I, 2^K*O), so a frame is ONE GEMV over one
  contiguous block (the same bytes as the sparse loop, streamed like MANN's single GEMV)
  at the price of duplicated weights: (n-1)^2 * 4 / n^2 times the memory for a clamped n x n
  grid (1.8x at 3x3, 2.6x at 5x5, 3.3x at 11x11).

Biases enter as ``w @ b`` (B, E) x (E, O) in all cases. Skipping experts of weight exactly
0 is exact. ``float16`` storage keeps W in half precision (half the memory and bytes
read); products are computed in float32 one expert block at a time (numpy has no float16
GEMM), so it saves memory, not time - see docs/model_files.md for measured error/speed.
"""

from __future__ import annotations

import numpy as np

ACTIVATIONS = ("relu", "elu", "tanh", "identity")
LAYOUTS = ("dense", "sparse", "cells")


def activate(h: np.ndarray, name: str) -> np.ndarray:
    """Hidden activation, in place where possible (float32)."""
    if name == "relu":
        return np.maximum(h, 0.0, out=h)
    if name == "elu":
        return np.where(h > 0, h, np.expm1(np.minimum(h, 0.0)))
    if name == "tanh":
        return np.tanh(h, out=h)
    if name == "identity":
        return h
    raise ValueError(f"activation must be one of {ACTIVATIONS}, got {name!r}")


class ExpertLayer:
    """One expert-blended linear layer: W (E, I, O), b (E, O), stored for ``layout``."""

    def __init__(self, W: np.ndarray, b: np.ndarray, layout: str = "sparse", dtype: str = "float32",
                 corners: np.ndarray | None = None):
        if W.ndim != 3 or b.shape != (W.shape[0], W.shape[2]):
            raise ValueError(f"expert layer needs W (E, I, O) and b (E, O), got {W.shape} and {b.shape}")
        if layout not in LAYOUTS:
            raise ValueError(f"layout must be one of {LAYOUTS}, got {layout!r}")
        if layout == "cells" and (corners is None or dtype != "float32"):
            raise ValueError("the 'cells' layout needs the cell corner table and float32 weights")
        if dtype not in ("float32", "float16"):
            raise ValueError(f"dtype must be 'float32' or 'float16', got {dtype!r}")
        if dtype == "float16" and np.asarray(W).dtype != np.float16:
            big = float(np.abs(W).max()) if W.size else 0.0
            if not big <= float(np.finfo(np.float16).max):   # the cast would make it inf: NaN outputs
                raise ValueError(f"a weight of magnitude {big:g} does not fit float16 storage (max 65504): "
                                 "load with weights_dtype='float32'")
        self.E, self.I, self.O = (int(s) for s in W.shape)
        self.layout = layout if self.E > 1 else "single"
        self.dtype = np.dtype(dtype)
        self.b = np.ascontiguousarray(b, dtype=np.float32)
        self.Wcell = None
        if self.layout == "dense":
            self.Wcat = np.ascontiguousarray(W.transpose(1, 0, 2).reshape(self.I, self.E * self.O), dtype=self.dtype)
            self.W = None
        elif self.layout == "cells":  # per cell its corner experts side by side: (C, I, A*O)
            corners = np.asarray(corners, dtype=np.int64)
            C, A = corners.shape
            self.A = A
            Wf = np.asarray(W, dtype=np.float32)
            self.Wcell = np.ascontiguousarray(Wf[corners].transpose(0, 2, 1, 3).reshape(C, self.I, A * self.O))
            self.bcell = np.ascontiguousarray(self.b[corners])  # (C, A, O)
            self.W = self.Wcat = None
        else:
            self.W = np.ascontiguousarray(W, dtype=self.dtype)
            self.Wcat = None

    @property
    def nbytes(self) -> int:
        if self.Wcell is not None:
            return int(self.Wcell.nbytes + self.bcell.nbytes)
        w = self.W if self.W is not None else self.Wcat
        return int(w.nbytes + self.b.nbytes)

    def expert(self, e: int) -> np.ndarray:
        """W[e] (I, O) as float32 (a view when stored in float32)."""
        if self.W is not None:
            w = self.W[e]
        else:
            w = self.Wcat[:, e * self.O : (e + 1) * self.O]
        return w if w.dtype == np.float32 else w.astype(np.float32)

    # -- evaluation -----------------------------------------------------------------
    def single(self, h: np.ndarray) -> np.ndarray:
        """E == 1: a plain linear layer."""
        return h @ self.expert(0) + self.b[0]

    def dense(self, h: np.ndarray, wd: np.ndarray) -> np.ndarray:
        """All experts, dense weights wd (B, E)."""
        B = h.shape[0]
        if self.dtype == np.float32:
            if B == 1:  # one GEMV over (I, E*O), then an (E,) x (E, O) product
                y = (h[0] @ self.Wcat).reshape(self.E, self.O)
                out = wd[0] @ y
                out += wd[0] @ self.b
                return out[None]
            y = (h @ self.Wcat).reshape(B, self.E, self.O)
        else:  # float16 storage: one expert block at a time, converted to float32
            y = np.empty((B, self.E, self.O), np.float32)
            for e in range(self.E):
                np.matmul(h, self.expert(e), out=y[:, e])
        out = np.einsum("be,beo->bo", wd, y)
        out += wd @ self.b
        return out

    def sparse(self, h: np.ndarray, idx: np.ndarray, w: np.ndarray) -> np.ndarray:
        """Active experts idx, w (B, A) (distinct indices per row)."""
        B = h.shape[0]
        if B == 1:  # loop over the active experts with non-zero weight: one GEMV each
            h1 = h[0]
            out = np.zeros(self.O, np.float32)
            nz = w[0] != 0
            ie, we = idx[0][nz], w[0][nz]
            if self.W.dtype == np.float32:
                W = self.W
                for e, c in zip(ie.tolist(), we.tolist()):
                    y = h1 @ W[e]
                    y *= c
                    out += y
            else:
                for e, c in zip(ie.tolist(), we.tolist()):
                    out += np.float32(c) * (h1 @ self.expert(e))
            out += we @ self.b[ie]
            return out[None]
        out = np.zeros((B, self.O), np.float32)
        fe = idx.reshape(-1)
        fw = w.reshape(-1)
        keep = fw != 0
        rows = np.repeat(np.arange(B), idx.shape[1])[keep]
        fe, fw = fe[keep], fw[keep]
        order = np.argsort(fe, kind="stable")
        fe, fw, rows = fe[order], fw[order], rows[order]
        experts, starts = np.unique(fe, return_index=True)
        stops = np.append(starts[1:], fe.shape[0])
        for e, s0, s1 in zip(experts.tolist(), starts.tolist(), stops.tolist()):
            r = rows[s0:s1]
            if s1 - s0 == B:  # every row uses this expert (rows sorted): no row gather
                out += fw[s0:s1, None] * (h @ self.expert(e) + self.b[e])
            else:
                out[r] += fw[s0:s1, None] * (h[r] @ self.expert(e) + self.b[e])
        return out

    def cells(self, h: np.ndarray, cell: np.ndarray, w: np.ndarray) -> np.ndarray:
        """Linear grids by cell: ``cell`` (B,), corner weights ``w`` (B, A). One GEMV over the
        cell's (I, A*O) block per frame; batches grouped by cell."""
        B, A, O = h.shape[0], self.A, self.O
        if B == 1:
            c = int(cell[0])
            y = (h[0] @ self.Wcell[c]).reshape(A, O)
            out = w[0] @ y
            out += w[0] @ self.bcell[c]
            return out[None]
        out = np.empty((B, O), np.float32)
        order = np.argsort(cell, kind="stable")
        cs, starts = np.unique(cell[order], return_index=True)
        stops = np.append(starts[1:], B)
        for c, s0, s1 in zip(cs.tolist(), starts.tolist(), stops.tolist()):
            r = order[s0:s1]
            y = (h[r] @ self.Wcell[c]).reshape(-1, A, O)
            out[r] = np.einsum("na,nao->no", w[r], y) + w[r] @ self.bcell[c]
        return out

    def __call__(self, h: np.ndarray, idx: np.ndarray | None, w: np.ndarray | None) -> np.ndarray:
        """Blend with sparse (idx, w) or dense (idx None, w (B, E)) weights; for the "cells"
        layout ``idx`` is the cell of each row (B,) and ``w`` its corner weights (B, A)."""
        if self.layout == "single":
            return self.single(h)
        if self.layout == "cells":
            return self.cells(h, idx, w)
        if self.layout == "dense":
            if idx is not None:
                w = dense_weights(idx, w, self.E)
            return self.dense(h, w)
        if idx is None:  # dense weights on sparse storage: use every expert with w != 0
            B = w.shape[0]
            idx = np.broadcast_to(np.arange(self.E), (B, self.E))
        return self.sparse(h, idx, w)


def dense_weights(idx: np.ndarray, w: np.ndarray, E: int) -> np.ndarray:
    """Scatter (B, A) sparse weights (distinct indices per row) to dense (B, E)."""
    B = idx.shape[0]
    wd = np.zeros((B, E), np.float32)
    np.put_along_axis(wd, idx, w.astype(np.float32, copy=False), axis=1)
    return wd


def mlp_forward(layers: list[ExpertLayer], h: np.ndarray, activation: str, idx=None, w=None) -> np.ndarray:
    """The base network (eq. 2.1) over blended layers; output layer linear."""
    last = len(layers) - 1
    for i, L in enumerate(layers):
        h = L(h, idx, w)
        if i < last:
            h = activate(h, activation)
    return h
