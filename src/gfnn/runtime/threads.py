"""BLAS thread control for the numpy runtime (no dependency: ctypes into the OpenBLAS that
numpy loaded).

Per-frame inference (batch 1) is a chain of matrix-vector products of a few MB; OpenBLAS
splits them over all cores by default, which on a busy machine (a game, other jobs) costs
far more in thread wake-ups than it gains: on the 2-core dev VM under load a cubic 3x3
frame took ~30 ms with 2 BLAS threads and ~1 ms with 1. Real-time callers should pin
BLAS to one thread (``set_blas_threads(1)``, or ``load_runtime(..., blas_threads=1)``),
and run characters in parallel at a higher level if at all. This changes a process-wide
setting, so the runtime never does it unless asked. (``threadpoolctl`` does the same
more generally; this avoids a dependency.)
"""

from __future__ import annotations

import ctypes
import os

_SETTERS = ("scipy_openblas_set_num_threads64_", "scipy_openblas_set_num_threads",
            "openblas_set_num_threads64_", "openblas_set_num_threads")
_GETTERS = ("scipy_openblas_get_num_threads64_", "scipy_openblas_get_num_threads",
            "openblas_get_num_threads64_", "openblas_get_num_threads")


def _openblas_libs() -> list[ctypes.CDLL]:
    import numpy  # noqa: F401 - make sure numpy's BLAS is loaded

    paths: list[str] = []
    try:
        with open("/proc/self/maps") as f:
            for line in f:
                p = line.split()[-1] if "/" in line else ""
                if "openblas" in os.path.basename(p).lower() and p not in paths:
                    paths.append(p)
    except OSError:  # not Linux: nothing found, functions become no-ops
        return []
    libs = []
    for p in paths:
        try:
            libs.append(ctypes.CDLL(p))
        except OSError:
            pass
    return libs


def _call(names, *args):
    out = None
    for lib in _openblas_libs():
        for n in names:
            fn = getattr(lib, n, None)
            if fn is not None:
                out = fn(*args)
                break
    return out


def set_blas_threads(n: int) -> bool:
    """Set OpenBLAS's thread count (process-wide); returns False if no OpenBLAS was found."""
    if int(n) < 1:
        raise ValueError(f"thread count must be >= 1, got {n}")
    found = False
    for lib in _openblas_libs():
        for name in _SETTERS:
            fn = getattr(lib, name, None)
            if fn is not None:
                fn(ctypes.c_int(int(n)))
                found = True
                break
    return found


def get_blas_threads() -> int | None:
    """OpenBLAS's current thread count, or None if not found."""
    v = _call(_GETTERS)
    return None if v is None else int(v)
