"""What the trainer does with a user's data and models as they come (review 5): targets of
the wrong shape, numpy float64 arrays, non-finite rows, missing keys, one data dict for GFNN
and its baselines, a resume into a model configured otherwise, loading a checkpoint's
weights, checkpoint paths, config types, TOML keys outside [train], rank after torchrun."""

from __future__ import annotations

import numpy as np
import pytest
import torch

import gfnn
from gfnn.train import (CheckpointError, ConfigError, TrainConfig, evaluate, load_checkpoint, load_config,
                        restore_model, train)
from gfnn.train import ddp

QUIET = dict(progress=False, log_every=0, val_every=0)


def _data(n=256, out=1, seed=0, numpy=False):
    rng = np.random.default_rng(seed)
    x, g = rng.normal(size=(n, 3)), rng.random((n, 2))
    y = np.sin(x[:, :out]) + g[:, :1]
    if numpy:
        return {"x": x, "gamma": g, "y": y}     # float64, as numpy makes them
    return {k: torch.as_tensor(v, dtype=torch.float32) for k, v in {"x": x, "gamma": g, "y": y}.items()}


def _gfnn(seed=0, **kw):
    torch.manual_seed(seed)
    return gfnn.GFNN(3, 1, hidden=(8,), grid_sizes=(3, 3), **kw)


@pytest.mark.parametrize("loss", ["mse", "sse"])
def test_a_target_of_another_shape_is_refused(loss):
    """(N,) against a (N, 1) prediction would broadcast to (B, B) and train on nonsense."""
    d = _data()
    d["y"] = d["y"][:, 0]
    with pytest.raises(ValueError, match=r"prediction has shape \(32, 1\) but the target batch\['y'\] \(32,\).*reshape"):
        train(_gfnn(), d, TrainConfig(steps=2, loss=loss, **QUIET))
    with pytest.raises(ValueError, match="target"):
        evaluate(_gfnn(), d)
    d["y"] = torch.zeros(256, 2)
    with pytest.raises(ValueError, match=r"\(32, 1\) but the target batch\['y'\] \(32, 2\)"):
        train(_gfnn(), d, TrainConfig(steps=2, **QUIET))


def test_numpy_float64_data_trains_like_float32():
    cfg = TrainConfig(steps=30, **QUIET)
    a, b = _gfnn(), _gfnn()
    ra = train(a, _data(numpy=True), cfg)
    rb = train(b, _data(), cfg)
    assert ra.loss == pytest.approx(rb.loss, rel=1e-5)
    assert all(torch.equal(p, q) for p, q in zip(a.parameters(), b.parameters()))


def test_a_non_finite_row_is_named_before_training():
    d = _data()
    d["gamma"][5, 1] = float("nan")
    with pytest.raises(ValueError, match=r"data\['gamma'\] row 5 is not finite .*1 such row"):
        train(_gfnn(), d, TrainConfig(steps=2, **QUIET))
    d = _data()
    d["x"][7] = float("inf")
    d["x"][9, 0] = float("nan")
    with pytest.raises(ValueError, match=r"data\['x'\] row 7 is not finite .*2 such row"):
        train(_gfnn(), d, TrainConfig(steps=2, **QUIET))
    v = _data()
    v["y"][3] = float("nan")
    with pytest.raises(ValueError, match=r"val_data\['y'\] row 3"):
        train(_gfnn(), _data(), TrainConfig(steps=2, **QUIET), val_data=v)


def test_missing_keys_are_named():
    d = _data()
    del d["y"]
    with pytest.raises(ValueError, match=r"data has no 'y'.*\['gamma', 'x'\]"):
        train(_gfnn(), d, TrainConfig(steps=2, **QUIET))
    d = _data()
    del d["gamma"]
    with pytest.raises(ValueError, match=r"GFNN needs the grid coordinates: the data has no 'gamma'"):
        train(_gfnn(), d, TrainConfig(steps=2, **QUIET))


def test_one_data_dict_trains_gfnn_mann_and_mlp():
    """The baselines ignore the gamma key (takes_gamma = False) instead of taking it as a
    MANN strategy (a crash) or an extra argument."""
    d = _data()
    for m in (_gfnn(), gfnn.MANN(3, 1, hidden=(8,), num_experts=4, gating_features=[0, 1]), gfnn.MLP(3, 1, hidden=(8,))):
        r = train(m, d, TrainConfig(steps=20, **QUIET))
        assert np.isfinite(r.loss)
    with pytest.raises(TypeError, match="MANN takes no gamma"):
        gfnn.MANN(3, 1, hidden=(8,), num_experts=4, gating_features=[0])(d["x"], d["gamma"])


def test_resume_into_a_model_configured_otherwise_is_refused(tmp_path):
    cfg = TrainConfig(steps=10, checkpoint_every=10, **QUIET)
    train(_gfnn(), _data(), cfg, out_dir=tmp_path)
    more = cfg.replace(steps=20)
    with pytest.raises(CheckpointError, match=r"configured otherwise.*periodic: checkpoint \[False, False\] vs now \[True, True\]"):
        train(_gfnn(periodic=True), _data(), more, out_dir=tmp_path, resume=True)
    with pytest.raises(CheckpointError, match=r"activation: checkpoint 'relu' vs now 'tanh'"):
        train(_gfnn(activation="tanh"), _data(), more, out_dir=tmp_path, resume=True)
    assert train(_gfnn(), _data(), more, out_dir=tmp_path, resume=True).step == 20   # the same model resumes


def test_restore_model_and_the_paths_load_checkpoint_takes(tmp_path):
    m = _gfnn()
    res = train(m, _data(), TrainConfig(steps=10, checkpoint_every=5, **QUIET), out_dir=tmp_path)
    for where in (res.checkpoint, tmp_path, tmp_path / "checkpoints", tmp_path / "checkpoints" / "latest.json",
                  res.checkpoint.with_suffix(".json")):
        assert load_checkpoint(where).step == 10, where
    fresh = _gfnn(seed=1)
    assert restore_model(fresh, tmp_path) == 10
    assert all(torch.equal(p, q) for p, q in zip(fresh.parameters(), m.parameters()))
    assert restore_model(_gfnn(seed=2), tmp_path / "checkpoints" / "step-00000005.json") == 5
    with pytest.raises(CheckpointError, match="configured otherwise.*dropout"):
        restore_model(_gfnn(dropout=0.5), tmp_path)


@pytest.mark.parametrize("kw, match", [
    (dict(steps=1.5), "steps: must be a whole number, got 1.5"),
    (dict(steps="100"), "steps: must be a whole number"),
    (dict(fused="no"), "fused: must be True or False"),
    (dict(l2=float("inf")), "l2: must be a finite number"),
    (dict(lr="1e-3"), "lr: must be a finite number"),
    (dict(seed=True), "seed: must be a whole number"),
])
def test_config_values_of_the_wrong_kind_are_refused(kw, match):
    with pytest.raises(ConfigError, match=match):
        TrainConfig(**kw)
    assert TrainConfig(steps=np.int64(5), lr=np.float32(1e-3)).steps == 5


def test_toml_options_outside_the_train_table_are_an_error(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text("# mine\nsteps = 10\nlr = 1e-4\n")
    with pytest.raises(ConfigError, match=r"c\.toml:2: field 'steps': training options go in the \[train\] table"):
        load_config(p)
    p.write_text("[model]\nhidden = [8]\n")
    with pytest.warns(UserWarning, match=r"c\.toml: no \[train\] table: the training defaults are used"):
        assert load_config(p) == TrainConfig()                 # no table, nothing misplaced: defaults
    p.write_text("[train]\nsteps = 10\n")
    assert load_config(p).steps == 10


def test_is_main_after_train_left_the_group(monkeypatch):
    """With no process group (train joins and leaves it), is_main falls back on torchrun's RANK."""
    assert not ddp.active()
    monkeypatch.setenv("RANK", "1")
    assert ddp.rank() == 0 and not ddp.is_main()
    monkeypatch.setenv("RANK", "0")
    assert ddp.is_main()
    monkeypatch.delenv("RANK")
    assert ddp.is_main()


def test_a_diverging_run_says_the_data_were_finite_and_names_the_last_checkpoint(tmp_path):
    cfg = TrainConfig(steps=400, lr=1e6, checkpoint_every=1, fused=False, **QUIET)
    with pytest.raises(FloatingPointError, match=r"at step \d+: the data are finite \(checked\), so the optimisation "
                                                 r"diverged \(try a lower lr, or grad_clip\); the model holds the weights before that step; "
                                                 r"step-\d+\.safetensors"):
        train(model := gfnn.MLP(3, 1, hidden=(64, 64)), _data(), cfg, out_dir=tmp_path)
    # checked before the optimiser's step: the model keeps the last finite weights it had
    assert all(torch.isfinite(p).all() for p in model.parameters())
