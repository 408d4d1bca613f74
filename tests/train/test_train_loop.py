from __future__ import annotations

import logging

import pytest
import torch

from gfnn.train import (BatchSampler, Callback, ConfigError, TrainConfig, evaluate,
                        l2_penalty, regularised_parameters, train)
from gfnn.train.logs import read_log
from gfnn.train.trainer import l2_coefficient

from train_helpers import TinyNet, assert_identical, make_data, make_model, params_of

FAST = dict(progress=False, log_every=25, val_every=50, checkpoint_every=50)


def test_learns_and_reports():
    data, val = make_data(512, 0), make_data(256, 1)
    model = make_model(0, dropout=0.0)
    before = evaluate(model, val)
    res = train(model, data, TrainConfig(steps=600, lr=3e-3, **FAST), val_data=val)
    assert res.step == 600 and res.start_step == 0
    assert res.optimizer == "adam-fused"
    assert res.val_loss < 0.35 * before
    assert res.history[-1]["loss"] < 0.35 * res.history[0]["loss"]
    assert res.val_loss == pytest.approx(evaluate(model, val))
    steps = [r["step"] for r in res.history]
    assert steps == list(range(25, 601, 25))
    assert not model.training  # returned in eval mode


def test_same_seed_same_parameters_other_seed_differs():
    data = make_data()
    cfg = TrainConfig(steps=60, seed=5, **FAST)
    a, b, c = make_model(1), make_model(1), make_model(1)
    train(a, data, cfg)
    train(b, data, cfg)
    train(c, data, cfg.replace(seed=6))
    assert_identical(params_of(a), params_of(b))
    assert not torch.equal(a.l1.weight, c.l1.weight)


def test_gamma_is_passed_by_default_forward():
    data = make_data(gamma=True)
    model = make_model(0, gamma_features=2)
    res = train(model, data, TrainConfig(steps=5, **FAST))
    assert res.step == 5
    with pytest.raises(ValueError, match=r"data\['gamma'\] has 3 rows"):
        train(model, {**data, "gamma": data["gamma"][:3]}, TrainConfig(steps=1, **FAST))


class Crash(Callback):
    def __init__(self, at: int):
        self.at = at

    def on_step(self, step, loss):
        if step == self.at:
            raise KeyboardInterrupt(f"simulated crash at {step}")


@pytest.mark.parametrize("sampling", ["replacement", "permutation"])
def test_crash_and_resume_is_bit_identical(tmp_path, sampling):
    """An uninterrupted run and one that crashed mid-interval and resumed agree exactly:
    parameters, Adam state, dropout masks (global RNG) and batch order are all restored."""
    data, val = make_data(200), make_data(64, 1)
    # log rows every 30 steps, checkpoints every 50: the resumed window is half-full
    cfg = TrainConfig(steps=230, l2=0.5, sampling=sampling, batch_size=48,
                      **{**FAST, "log_every": 30})
    ref = make_model(2, dropout=0.2)
    r_ref = train(ref, data, cfg, val_data=val, out_dir=tmp_path / "ref")

    run = make_model(2, dropout=0.2)
    with pytest.raises(KeyboardInterrupt):
        train(run, data, cfg, val_data=val, out_dir=tmp_path / "run", callbacks=[Crash(137)])
    fresh = make_model(99, dropout=0.2)  # a new process would rebuild the model from scratch
    r = train(fresh, data, cfg, val_data=val, out_dir=tmp_path / "run", resume=True)
    assert r.start_step == 100 and r.step == 230
    assert_identical(params_of(ref), params_of(fresh))
    ref_rows = read_log(tmp_path / "ref" / "train_log.csv")
    rows = read_log(tmp_path / "run" / "train_log.csv")
    keep = ("step", "loss", "l2", "val_loss", "lr")
    assert [{k: x[k] for k in keep} for x in rows] == [{k: x[k] for k in keep} for x in ref_rows]
    assert r.val_loss == r_ref.val_loss


def test_resume_finished_run_and_extend(tmp_path):
    data = make_data(128)
    cfg = TrainConfig(steps=40, **FAST)
    m = make_model(0)
    train(m, data, cfg, out_dir=tmp_path)
    again = train(make_model(7), data, cfg, out_dir=tmp_path, resume=True)
    assert again.start_step == 40 and again.step == 40
    assert_identical(params_of(m), params_of(again.model))
    longer = train(make_model(7), data, cfg.replace(steps=60), out_dir=tmp_path, resume=True)
    assert longer.start_step == 40 and longer.step == 60
    straight = make_model(0)
    train(straight, data, cfg.replace(steps=60), out_dir=tmp_path / "straight")
    assert_identical(params_of(straight), params_of(longer.model))


def test_resume_refuses_changed_trajectory_options(tmp_path):
    data = make_data(128)
    train(make_model(0), data, TrainConfig(steps=10, **FAST), out_dir=tmp_path)
    with pytest.raises(ConfigError, match="lr"):
        train(make_model(0), data, TrainConfig(steps=20, lr=0.1, **FAST), out_dir=tmp_path,
              resume=True)


def test_resume_without_checkpoint_starts_fresh(tmp_path):
    res = train(make_model(0), make_data(64), TrainConfig(steps=3, **FAST),
                out_dir=tmp_path / "new", resume=True)
    assert res.start_step == 0 and res.step == 3


def test_regularised_parameters_exclude_biases():
    m = TinyNet()
    names = [n for n, _ in regularised_parameters(m)]
    assert names == ["l1.weight", "l2.weight"]
    assert len(regularised_parameters(m, include_biases=True)) == 4

    class Experts(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.weight = torch.nn.Parameter(torch.zeros(9, 4, 3))
            self.bias = torch.nn.Parameter(torch.zeros(9, 4))   # per-expert bias table

    assert [n for n, _ in regularised_parameters(Experts())] == ["weight"]


@pytest.mark.parametrize("reading", ["mean", "sum"])
def test_l2_gradient_matches_objective(reading):
    """The gradient the trainer applies equals autograd of data loss + L2 term (eq. A.10)."""
    data = make_data(64)
    m = make_model(3, dropout=0.0)
    cfg = TrainConfig(steps=1, batch_size=64, sampling="permutation", l2=0.7,
                      l2_reading=reading, lr=1e-3, fused=False, **FAST)
    ref = make_model(3, dropout=0.0)
    reg = [p for _, p in regularised_parameters(ref)]
    T = sum(p.numel() for p in reg)
    g = torch.Generator().manual_seed(cfg.seed)
    idx = torch.randperm(64, generator=g)
    x, y = data["x"][idx], data["y"][idx]
    pen = sum((p ** 2).sum() for p in reg)
    obj = torch.mean((ref(x) - y) ** 2) + 0.7 * (pen / T if reading == "mean" else pen)
    obj.backward()
    assert float(l2_penalty(reg, 1.0)) == pytest.approx(float(pen.detach()))
    opt = torch.optim.Adam(ref.parameters(), lr=1e-3)
    opt.step()
    train(m, data, cfg)
    for (n, a), b in zip(m.named_parameters(), ref.parameters()):
        torch.testing.assert_close(a, b, rtol=0, atol=1e-7, msg=n)
    assert l2_coefficient(cfg, T) == pytest.approx(0.7 / T if reading == "mean" else 0.7)


@pytest.mark.parametrize("fused", [True, False])
def test_l2_inside_adam_is_bit_identical_to_adding_its_gradient(fused):
    """Without clipping the L2 gradient is Adam's weight_decay on the regularised group; a
    clip that never bites (max norm 1e30: every gradient times exactly 1) keeps the explicit
    ``grad += 2 c theta`` path: the two trajectories agree bit for bit."""
    data = make_data(256)
    cfg = TrainConfig(steps=120, l2=0.5, lr=3e-3, batch_size=32, fused=fused, **FAST)
    inside, explicit = make_model(4, dropout=0.2), make_model(4, dropout=0.2)
    train(inside, data, cfg)
    train(explicit, data, cfg.replace(grad_clip=1e30))
    assert_identical(params_of(inside), params_of(explicit))
    assert not torch.equal(params_of(inside)["l1.weight"], params_of(make_model(4))["l1.weight"])


def test_l2_still_acts_on_a_regularised_parameter_without_gradient():
    """A regularised parameter the forward never uses has no gradient; Adam would skip it,
    but the L2 term (2 c theta) still moves it, as on the explicit path."""
    class Unused(TinyNet):
        def __init__(self):
            super().__init__(dropout=0.0)
            self.extra = torch.nn.Linear(3, 3)

    data = make_data(128)
    cfg = TrainConfig(steps=30, l2=0.5, lr=3e-3, batch_size=32, **FAST)
    torch.manual_seed(6)
    inside = Unused()
    torch.manual_seed(6)
    explicit = Unused()
    w0 = inside.extra.weight.detach().clone()
    train(inside, data, cfg)
    train(explicit, data, cfg.replace(grad_clip=1e30))
    assert not torch.equal(inside.extra.weight, w0)
    assert_identical(params_of(inside), params_of(explicit))


@pytest.mark.parametrize("l2_biases", [False, True])
def test_resume_regroups_an_optimizer_state_saved_as_one_group(tmp_path, l2_biases):
    """Checkpoints written before the L2 moved inside Adam hold one param group in model
    order with weight_decay 0; resuming one regroups each parameter's moments by name, takes
    the current weight_decay (also when every parameter is regularised, so the grouping
    itself is unchanged) and continues exactly."""
    from gfnn.train.checkpoint import latest_checkpoint, load_checkpoint, save_checkpoint

    data = make_data(200)
    cfg = TrainConfig(steps=100, l2=0.5, lr=3e-3, batch_size=32, l2_biases=l2_biases, **FAST)
    ref = make_model(5, dropout=0.2)
    train(ref, data, cfg, out_dir=tmp_path / "ref")
    run = make_model(5, dropout=0.2)
    train(run, data, cfg.replace(steps=50), out_dir=tmp_path / "run")
    # rewrite the step-50 checkpoint in the old layout: one group, state indexed in model order
    ck = load_checkpoint(latest_checkpoint(tmp_path / "run"))
    meta = {k: v for k, v in ck.meta.items() if k not in ("format", "step", "tensors_file", "tensors_sha256",
                                                         "tensors_bytes")}
    opt, names = meta["optimizer"], meta["param_names"]
    assert opt["l2_in_adam"] and opt["group_names"] == (
        [["l1.weight", "l1.bias", "l2.weight", "l2.bias"]] if l2_biases
        else [["l1.weight", "l2.weight"], ["l1.bias", "l2.bias"]])
    flat = [n for g in opt["group_names"] for n in g]
    old = {k: v for k, v in ck.tensors.items() if not k.startswith("optim/")}
    for k, v in ck.tensors.items():
        if k.startswith("optim/"):
            i, key = k[len("optim/"):].split("/", 1)
            old[f"optim/{names.index(flat[int(i)])}/{key}"] = v
    g0 = {**opt["param_groups"][0], "weight_decay": 0.0, "params": list(range(len(names)))}
    meta["optimizer"] = {"name": opt["name"], "param_groups": [g0],
                         "scalar_state": {str(names.index(flat[int(i)])): s for i, s in opt["scalar_state"].items()}}
    save_checkpoint(tmp_path / "run", 50, old, meta)
    r = train(make_model(9, dropout=0.2), data, cfg, out_dir=tmp_path / "run", resume=True)
    assert r.start_step == 50
    assert_identical(params_of(ref), params_of(r.model))


def test_literal_sum_reading_collapses_weights_mean_does_not():
    """lambda = 1 (ch. 4) under the literal reading drives the weights to ~0; the mean
    reading leaves the fit intact — the motivation for the default."""
    data = make_data(256)
    base = TrainConfig(steps=400, lr=3e-3, l2=1.0, **FAST)
    m_mean, m_sum = make_model(0, dropout=0.0), make_model(0, dropout=0.0)
    r_mean = train(m_mean, data, base, val_data=data)
    r_sum = train(m_sum, data, base.replace(l2_reading="sum"), val_data=data)
    assert m_sum.l1.weight.abs().mean() < 0.5 * m_mean.l1.weight.abs().mean()
    assert r_mean.val_loss < 0.5 * r_sum.val_loss


def test_grad_clip_limits_update():
    """The gradient the optimizer steps with has norm <= grad_clip (read in a step pre-hook,
    so a clip applied after the step would be caught), and without the clip it is far larger."""
    from torch.optim.optimizer import register_optimizer_step_pre_hook

    data = make_data(64)
    data = {"x": data["x"], "y": data["y"] * 1e6}

    def norms_at_step(clip):
        seen = []

        def hook(opt, args, kwargs):
            seen.append(torch.sqrt(sum((p.grad ** 2).sum() for g in opt.param_groups for p in g["params"]
                                       if p.grad is not None)).item())

        handle = register_optimizer_step_pre_hook(hook)
        try:
            train(make_model(0), data, TrainConfig(steps=3, grad_clip=clip, **FAST))
        finally:
            handle.remove()
        assert len(seen) == 3
        return seen

    assert max(norms_at_step(1.0)) <= 1.0 + 1e-5
    assert min(norms_at_step(0.0)) > 10.0                # 0 = off


def test_tensorboard_optional(tmp_path, caplog):
    try:
        import torch.utils.tensorboard  # noqa: F401
        pytest.skip("tensorboard is installed here")
    except ImportError:
        pass
    with caplog.at_level(logging.WARNING, logger="gfnn.train"):
        res = train(make_model(0), make_data(64), TrainConfig(steps=3, tensorboard=True, **FAST),
                    out_dir=tmp_path)
    assert res.step == 3
    assert "TensorBoard unavailable" in caplog.text


def test_non_fused_fallback_path():
    a, b = make_model(0), make_model(0)
    res = train(a, make_data(64), TrainConfig(steps=3, fused=False, **FAST))
    assert res.optimizer == "adam"
    assert train(b, make_data(64), TrainConfig(steps=3, **FAST)).optimizer == "adam-fused"
    for p, q in zip(a.parameters(), b.parameters()):   # the same Adam, up to the kernels' rounding
        torch.testing.assert_close(p, q, rtol=1e-5, atol=1e-6)


def test_permutation_sampler_covers_each_epoch():
    s = BatchSampler(10, 4, "permutation", seed=1)
    drawn = torch.cat([s.next() for _ in range(5)])  # 20 = two epochs
    assert sorted(drawn[:10].tolist()) == list(range(10))
    assert sorted(drawn[10:].tolist()) == list(range(10))
    r = BatchSampler(10, 4, "replacement", seed=1)
    draws = torch.stack([r.next() for _ in range(50)])
    assert draws.shape == (50, 4) and draws.min() >= 0 and draws.max() <= 9
    assert any(len(set(b.tolist())) < 4 for b in draws)        # with replacement: repeats within a batch
    again = BatchSampler(10, 4, "replacement", seed=1)
    assert torch.equal(torch.stack([again.next() for _ in range(50)]), draws)   # seeded


def test_csv_log_columns(tmp_path):
    train(make_model(0), make_data(64), TrainConfig(steps=50, **FAST), val_data=make_data(32, 1),
          out_dir=tmp_path)
    text = (tmp_path / "train_log.csv").read_text().splitlines()
    assert text[0] == "step,loss,l2,val_loss,lr,samples_per_s,wall_time,smooth"
    rows = read_log(tmp_path / "train_log.csv")
    assert [r["step"] for r in rows] == [25, 50]
    assert rows[0]["val_loss"] is None and rows[1]["val_loss"] is not None
    assert all(r["samples_per_s"] > 0 and r["wall_time"] > 0 for r in rows)
    assert all(r["smooth"] is None for r in rows)   # the grid-smoothness term is off


def test_a_log_from_before_the_smooth_column_reads_and_resumes(tmp_path):
    cfg = TrainConfig(steps=50, **FAST)
    train(make_model(0), make_data(64), cfg, out_dir=tmp_path)
    log = tmp_path / "train_log.csv"
    old = [",".join(line.split(",")[:7]) for line in log.read_text().splitlines()]   # the 7 columns of before
    log.write_text("\n".join(old) + "\n")
    assert [r["smooth"] for r in read_log(log)] == [None, None]
    train(make_model(0), make_data(64), cfg.replace(steps=75), out_dir=tmp_path, resume=True)
    text = log.read_text().splitlines()
    assert text[0].endswith(",smooth") and [r["step"] for r in read_log(log)] == [25, 50, 75]


from hypothesis import given, settings, strategies as st  # noqa: E402


@settings(max_examples=40, deadline=None)
@given(n=st.integers(1, 40), batch=st.integers(1, 17), draws=st.integers(1, 12),
       cut=st.integers(0, 12), mode=st.sampled_from(["replacement", "permutation"]),
       seed=st.integers(0, 2**31))
def test_sampler_state_round_trip_and_epochs(n, batch, draws, cut, mode, seed):
    """Permutation batches tile successive permutations of range(n); saving the sampler's
    state after any number of draws and loading it into a fresh sampler continues the
    same index stream exactly."""
    a = BatchSampler(n, batch, mode, seed)
    cut = min(cut, draws)
    first = [a.next() for _ in range(cut)]
    tensors, meta = a.state()
    b = BatchSampler(n, batch, mode, seed + 1)
    b.load(tensors, meta)
    rest_a = [a.next() for _ in range(draws - cut)]
    rest_b = [b.next() for _ in range(draws - cut)]
    assert all(torch.equal(x, y) for x, y in zip(rest_a, rest_b))
    stream = torch.cat(first + rest_a)
    assert stream.shape == (draws * batch,) and int(stream.min()) >= 0 and int(stream.max()) < n
    if mode == "permutation":
        full = len(stream) // n
        for e in range(full):
            assert sorted(stream[e * n:(e + 1) * n].tolist()) == list(range(n))


def test_tensorboard_resume_purges_and_a_fresh_start_clears(tmp_path, monkeypatch):
    """A resume purges the events after its start step (they are written again, as the CSV's
    rows are); a fresh start removes an earlier run's event files (a stand-in SummaryWriter:
    the tensorboard package is optional)."""
    import sys
    import types

    from gfnn.train.logs import TensorBoardLog

    made = []

    class Writer:
        def __init__(self, log_dir, purge_step=None):
            made.append(purge_step)

    fake = types.ModuleType("torch.utils.tensorboard")
    fake.SummaryWriter = Writer
    monkeypatch.setitem(sys.modules, "torch.utils.tensorboard", fake)
    d = tmp_path / "tb"
    d.mkdir()
    (d / "events.out.tfevents.1.host").write_bytes(b"old")
    TensorBoardLog(d, True, start_step=400)
    assert made == [401] and (d / "events.out.tfevents.1.host").exists()
    TensorBoardLog(d, True, start_step=0)
    assert made == [401, None] and not list(d.glob("events.out.tfevents.*"))
