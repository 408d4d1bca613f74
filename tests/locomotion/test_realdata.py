"""The real MANN dog clips through the feature pipeline (skipped without ../shared/data)."""

from __future__ import annotations

import numpy as np
import pytest

from gfnn.motion.dog import data_root

pytestmark = pytest.mark.realdata

if not (data_root() / "dog").is_dir():
    pytest.skip(f"real dog data not found at {data_root() / 'dog'} (set GFNN_DATA)", allow_module_level=True)


def test_dog_clips_give_the_thesis_layout_and_plausible_grid_coordinates():
    from gfnn.locomotion.dataset import build_dataset, normalization
    from gfnn.locomotion.gamma import locomotion_gamma

    d = build_dataset("dog")
    assert d.x_train.shape[1] == 210 and d.y_train.shape[1] == 351
    assert len(d.x_train) > 4000 and len(d.x_test) > 300
    assert not set(d.clips_train) & set(d.clips_test)             # split by take
    g = locomotion_gamma(d.spec).numpy(d.x_train, None)
    assert np.isfinite(g).all()
    # mostly slow or straight (fig. 4-4f): the median speed is well under VMax
    assert np.median(g[:, 1]) < 0.4 and abs(np.median(g[:, 0]) - 0.5) < 0.05
    # the real dog reaches gallop speeds too
    assert np.percentile(g[:, 1], 99) > 0.8
    ins, outs = normalization(d.x_train, d.y_train, d.spec)
    assert np.isfinite(ins.apply(d.x_train)).all() and np.isfinite(outs.apply(d.y_train)).all()
