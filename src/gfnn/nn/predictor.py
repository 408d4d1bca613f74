"""A self-contained predictor: input normalisation, gamma function, model, output
de-normalisation (thesis §3.3: data normalised by the training mean/std, gamma the
sigmoid of normalised features; eq. 3.7 for the GFNN itself).

``Predictor(model, input_stats, output_stats, gamma, input_layout, output_layout)`` is
what gets saved (:func:`gfnn.io.save_model`), exported (:func:`gfnn.io.export_onnx`,
:func:`gfnn.io.export_bin`) and run by the numpy runtime (:mod:`gfnn.runtime`):

    y_raw = predictor(x_raw)                 # torch, differentiable
    y_raw = predictor.predict(x_raw)         # numpy or torch in, same kind out, no grad
    y_raw = predictor(x_raw, gamma)          # gamma function "external"

Trainers work in normalised space: ``x_norm, gamma = predictor.inputs(x_raw)`` then
``predictor.forward_normalized(x_norm, gamma)`` against ``predictor.output_norm(y_raw)``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch
from torch import nn

from gfnn.data.layout import FeatureLayout
from gfnn.nn.gamma import ExternalGamma, GammaFunction, GammaModule, gamma_from_spec
from gfnn.nn.models import GFNN, MANN, MLP
from gfnn.nn.normalize import Normalizer, NormStats

MODEL_TYPES = {"gfnn": GFNN, "mann": MANN, "mlp": MLP}


def model_from_config(cfg: dict[str, Any], dtype: torch.dtype | None = None) -> nn.Module:
    """Rebuild an (untrained) GFNN / MANN / MLP from its ``.config()`` dict."""
    kind = cfg.get("type")
    common = dict(
        in_features=int(cfg["in_features"]),
        out_features=int(cfg["out_features"]),
        hidden=[int(h) for h in cfg["hidden"]],
        activation=str(cfg.get("activation", "relu")),
        dropout=float(cfg.get("dropout", 0.0)),
        dtype=dtype,
    )
    if kind == "gfnn":
        return GFNN(
            grid_sizes=[int(n) for n in cfg["grid_sizes"]],
            periodic=[bool(p) for p in cfg["periodic"]],
            mode=str(cfg.get("mode", "cubic")),
            **common,
        )
    if kind == "mann":
        return MANN(
            num_experts=int(cfg["num_experts"]),
            gating_features=[int(i) for i in cfg["gating_features"]],
            gating_hidden=[int(h) for h in cfg["gating_hidden"]],
            **common,
        )
    if kind == "mlp":
        return MLP(**common)
    raise ValueError(f"unknown model type {kind!r}; expected one of {sorted(MODEL_TYPES)}")


def _layout(lay, size: int, what: str) -> FeatureLayout:
    if lay is None:
        return FeatureLayout.flat(size, "x" if what == "input" else "y")
    if isinstance(lay, dict):
        lay = FeatureLayout.from_dict(lay)
    elif not isinstance(lay, FeatureLayout):
        lay = FeatureLayout(lay)
    if lay.size != size:
        raise ValueError(f"{what} layout has {lay.size} columns, the model has {size}")
    return lay


def _stats(st, size: int, what: str) -> NormStats:
    if st is None:
        return NormStats.identity(size)
    if isinstance(st, dict):
        st = NormStats.from_dict(st)
    if st.size != size:
        raise ValueError(f"{what} statistics have {st.size} columns, the model has {size}")
    return st


class Predictor(nn.Module):
    """Model + input/output normalisation + gamma function: ``forward(x_raw[, gamma])``."""

    def __init__(
        self,
        model: nn.Module,
        input_stats: NormStats | dict | None = None,
        output_stats: NormStats | dict | None = None,
        gamma: GammaFunction | dict | None = None,
        input_layout: FeatureLayout | dict | None = None,
        output_layout: FeatureLayout | dict | None = None,
        meta: dict[str, Any] | None = None,
    ):
        super().__init__()
        cfg = model.config()
        self.kind = cfg["type"]
        if self.kind not in MODEL_TYPES:
            raise ValueError(f"Predictor wraps GFNN, MANN or MLP; got model type {self.kind!r}")
        self.model = model
        nin, nout = model.in_features, model.out_features
        self.input_norm = Normalizer(_stats(input_stats, nin, "input"))
        self.output_norm = Normalizer(_stats(output_stats, nout, "output"))
        self.input_layout = _layout(input_layout, nin, "input")
        self.output_layout = _layout(output_layout, nout, "output")
        self.meta = dict(meta or {})
        fn = gamma_from_spec(gamma)
        if self.kind == "gfnn":
            K = len(model.grid_sizes)
            if fn is None:
                fn = ExternalGamma(K)
            if fn.dims != K:
                raise ValueError(f"gamma function {fn.name!r} gives {fn.dims} dims, the grid has {K}")
            fn.check_input(nin)
            self.gamma_fn = GammaModule(fn)
        else:
            if fn is not None:
                raise ValueError(f"a {self.kind.upper()} takes no gamma function (got {fn.name!r})")
            self.gamma_fn = None

    # -- description ----------------------------------------------------------------
    @property
    def in_features(self) -> int:
        return self.model.in_features

    @property
    def out_features(self) -> int:
        return self.model.out_features

    @property
    def num_experts(self) -> int:
        return 1 if self.kind == "mlp" else int(self.model.num_experts)

    @property
    def needs_gamma(self) -> bool:
        """True when the caller must pass gamma (gamma function "external")."""
        return self.gamma_fn is not None and self.gamma_fn.external

    def gamma_spec(self) -> dict | None:
        return None if self.gamma_fn is None else self.gamma_fn.fn.spec()

    def export_strategy(self) -> str:
        """Blending strategy with a static graph (no data-dependent Python loop) for tracing:
        dense outputs for small expert counts, blended gathered weights for large grids."""
        return "outputs_dense" if self.num_experts <= 16 or self.kind == "mann" else "weights"

    # -- evaluation -----------------------------------------------------------------
    def grid_coordinates(self, x_raw: torch.Tensor, x_norm: torch.Tensor | None = None, gamma=None):
        """gamma (B, K) for a GFNN (a given gamma is passed through: required for "external",
        an override of the gamma function otherwise); None for MANN/MLP."""
        if self.gamma_fn is None:
            return None
        if self.gamma_fn.external or gamma is not None:
            if gamma is None:
                if math.prod(self.model.grid_sizes) == 1:
                    return x_raw.new_zeros((x_raw.shape[0], len(self.model.grid_sizes)))
                raise ValueError("this predictor's gamma function is 'external': pass gamma")
            return torch.as_tensor(gamma, dtype=x_raw.dtype, device=x_raw.device)
        if x_norm is None:
            x_norm = self.input_norm(x_raw)
        return self.gamma_fn(x_raw, x_norm)

    def _tensor(self, a):
        """A numpy array (or list) as a tensor in the model's dtype; tensors pass unchanged."""
        if a is None or isinstance(a, torch.Tensor):
            return a
        return torch.as_tensor(np.asarray(a, dtype=np.float64), dtype=self.input_norm.mean.dtype)

    def inputs(self, x_raw: torch.Tensor, gamma=None):
        """``(x_norm, gamma)`` for training in normalised space (numpy arrays are accepted and
        returned as tensors)."""
        x_raw, gamma = self._tensor(x_raw), self._tensor(gamma)
        x_norm = self.input_norm(x_raw)
        return x_norm, self.grid_coordinates(x_raw, x_norm, gamma)

    def forward_normalized(self, x_norm: torch.Tensor, gamma=None, strategy: str | None = None):
        if self.kind == "gfnn":
            return self.model(x_norm, gamma, strategy=strategy)
        if self.kind == "mann":
            return self.model(x_norm, strategy=strategy)
        return self.model(x_norm)

    def forward(self, x_raw: torch.Tensor, gamma=None, strategy: str | None = None) -> torch.Tensor:
        x_raw, gamma = self._tensor(x_raw), self._tensor(gamma)
        if x_raw.ndim != 2 or x_raw.shape[1] != self.in_features:
            raise ValueError(f"expected x of shape (batch, {self.in_features}), got {tuple(x_raw.shape)}")
        x_norm, g = self.inputs(x_raw, gamma)
        return self.output_norm.inverse(self.forward_normalized(x_norm, g, strategy))

    @torch.no_grad()
    def predict(self, x_raw, gamma=None):
        """Inference helper: numpy or torch in (B, D) or (D,), same kind and shape out."""
        is_np = not isinstance(x_raw, torch.Tensor)
        dtype = self.input_norm.mean.dtype
        x = torch.as_tensor(np.asarray(x_raw, dtype=np.float32) if is_np else x_raw, dtype=dtype)
        single = x.ndim == 1
        if single:
            x = x[None]
            if gamma is not None:
                gamma = torch.as_tensor(np.asarray(gamma, dtype=np.float32))[None]
        was = self.training
        self.eval()
        try:
            y = self(x, gamma)
        finally:
            self.train(was)
        if single:
            y = y[0]
        return y.numpy() if is_np else y
