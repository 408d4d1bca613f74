"""gfnn.bench.timing.interleaved_calls: call counts, alternating order, per-call times."""

from __future__ import annotations

import time

import numpy as np
import pytest

from gfnn.bench.timing import interleaved_calls


def test_counts_order_and_shapes():
    log = []
    fns = {k: (lambda k=k: log.append(k)) for k in "abc"}
    out = interleaved_calls(fns, rounds=3, calls=2, warmup=1, rewarm=1)
    # warm-up once each, then per round each callable: 1 untimed + 2 timed, order reversed on odd rounds
    assert log == list("abc") + list("aaabbbccc") + list("cccbbbaaa") + list("aaabbbccc")
    assert set(out) == set("abc") and all(len(v) == 3 and all(r.shape == (2,) for r in v) for v in out.values())


def test_each_call_is_timed_on_its_own():
    out = interleaved_calls({"slow": lambda: time.sleep(0.05), "fast": lambda: None}, rounds=2, calls=3, warmup=0)
    assert all((r >= 0.049).all() for r in out["slow"])
    # a no-op is timed alone, not with the sleep before it: the median call is far below the sleep
    # (the median, so that one preemption on a loaded machine cannot fail the test)
    fast = np.concatenate(out["fast"])
    assert np.median(fast) < 0.005 and fast.shape == (6,)


@pytest.mark.parametrize("rounds,calls", [(0, 1), (1, 0)])
def test_rejects_empty_schedules(rounds, calls):
    with pytest.raises(ValueError, match="rounds and calls"):
        interleaved_calls({"a": lambda: None}, rounds=rounds, calls=calls)
