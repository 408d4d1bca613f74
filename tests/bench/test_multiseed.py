"""benchmarks/multiseed.py: the stacked (vmap) multi-seed step computes each seed's own gradients."""

from __future__ import annotations

import pytest
import torch

@pytest.fixture(scope="module")
def multiseed(bench_script):
    return bench_script("multiseed")


@pytest.mark.parametrize("name", ["gfnn_cubic_3x3", "mann8"])
def test_vmap_gradients_equal_separate_models(multiseed, name):
    assert multiseed.check_same_gradients(name, S=2) < 1e-5


def test_gradient_check_fails_on_nan(multiseed, monkeypatch):
    """A NaN gradient on either side is the worst difference (inf), never 0 (NaN compares false)."""
    loss = multiseed._seed_loss
    monkeypatch.setattr(multiseed, "_seed_loss", lambda *a: loss(*a) * float("nan"))
    assert multiseed.check_same_gradients("mann8", S=2) == float("inf")


def test_vmap_dropout_differs_per_seed(multiseed):
    # two identical models on identical inputs: with dropout drawn per seed the stacked
    # outputs differ, so the seeds are not trained on one shared mask
    torch.manual_seed(0)
    m = multiseed.MODELS["mann8"]()
    models = [m, m]
    x, y, _ = multiseed._data(1, 0)
    x, y = x.expand(2, *x.shape[1:]).contiguous(), y.expand(2, *y.shape[1:]).contiguous()
    step = multiseed.vmap_step(models, x, y, None)
    step.opt.step = lambda: None
    step()
    g = next(iter(step.params.values())).grad
    assert not torch.allclose(g[0], g[1])
