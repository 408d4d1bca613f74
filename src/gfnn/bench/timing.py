"""Interleaved timing: the one way our benchmarks and Table 4-1 time callables against each other.

On a noisy machine (other processes, frequency changes) the absolute time of a callable drifts
over a run; timing every callable in each round, in alternating order, makes that drift fall
on all of them alike, so ratios between callables of the same round are far more stable than
their absolute times.
"""

from __future__ import annotations

import time
from typing import Callable, Hashable, Mapping

import numpy as np


def interleaved_calls(fns: Mapping[Hashable, Callable[[], object]], rounds: int, calls: int,
                      warmup: int = 1, rewarm: int = 0) -> dict[Hashable, list[np.ndarray]]:
    """Seconds of every timed call, per round: ``{name: [array of calls] * rounds}``.

    ``warmup`` untimed calls of each callable before the first round; in each round, every
    callable in turn (the order reversed every other round) gets ``rewarm`` untimed calls and
    then ``calls`` timed ones (each timed on its own).
    """
    if rounds < 1 or calls < 1:
        raise ValueError(f"rounds and calls must be >= 1, got {rounds} and {calls}")
    for f in fns.values():
        for _ in range(warmup):
            f()
    out: dict[Hashable, list[np.ndarray]] = {k: [] for k in fns}
    order = list(fns)
    for r in range(rounds):
        for k in (order if r % 2 == 0 else order[::-1]):
            f = fns[k]
            for _ in range(rewarm):
                f()
            ts = np.empty(calls)
            for i in range(calls):
                t0 = time.perf_counter()
                f()
                ts[i] = time.perf_counter() - t0
            out[k].append(ts)
    return out
