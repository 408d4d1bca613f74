"""The trainer on the library's own models (GFNN with gamma, MANN, MLP)."""

from __future__ import annotations

import pytest
import torch

import gfnn
from gfnn.train import Callback, TrainConfig, evaluate, regularised_parameters, train

from train_helpers import assert_identical, params_of

FAST = dict(progress=False, log_every=20, val_every=40, checkpoint_every=40)


def ackley_data(n: int, seed: int) -> dict[str, torch.Tensor]:
    """2-D Ackley on [-2, 2]^2; gamma = sigmoid of the normalised inputs (§4.1)."""
    g = torch.Generator().manual_seed(seed)
    x = torch.rand(n, 2, generator=g) * 4 - 2
    r = torch.sqrt(0.5 * (x ** 2).sum(1, keepdim=True))
    c = 0.5 * torch.cos(2 * torch.pi * x).sum(1, keepdim=True)
    y = -20 * torch.exp(-0.2 * r) - torch.exp(c) + torch.e + 20
    xn = x / (4 / 12 ** 0.5)   # uniform [-2, 2]: std = 4 / sqrt(12)
    return {"x": xn, "gamma": torch.sigmoid(xn), "y": (y - 4.0) / 2.0}


def small_gfnn(seed: int = 0, dropout: float = 0.1) -> torch.nn.Module:
    torch.manual_seed(seed)
    return gfnn.GFNN(2, 1, hidden=(16, 16), grid_sizes=(3, 3), periodic=False, dropout=dropout)


class Crash(Callback):
    def on_step(self, step, loss):
        if step == 95:
            raise KeyboardInterrupt


def test_gfnn_crash_resume_bit_identical(tmp_path):
    data, val = ackley_data(400, 0), ackley_data(128, 1)
    cfg = TrainConfig(steps=130, lr=3e-3, l2=1.0, **FAST)
    ref = small_gfnn()
    train(ref, data, cfg, val_data=val, out_dir=tmp_path / "ref")
    with pytest.raises(KeyboardInterrupt):
        train(small_gfnn(), data, cfg, val_data=val, out_dir=tmp_path / "run", callbacks=[Crash()])
    res = train(small_gfnn(5), data, cfg, val_data=val, out_dir=tmp_path / "run", resume=True)
    assert res.start_step == 80 and res.step == 130
    assert_identical(params_of(ref), params_of(res.model))


def test_gfnn_learns_and_l2_covers_expert_weights_only():
    data, val = ackley_data(1000, 0), ackley_data(256, 1)
    m = small_gfnn(dropout=0.0)
    before = evaluate(m, val)
    res = train(m, data, TrainConfig(steps=300, lr=3e-3, l2=1.0, **FAST), val_data=val)
    assert res.val_loss < 0.5 * before
    names = [n for n, _ in regularised_parameters(m)]
    assert names == ["layers.0.weight", "layers.1.weight", "layers.2.weight"]
    assert res.l2_parameters == 9 * (2 * 16 + 16 * 16 + 16 * 1)


def test_mann_and_mlp_default_forward():
    data = ackley_data(400, 0)
    data_x = {"x": data["x"], "y": data["y"]}
    torch.manual_seed(0)
    mann = gfnn.MANN(2, 1, hidden=(16,), num_experts=4, gating_features=(0, 1),
                     gating_hidden=(8,))
    before = evaluate(mann, data_x)
    res = train(mann, data_x, TrainConfig(steps=150, lr=3e-3, **FAST), val_data=data_x)
    assert res.val_loss < before
    assert any(n.startswith("gating.") for n, _ in regularised_parameters(mann))
    torch.manual_seed(0)
    mlp = gfnn.MLP(2, 1, (16,))
    assert train(mlp, data_x, TrainConfig(steps=20, **FAST)).step == 20
