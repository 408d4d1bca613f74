"""Gamma functions (grid coordinates from the input; thesis §3.3, ch. 4 eq. 4.1-4.3).

The registry, the built-ins (``external``, ``sigmoid``, ``minmax``) and the numpy twins
live in the torch-free :mod:`gfnn.runtime.gamma` (the numpy runtime needs them without
torch); this module re-exports them for model code and adds :class:`GammaModule`, the
torch wrapper used by :class:`gfnn.nn.predictor.Predictor` and traced into ONNX graphs.
How to register a new gamma function: see :mod:`gfnn.runtime.gamma`.
"""

from __future__ import annotations

from torch import nn

from gfnn.runtime.gamma import (
    ExternalGamma,
    GammaFunction,
    MinMaxGamma,
    SigmoidGamma,
    gamma_from_spec,
    register_gamma,
    registered_gammas,
)

__all__ = [
    "ExternalGamma",
    "GammaFunction",
    "GammaModule",
    "MinMaxGamma",
    "SigmoidGamma",
    "gamma_from_spec",
    "register_gamma",
    "registered_gammas",
]


class GammaModule(nn.Module):
    """``forward(x_raw, x_norm) -> gamma`` via the function's torch twin."""

    def __init__(self, fn: GammaFunction | dict):
        super().__init__()
        self.fn = gamma_from_spec(fn)

    @property
    def external(self) -> bool:
        return self.fn.external

    @property
    def dims(self) -> int:
        return self.fn.dims

    def forward(self, x_raw, x_norm):
        return self.fn.torch(x_raw, x_norm)

    def extra_repr(self) -> str:
        return repr(self.fn)
