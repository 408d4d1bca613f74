"""Gamma functions: how a model's grid coordinates ``gamma`` (B, K) in [0, 1]^K are
computed from its input (thesis §3.2-3.3, eq. 3.7; ch. 4 eq. 4.1-4.3 adds more).

A gamma function is a small object with JSON-serialisable parameters and two twins of
one formula: :meth:`~GammaFunction.numpy` (used by the torch-free runtime) and
:meth:`~GammaFunction.torch` (used by the torch ``Predictor`` and traced into the ONNX
graph). Both receive the *raw* input row and its *normalised* version and return gamma.

Built-in functions:

* ``"external"`` (params ``{"dims": K}``): the caller passes gamma itself.
* ``"sigmoid"`` (params ``{"columns": [i_1, ..., i_K]}``): ``gamma_k =
  sigmoid(x_norm[:, i_k])`` - the thesis's ch. 3.3 choice ("a squashed version of the
  input features ... applying the sigmoid function to their normalised values").
* ``"minmax"`` (params ``{"columns": [...], "lo": [...], "hi": [...]}``): ``gamma_k =
  clip((x_raw[:, i_k] - lo_k) / (hi_k - lo_k), 0, 1)`` on the raw input.

Registering a new one (e.g. the locomotion velocity/direction gamma, eq. 4.1-4.3)::

    from gfnn.nn.gamma import GammaFunction, register_gamma   # or gfnn.runtime.gamma

    @register_gamma("locomotion")
    class LocomotionGamma(GammaFunction):
        def __init__(self, vel_cols, dir_cols, v_max):
            self.vel_cols, self.dir_cols, self.v_max = list(vel_cols), list(dir_cols), float(v_max)
            self.dims = 2
        def params(self):
            return {"vel_cols": self.vel_cols, "dir_cols": self.dir_cols, "v_max": self.v_max}
        def numpy(self, x_raw, x_norm):   # float32 (B, D) arrays -> (B, 2)
            ...
        def torch(self, x_raw, x_norm):   # same formula on tensors, traceable for ONNX
            ...

The module holding it must not import torch at import time (import torch inside the
``torch`` method if needed, or use tensor methods) and must live inside the ``gfnn``
package: a model file records ``{"name", "params", "module"}`` and the runtime imports
``module`` to find an unregistered name. If the model is to be exported, the torch twin
must trace to ONNX opset 15 (arithmetic, indexing with constant columns, ``clamp``,
``sigmoid`` ... ; check new ops with ``gfnn.io.export_onnx`` and onnxruntime, as
tests/io does for the built-ins).
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Sequence
from typing import Any, ClassVar

import numpy as np

_REGISTRY: dict[str, type[GammaFunction]] = {}


class GammaFunction:
    """Base class. Subclasses set ``dims`` (K) and implement params/numpy/torch."""

    name: ClassVar[str] = ""
    external: ClassVar[bool] = False
    dims: int = 0

    def params(self) -> dict[str, Any]:
        raise NotImplementedError

    @classmethod
    def from_params(cls, params: dict[str, Any]) -> GammaFunction:
        return cls(**params)

    def numpy(self, x_raw: np.ndarray, x_norm: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def torch(self, x_raw, x_norm):
        raise NotImplementedError

    def spec(self) -> dict[str, Any]:
        return {"name": self.name, "params": self.params(), "module": type(self).__module__}

    def check_input(self, in_features: int) -> None:
        """Raise ValueError if the function reads columns outside ``[0, in_features)``."""
        cols = getattr(self, "columns", None)
        if cols is not None:
            bad = [c for c in cols if not 0 <= c < in_features]
            if bad:
                raise ValueError(f"gamma {self.name!r} reads columns {bad} outside [0, {in_features})")

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.params()})"

    def __eq__(self, other) -> bool:
        return isinstance(other, GammaFunction) and self.spec()["name"] == other.spec()["name"] and (
            self.params() == other.params()
        )


def register_gamma(name: str):
    """Class decorator: register a :class:`GammaFunction` subclass under ``name``."""

    def deco(cls: type[GammaFunction]) -> type[GammaFunction]:
        if not (isinstance(cls, type) and issubclass(cls, GammaFunction)):
            raise TypeError("register_gamma decorates GammaFunction subclasses")
        old = _REGISTRY.get(name)
        if old is not None and old.__qualname__ != cls.__qualname__:
            raise ValueError(f"gamma function {name!r} is already registered by {old.__module__}.{old.__qualname__}")
        cls.name = name
        _REGISTRY[name] = cls
        return cls

    return deco


def registered_gammas() -> list[str]:
    return sorted(_REGISTRY)


def gamma_from_spec(spec: dict[str, Any] | GammaFunction | None) -> GammaFunction | None:
    """Rebuild a gamma function from its ``{"name", "params"[, "module"]}`` spec."""
    if spec is None or isinstance(spec, GammaFunction):
        return spec
    if not isinstance(spec, dict) or "name" not in spec:
        raise ValueError(f"gamma spec must be a dict with 'name' and 'params', got {spec!r}")
    name = spec["name"]
    if name not in _REGISTRY:
        mod = spec.get("module")
        if isinstance(mod, str) and (mod == "gfnn" or mod.startswith("gfnn.")):
            try:
                importlib.import_module(mod)
            except ImportError:
                raise ValueError(f"gamma function {name!r}: its module {mod!r} is not part of this gfnn "
                                 f"(registered: {registered_gammas()})") from None
    if name not in _REGISTRY:
        raise ValueError(f"unknown gamma function {name!r}; registered: {registered_gammas()}")
    try:
        return _REGISTRY[name].from_params(dict(spec.get("params", {})))
    except (TypeError, ValueError) as exc:
        raise ValueError(f"gamma function {name!r}: bad params {spec.get('params')!r}: {exc}") from None


def _columns(columns: Sequence[int]) -> list[int]:
    cols = [int(c) for c in columns]
    if not cols:
        raise ValueError("a gamma function needs at least one column")
    if any(c < 0 for c in cols):
        raise ValueError(f"gamma columns must be >= 0, got {cols}")
    return cols


@register_gamma("external")
class ExternalGamma(GammaFunction):
    """The caller passes gamma (B, K) itself."""

    external = True

    def __init__(self, dims: int):
        if int(dims) < 1:
            raise ValueError(f"dims must be >= 1, got {dims}")
        self.dims = int(dims)

    def params(self):
        return {"dims": self.dims}

    def numpy(self, x_raw, x_norm):
        raise ValueError("gamma function 'external': pass gamma explicitly")

    def torch(self, x_raw, x_norm):
        raise ValueError("gamma function 'external': pass gamma explicitly")


@register_gamma("sigmoid")
class SigmoidGamma(GammaFunction):
    """``gamma_k = sigmoid(x_norm[:, i_k])`` (thesis §3.3)."""

    def __init__(self, columns: Sequence[int]):
        self.columns = _columns(columns)
        self.dims = len(self.columns)

    def params(self):
        return {"columns": list(self.columns)}

    def numpy(self, x_raw, x_norm):
        if x_norm.shape[0] == 1:  # batch 1: plain floats beat array overhead
            row = x_norm[0]
            out = []
            for c in self.columns:
                v = float(row[c])
                if v >= 0:
                    out.append(1.0 / (1.0 + math.exp(-v)))
                else:
                    e = math.exp(v)
                    out.append(e / (1.0 + e))
            return np.asarray([out], dtype=x_norm.dtype)
        z = x_norm[:, self.columns]
        # numerically stable logistic in float32: exp of a non-positive number only
        e = np.exp(-np.abs(z))
        return np.where(z >= 0, 1.0 / (1.0 + e), e / (1.0 + e)).astype(x_norm.dtype, copy=False)

    def torch(self, x_raw, x_norm):
        return x_norm[:, self.columns].sigmoid()


@register_gamma("minmax")
class MinMaxGamma(GammaFunction):
    """``gamma_k = clip((x_raw[:, i_k] - lo_k) / (hi_k - lo_k), 0, 1)``."""

    def __init__(self, columns: Sequence[int], lo: Sequence[float], hi: Sequence[float]):
        self.columns = _columns(columns)
        self.lo = [float(v) for v in lo]
        self.hi = [float(v) for v in hi]
        if not len(self.lo) == len(self.hi) == len(self.columns):
            raise ValueError("columns, lo and hi must have the same length")
        for k, (a, b) in enumerate(zip(self.lo, self.hi)):
            if not (math.isfinite(a) and math.isfinite(b) and b > a):
                raise ValueError(f"minmax dimension {k}: need finite lo < hi, got lo={a}, hi={b}")
        self.dims = len(self.columns)
        self._lo = np.asarray(self.lo, np.float32)
        self._scale = np.asarray([1.0 / (b - a) for a, b in zip(self.lo, self.hi)], np.float32)

    def params(self):
        return {"columns": list(self.columns), "lo": list(self.lo), "hi": list(self.hi)}

    def numpy(self, x_raw, x_norm):
        return np.clip((x_raw[:, self.columns] - self._lo) * self._scale, 0.0, 1.0)

    def torch(self, x_raw, x_norm):
        lo = x_raw.new_tensor(self._lo)
        sc = x_raw.new_tensor(self._scale)
        return ((x_raw[:, self.columns] - lo) * sc).clamp(0.0, 1.0)
