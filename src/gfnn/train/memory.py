"""Keep freed memory in the process heap during training (glibc ``mallopt``).

Speed only: the arithmetic of a training step is unchanged.

glibc returns large freed blocks to the kernel (blocks above ``M_MMAP_THRESHOLD`` are
``munmap``-ed, and a free top of the heap above ``M_TRIM_THRESHOLD`` is trimmed); its dynamic
thresholds adapt to *one* block size, not to a training step that frees and re-allocates
several gradient and activation buffers of 4-10 MB every step (``zero_grad(set_to_none=True)``
frees the gradients, ``backward`` allocates them again). Every re-allocation is then faulted in
afresh, page by page, and the kernel zeroes each page: measured on the locomotion models (GFNN
3x3 and MANN 8, 4.4-5 M parameters, batch 32, one thread; ``benchmarks/train_memory.py``,
``docs/results/train_memory.md``) 1 100-4 200 minor page faults per step (4-17 MB) by default,
0-7 with :func:`retain_freed_memory`, and 1.18x / 1.31x faster steps beside two other trainings. In
a virtual machine a fault costs several microseconds.

:func:`retain_freed_memory` raises the mmap threshold to glibc's maximum (32 MiB: smaller
blocks come from the heap), the trim threshold to 1 GiB and the top pad to 64 MiB, so freed
blocks stay mapped and are reused. The cost is resident memory: freed memory up to 1 GiB stays
with the process instead of going back to the system (for the thesis's models a training's
working set is a few tens of MB).

The settings are **process-wide and permanent**: they outlive :func:`gfnn.train.train` and apply
to everything else in the process (an application embedding the trainer included); a later
``retain_memory=False`` cannot undo them. Where the user chose malloc settings, they are left
alone: a ``MALLOC_MMAP_THRESHOLD_``, ``MALLOC_TRIM_THRESHOLD_`` or ``MALLOC_TOP_PAD_`` in the
environment keeps its parameter as it is (these variables, read by glibc at start-up, do the same
as this function for any process; one set in ``os.environ`` after start-up is not read by glibc,
and the parameter then keeps glibc's default), and ``GLIBC_TUNABLES`` naming any
``glibc.malloc.`` tunable turns the function off. Under a preloaded allocator (jemalloc,
tcmalloc via ``LD_PRELOAD``) glibc's ``mallopt`` still accepts the call but allocation goes
elsewhere: nothing changes, and the returned settings say what glibc was told.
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
    if not sys.platform.startswith("linux") or "glibc.malloc." in os.environ.get("GLIBC_TUNABLES", ""):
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
