"""The trainer on the library's own models (GFNN with gamma, MANN, MLP)."""

from __future__ import annotations

import pytest
import torch

import gfnn
from gfnn.train import Callback, ConfigError, TrainConfig, evaluate, regularised_parameters, train
from gfnn.train.logs import read_log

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


@pytest.mark.parametrize("smooth", [0.0, 50.0])
def test_gfnn_crash_resume_bit_identical(tmp_path, smooth):
    data, val = ackley_data(400, 0), ackley_data(128, 1)
    cfg = TrainConfig(steps=130, lr=3e-3, l2=1.0, grid_smoothness=smooth, **FAST)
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


def test_grid_smoothness_holds_the_experts_the_data_do_not_reach(tmp_path):
    """Data only near one corner of the grid (gamma in [0, 0.2]^2): without the penalty the
    far experts drift from their neighbours through their small spline weights; with it they
    stay close; the data fit near the corner is about the same; the term is logged."""
    data = ackley_data(600, 0)
    data["gamma"] = data["gamma"] * 0.2
    far = [2, 5, 6, 7, 8]   # the experts whose knots no example comes near

    def run(smooth, out):
        m = small_gfnn(dropout=0.0)
        res = train(m, data, TrainConfig(steps=400, lr=3e-3, grid_smoothness=smooth, **FAST), out_dir=out)
        return m, res

    plain, r0 = run(0.0, tmp_path / "plain")
    held, r1 = run(5.0, tmp_path / "held")
    start = small_gfnn(dropout=0.0)

    def drift(m):   # how far the far experts moved from their initial weights
        return sum(float((a.weight[far] - b.weight[far]).detach().norm()) for a, b in zip(m.layers, start.layers))

    with torch.no_grad():
        s_plain, s_held, s_start = (float(m.grid_smoothness()) for m in (plain, held, start))
    assert s_plain > s_start          # nothing holds them: the experts drift apart (measured 0.14 -> 0.20)
    assert s_held < 0.1 * s_plain     # held together (measured 0.003)
    assert drift(held) > drift(plain)   # pulled towards their neighbours, away from the initialisation
    assert r1.loss < 1.2 * r0.loss    # at about the same fit of the data (measured +1.5 %)
    rows = read_log(tmp_path / "held" / "train_log.csv")
    assert all(r["smooth"] is not None and r["smooth"] > 0 for r in rows)
    assert rows[-1]["smooth"] == pytest.approx(5.0 * s_held, rel=1e-5)
    assert all(r["smooth"] is None for r in read_log(tmp_path / "plain" / "train_log.csv"))


def test_grid_smoothness_needs_a_grid():
    data = ackley_data(64, 0)
    torch.manual_seed(0)
    mann = gfnn.MANN(2, 1, hidden=(8,), num_experts=4, gating_features=(0, 1), gating_hidden=(4,))
    with pytest.raises(ConfigError, match="grid_smoothness: needs a model with a grid of experts.*MANN"):
        train(mann, {"x": data["x"], "y": data["y"]}, TrainConfig(steps=2, grid_smoothness=1.0, **FAST))
    with pytest.raises(ConfigError, match="grid_smoothness: must be >= 0"):
        TrainConfig(grid_smoothness=-1.0)


def test_a_checkpoint_from_before_grid_smoothness_resumes_with_it_off():
    from gfnn.train.trainer import _check_resume

    cfg = TrainConfig(steps=10)
    old = {k: v for k, v in cfg.to_dict().items() if k != "grid_smoothness"}   # written before the field
    _check_resume({"config": old, "param_names": ["w"]}, cfg, ["w"], 1)
    with pytest.raises(ConfigError, match="grid_smoothness: checkpoint 0.0 vs now 5.0"):
        _check_resume({"config": old, "param_names": ["w"]}, cfg.replace(grid_smoothness=5.0), ["w"], 1)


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
    before = evaluate(mlp, data_x)
    res = train(mlp, data_x, TrainConfig(steps=150, lr=3e-3, **FAST), val_data=data_x)
    assert res.step == 150 and res.val_loss < before
