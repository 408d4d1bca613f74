"""Time and page faults of quadruped-size training steps, one process per reading.

Used by ``benchmarks/train_memory.py`` and ``tests/train/test_train_memory.py`` to measure
:func:`gfnn.train.memory.retain_freed_memory`. Its malloc settings are process-wide and cannot
be undone, so each reading is a fresh interpreter::

    python -m gfnn.locomotion.train_steps {gfnn_cubic_3x3|mann8} {0|1} STEPS [THREADS] [WARMUP]

prints one JSON line: ``ms_per_step`` and ``faults_per_step`` (minor page faults,
``ru_minflt``) of the ``STEPS`` steps after ``WARMUP`` warm-up steps, and ``applied`` (the
malloc settings :func:`~gfnn.train.memory.retain_freed_memory` applied, None if it was never
called). The models are the locomotion ones (Table 4-1: 210 -> 512 -> 512 -> 351, batch 32, SSE
loss, L2 1.0, dropout 0.3, fused Adam) on random data: the step's buffer sizes, not its
numbers, are what is measured.
"""

from __future__ import annotations

import json
import resource
import sys
import time

MODELS = ("gfnn_cubic_3x3", "mann8")


def measure(model_name: str, retain: bool, steps: int, threads: int = 1, warmup: int = 20,
            examples: int = 4096, grid_smoothness: float = 0.0) -> dict:
    """Train ``model_name`` for ``warmup + steps`` steps in this process; see the module.
    ``grid_smoothness``: the trainer's lambda_s (GFNN only; ``benchmarks/grid_smoothness_cost.py``)."""
    import torch

    from gfnn.locomotion.train import mann_gating_features
    from gfnn.nn.models import GFNN, MANN
    from gfnn.train import Callback, TrainConfig, memory, train

    if model_name not in MODELS:
        raise ValueError(f"model {model_name!r}: expected one of {', '.join(MODELS)}")
    if steps < 1 or warmup < 1:
        raise ValueError(f"steps and warmup must be >= 1, got {steps} and {warmup}")
    torch.set_num_threads(threads)
    marks = (warmup, warmup + steps)

    class Clock(Callback):
        def __init__(self) -> None:
            self.at: dict[int, tuple[float, int]] = {}

        def on_step(self, step: int, loss: float) -> None:
            if step in marks:
                self.at[step] = (time.perf_counter(), resource.getrusage(resource.RUSAGE_SELF).ru_minflt)

    torch.manual_seed(0)
    g = torch.Generator().manual_seed(0)
    data = {"x": torch.randn(examples, 210, generator=g), "y": torch.randn(examples, 351, generator=g)}
    if model_name == "gfnn_cubic_3x3":
        model = GFNN(210, 351, (512, 512), (3, 3), periodic=(False, False), activation="relu", dropout=0.3)
        data["gamma"] = torch.rand(examples, 2, generator=g)
    else:
        model = MANN(210, 351, (512, 512), 8, gating_features=mann_gating_features(), activation="relu",
                     dropout=0.3)
    clock = Clock()
    train(model, data, TrainConfig(steps=marks[1], lr=1e-4, l2=1.0, loss="sse", progress=False, log_every=0,
                                   val_every=0, checkpoint_every=0, retain_memory=retain,
                                   grid_smoothness=grid_smoothness), callbacks=[clock])
    (t0, f0), (t1, f1) = clock.at[marks[0]], clock.at[marks[1]]
    return {"ms_per_step": (t1 - t0) / steps * 1e3, "faults_per_step": (f1 - f0) / steps,
            "applied": memory._applied}


def main(argv: list[str]) -> None:
    if not 3 <= len(argv) <= 5 or argv[1] not in ("0", "1"):
        raise SystemExit("usage: python -m gfnn.locomotion.train_steps {gfnn_cubic_3x3|mann8} {0|1} STEPS [THREADS] [WARMUP]")
    try:
        print(json.dumps(measure(argv[0], argv[1] == "1", *(int(a) for a in argv[2:]))))
    except ValueError as exc:  # a bad model name or count: say what to fix, no traceback
        raise SystemExit(f"gfnn.locomotion.train_steps: {exc}") from None


if __name__ == "__main__":
    main(sys.argv[1:])
