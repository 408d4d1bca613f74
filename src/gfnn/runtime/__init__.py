"""Numpy inference runtime (no torch): load a model file, predict.

``import gfnn.runtime`` never imports torch (tested in a subprocess). See
:mod:`gfnn.runtime.model` for the API, :mod:`gfnn.runtime.kernel` for the blending kernel
the benchmarks time, :mod:`gfnn.runtime.gamma` for gamma functions and
:mod:`gfnn.runtime.normalize` for normalisation statistics.
"""

from gfnn.runtime.gamma import GammaFunction, gamma_from_spec, register_gamma, registered_gammas
from gfnn.runtime.kernel import ExpertLayer, mlp_forward
from gfnn.runtime.model import CELLS_AUTO_MAX_BYTES, RuntimeModel, load_runtime
from gfnn.runtime.normalize import NormStats, compute_stats
from gfnn.runtime.threads import get_blas_threads, set_blas_threads

__all__ = [
    "CELLS_AUTO_MAX_BYTES",
    "ExpertLayer",
    "GammaFunction",
    "NormStats",
    "RuntimeModel",
    "compute_stats",
    "get_blas_threads",
    "set_blas_threads",
    "gamma_from_spec",
    "load_runtime",
    "mlp_forward",
    "register_gamma",
    "registered_gammas",
]
