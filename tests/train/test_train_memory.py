"""gfnn.train.memory: training steps reuse freed buffers instead of faulting them in again."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc mallopt is Linux-only")

# One process per reading (gfnn.locomotion.train_steps): malloc settings are process-wide and cannot
# be undone. The locomotion GFNN's size (thesis 4.4.3): its middle-layer gradient is a 9.4 MB buffer.


def _python(args: list[str], env: dict | None = None) -> dict:
    # glibc's own defaults: no malloc variables, tunables or preloaded allocator from outside
    e = {k: v for k, v in os.environ.items()
         if not k.startswith("MALLOC_") and k not in ("GLIBC_TUNABLES", "LD_PRELOAD")}
    e.update(env or {})
    out = subprocess.run([sys.executable, *args], env=e, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


def _run(retain: bool) -> dict:
    return _python(["-m", "gfnn.locomotion.train_steps", "gfnn_cubic_3x3", "1" if retain else "0", "20", "1", "10"])


def _applied(env: dict) -> dict:
    return _python(["-c", "import json; from gfnn.train import memory; "
                          "print(json.dumps(memory.retain_freed_memory()))"], env)


def test_retained_memory_stops_the_per_step_page_faults():
    on, off = _run(True), _run(False)
    assert set(on["applied"]) == {"MALLOC_MMAP_THRESHOLD_", "MALLOC_TRIM_THRESHOLD_", "MALLOC_TOP_PAD_"}
    assert off["applied"] is None  # never called
    # measured here: 0-25 faults per step retained, 1 100-4 900 (4-19 MB re-faulted) by glibc's default
    assert on["faults_per_step"] < 200, on
    if off["faults_per_step"] < 500:
        pytest.skip(f"this C library's default allocator does not re-fault ({off}): nothing to fix here")
    assert off["faults_per_step"] > 10 * max(on["faults_per_step"], 1.0), (on, off)


def test_a_variable_the_user_set_is_left_alone():
    assert set(_applied({"MALLOC_TOP_PAD_": "0"})) == {"MALLOC_MMAP_THRESHOLD_", "MALLOC_TRIM_THRESHOLD_"}


def test_glibc_malloc_tunables_turn_it_off():
    assert _applied({"GLIBC_TUNABLES": "glibc.malloc.trim_threshold=0"}) == {}
    assert len(_applied({"GLIBC_TUNABLES": "glibc.rtld.optional_static_tls=512"})) == 3   # not malloc


def test_idempotent():
    # a second call returns the first call's settings, even where the environment changed between
    # them (glibc read the environment once, at start-up; the first call already set the values)
    out = _python(["-c", "import json, os; from gfnn.train import memory; a = memory.retain_freed_memory(); "
                         "os.environ['MALLOC_TOP_PAD_'] = '0'; b = memory.retain_freed_memory(); "
                         "print(json.dumps({'a': a, 'b': b}))"])
    assert len(out["a"]) == 3 and out["b"] == out["a"]
