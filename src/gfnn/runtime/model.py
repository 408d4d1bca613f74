"""Numpy inference of a saved model - no torch (thesis ch. 3; used by the engines'
reference runtime, the locomotion controller and the latency benchmarks).

    from gfnn.runtime import load_runtime
    rt = load_runtime("walk.json")                  # GFNN (cubic/linear/constant), MANN, MLP
    y = rt.predict(x)                               # x (D,) or (B, D) raw -> y raw, float32
    y = rt.predict(x, gamma)                        # gamma function "external"

Pipeline, the same as :class:`gfnn.nn.predictor.Predictor`: ``x_norm = (x - mean)/std``;
gamma from the gamma function (numpy twin); expert weights from :mod:`gfnn.grid`
(GFNN) or the softmax gating MLP (MANN, eq. 3.1); the blended layers of
:mod:`gfnn.runtime.kernel`; ``y = y_norm * std + mean``. Float32 throughout; with
``weights_dtype="float16"`` the expert weights are stored in half precision.

Non-finite input (NaN/Inf in x or in a passed gamma): by default ``predict`` raises
``ValueError`` naming the first bad row and its bad columns, before any work. With
``on_invalid="hold"`` a bad row is replaced by the last good input seen *at that row
position* (row i of the previous calls; a character index in a crowd), and the rows
replaced by the last call are listed in ``rt.last_replaced``; a bad row with no good
input yet still raises. The grid itself also rejects non-finite gamma (ValueError).
"""

from __future__ import annotations

import os

import numpy as np

from gfnn.grid import active_count, axis_weights, sparse_grid_weights
from gfnn.runtime.gamma import gamma_from_spec
from gfnn.runtime.guard import ON_INVALID, RowGuard
from gfnn.runtime.kernel import ExpertLayer, activate, mlp_forward
from gfnn.runtime.normalize import NormStats
from gfnn.runtime.rowgrid import cell_corners, grid_row, linear_cell_row, linear_cells



def _softmax(z: np.ndarray) -> np.ndarray:
    z = z - z.max(axis=1, keepdims=True)
    e = np.exp(z)
    return e / e.sum(axis=1, keepdims=True)


#: the most memory ``layout="auto"`` spends on the cells layout's duplicated weights
CELLS_AUTO_MAX_BYTES = 64 * 2 ** 20


class RuntimeModel:
    """A loaded model, numpy only. Build with :func:`load_runtime` or :meth:`from_predictor`."""

    def __init__(self, header: dict, arrays: dict[str, np.ndarray], weights_dtype: str | None = None,
                 on_invalid: str = "raise", layout: str = "auto"):
        if on_invalid not in ON_INVALID:  # checked first, before any array is touched
            raise ValueError(f"on_invalid must be one of {ON_INVALID}, got {on_invalid!r}")
        cfg = header["model"]
        self.header, self.config = header, cfg
        self.kind = cfg["type"]
        self.in_features, self.out_features = int(cfg["in_features"]), int(cfg["out_features"])
        self.activation = cfg.get("activation", "relu")
        self.on_invalid = on_invalid
        self.weights_dtype = weights_dtype or "float32"
        self.input_stats = NormStats(arrays["input_norm.mean"], arrays["input_norm.std"])
        self.output_stats = NormStats(arrays["output_norm.mean"], arrays["output_norm.std"])
        self.gamma_fn = gamma_from_spec(header.get("gamma")) if self.kind == "gfnn" else None
        if self.kind == "gfnn":
            self.grid_sizes = tuple(int(n) for n in cfg["grid_sizes"])
            self.periodic = tuple(bool(p) for p in cfg["periodic"])
            self.mode = cfg["mode"]
            self.num_experts = int(np.prod(self.grid_sizes))
            all_active = active_count(self.grid_sizes, self.mode) == self.num_experts
            self._all_active = all_active
        elif self.kind == "mann":
            self.num_experts = int(cfg["num_experts"])
            all_active = True
            self.gating_index = np.asarray(cfg["gating_features"], dtype=np.int64)
            n = len(cfg["gating_hidden"]) + 1
            self.gating = [ExpertLayer(arrays[f"model.gating.layers.{i}.weight"],
                                       arrays[f"model.gating.layers.{i}.bias"]) for i in range(n)]
        else:
            self.num_experts = 1
            all_active = True
        corners = None
        if layout == "auto":
            layout = "dense" if all_active else "sparse"
            corners = self._cells_fit(arrays, cfg)
            if corners is not None:
                layout = "cells"
        if layout == "cells":
            if self.kind != "gfnn" or self.mode != "linear":
                raise ValueError("layout 'cells' is for baked linear GFNN grids "
                                 f"(this is a {self.kind}{' ' + self.mode if self.kind == 'gfnn' else ''} model)")
            if self.weights_dtype != "float32":
                raise ValueError("layout 'cells' stores float32 weights only")
            if corners is None:
                corners = cell_corners(self.grid_sizes, self.periodic)
        self.layout = layout
        n = len(cfg["hidden"]) + 1
        self.layers = [ExpertLayer(arrays[f"model.layers.{i}.weight"], arrays[f"model.layers.{i}.bias"],
                                   layout, self.weights_dtype, corners) for i in range(n)]
        self._guard = RowGuard(on_invalid, overflow=True)

    def _cells_fit(self, arrays: dict, cfg: dict) -> np.ndarray | None:
        """``layout="auto"``: a baked linear float32 grid takes the cells layout when its
        duplicated weights stay within :data:`CELLS_AUTO_MAX_BYTES` (a 3x3 quadruped grid:
        34 MiB; 5x5 and larger keep the sparse layout's memory). Returns the grid's
        :func:`cell_corners` when it does (the layers use them), else None."""
        if self.kind != "gfnn" or self.mode != "linear" or self.weights_dtype != "float32" or self.num_experts < 2:
            return None
        if min(self.grid_sizes) < 2:
            return None
        corners = cell_corners(self.grid_sizes, self.periodic)
        n_cells, n_corners = corners.shape
        per_expert = sum(arrays[f"model.layers.{i}.weight"][0].size + arrays[f"model.layers.{i}.bias"][0].size
                         for i in range(len(cfg["hidden"]) + 1))
        return corners if n_cells * n_corners * per_expert * 4 <= CELLS_AUTO_MAX_BYTES else None

    @classmethod
    def from_predictor(cls, predictor, **kw) -> RuntimeModel:
        """Convenience for tests/benchmarks: build from a torch Predictor (imports torch)."""
        from gfnn.io.modelfile import build_header

        arrays = {n: t.detach().cpu().float().numpy() for n, t in predictor.state_dict().items()}
        return cls(build_header(predictor), arrays, **kw)

    # -- description ----------------------------------------------------------------
    @property
    def needs_gamma(self) -> bool:
        return self.gamma_fn is not None and self.gamma_fn.external

    @property
    def weight_bytes(self) -> int:
        return sum(L.nbytes for L in self.layers)

    # -- evaluation -----------------------------------------------------------------
    @property
    def last_replaced(self) -> np.ndarray:
        """Rows replaced by the last call (``on_invalid="hold"``)."""
        return self._guard.last_replaced

    def expert_weights(self, x_raw: np.ndarray, x_norm: np.ndarray, gamma=None):
        """``(idx, w)`` sparse (GFNN) or ``(None, w)`` dense (MANN) expert weights."""
        if self.kind == "gfnn":
            if self.gamma_fn.external:
                if gamma is None:
                    if self.num_experts == 1:
                        gamma = np.zeros((x_raw.shape[0], len(self.grid_sizes)), np.float32)
                    else:
                        raise ValueError("this model's gamma function is 'external': pass gamma")
            elif gamma is None:  # a given gamma overrides the model's gamma function
                gamma = self.gamma_fn.numpy(x_raw, x_norm)
            gamma = np.asarray(gamma, np.float32)
            if self.layout == "cells":  # (cell (B,), corner weights (B, 2^K))
                if gamma.shape[0] == 1 and gamma.ndim == 2 and gamma.shape[1] == len(self.grid_sizes):
                    c, ww = linear_cell_row(gamma[0].tolist(), self.grid_sizes, self.periodic)
                    return np.asarray([c], np.int64), np.asarray([ww], np.float32)
                return linear_cells(gamma, self.grid_sizes, self.periodic)
            if gamma.shape[0] == 1 and gamma.ndim == 2 and gamma.shape[1] == len(self.grid_sizes):
                ii, ww = grid_row(gamma[0].tolist(), self.grid_sizes, self.periodic, self.mode)
                if self.layout == "dense":
                    wd = np.zeros((1, self.num_experts), np.float32)
                    wd[0, ii] = ww  # indices are distinct
                    return None, wd
                return np.asarray([ii], np.int64), np.asarray([ww], np.float32)
            if self.layout == "dense" and self._all_active:
                return None, self._dense_grid_weights(gamma)
            idx, w = sparse_grid_weights(gamma, self.grid_sizes, self.periodic, self.mode)
            return idx, w.astype(np.float32, copy=False)
        if self.kind == "mann":
            g = x_norm[:, self.gating_index]
            return None, _softmax(mlp_forward(self.gating, g, self.activation))
        return None, None

    def _dense_grid_weights(self, gamma: np.ndarray) -> np.ndarray:
        """Dense (B, E) weights when every expert is active (N_k <= 4 cubic): the outer
        product of the per-dimension weights (eq. 3.6), cheaper than the sparse form."""
        if gamma.ndim != 2 or gamma.shape[1] != len(self.grid_sizes):
            raise ValueError(f"gamma must have shape (batch, {len(self.grid_sizes)}), got {gamma.shape}")
        ok = np.isfinite(gamma).all(axis=1)
        if not ok.all():
            r = int(np.flatnonzero(~ok)[0])
            raise ValueError(f"gamma row {r} is not finite (NaN or Inf): {gamma[r].tolist()}")
        B = gamma.shape[0]
        wd = np.ones((B, 1), np.float32)
        for k, (n, p) in enumerate(zip(self.grid_sizes, self.periodic)):
            start, wk = axis_weights(gamma[:, k], n, p, self.mode)
            if wk.shape[1] != n:
                raise AssertionError("dense grid weights need every control point active")
            if start.any():
                dk = np.zeros((B, n), np.float32)
                np.put_along_axis(dk, (start[:, None] + np.arange(n)) % n, wk, axis=1)
                wk = dk
            wd = (wd[:, :, None] * wk[:, None, :]).reshape(B, -1)
        return wd.astype(np.float32, copy=False)

    def predict_normalized(self, x_norm: np.ndarray, idx, w) -> np.ndarray:
        return mlp_forward(self.layers, x_norm, self.activation, idx, w)

    def predict(self, x, gamma=None) -> np.ndarray:
        """Raw input x (D,) or (B, D) (and gamma (K,) / (B, K) for "external") -> raw y
        (B = 0 gives an empty (0, O) result).

        A ``gamma`` given to a model whose gamma function is computed from ``x`` overrides
        that function (e.g. a controller that clamps the grid coordinates); an MLP or MANN
        ignores a given ``gamma`` (they have no grid)."""
        x = np.asarray(x, dtype=np.float32)
        single = x.ndim == 1
        if single:
            x = x[None]
        if x.ndim != 2 or x.shape[1] != self.in_features:
            raise ValueError(f"expected x of shape (batch, {self.in_features}), got {x.shape}")
        if gamma is not None:
            gamma = np.asarray(gamma, dtype=np.float32)
            if single and gamma.ndim == 1:
                gamma = gamma[None]
            if gamma.ndim != 2 or gamma.shape[0] != x.shape[0]:
                raise ValueError(f"gamma must have shape ({x.shape[0]}, K), got {gamma.shape}")
        self._guard.last_replaced = np.zeros(0, np.int64)   # this call's, even if it returns early or raises
        if x.shape[0] == 0:   # no character this frame: nothing to run (the kernels assume rows)
            return np.zeros((0, self.out_features), np.float32)
        with np.errstate(over="ignore", invalid="ignore"):
            x_norm = self.input_stats.apply(x)
        over = ~np.isfinite(x_norm) & np.isfinite(x)
        if over.any():   # finite but beyond float32 once normalised: as invalid as a NaN
            x = np.where(over, np.float32(np.nan), x)
        checked, gamma = self._guard.check(x, gamma)
        if checked is not x or over.any():   # rows were replaced: normalise what is run
            x_norm = self.input_stats.apply(checked)
        x = checked
        idx, w = self.expert_weights(x, x_norm, gamma)
        y = self.output_stats.invert(self.predict_normalized(x_norm, idx, w))
        return y[0] if single else y

    __call__ = predict

    def __repr__(self) -> str:
        extra = f" grid={self.grid_sizes} {self.mode}" if self.kind == "gfnn" else ""
        return (f"RuntimeModel({self.kind}{extra}, {self.in_features}->{self.out_features}, "
                f"experts={self.num_experts}, layout={self.layout}, weights={self.weights_dtype})")


def load_runtime(path: str | os.PathLike, weights_dtype: str | None = None, on_invalid: str = "raise",
                 verify: bool = True, layout: str = "auto", blas_threads: int | None = None) -> RuntimeModel:
    """Load a model file (:mod:`gfnn.io.modelfile`) for numpy inference.

    ``weights_dtype``: storage of the expert weights in memory, ``"float32"`` (default, also
    for files saved with float16 weights: fastest in numpy) or ``"float16"`` (half the
    memory; numpy has no float16 GEMM, so each expert block is converted on use - slower). ``layout``: "auto" (dense when every expert is always
    active; cells for a baked linear grid whose cells layout needs at most
    ``CELLS_AUTO_MAX_BYTES``; else sparse), "dense", "sparse" or, for baked linear grids, "cells" (each
    cell's corner experts stored side by side: one GEMV per layer per frame, duplicated
    memory; see :mod:`gfnn.runtime.kernel`).
    ``blas_threads``: if given, set numpy's OpenBLAS thread count (process-wide; 1 is
    best for per-frame work, see :mod:`gfnn.runtime.threads`).
    """
    from gfnn.io.modelfile import read_model_file

    header, arrays = read_model_file(path, verify=verify)
    rt = RuntimeModel(header, arrays, weights_dtype, on_invalid, layout)
    if blas_threads is not None:   # after the file loaded: a failed load changes nothing process-wide
        from gfnn.runtime.threads import set_blas_threads

        set_blas_threads(blas_threads)
    return rt


__all__ = ["RuntimeModel", "load_runtime", "activate", "CELLS_AUTO_MAX_BYTES"]
