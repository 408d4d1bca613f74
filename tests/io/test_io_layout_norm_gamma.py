"""Feature layouts, normalisation statistics (numpy and torch twins), gamma functions."""

import json

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from gfnn.data import FeatureLayout
from gfnn.nn.gamma import GammaFunction, GammaModule, gamma_from_spec, register_gamma, registered_gammas
from gfnn.nn.normalize import Normalizer
from gfnn.runtime.normalize import NormStats, compute_stats


def test_layout_offsets_slices_names_roundtrip():
    lay = FeatureLayout([("traj", 4), ("joints", 6), ("phase", 1)])
    assert lay.size == 11
    assert lay.offset("joints") == 4 and lay.slice("phase") == slice(10, 11)
    x = np.arange(22).reshape(2, 11)
    np.testing.assert_array_equal(lay.block(x, "joints"), x[:, 4:10])
    assert lay.column_names()[:5] == ["traj[0]", "traj[1]", "traj[2]", "traj[3]", "joints[0]"]
    assert lay.column_names()[-1] == "phase"
    np.testing.assert_array_equal(lay.indices(["phase", "traj"]), [10, 0, 1, 2, 3])
    assert FeatureLayout.from_json(lay.to_json()) == lay
    assert FeatureLayout.from_dict(json.loads(json.dumps(lay.to_dict()))).block_names == ["traj", "joints", "phase"]
    g = lay.groups(["joints"])
    assert len(set(g[4:10])) == 1 and len(set(g)) == 4 + 1 + 1


@pytest.mark.parametrize("blocks,match", [([("a", 0)], r"block 0 \('a'\): size must be a positive integer, got 0"),
                                          ([("a", 2), ("a", 1)], "block 1: duplicate name 'a'"),
                                          ([("1bad", 2)], "block 0: invalid name '1bad'"),
                                          ([("a", 2.5)], "positive integer, got 2.5")])
def test_layout_rejects_bad_blocks(blocks, match):
    with pytest.raises(ValueError, match=match):
        FeatureLayout(blocks)


def test_layout_block_wrong_width():
    with pytest.raises(ValueError, match="columns"):
        FeatureLayout([("a", 3)]).block(np.zeros((2, 4)), "a")


def test_stats_per_column_pooled_and_constant():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(500, 5)) * [1, 2, 3, 4, 0] + [0, 1, 2, 3, 7]
    lay = FeatureLayout([("a", 1), ("b", 3), ("c", 1)])
    s = compute_stats(x)
    np.testing.assert_allclose(s.mean, x.mean(0), rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(s.std[:4], x.std(0)[:4], rtol=1e-6)
    assert s.std[4] == 1.0 and s.constant.tolist() == [False] * 4 + [True]
    p = compute_stats(x, lay, pooled=["b"])
    pooled = np.sqrt(x[:, 1:4].var(0).mean())
    np.testing.assert_allclose(p.std[1:4], pooled, rtol=1e-6)
    np.testing.assert_allclose(p.std[0], x[:, 0].std(), rtol=1e-6)
    z = p.apply(x)
    assert np.all(z[:, 4] == 0.0)  # constant column normalises to exactly 0
    np.testing.assert_allclose(p.invert(z), x, atol=1e-4)
    assert NormStats.from_dict(json.loads(json.dumps(p.to_dict()))).pooled == ["b"]


def test_stats_reject_nonfinite_and_need_layout_for_pooling():
    with pytest.raises(ValueError, match="row 1"):
        compute_stats(np.array([[0.0], [np.nan]]))
    with pytest.raises(ValueError, match="layout"):
        compute_stats(np.zeros((3, 2)), pooled=["a"])


def test_stats_refuse_a_std_below_the_floor_and_never_make_one():
    with pytest.raises(ValueError, match=r"std must be >= 1e-12 \(column 1 is 1e-38\)"):
        NormStats(np.zeros(3), np.array([1.0, 1e-38, 1.0]))
    NormStats(np.zeros(1), np.array([1e-12]))
    # a column whose spread is tiny but above eps * max(1, |mean|) with a tiny eps: constant, std 1
    x = np.array([[0.0, 0.0], [1e-14, 1.0]])
    s = compute_stats(x, eps=1e-20)
    assert s.constant.tolist() == [True, False] and s.std[0] == 1.0
    assert np.isfinite(s.apply(np.full((1, 2), 1e6))).all()


@settings(max_examples=10, deadline=None)
@given(st.integers(1, 8), st.integers(2, 30), st.integers(0, 10_000))
def test_normalizer_twins_agree(d, n, seed):
    rng = np.random.default_rng(seed)
    x = (rng.normal(size=(n, d)) * rng.uniform(0.1, 10, d) + rng.uniform(-5, 5, d)).astype(np.float32)
    s = compute_stats(x)
    m = Normalizer(s)
    zt = m(torch.from_numpy(x)).numpy()
    np.testing.assert_allclose(zt, s.apply(x), rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(m.inverse(torch.from_numpy(zt)).numpy(), s.invert(zt), rtol=1e-6, atol=1e-5)
    assert "mean" in m.state_dict() and "std" in m.state_dict() and not list(m.parameters())


@settings(max_examples=10, deadline=None)
@given(st.integers(0, 10_000))
def test_gamma_twins_agree_and_stay_in_unit_cube(seed):
    rng = np.random.default_rng(seed)
    x = (rng.normal(size=(7, 5)) * 50).astype(np.float32)
    xn = (x / 10).astype(np.float32)
    for spec in (
        {"name": "sigmoid", "params": {"columns": [0, 3]}},
        {"name": "minmax", "params": {"columns": [4, 1, 2], "lo": [-20, -5, 0], "hi": [20, 5, 1]}},
    ):
        fn = gamma_from_spec(json.loads(json.dumps(spec)))
        a = fn.numpy(x, xn)
        b = GammaModule(fn)(torch.from_numpy(x), torch.from_numpy(xn)).numpy()
        assert a.shape == (7, fn.dims) and a.dtype == np.float32
        np.testing.assert_allclose(a, b, atol=1e-7)
        assert np.all((a >= 0) & (a <= 1))
    sig = gamma_from_spec({"name": "sigmoid", "params": {"columns": [0]}}).numpy(x, xn)
    np.testing.assert_allclose(sig[:, 0], 1 / (1 + np.exp(-xn[:, 0].astype(np.float64))), rtol=1e-6)


def test_gamma_registry_decorator_and_errors():
    @register_gamma("test_half")
    class Half(GammaFunction):
        def __init__(self, column):
            self.column, self.dims = int(column), 1

        def params(self):
            return {"column": self.column}

        def numpy(self, x_raw, x_norm):
            return np.clip(x_raw[:, [self.column]] * 0.5, 0, 1)

        def torch(self, x_raw, x_norm):
            return (x_raw[:, [self.column]] * 0.5).clamp(0, 1)

    assert "test_half" in registered_gammas()
    fn = gamma_from_spec(Half(1).spec())
    assert fn == Half(1) and fn.numpy(np.ones((2, 3), np.float32), None).tolist() == [[0.5], [0.5]]
    with pytest.raises(ValueError, match="unknown gamma"):
        gamma_from_spec({"name": "nope", "params": {}})
    with pytest.raises(ValueError, match="bad params"):
        gamma_from_spec({"name": "minmax", "params": {"columns": [0], "lo": [1], "hi": [0]}})
    with pytest.raises(ValueError, match="already registered"):
        register_gamma("sigmoid")(Half)
    with pytest.raises(ValueError, match="external"):
        gamma_from_spec({"name": "external", "params": {"dims": 2}}).numpy(np.zeros((1, 2)), None)


@pytest.mark.parametrize("size", ["9", 9.9, True])
def test_layout_from_a_file_takes_the_size_as_written(size):
    """A header's block size "9" or 9.9 was cast to 9 and read as a valid layout."""
    with pytest.raises(ValueError, match="size must be a positive integer"):
        FeatureLayout.from_dict({"blocks": [{"name": "a", "size": size}]})
    assert FeatureLayout.from_dict({"blocks": [{"name": "a", "size": 9}]}).size == 9
