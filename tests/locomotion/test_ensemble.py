"""Several seeds in one process: members equal the single models, steps equal single steps."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
import torch

from gfnn.locomotion.ensemble import SeedEnsemble, ensemble_l2, ensemble_loss
from gfnn.locomotion.train import LocomotionTrainConfig, build_model


def _models(kind, seeds, dropout=0.0):
    cfg = LocomotionTrainConfig(model=kind, hidden=(16, 16), gating_hidden=(4, 4), dropout=dropout)
    return [build_model(replace(cfg, seed=s)) for s in seeds]


def _batch(n=12, seed=0):
    g = torch.Generator().manual_seed(seed)
    return torch.randn(n, 210, generator=g), torch.rand(n, 2, generator=g), torch.randn(n, 351, generator=g)


@pytest.mark.parametrize("kind", ["gfnn", "mann8", "mlp"])
def test_members_equal_the_models_they_were_built_from(kind):
    ms = _models(kind, (0, 1, 2))
    ens = SeedEnsemble(ms).eval()
    x, g, _ = _batch()
    with torch.no_grad():
        out = ens(x, g)
        for i, m in enumerate(ms):
            ref = m.eval()(x, g) if kind == "gfnn" else m.eval()(x)
            torch.testing.assert_close(out[i], ref, rtol=1e-5, atol=1e-5)
            mi = ens.member(i)
            for (n, p), (_, q) in zip(mi.named_parameters(), m.named_parameters()):
                torch.testing.assert_close(p, q)
    assert not torch.equal(out[0], out[1])


@pytest.mark.parametrize("kind,reading", [("gfnn", "mean"), ("mann8", "mean"), ("gfnn", "sum")])
def test_an_ensemble_step_is_each_members_own_step(kind, reading):
    """With dropout off and the same batches, training the ensemble (L2 scaled by
    ensemble_l2: x S for the mean reading, as it is for the sum) moves every member exactly as
    training it alone (train_seeds scaled by S under both readings: 2x too strong for "sum")."""
    from gfnn.train import TrainConfig, train

    x, g, y = _batch(64)
    data = {"x": x, "y": y, **({"gamma": g} if kind == "gfnn" else {})}
    cfg = TrainConfig(steps=3, batch_size=8, lr=1e-2, l2=1.0 if reading == "mean" else 1e-3, l2_reading=reading,
                      loss="sse", seed=5, progress=False, log_every=0, val_every=0, checkpoint_every=0)
    ms = _models(kind, (0, 1))
    ens = SeedEnsemble(ms)
    train(ens, data, cfg.replace(l2=ensemble_l2(cfg.l2, reading, 2)), loss=ensemble_loss("sse"))
    for i, m in enumerate(_models(kind, (0, 1))):
        train(m, data, cfg)
        for (n, p), (_, q) in zip(ens.member(i).named_parameters(), m.named_parameters()):
            # atol: Adam (lr 1e-2) turns float rounding of a near-zero gradient into ~1e-6
            # moves; a wrong step would be off by ~lr
            torch.testing.assert_close(p, q, rtol=1e-4, atol=1e-5, msg=n)


def test_grid_smoothness_gives_each_member_its_own_step():
    """With grid smoothness on (the same lambda_s, not scaled by the size), the ensemble moves
    every GFNN member exactly as training it alone; an ensemble of MANNs refuses it."""
    from gfnn.train import ConfigError, TrainConfig, train

    x, g, y = _batch(64)
    cfg = TrainConfig(steps=3, batch_size=8, lr=1e-2, l2=1.0, grid_smoothness=500.0, loss="sse", seed=5,
                      progress=False, log_every=0, val_every=0, checkpoint_every=0)
    ens = SeedEnsemble(_models("gfnn", (0, 1)))
    with torch.no_grad():   # the value is the members' sum
        torch.testing.assert_close(ens.grid_smoothness(), sum(m.grid_smoothness() for m in _models("gfnn", (0, 1))))
    train(ens, {"x": x, "y": y, "gamma": g}, cfg.replace(l2=2.0), loss=ensemble_loss("sse"))
    moved = False
    for i, m in enumerate(_models("gfnn", (0, 1))):
        plain = _models("gfnn", (i,))[0]
        train(m, {"x": x, "y": y, "gamma": g}, cfg)
        train(plain, {"x": x, "y": y, "gamma": g}, cfg.replace(grid_smoothness=0.0))
        for (n, p), (_, q), (_, r) in zip(ens.member(i).named_parameters(), m.named_parameters(),
                                          plain.named_parameters()):
            torch.testing.assert_close(p, q, rtol=1e-4, atol=1e-5, msg=n)
            moved |= not torch.allclose(q, r, rtol=1e-4, atol=1e-5)
    assert moved   # the penalty changed the steps (so the equality above is not the plain steps')
    with pytest.raises(ConfigError, match="grid smoothness needs GFNN members"):
        train(SeedEnsemble(_models("mann8", (0, 1))), {"x": x, "y": y}, cfg, loss=ensemble_loss("sse"))


def test_train_seeds_cli_writes_one_model_per_seed(tmp_path):
    from typer.testing import CliRunner

    from gfnn.locomotion.cli import app
    from gfnn.runtime import load_runtime

    r = CliRunner(env={"COLUMNS": "200"}).invoke(app, ["train", "--model", "gfnn", "--seeds", "0,3", "--steps", "4", "--out",
                                 str(tmp_path), "--minutes", "0.4", "--test-minutes", "0.2", "--hidden", "8,8",
                                 "--kde-n", "300", "--no-progress", "--val-every", "2", "--checkpoint-every", "2"])
    assert r.exit_code == 0, r.output + repr(r.exception)
    outs = [load_runtime(tmp_path / f"seed{s}" / "model.json") for s in (0, 3)]
    x = np.asarray(outs[0].header["meta"]["locomotion"]["initial_input"], np.float32)
    a, b = outs[0].predict(x), outs[1].predict(x)
    assert a.shape == (351,) and not np.allclose(a, b)
    run = json.loads((tmp_path / "seed3" / "run.json").read_text())
    assert run["ensemble"] == [0, 3] and run["config"]["seed"] == 3 and run["steps"] == 4
    assert (tmp_path / "ensemble" / "checkpoints").is_dir()
