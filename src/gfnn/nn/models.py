"""GFNN, PFNN, MANN and MLP as thin ``nn.Module`` s over one expert-blending layer.

* :class:`GFNN` - grid-functioned network, thesis eq. 3.7: the base MLP (eq. 2.1) whose
  parameters are the grid interpolation (eq. 3.6, weights from :mod:`gfnn.grid`) of
  ``prod(grid_sizes)`` expert parameter sets. ``mode`` "linear"/"constant" are the baked
  runtimes of eq. 3.11/3.13 (see :mod:`gfnn.nn.bake`).
* :func:`PFNN` - the 1-D periodic case with four control points (eq. 2.5, Holden et al.
  2017): at phase p the active control points are floor(4p) mod 4 and its neighbours.
* :class:`MANN` - gated parameterisation, eq. 3.1-3.2 (Zhang et al. 2018): a softmax gating
  MLP over selected input features mixes ``num_experts`` parameter sets.
* :class:`MLP` - the baseline; exactly a GFNN with a 1x1 grid.

Conventions shared by all four:

* Layers are ``ExpertLinear`` with weights (E, D_in, D_out); the hidden activation is
  ``activation``, the output layer is linear.
* Dropout is a *drop* probability (PyTorch convention) applied to the input of every
  layer, the input layer included, as the PFNN and MANN networks do.
* Initialisation: every expert independently, weights Glorot-uniform
  ``U(-a, a), a = sqrt(6 / (D_in + D_out))``, biases zero (the PFNN/MANN choice). The MANN
  gating network uses the same initialisation.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import torch
from torch import nn

from gfnn.grid import MODES, active_count, normalize_grid_spec, sparse_grid_weights
from gfnn.nn.blend import STRATEGIES, Mixture, blend

ACTIVATIONS = {
    "relu": torch.relu,
    "elu": nn.functional.elu,
    "tanh": torch.tanh,
    "identity": lambda x: x,
}


def _activation(name: str):
    try:
        return ACTIVATIONS[name]
    except KeyError:
        raise ValueError(f"activation must be one of {sorted(ACTIVATIONS)}, got {name!r}") from None


class ExpertLinear(nn.Module):
    """A linear layer with ``num_experts`` parameter sets, blended per sample (eq. 3.7)."""

    def __init__(self, num_experts: int, in_features: int, out_features: int, dtype=None):
        super().__init__()
        self.num_experts, self.in_features, self.out_features = num_experts, in_features, out_features
        self.weight = nn.Parameter(torch.empty(num_experts, in_features, out_features, dtype=dtype))
        self.bias = nn.Parameter(torch.zeros(num_experts, out_features, dtype=dtype))
        self.reset_parameters()

    def reset_parameters(self) -> None:
        a = math.sqrt(6.0 / (self.in_features + self.out_features))
        with torch.no_grad():
            self.weight.uniform_(-a, a)
            self.bias.zero_()

    def forward(self, h: torch.Tensor, mix: Mixture | None = None, strategy: str = "auto"):
        if mix is None:
            if self.num_experts != 1:
                raise ValueError("a layer with several experts needs a Mixture")
            return torch.addmm(self.bias[0], h, self.weight[0])
        return blend(h, self.weight, self.bias, mix, strategy)

    def extra_repr(self) -> str:
        return f"experts={self.num_experts}, in={self.in_features}, out={self.out_features}"


def _check_x(x: torch.Tensor, in_features: int, who: str, dtype: torch.dtype | None = None,
             name: str = "x") -> None:
    if not isinstance(x, torch.Tensor):
        raise TypeError(f"{who} expects {name} as a torch tensor, got {type(x).__module__}.{type(x).__name__} "
                        f"(torch.as_tensor({name}, dtype=torch.float32); the numpy runtime, gfnn.runtime, takes arrays)")
    if x.ndim != 2 or x.shape[1] != in_features:
        raise ValueError(f"{who} expects {name} of shape (batch, {in_features}), got {tuple(x.shape)}")
    if dtype is not None and x.dtype != dtype:
        raise TypeError(f"{who}: {name} is {x.dtype} but the model's weights are {dtype} "
                        f"({name}.to({dtype}), or build the model with dtype={x.dtype})")


def _sizes(value, what: str, allow_empty: bool = True) -> tuple[int, ...]:
    """Layer widths as a tuple of whole numbers >= 1 (an int alone is refused: (8,) is one layer)."""
    if isinstance(value, (str, bytes)) or not hasattr(value, "__iter__"):
        raise ValueError(f"{what} must be a sequence of layer widths, e.g. (512, 512) or (8,); got {value!r}")
    out = tuple(value)
    for v in out:
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
            raise ValueError(f"{what} must hold whole numbers >= 1, got {value!r}")
    if not out and not allow_empty:
        raise ValueError(f"{what} must name at least one layer, got {value!r}")
    return tuple(int(v) for v in out)


def _count(value, what: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"{what} must be a whole number >= 1, got {value!r}")
    return int(value)


class _ExpertStack(nn.Module):
    """The base MLP (eq. 2.1) over ExpertLinear layers: shared by GFNN, MANN and MLP."""

    def __init__(self, num_experts, in_features, out_features, hidden, activation, dropout, dtype):
        super().__init__()
        if not 0.0 <= dropout < 1.0:
            raise ValueError(f"dropout is a drop probability in [0, 1), got {dropout}")
        self.in_features, self.out_features = _count(in_features, "in_features"), _count(out_features, "out_features")
        self.hidden = _sizes(hidden, "hidden")
        self.activation, self.dropout = activation, float(dropout)
        self._act = _activation(activation)
        dims = (self.in_features, *self.hidden, self.out_features)
        self.layers = nn.ModuleList(
            ExpertLinear(num_experts, dims[i], dims[i + 1], dtype=dtype) for i in range(len(dims) - 1)
        )

    def run(self, x, mix: Mixture | None, strategy: str = "auto"):
        h = x
        last = len(self.layers) - 1
        for i, layer in enumerate(self.layers):
            if self.dropout > 0.0:
                h = nn.functional.dropout(h, self.dropout, self.training)
            h = layer(h, mix, strategy)
            if i < last:
                h = self._act(h)
        return h


class GFNN(_ExpertStack):
    """Grid-functioned neural network (thesis §3.2, eq. 3.7).

    ``forward(x, gamma)``: x (B, in_features), gamma (B, K) grid coordinates in [0, 1]
    (non-periodic dimensions are clamped, periodic ones wrap).
    """

    takes_gamma = True    # :func:`gfnn.train.default_forward` passes batch["gamma"]

    def __init__(
        self,
        in_features: int,
        out_features: int,
        hidden: Sequence[int] = (512, 512),
        grid_sizes: Sequence[int] = (3, 3),
        periodic: Sequence[bool] | bool = False,
        activation: str = "relu",
        dropout: float = 0.0,
        mode: str = "cubic",
        strategy: str = "auto",
        dtype: torch.dtype | None = None,
    ):
        sizes, per = normalize_grid_spec(grid_sizes, periodic)
        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
        if strategy not in STRATEGIES:
            raise ValueError(f"strategy must be one of {STRATEGIES}, got {strategy!r}")
        super().__init__(math.prod(sizes), in_features, out_features, hidden, activation, dropout, dtype)
        self.grid_sizes, self.periodic, self.mode, self.strategy = sizes, per, mode, strategy

    @property
    def num_experts(self) -> int:
        return math.prod(self.grid_sizes)

    @property
    def active_experts(self) -> int:
        return active_count(self.grid_sizes, self.mode)

    def grid_smoothness(self) -> torch.Tensor:
        """Mean squared difference of neighbouring experts' weights (:mod:`gfnn.nn.smooth`; ours),
        the penalty ``TrainConfig.grid_smoothness`` weights."""
        from gfnn.nn.smooth import grid_smoothness

        return grid_smoothness([layer.weight for layer in self.layers], self.grid_laplacian())

    def add_grid_smoothness_grad_(self, lam: float) -> None:
        """Add the gradient of ``lam * grid_smoothness()`` to the weights' ``.grad`` in place."""
        from gfnn.nn.smooth import add_grid_smoothness_grad_

        add_grid_smoothness_grad_([layer.weight for layer in self.layers], self.grid_laplacian(), lam)

    def grid_laplacian(self):
        """The grid's neighbour Laplacian (:func:`gfnn.nn.smooth.grid_laplacian`), made once."""
        from gfnn.nn.smooth import grid_laplacian

        if getattr(self, "_laplacian", None) is None:   # the grid does not change
            self._laplacian = grid_laplacian(self.grid_sizes, self.periodic)
        return self._laplacian

    def mixture(self, gamma: torch.Tensor) -> Mixture:
        idx, w = sparse_grid_weights(gamma, self.grid_sizes, self.periodic, self.mode)
        return Mixture(self.num_experts, w.to(self.layers[0].weight.dtype), idx)

    def forward(self, x: torch.Tensor, gamma: torch.Tensor, strategy: str | None = None):
        _check_x(x, self.in_features, "GFNN", self.layers[0].weight.dtype)
        if gamma is None:
            raise TypeError("GFNN needs gamma, the grid coordinates (batch, K); a model without them is an MLP")
        _check_x(gamma, len(self.grid_sizes), "GFNN", name="gamma")
        if gamma.shape[0] != x.shape[0]:
            raise ValueError(f"gamma has {gamma.shape[0]} rows but x has {x.shape[0]}")
        if self.num_experts == 1:   # one expert: its weight is 1 wherever gamma is, but gamma must still be valid
            if gamma.is_floating_point() and not bool(torch.isfinite(gamma).all()):
                bad = int((~torch.isfinite(gamma).all(1)).nonzero()[0, 0])
                raise ValueError(f"gamma row {bad} is not finite (NaN or Inf): {gamma[bad].tolist()}")
            return self.run(x, None)
        return self.run(x, self.mixture(gamma), strategy or self.strategy)

    def config(self) -> dict:
        return {
            "type": "gfnn",
            "in_features": self.in_features,
            "out_features": self.out_features,
            "hidden": list(self.hidden),
            "grid_sizes": list(self.grid_sizes),
            "periodic": list(self.periodic),
            "activation": self.activation,
            "dropout": self.dropout,
            "mode": self.mode,
        }

    def extra_repr(self) -> str:
        return f"grid={self.grid_sizes}, periodic={self.periodic}, mode={self.mode}"


class PFNN(GFNN):
    """Phase-functioned network (Holden et al. 2017; thesis eq. 2.5): a GFNN on one periodic
    dimension of ``control_points`` (4) experts. Call it with the phase as gamma, shape (B, 1),
    in [0, 1) per cycle. It is a :class:`GFNN` in every respect (saved, loaded, baked and
    exported as one: a model file records ``type = "gfnn"`` with ``grid_sizes = [4]``)."""

    def __init__(
        self,
        in_features: int,
        out_features: int,
        hidden: Sequence[int] = (512, 512),
        activation: str = "elu",
        dropout: float = 0.0,
        control_points: int = 4,
        **kwargs,
    ):
        super().__init__(in_features, out_features, hidden, (control_points,), (True,), activation, dropout, **kwargs)


class MLP(_ExpertStack):
    """Multilayer perceptron (eq. 2.1): one expert set."""

    def __init__(
        self,
        in_features: int,
        out_features: int,
        hidden: Sequence[int] = (512, 512),
        activation: str = "relu",
        dropout: float = 0.0,
        dtype: torch.dtype | None = None,
    ):
        super().__init__(1, in_features, out_features, hidden, activation, dropout, dtype)

    takes_gamma = False   # :func:`gfnn.train.default_forward` calls it as model(x) whatever the batch holds

    def forward(self, x: torch.Tensor):
        _check_x(x, self.in_features, "MLP", self.layers[0].weight.dtype)
        return self.run(x, None)

    def config(self) -> dict:
        return {
            "type": "mlp",
            "in_features": self.in_features,
            "out_features": self.out_features,
            "hidden": list(self.hidden),
            "activation": self.activation,
            "dropout": self.dropout,
        }


class MANN(_ExpertStack):
    """Mode-adaptive network (Zhang et al. 2018; thesis eq. 3.1-3.2).

    The gating MLP (``gating_hidden``, same activation, softmax output, eq. 3.1) reads the
    input columns ``gating_features`` of x and outputs the weights of ``num_experts``
    parameter sets of the main network; ``forward(x)``.
    """

    def __init__(
        self,
        in_features: int,
        out_features: int,
        hidden: Sequence[int] = (512, 512),
        num_experts: int = 8,
        gating_features: Sequence[int] = (),
        gating_hidden: Sequence[int] = (32, 32),
        activation: str = "relu",
        dropout: float = 0.0,
        strategy: str = "auto",
        dtype: torch.dtype | None = None,
    ):
        _count(num_experts, "num_experts")
        gf = [int(i) for i in gating_features]
        if not gf:
            raise ValueError("MANN needs at least one gating feature index")
        bad = [i for i in gf if not 0 <= i < in_features]
        if bad:
            raise ValueError(f"gating feature indices {bad} are outside [0, {in_features})")
        super().__init__(num_experts, in_features, out_features, hidden, activation, dropout, dtype)
        self.num_experts_, self.strategy = int(num_experts), strategy
        self.register_buffer("gating_index", torch.tensor(gf, dtype=torch.int64), persistent=False)
        self.gating = MLP(len(gf), num_experts, gating_hidden, activation, dropout, dtype)

    @property
    def num_experts(self) -> int:
        return self.num_experts_

    @property
    def gating_features(self) -> list[int]:
        return self.gating_index.tolist()

    def mixture(self, x: torch.Tensor) -> Mixture:
        logits = self.gating(x.index_select(1, self.gating_index))
        return Mixture(self.num_experts, torch.softmax(logits, dim=1))

    takes_gamma = False   # its gating network reads x: :func:`gfnn.train.default_forward` calls model(x)

    def forward(self, x: torch.Tensor, strategy: str | None = None):
        _check_x(x, self.in_features, "MANN", self.layers[0].weight.dtype)
        if strategy is not None and not isinstance(strategy, str):
            raise TypeError(f"MANN takes no gamma (its gating network reads x[:, gating_features]): call mann(x); "
                            f"got a {type(strategy).__name__} as its strategy")
        return self.run(x, self.mixture(x), strategy or self.strategy)

    def config(self) -> dict:
        return {
            "type": "mann",
            "in_features": self.in_features,
            "out_features": self.out_features,
            "hidden": list(self.hidden),
            "num_experts": self.num_experts,
            "gating_features": self.gating_features,
            "gating_hidden": list(self.gating.hidden),
            "activation": self.activation,
            "dropout": self.dropout,
        }


def count_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())
