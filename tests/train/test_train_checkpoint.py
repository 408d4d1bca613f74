from __future__ import annotations

import json

import pytest
import torch

from gfnn.train import CheckpointError, TrainConfig, load_checkpoint, train
from gfnn.train.checkpoint import (atomic_write_bytes, latest_checkpoint, pack_optimizer,
                                   save_checkpoint, unpack_optimizer)

from train_helpers import make_data, make_model

FAST = dict(progress=False, log_every=10, val_every=0, checkpoint_every=10)


def test_atomic_write_replaces_and_leaves_no_temp(tmp_path):
    p = tmp_path / "a" / "f.bin"
    atomic_write_bytes(p, b"one")
    atomic_write_bytes(p, b"two")
    assert p.read_bytes() == b"two"
    assert [q.name for q in p.parent.iterdir()] == ["f.bin"]


def test_pruning_keeps_the_checkpoint_latest_names(tmp_path):
    """A leftover checkpoint *after* the current one (a crash between writing step 3000 and
    moving latest.json) used to outrank it: with keep=1 the one just written was deleted and
    latest.json dangled. Leftovers go first; stray tensor files are pruned too."""
    t = {"model/w": torch.zeros(2)}
    save_checkpoint(tmp_path, 2000, t, {"config": {}}, keep=1)
    ck = tmp_path / "checkpoints"
    (ck / "step-00003000.json").write_text("{}")               # the crash's leftovers
    (ck / "step-00003000.safetensors").write_bytes(b"x")
    (ck / "step-00004000.safetensors").write_bytes(b"x")       # a tensor file without its metadata
    save_checkpoint(tmp_path, 2500, t, {"config": {}}, keep=1)
    assert sorted(q.name for q in ck.iterdir()) == ["latest.json", "step-00002500.json", "step-00002500.safetensors"]
    assert latest_checkpoint(tmp_path).name == "step-00002500.json"


def test_checkpoint_contents_and_pruning(tmp_path):
    m = make_model(0)
    train(m, make_data(64), TrainConfig(steps=35, keep_checkpoints=2, **FAST), out_dir=tmp_path)
    names = sorted(q.name for q in (tmp_path / "checkpoints").iterdir())
    assert names == ["latest.json", "step-00000030.json", "step-00000030.safetensors",
                     "step-00000035.json", "step-00000035.safetensors"]
    ck = load_checkpoint(tmp_path)
    assert ck.step == 35 and ck.meta["config"]["steps"] == 35
    for k, v in m.state_dict().items():
        assert torch.equal(ck.tensors[f"model/{k}"], v)
    assert ck.tensors["rng/batch"].dtype == torch.uint8
    assert ck.tensors["rng/torch/rank0"].dtype == torch.uint8
    assert {"optim/0/exp_avg", "optim/0/exp_avg_sq", "optim/0/step"} <= set(ck.tensors)
    assert float(ck.tensors["optim/0/step"]) == 35.0
    assert ck.meta["log"] == {"csv": "train_log.csv", "rows": 4, "last_step": 35}
    # pure JSON + safetensors: nothing pickled
    assert not any(q.suffix in (".pt", ".pkl", ".pth") for q in tmp_path.rglob("*"))


def test_corrupt_truncated_and_missing_checkpoints_raise(tmp_path):
    train(make_model(0), make_data(64), TrainConfig(steps=10, **FAST), out_dir=tmp_path)
    meta = latest_checkpoint(tmp_path)
    tfile = meta.with_suffix(".safetensors")
    blob = tfile.read_bytes()
    tfile.write_bytes(blob[: len(blob) // 2])
    with pytest.raises(CheckpointError, match="truncated or corrupt"):
        load_checkpoint(tmp_path)
    with pytest.raises(CheckpointError, match="truncated or corrupt"):
        train(make_model(0), make_data(64), TrainConfig(steps=20, **FAST), out_dir=tmp_path,
              resume=True)
    tfile.write_bytes(blob[:-1] + bytes([blob[-1] ^ 1]))
    with pytest.raises(CheckpointError, match="sha256"):
        load_checkpoint(meta)
    tfile.unlink()
    with pytest.raises(CheckpointError, match="missing"):
        load_checkpoint(meta)
    meta.write_text("{not json")
    with pytest.raises(CheckpointError, match="corrupt checkpoint metadata"):
        load_checkpoint(meta)
    with pytest.raises(CheckpointError, match="no checkpoint"):
        load_checkpoint(tmp_path / "nothing_here")


def test_malformed_checkpoint_metadata_names_the_field(tmp_path):
    """Metadata that parses as JSON but is not a checkpoint's (a list, a missing or ill-typed
    field) is a CheckpointError naming the file and the field, not a KeyError/AttributeError."""
    save_checkpoint(tmp_path, 3, {"w": torch.zeros(2)}, {})
    meta = latest_checkpoint(tmp_path)
    good = json.loads(meta.read_text())
    assert load_checkpoint(meta).step == 3
    meta.write_text("[1, 2]")
    with pytest.raises(CheckpointError, match=r"step-.*\.json: checkpoint metadata is not a JSON object"):
        load_checkpoint(meta)
    for key, value in (("tensors_file", None), ("tensors_bytes", "12"), ("step", 2.5)):
        bad = {k: v for k, v in {**good, key: value}.items() if v is not None}
        meta.write_text(json.dumps(bad))
        with pytest.raises(CheckpointError, match=rf"step-.*\.json: field '{key}'"):
            load_checkpoint(meta)


def test_model_mismatch_is_reported(tmp_path):
    train(make_model(0), make_data(64), TrainConfig(steps=10, **FAST), out_dir=tmp_path)
    with pytest.raises(CheckpointError, match="does not match the model.*shape mismatch"):
        train(make_model(0, hidden=8), make_data(64), TrainConfig(steps=20, **FAST),
              out_dir=tmp_path, resume=True)


def test_optimizer_round_trip_exact(tmp_path):
    m = make_model(0)
    opt = torch.optim.Adam(m.parameters(), lr=1e-2, fused=True)
    for _ in range(3):
        opt.zero_grad()
        m(torch.randn(8, 2)).pow(2).mean().backward()
        opt.step()
    tensors, meta = pack_optimizer(opt)
    save_checkpoint(tmp_path, 3, tensors, {"optimizer": meta})
    ck = load_checkpoint(tmp_path)
    m2 = make_model(0)
    opt2 = torch.optim.Adam(m2.parameters(), lr=1.0, fused=True)
    unpack_optimizer(opt2, ck.tensors, json.loads(json.dumps(ck.meta["optimizer"])))
    assert opt2.param_groups[0]["lr"] == 1e-2
    for i, st in opt.state_dict()["state"].items():
        for k, v in st.items():
            assert torch.equal(v, opt2.state_dict()["state"][i][k]), (i, k)
    # restored into an optimizer built otherwise (fused Adam fell back to foreach this session):
    # the checkpoint's hyper-parameters, this optimizer's implementation flags; it steps as fused
    m3 = make_model(0)
    opt3 = torch.optim.Adam(m3.parameters(), lr=1.0, foreach=True)
    unpack_optimizer(opt3, ck.tensors, json.loads(json.dumps(ck.meta["optimizer"])))
    assert opt3.param_groups[0]["lr"] == 1e-2 and not opt3.param_groups[0]["fused"]
    assert opt3.param_groups[0]["foreach"] is True
    m2.load_state_dict(m.state_dict())
    m3.load_state_dict(m.state_dict())
    x = torch.randn(8, 2)
    for mm, oo in ((m2, opt2), (m3, opt3)):
        mm.eval()   # no dropout: the same gradients
        oo.zero_grad()
        mm(x).pow(2).mean().backward()
        oo.step()
    for p2, p3 in zip(m2.parameters(), m3.parameters()):
        torch.testing.assert_close(p2, p3, rtol=1e-5, atol=1e-6)


def test_fresh_start_clears_an_earlier_runs_checkpoints(tmp_path, caplog):
    train(make_model(0), make_data(64), TrainConfig(steps=50, **FAST), out_dir=tmp_path)
    with caplog.at_level("WARNING", logger="gfnn.train"):
        train(make_model(0), make_data(64), TrainConfig(steps=15, **FAST), out_dir=tmp_path)
    assert "removed" in caplog.text
    names = sorted(q.name for q in (tmp_path / "checkpoints").iterdir())
    assert names == ["latest.json", "step-00000010.json", "step-00000010.safetensors",
                     "step-00000015.json", "step-00000015.safetensors"]
    assert load_checkpoint(tmp_path).step == 15
