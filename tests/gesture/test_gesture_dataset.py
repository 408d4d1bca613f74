"""Protocol data sets: split seeds, the label-onset amendment, the hash."""

from __future__ import annotations

import numpy as np
import pytest

from gfnn.gesture.dataset import GestureDataConfig, procedural_split, relabel_onset, split_takes
from gfnn.gesture.recording import NONE


def test_label_onset_cut_moves_presses_to_the_cut():
    cfg = GestureDataConfig(train_takes=1, take_seconds=20.0)
    a = procedural_split(cfg, "train")[0]
    b = relabel_onset(a, "cut")
    assert relabel_onset(a, "windup") is a
    for s in a.meta["strikes"]:
        new = min(max(s["cut_start"] + s["start"] - s["motion_start"], s["start"]), s["stop"] - 4)
        assert (b.labels[s["start"]:new] == NONE).all()
        assert (b.labels[new:s["stop"]] == a.labels[s["start"]]).all()
        np.testing.assert_allclose(b.progress[new:s["stop"]], np.linspace(0, 1, s["stop"] - new))
    assert (b.labels != NONE).sum() < (a.labels != NONE).sum()
    assert len(b.segments()) == len(a.segments())  # no gesture lost or merged
    same = procedural_split(GestureDataConfig(train_takes=1, take_seconds=20.0, label_onset="cut"), "train")[0]
    np.testing.assert_array_equal(same.labels, b.labels)
    np.testing.assert_array_equal(same.positions, a.positions)  # the same motion


def test_hash_names_the_data():
    base = GestureDataConfig()
    assert base.hash() == GestureDataConfig().hash()
    assert GestureDataConfig(label_onset="cut").hash() != base.hash()
    assert GestureDataConfig(seed=1).hash() != base.hash()
    with pytest.raises(ValueError, match="label_onset"):
        GestureDataConfig(label_onset="later")


def test_split_takes_is_by_whole_take():
    takes = list(range(10))
    tr, va = split_takes(takes, 0.2)
    assert sorted(tr + va) == takes and len(va) == 2
    assert split_takes(takes, 0.0) == (takes, [])


def test_training_takes_at_two_rates_are_refused_naming_one_of_each():
    from gfnn.gesture.procedural import generate_dataset
    from gfnn.gesture.recording import Recording
    from gfnn.gesture.train import train_gesture

    takes = generate_dataset(0, 2, 2.0)
    r = takes[0]
    slow = Recording(r.positions, r.rotations, r.labels, r.progress, fps=60.0, name="slow")
    with pytest.raises(ValueError, match=r"one frame rate, got 60 Hz \(slow\), 90 Hz \(take_000, \.\.\.\); resample"):
        train_gesture(takes + [slow], None)
