"""Kill a training process with SIGKILL after a checkpoint, resume it, compare with an
uninterrupted run: same final step count, at most one checkpoint interval redone, and
bit-identical parameters."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
from safetensors.torch import load_file

from gfnn.train.logs import read_log

import kill_resume_script

SCRIPT = Path(__file__).with_name("kill_resume_script.py")
STEPS, INTERVAL = 200, 40


def _run(out: Path, sleep: float, resume: bool, params: Path) -> subprocess.Popen:
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    return subprocess.Popen([sys.executable, str(SCRIPT), str(out), str(STEPS), str(sleep),
                             "1" if resume else "0", str(params)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)


def _ckpt_step(out: Path) -> int:
    try:
        return json.loads((out / "checkpoints" / "latest.json").read_text())["step"]
    except (FileNotFoundError, ValueError):
        return 0


@pytest.mark.skipif(not hasattr(signal, "SIGKILL"), reason="needs SIGKILL (POSIX)")
def test_sigkill_then_resume(tmp_path):
    run = _run(tmp_path / "run", 0.015, False, tmp_path / "run.safetensors")
    deadline = time.monotonic() + 300
    while _ckpt_step(tmp_path / "run") < 2 * INTERVAL:   # at least two checkpoints written
        assert run.poll() is None, run.communicate()
        assert time.monotonic() < deadline, "no checkpoint within 300 s"
        time.sleep(0.02)
    run.send_signal(signal.SIGKILL)
    run.wait()
    assert run.returncode == -signal.SIGKILL
    killed_at = int((tmp_path / "run" / "steps.txt").read_text().split()[-1])
    assert killed_at < STEPS, "the run finished before it could be killed"

    res = _run(tmp_path / "run", 0.0, True, tmp_path / "run.safetensors")
    # the uninterrupted reference, in this process (same code, one thread as well), while
    # the resumed subprocess imports torch
    assert f"step={STEPS}" in kill_resume_script.run(tmp_path / "ref", STEPS, 0.0, "0",
                                                     tmp_path / "ref.safetensors")
    out, err = res.communicate(timeout=300)
    assert res.returncode == 0, err
    start = int(out.split("start=")[1].split()[0])
    assert f"step={STEPS}" in out
    assert start % INTERVAL == 0 and start >= 2 * INTERVAL
    assert killed_at - start <= INTERVAL          # lost at most one checkpoint interval
    lines = (tmp_path / "run" / "steps.txt").read_text().split()
    assert lines[killed_at:] == [str(s) for s in range(start + 1, STEPS + 1)]  # redone from start

    a, b = load_file(tmp_path / "ref.safetensors"), load_file(tmp_path / "run.safetensors")
    for k in a:
        assert torch.equal(a[k], b[k]), k
    rows = read_log(tmp_path / "run" / "train_log.csv")
    ref_rows = read_log(tmp_path / "ref" / "train_log.csv")
    assert [r["step"] for r in rows] == [r["step"] for r in ref_rows] == list(range(20, 201, 20))
    assert [r["loss"] for r in rows] == [r["loss"] for r in ref_rows]
