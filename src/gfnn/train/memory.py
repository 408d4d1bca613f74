"""Keep freed memory in the process heap during training (glibc ``mallopt``).

Speed only: the arithmetic of a training step is unchanged.

glibc returns large freed blocks to the kernel (blocks above ``M_MMAP_THRESHOLD`` are
``munmap``-ed, and a free top of the heap above ``M_TRIM_THRESHOLD`` is trimmed); its dynamic
thresholds adapt to *one* block size, not to a training step that frees and re-allocates
several gradient and activation buffers of 4-10 MB every step (``zero_grad(set_to_none=True)``
frees the gradients, ``backward`` allocates them again). Every re-allocation is then faulted in
afresh, page by page, and the kernel zeroes each page: measured on the locomotion GFNN 3x3
(5 M parameters, batch 32, one thread), ~4 900 minor page faults per step (19 MB) by default,
~25 with :func:`retain_freed_memory` (``benchmarks/train_memory.py``, results in
``docs/results/train_memory.md``). In a virtual machine a fault costs several microseconds.

:func:`retain_freed_memory` raises the mmap threshold to glibc's maximum (32 MiB: smaller
blocks come from the heap), the trim threshold to 1 GiB and the top pad to 64 MiB, so freed
blocks stay mapped and are reused. The cost is resident memory: up to the largest step's
working set stays allocated between steps (a few tens of MB for the thesis's models). The
environment variables ``MALLOC_MMAP_THRESHOLD_``, ``MALLOC_TRIM_THRESHOLD_`` and
``MALLOC_TOP_PAD_`` (read by glibc at start-up) do the same for any process; where one of them
is set, it is left as the user set it.
"""

from __future__ import annotations

import ctypes
import logging
import os
import sys

log = logging.getLogger(__name__)

# mallopt parameter numbers (glibc malloc.h) and the values set
M_TRIM_THRESHOLD, M_TOP_PAD, M_MMAP_THRESHOLD = -1, -2, -3
SETTINGS = {
    "MALLOC_MMAP_THRESHOLD_": (M_MMAP_THRESHOLD, 32 << 20),   # glibc's maximum on 64-bit
    "MALLOC_TRIM_THRESHOLD_": (M_TRIM_THRESHOLD, 1 << 30),
    "MALLOC_TOP_PAD_": (M_TOP_PAD, 64 << 20),
}

_applied: dict[str, int] | None = None


def retain_freed_memory() -> dict[str, int]:
    """Set glibc's malloc thresholds so training steps reuse their freed buffers.

    Returns the settings applied, by environment-variable name (empty where the C library
    is not glibc, e.g. macOS or musl, or every variable was already set by the user).
    Idempotent: later calls return the first call's result.
    """
    global _applied
    if _applied is not None:
        return dict(_applied)
    _applied = {}
    if not sys.platform.startswith("linux"):
        return {}
    try:
        libc = ctypes.CDLL(None)
        mallopt = libc.mallopt
        libc.gnu_get_libc_version  # glibc only; musl has no mallopt thresholds
    except (OSError, AttributeError):
        return {}
    mallopt.argtypes, mallopt.restype = (ctypes.c_int, ctypes.c_int), ctypes.c_int
    for env, (param, value) in SETTINGS.items():
        if env in os.environ:
            continue
        if mallopt(param, value) == 1:
            _applied[env] = value
        else:
            log.warning("mallopt(%d, %d) refused; %s left at glibc's default", param, value, env)
    if _applied:
        log.info("malloc: freed memory kept in the heap (%s)",
                 ", ".join(f"{k}={v}" for k, v in _applied.items()))
    return dict(_applied)
