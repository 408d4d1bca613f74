"""gfnn: grid-functioned neural networks (Dehesa, thesis ch. 3) for character animation.

Importing :mod:`gfnn` does not import torch: :func:`grid_weights` is pure numpy (it
dispatches to torch only when given a tensor) and the torch models are loaded lazily on
first attribute access, so the numpy runtime (:mod:`gfnn.runtime`) stays torch-free.
"""

from __future__ import annotations

from gfnn.grid import grid_weights, sparse_grid_weights

__version__ = "0.1.0"

_LAZY = {
    "GFNN": "gfnn.nn.models",
    "MANN": "gfnn.nn.models",
    "MLP": "gfnn.nn.models",
    "PFNN": "gfnn.nn.models",
}

__all__ = ["grid_weights", "sparse_grid_weights", "__version__", *_LAZY]


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'gfnn' has no attribute {name!r}")
