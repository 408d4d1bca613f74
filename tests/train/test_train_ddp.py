"""Two-process DDP on CPU (gloo) through torchrun: replicas agree exactly, only rank 0
writes, and a step on the sharded global batch equals a single-process step (float tol.)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest
import torch
from safetensors.torch import load_file

import torch.distributed as dist

pytestmark = pytest.mark.skipif(not dist.is_available() or not dist.is_gloo_available(),
                                reason="torch.distributed with gloo is not available")


def _json_line(out: str) -> dict:
    return json.loads([ln for ln in out.splitlines() if ln.startswith("{")][-1])


def test_torchrun_two_processes_agree(tmp_path, capsys):
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    common = ["-m", "gfnn.train.ddp_check", "--steps", "12", "--dropout", "0"]
    two = subprocess.Popen(
        [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node=2",
         *common, "--out", str(tmp_path / "out"), "--dump", str(tmp_path / "two")],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    # the 1-process reference runs here while torchrun starts up
    from gfnn.train import ddp_check

    assert ddp_check.main(common[2:] + ["--dump", str(tmp_path / "one")]) == 0
    out, err = two.communicate(timeout=300)
    assert two.returncode == 0, out[-2000:] + "\n" + err[-3000:]
    res = _json_line(out)
    assert res["world_size"] == 2 and res["steps"] == 12 and res["agree"] is True
    assert res["max_abs_diff"] == 0.0
    # leaving the group freed it: no gloo thread outlives it into interpreter shutdown, where
    # one aborted the process after the work was done (gfnn.train.ddp._import_world_default_users)
    if res["gloo_threads_after_leave"] is not None:
        assert res["gloo_threads_after_leave"] == 0
    r0 = load_file(tmp_path / "two" / "rank0.safetensors")
    r1 = load_file(tmp_path / "two" / "rank1.safetensors")
    for k in r0:
        assert torch.equal(r0[k], r1[k]), k
    # only rank 0 wrote: one CSV with one row per log step, checkpoints at 10 and 12
    rows = (tmp_path / "out" / "train_log.csv").read_text().splitlines()
    assert [r.split(",")[0] for r in rows[1:]] == ["5", "10", "12"]
    assert sorted(p.name for p in (tmp_path / "out" / "checkpoints").glob("*.json")) == [
        "latest.json", "step-00000010.json", "step-00000012.json"]
    # global batch = config batch: 2 x 16 rows with averaged gradients == 1 x 32 rows.
    # Sharded: at step 1 (same parameters everywhere) the ranks' losses differ, each on its own
    # 16 rows, and their mean is the 1-process loss on all 32; so the replicas' agreement
    # below is the gradient all-reduce, not two processes doing the same thing alone.
    ref = _json_line(capsys.readouterr().out)
    assert ref["world_size"] == 1 and len(ref["first_losses"]) == 1
    l0, l1 = res["first_losses"]
    assert abs(l0 - l1) > 1e-4 * max(abs(l0), abs(l1))
    assert (l0 + l1) / 2 == pytest.approx(ref["first_losses"][0], rel=1e-6)
    single = load_file(tmp_path / "one" / "rank0.safetensors")
    for k in r0:
        torch.testing.assert_close(r0[k], single[k], rtol=0, atol=1e-5)
        assert not torch.equal(r0[k], torch.zeros_like(r0[k]))


def test_torchrun_train_joins_and_leaves_the_group_and_frees_it():
    """The apps' path: ``train`` joins the group itself and leaves it at the end; no gloo
    thread outlives it on any rank (each rank's exit status says so)."""
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    two = subprocess.run(
        [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node=2",
         "-m", "gfnn.train.ddp_check", "--steps", "4", "--train-joins"],
        capture_output=True, text=True, env=env, timeout=300)
    assert two.returncode == 0, two.stdout[-2000:] + "\n" + two.stderr[-3000:]
    res = _json_line(two.stdout)
    assert res["world_size"] == 2 and res["steps"] == 4 and "agree" not in res
    if res["gloo_threads_after_leave"] is not None:
        assert res["gloo_threads_after_leave"] == 0
    assert "outlived the process group" not in two.stderr
