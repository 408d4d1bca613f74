"""Normalisation groups: components of planar blocks, whole joint blocks, constant columns."""

from __future__ import annotations

import numpy as np
import pytest

from gfnn.locomotion.dataset import normalization, pooled_stats, pooling_groups
from gfnn.locomotion.features import input_layout, output_layout
from gfnn.runtime.normalize import compute_stats


def test_component_groups_split_forward_and_lateral():
    g, names = pooling_groups(output_layout(), "component")
    assert names[:4] == ["root_disp/forward", "root_disp/left", "root_turn", "traj_pos/forward"]
    lay = output_layout()
    tp = g[lay.slice("traj_pos")]
    assert len(set(tp[0::2])) == 1 and len(set(tp[1::2])) == 1 and tp[0] != tp[1]
    assert len(set(g[lay.slice("joint_pos")])) == 1
    assert len(pooling_groups(input_layout(), "none")[1]) == 210
    with pytest.raises(ValueError):
        pooling_groups(input_layout(), "per-joint")


def test_stats_follow_the_groups_and_constant_columns_normalise_to_zero(small_data):
    x, y = small_data.x_train, small_data.y_train
    ins, outs = normalization(x, y, pooling="component")
    lay = output_layout()
    sd = outs.std[lay.slice("root_disp")]
    raw = y[:, lay.slice("root_disp")].std(0)
    np.testing.assert_allclose(sd, raw, rtol=1e-4)                 # one column per component group
    tp = outs.std[lay.slice("traj_pos")]
    fwd = y[:, lay.slice("traj_pos")][:, 0::2].var(0).mean() ** 0.5
    assert tp[0] == pytest.approx(fwd, rel=1e-4) and tp[1] < tp[0]
    # r^{t+1}_1 = 0 and d^{t+1}_1 = (1, 0) are constant: exactly 0 after normalisation
    zn = outs.apply(y)
    const = np.r_[lay.offset("traj_pos") + np.arange(2), lay.offset("traj_dir") + np.arange(2)]
    np.testing.assert_array_equal(zn[:, const], 0.0)
    assert np.isfinite(ins.apply(x)).all() and np.isfinite(zn).all()
    # "block" pooling is the runtime's pooled statistics
    b = pooled_stats(x, input_layout(), "block")
    ref = compute_stats(x, input_layout(), pooled=True)
    np.testing.assert_allclose(b.std, ref.std, rtol=1e-5)
    np.testing.assert_allclose(b.mean, ref.mean, rtol=1e-6, atol=1e-6)


def test_a_fully_constant_group_gets_std_one():
    lay = output_layout()
    y = np.random.default_rng(0).normal(size=(50, lay.size))
    y[:, lay.slice("root_turn")] = 0.25
    st = pooled_stats(y, lay, "component")
    assert st.std[lay.offset("root_turn")] == 1.0 and st.constant[lay.offset("root_turn")]
    np.testing.assert_array_equal(st.apply(y)[:, lay.offset("root_turn")], 0.0)


def test_default_is_block_pooling(small_data):
    ins, outs = normalization(small_data.x_train, small_data.y_train)
    ref = compute_stats(small_data.y_train, output_layout(), pooled=True)
    np.testing.assert_allclose(outs.std, ref.std, rtol=1e-5)
    assert set(ins.pooled) == set(input_layout().block_names)
