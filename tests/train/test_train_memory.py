"""gfnn.train.memory: training steps reuse freed buffers instead of faulting them in again."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc mallopt is Linux-only")

# One process per reading: malloc settings are process-wide and cannot be undone.
SCRIPT = r"""
import json, resource, sys, torch
torch.set_num_threads(1)
from gfnn.nn.models import GFNN
from gfnn.train import Callback, TrainConfig, train
from gfnn.train import memory

class Faults(Callback):
    def __init__(self): self.at = {}
    def on_step(self, step, loss):
        if step in (10, 30): self.at[step] = resource.getrusage(resource.RUSAGE_SELF).ru_minflt

torch.manual_seed(0)
# the locomotion GFNN's size (thesis 4.4.3): its middle-layer gradient is a 9.4 MB buffer
model = GFNN(210, 351, (512, 512), (3, 3), periodic=(True, False), dropout=0.3)
g = torch.Generator().manual_seed(0)
data = {"x": torch.randn(256, 210, generator=g), "gamma": torch.rand(256, 2, generator=g),
        "y": torch.randn(256, 351, generator=g)}
cb = Faults()
train(model, data, TrainConfig(steps=30, progress=False, log_every=0, val_every=0,
                               checkpoint_every=0, retain_memory=sys.argv[1] == "1"), callbacks=[cb])
print(json.dumps({"faults_per_step": (cb.at[30] - cb.at[10]) / 20, "applied": memory._applied}))
"""


def _python(args: list[str], env: dict | None = None) -> dict:
    # glibc's own defaults: no malloc variables, tunables or preloaded allocator from outside
    e = {k: v for k, v in os.environ.items()
         if not k.startswith("MALLOC_") and k not in ("GLIBC_TUNABLES", "LD_PRELOAD")}
    e.update(env or {})
    out = subprocess.run([sys.executable, *args], env=e, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


def _run(retain: bool) -> dict:
    return _python(["-c", SCRIPT, "1" if retain else "0"])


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


def test_idempotent(monkeypatch):
    from gfnn.train import memory

    monkeypatch.setattr(memory, "_applied", {"MALLOC_TOP_PAD_": 1})
    assert memory.retain_freed_memory() == {"MALLOC_TOP_PAD_": 1}
