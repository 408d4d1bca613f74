"""Data-parallel training on CPU (torch.distributed, gloo) for :func:`gfnn.train.train`.

Launch any script or CLI command that calls :func:`gfnn.train.train` with torchrun::

    .venv/bin/torchrun --standalone --nproc_per_node=2 -m gfnn.train.ddp_check --steps 50

torchrun sets ``RANK``, ``WORLD_SIZE``, ``LOCAL_RANK``, ``MASTER_ADDR``/``MASTER_PORT``;
:func:`init_distributed` (called by ``train`` itself) then joins the process group with the
gloo backend. Semantics (see ``docs/training.md``):

* every rank draws the same *global* batch indices from the same seeded generator and keeps
  its contiguous shard of ``batch_size / world_size`` rows, so the global batch equals
  ``TrainConfig.batch_size`` whatever the number of processes;
* :class:`torch.nn.parallel.DistributedDataParallel` averages the gradients, so a step
  equals a single-process step on the global batch (up to float summation order);
* only rank 0 writes checkpoints, CSV/TensorBoard logs and the progress bar;
* leaving the group (``destroy_process_group``, which ``train`` does for a group it joined)
  really frees it: :func:`init_distributed` imports the torch modules that would otherwise
  keep it alive first (:func:`_import_world_default_users`), and :func:`gloo_threads` counts
  what is left.
"""

from __future__ import annotations

import logging
import os

import torch
import torch.distributed as dist

__all__ = ["init_distributed", "rank", "world_size", "is_main", "barrier", "all_reduce_sum",
           "all_gather_tensor", "free_port", "gloo_threads", "leave"]

log = logging.getLogger("gfnn.train")


def init_distributed(backend: str = "gloo") -> bool:
    """Join the process group described by torchrun's environment.

    Returns ``True`` when this call initialised it (the caller should then destroy it),
    ``False`` when it was already initialised or when not launched distributed
    (``WORLD_SIZE`` unset or 1).
    """
    if not dist.is_available():
        return False
    if dist.is_initialized():
        return False
    if int(os.environ.get("WORLD_SIZE", "1")) <= 1:
        return False
    _import_world_default_users()
    dist.init_process_group(backend=backend, init_method="env://")
    log.info("joined process group: rank %d of %d (%s)", dist.get_rank(), dist.get_world_size(),
             backend)
    return True


def _import_world_default_users() -> None:
    """Import, before the world group exists, the torch module that captures it at import time.

    ``torch.distributed.nn.functional`` declares ``group=group.WORLD`` as the default argument of
    its collectives, and Python evaluates a default once, at import. torch imports that
    module lazily (``torch._dynamo`` does, and an optimiser's first step imports
    ``torch._dynamo``), so in a training run it is imported *after* ``init_process_group`` and
    its defaults hold the world group. ``destroy_process_group`` then cannot free the group: its
    gloo worker threads live on into interpreter shutdown, and one that drops a finished
    collective's tensors there needs the GIL that is being torn down, which aborts the process
    (``terminate called without an active exception``, exit status -6) after all the work was
    done. Seen in 5 runs of 30 of ``ddp_check`` on an idle 2-core machine with torch 2.13.0,
    and in CI. Imported first, the defaults hold ``None`` (the default group at call time),
    and the group is freed, with its threads, when it is destroyed (``gloo_threads() == 0``;
    ``tests/train/test_train_ddp.py``). The module imported late in a training run, found by
    bisecting torch's lazy imports; other torch modules with such defaults (e.g.
    ``ZeroRedundancyOptimizer``) are not imported by gfnn.
    """
    import torch.distributed.nn.functional  # noqa: F401


def gloo_threads() -> int | None:
    """How many of this process's threads are gloo's (``pt_gloo_runloop``, ``gloo_tcp_loop``):
    0 once every gloo process group has been destroyed and freed. ``None`` where the thread
    names cannot be read (no ``/proc/self/task``, i.e. not Linux)."""
    task = "/proc/self/task"
    try:
        tids = os.listdir(task)
    except OSError:
        return None
    n = 0
    for tid in tids:
        try:
            with open(f"{task}/{tid}/comm", encoding="utf-8") as f:
                name = f.read().strip()
        except OSError:   # the thread ended meanwhile
            continue
        n += name.startswith(("pt_gloo", "gloo_"))
    return n


def leave() -> int | None:
    """Destroy the process group this process joined (:func:`init_distributed` returned True)
    and return :func:`gloo_threads`: 0 when the group was freed. Warns when gloo threads are
    left: something still holds the group, and the process may abort at interpreter exit."""
    dist.destroy_process_group()
    left = gloo_threads()
    if left:
        log.warning("%d gloo threads outlived the process group (something still holds it; the process "
                    "may abort at exit): see gfnn.train.ddp._import_world_default_users", left)
    return left


def active() -> bool:
    return dist.is_available() and dist.is_initialized() and dist.get_world_size() > 1


def rank() -> int:
    """This process's rank in the active process group; 0 when none is active (also after
    :func:`gfnn.train.train` left the group it joined: see :func:`is_main`)."""
    return dist.get_rank() if active() else 0


def world_size() -> int:
    return dist.get_world_size() if active() else 1


def is_main() -> bool:
    """True on the process that should write results: rank 0 of the active group, or, with no
    group active (before or after ``train``, which joins and leaves the group itself), the
    process torchrun launched as ``RANK`` 0 (every process when not launched by torchrun)."""
    if active():
        return rank() == 0
    return int(os.environ.get("RANK", "0")) == 0


def barrier() -> None:
    if active():
        dist.barrier()


def all_reduce_sum(values: list[float]) -> list[float]:
    """Sum a few float64 scalars over the ranks (identity when not distributed)."""
    if not active():
        return list(values)
    t = torch.tensor(values, dtype=torch.float64)
    dist.all_reduce(t, op=dist.ReduceOp.SUM)
    return t.tolist()


def all_gather_tensor(t: torch.Tensor) -> list[torch.Tensor]:
    """Gather an equally shaped tensor from every rank (a list of one when not distributed)."""
    if not active():
        return [t]
    out = [torch.empty_like(t) for _ in range(world_size())]
    dist.all_gather(out, t.contiguous())
    return out


def free_port() -> int:
    """A TCP port on localhost that was free a moment ago (for spawn-based launches)."""
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]
