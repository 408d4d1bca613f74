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


def test_page_only_builds_figure_and_page_from_the_json(multiseed, page_only_roundtrip):
    text, res = page_only_roundtrip(multiseed)
    for r in res["rows"]:
        assert f"| {r['model']} | {r['seeds']} | " in text
    # the "Reading" section is the discussion file, whole
    assert "## Reading\n\n" + multiseed.DISCUSSION.read_text().strip() in text


def test_load_text_marks_a_single_reading(multiseed):
    one = {"load_avg_at_start": None, "load_avg_at_end": [1.7, 1.6, 1.1]}
    assert "start's load is not recorded" in multiseed._load_text(one)
    same = {"load_avg_at_start": [0.0, 0.0, 0.0], "load_avg_at_end": [0.0, 0.0, 0.0]}   # an idle box: two readings
    assert multiseed._load_text(same) == "load average 0.0 at the start, 0.0 at the end"
    two = {"load_avg_at_start": [0.5, 1.6, 1.1], "load_avg_at_end": [1.7, 1.6, 1.1]}
    assert multiseed._load_text(two) == "load average 0.5 at the start, 1.7 at the end"
