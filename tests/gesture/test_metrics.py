"""Table 5-1 metrics and false triggers on hand-built predictions with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from gfnn.gesture.evaluate import confusion, precision_recall, summarise, take_stats, trigger_runs
from gfnn.gesture.recording import NONE, Recording

N = 9


def _take(labels, progress):
    T = len(labels)
    rot = np.zeros((T, 3, 4))
    rot[..., 3] = 1
    return Recording(np.zeros((T, 3, 3)), rot, np.asarray(labels), np.asarray(progress, float))


def test_precision_recall_and_most_correct_by_hand():
    # none x4, up x4 (progress 0..1), none x4, up x4
    lab = [NONE] * 4 + [0] * 4 + [NONE] * 4 + [0] * 4
    prog = [0] * 4 + [0, 1 / 3, 2 / 3, 1] + [0] * 4 + [0, 1 / 3, 2 / 3, 1]
    pred = np.array([NONE, 0, NONE, NONE, NONE, 0, 0, 0, NONE, NONE, NONE, NONE, NONE, NONE, 0, 1])
    s = take_stats(_take(lab, prog), pred, np.full(16, 0.5), N)
    p, r = precision_recall(s["conf"])
    assert r[0] == pytest.approx(4 / 8) and p[0] == pytest.approx(4 / 5)  # 4 right of 5 "up" predictions
    assert r[NONE] == pytest.approx(7 / 8) and p[NONE] == pytest.approx(7 / 10)
    assert p[1] == 0.0  # class 1 predicted once, never right
    # examples: 2 none stretches (3/4 and 4/4 right -> both mostly), 2 ups (3/4 -> yes, 1/4 -> no)
    assert s["seg_total"][0] == 2 and s["seg_mostly"][0] == 1
    assert s["seg_total"][NONE] == 2 and s["seg_mostly"][NONE] == 2
    # progress error over gesture frames with true progress in [0.25, 0.75]: 1/3 and 2/3, twice
    assert s["mid_frames"] == 4
    summ = summarise([s, s], ())
    assert summ["progress_mae_mid"] == pytest.approx((abs(0.5 - 1 / 3) + abs(0.5 - 2 / 3)) / 2)
    assert summ["most_correct"][0] == pytest.approx(0.5)


def test_back_to_back_gestures_are_two_examples():
    lab = [0] * 6
    prog = [0, 0.5, 1, 0, 0.5, 1]  # the same strike twice: progress restarts
    s = take_stats(_take(lab, prog), np.zeros(6, int), np.zeros(6), N)
    assert s["seg_total"][0] == 2


def test_trigger_runs():
    pred = np.full(40, NONE)
    pred[2:9] = 3  # one run of 7
    pred[15:18] = 2  # too short
    pred[25:35:2] = 1  # flicker between two strikes: 1,2,1,2,...
    pred[26:35:2] = 2
    assert trigger_runs(pred, 5) == 1  # per class, only the first run counts
    assert trigger_runs(pred, 5, any_strike=True) == 2  # the flicker is one run of strike frames
    assert trigger_runs(pred, 1) == 1 + 1 + 10
    assert confusion(np.array([0, 1]), np.array([1, 1]), 2).tolist() == [[0, 1], [0, 1]]
