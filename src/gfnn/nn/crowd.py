"""Crowd runtime: many characters per call, torch CPU, bfloat16 expert weights (thesis eq.
3.7 evaluated exactly, in reduced precision; issue 2's crowd target).

The numpy runtime (:mod:`gfnn.runtime`) is the per-character inference path: float32,
memory-bound GEMVs. A crowd is a different regime: ``N`` characters' inputs form one matrix,
so every layer is one large matrix product ``H (N, I) @ Wcat (I, E*O)`` over all experts
(``Wcat[i, e*O + o] = W[e, i, o]``, the dense layout of :class:`gfnn.runtime.kernel.ExpertLayer`)
followed by the per-character blend ``y_n = sum_e w_ne (H W_e)_n + w_n b`` as a batched
(1, E) x (E, O) product per character, in the product's precision. Inputs and each
expert's outputs are zero-padded to multiples of 32 (AMX tile sizes; exact). (Folding the weights into
the product's input instead, ``[w_n1 h_n, ..., w_nE h_n] @ W.reshape(E*I, O)``, does the same
multiply-adds and writes (N, O) instead of (N, E*O), but oneDNN runs the long-reduction
product ~1.8x slower here - 5.4 vs 2.9 ms at 1 000 characters, 512 -> 9 x 512 - and
measured end to end it was no faster even on the widening 210 -> 512 layer.) The product is
compute bound, and on CPUs with AMX or AVX512-BF16 (Sapphire Rapids and later; oneDNN picks
the kernel) torch runs it in bfloat16 about 6x faster than float32 (measured here: 1 240 vs
190 GFLOP/s at 1 000 x 512 x 4 608 on 2 cores; benchmarks/results/core.json, "crowd").

Precision: weights, layer inputs and the blend weights are rounded to bfloat16 (8
significant bits; the rounded blend weights need not sum to exactly 1). Each product
accumulates in float32 inside the kernel but returns bfloat16, so every expert's output
is rounded, and so is the blend's result, once per layer, before the float32 bias is added.
Normalisation, gamma and the MANN gating network run in float32. The one-step output error
against the float32 model is measured, not bounded: NRMSE ~3e-3 of the outputs' spread
(~7e-4 of the output normalisation std) on the random-weight quadruped-size benchmark
models, and on the trained locomotion models in docs/results/locomotion.md - fine for drawing
a crowd, not a replacement for the float32 runtime in a closed control loop unless measured
there. ``dtype="float32"`` gives the same code path at full precision (equal to the
torch model within 1e-5, tested).

Every expert is evaluated for every character (cubic grids with N_k <= 4, MANN, MLP: no
work is wasted). Baked grids with many experts would waste most of the product; they are
rejected above ``max_experts`` (use the numpy runtime's grouped sparse path for them).
"""

from __future__ import annotations

import os

import numpy as np
import torch

from gfnn.runtime.guard import RowGuard

DTYPES = {"bfloat16": torch.bfloat16, "float32": torch.float32}
PAD = 32  # matrix sizes padded to a multiple of this (AMX tiles: K 210 -> 224 took 1.83 -> 1.34 ms)


def _pad(n: int) -> int:
    return -(-n // PAD) * PAD


class CrowdRuntime:
    """Batched inference of a :class:`gfnn.nn.predictor.Predictor` for crowds.

    ``predict(x (N, D) or (D,), gamma=None) -> y (N, O) or (O,)`` numpy float32, raw units,
    like :meth:`gfnn.runtime.RuntimeModel.predict`; ``on_invalid`` as there
    (:mod:`gfnn.runtime.guard`). ``threads`` sets torch's intra-op threads (process-wide).
    Calls with more than ``block`` characters run in blocks of that many rows (measured on
    the dev VM: 1 000 rows per call ~1.6x faster per character than 2 000).
    """

    def __init__(self, predictor, dtype: str = "bfloat16", threads: int | None = None,
                 on_invalid: str = "raise", max_experts: int = 16,
                 block: int = 1024):
        if dtype not in DTYPES:
            raise ValueError(f"dtype must be one of {sorted(DTYPES)}, got {dtype!r}")
        if not hasattr(predictor, "kind") or not hasattr(predictor, "model"):
            raise TypeError(f"CrowdRuntime needs a Predictor (the model with its normalisation and gamma: "
                            f"gfnn.io.load_model(path), or CrowdRuntime.load(path)), got {type(predictor).__name__}")
        self.predictor = predictor.eval()
        self.kind = predictor.kind
        self.dtype = DTYPES[dtype]
        self._guard = RowGuard(on_invalid)
        if block < 1:
            raise ValueError(f"block must be >= 1, got {block}")
        self.block = int(block)
        if threads is not None:
            torch.set_num_threads(int(threads))
        model = predictor.model
        E = predictor.num_experts
        if self.kind == "gfnn" and model.active_experts < E and E > max_experts:
            raise ValueError(f"the crowd runtime evaluates every expert; this grid has {E} experts of which only "
                             f"{model.active_experts} are active per character (max_experts={max_experts}): use "
                             "gfnn.runtime (numpy, grouped sparse experts) for grids with more experts than "
                             "are active, baked or not, or raise max_experts")
        self.layers = []
        with torch.no_grad():
            for L in model.layers:
                W = L.weight.detach().float()  # (E, I, O)
                e, i, o = W.shape
                ip, op = _pad(i), _pad(o)  # zero rows/columns up to the kernel's block size
                Wp = torch.zeros(ip, e, op)
                Wp[:i, :, :o] = W.permute(1, 0, 2)
                Wcat = Wp.reshape(ip, e * op).to(self.dtype)
                self.layers.append((Wcat, L.bias.detach().float().contiguous(), e, i, o))
        self._act = model._act

    @classmethod
    def load(cls, path: str | os.PathLike, **kw) -> CrowdRuntime:
        from gfnn.io.modelfile import load_model

        return cls(load_model(path), **kw)

    @property
    def header(self) -> dict:
        """The model file's metadata, as :class:`gfnn.runtime.RuntimeModel` exposes it (so a
        :class:`gfnn.locomotion.controller.Controller` can drive this runtime; it has no numpy
        ``gamma_fn``, so such a controller cannot clamp gamma and its frames carry no gamma)."""
        return {"model": self.predictor.model.config(), "meta": dict(self.predictor.meta)}

    @property
    def last_replaced(self) -> np.ndarray:
        return self._guard.last_replaced

    @property
    def weight_bytes(self) -> int:
        return sum(W.numel() * W.element_size() + b.numel() * 4 for W, b, *_ in self.layers)

    def _weights(self, x_norm: torch.Tensor, gamma) -> torch.Tensor | None:
        """Dense (N, E) expert weights in float32 (None for an MLP)."""
        m = self.predictor.model
        if self.kind == "gfnn":
            if m.num_experts == 1:
                return None
            return m.mixture(gamma).dense().float()
        if self.kind == "mann":
            return m.mixture(x_norm).weights.float()
        return None

    @torch.no_grad()
    def predict(self, x, gamma=None) -> np.ndarray:
        p = self.predictor
        x = np.asarray(x, dtype=np.float32)
        if x.ndim == 1:  # one character (what a per-frame controller passes); gamma (K,) or (1, K)
            g = None if gamma is None else np.asarray(gamma, np.float32)
            return self.predict(x[None], None if g is None else (g[None] if g.ndim == 1 else g))[0]
        if x.ndim != 2 or x.shape[1] != p.in_features:
            raise ValueError(f"expected x of shape (characters, {p.in_features}), got {x.shape}")
        if gamma is not None:
            gamma = np.asarray(gamma, dtype=np.float32)
            if gamma.ndim != 2 or gamma.shape[0] != x.shape[0]:
                raise ValueError(f"gamma must have shape ({x.shape[0]}, K), got {gamma.shape}")
        if x.shape[0] == 0:   # no character this frame
            return np.zeros((0, p.out_features), np.float32)
        x, gamma = self._guard.check(x, gamma)
        if x.shape[0] > self.block:  # blocks keep each product's output in cache
            return np.concatenate([self._forward(x[i : i + self.block],
                                                 None if gamma is None else gamma[i : i + self.block])
                                   for i in range(0, x.shape[0], self.block)])
        return self._forward(x, gamma)

    def _forward(self, x: np.ndarray, gamma) -> np.ndarray:
        p = self.predictor
        xt = torch.from_numpy(np.ascontiguousarray(x))
        x_norm, g = p.inputs(xt, None if gamma is None else torch.from_numpy(gamma))
        w = self._weights(x_norm, g)
        h = x_norm
        last = len(self.layers) - 1
        wl = None if w is None else w.to(self.dtype)[:, None, :]  # (N, 1, E)
        for k, (Wcat, b, E, I, O) in enumerate(self.layers):
            hl = h.to(self.dtype)
            if hl.shape[1] != Wcat.shape[0]:  # zero-pad the reduction to the padded weights
                hl = torch.nn.functional.pad(hl, (0, Wcat.shape[0] - hl.shape[1]))
            y = hl @ Wcat  # (N, E*O'): every expert in one product
            if E == 1:
                h = y[:, :O].float() + b[0]
            else:  # per-character (1, E) x (E, O') blend (float32 accumulation, bfloat16 result)
                h = torch.bmm(wl, y.view(y.shape[0], E, -1))[:, 0, :O].float() + w @ b
            if k < last:
                h = self._act(h)
        return p.output_norm.inverse(h).numpy()

    __call__ = predict

    def __repr__(self) -> str:
        return (f"CrowdRuntime({self.kind}, experts={self.predictor.num_experts}, "
                f"dtype={str(self.dtype).removeprefix('torch.')})")


__all__ = ["CrowdRuntime", "DTYPES"]
