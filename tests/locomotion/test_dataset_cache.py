"""LocomotionData.load: a cached data.npz whose arrays do not fit its spec is a named error
(the trainer then rebuilds the cache), never arrays of the wrong shape or NaN."""

from __future__ import annotations

import numpy as np
import pytest

from gfnn.locomotion.dataset import LocomotionData
from gfnn.locomotion.features import LocomotionSpec, input_layout, output_layout


@pytest.fixture()
def cache(tmp_path):
    s = LocomotionSpec()
    n_in, n_out = input_layout(s).size, output_layout(s).size
    rng = np.random.default_rng(0)
    d = LocomotionData(rng.normal(size=(20, n_in)).astype(np.float32), rng.normal(size=(20, n_out)).astype(np.float32),
                       np.zeros((0, n_in), np.float32), np.zeros((0, n_out), np.float32),   # an empty test split
                       np.zeros(20, np.int64), np.zeros(0, np.int64), np.arange(20), np.zeros(0, np.int64),
                       ["a"], [], s, {"source": "test"})
    path = d.save(tmp_path / "data.npz")
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    return path, arrays


def test_good_cache_loads(cache):
    path, _ = cache
    d = LocomotionData.load(path)
    assert d.x_train.shape == (20, 210) and d.x_test.shape == (0, 210)


@pytest.mark.parametrize("key, value, match", [
    ("x_train", np.full((20, 210), np.nan), r"x_train is not finite \(row 0, column 0\)"),
    ("x_train", np.zeros((20, 209)), r"x_train has shape \(20, 209\).*\(N, 210\)"),
    ("x_train", np.zeros(20), r"x_train has shape \(20,\)"),
    ("x_train", np.full((20, 210), "a"), "x_train .*dtype <U1"),
    ("y_train", np.zeros((17, 351)), "y_train has 17 rows, x_train has 20"),
    ("clip_train", np.full(20, 5), r"clip_train indexes clips outside \[0, 1\)"),
    ("frame_train", np.zeros(20), "frame_train .*integers"),
])
def test_arrays_that_do_not_fit_the_spec(cache, tmp_path, key, value, match):
    _, arrays = cache
    bad = tmp_path / "bad.npz"
    np.savez(bad, **{**arrays, key: value})
    with pytest.raises(ValueError, match=rf"bad\.npz: not a readable locomotion dataset file \(array {match}"):
        LocomotionData.load(bad)


def test_no_training_examples(cache, tmp_path):
    _, arrays = cache
    bad = tmp_path / "bad.npz"
    np.savez(bad, **{**arrays, "x_train": arrays["x_test"], "y_train": arrays["y_test"],
                     "clip_train": np.zeros(0, np.int64), "frame_train": np.zeros(0, np.int64)})
    with pytest.raises(ValueError, match=r"bad\.npz: .*no training examples"):
        LocomotionData.load(bad)
