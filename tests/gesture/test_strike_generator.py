"""Procedural VR sword-fighting recordings (gfnn.gesture.procedural): determinism, array
contracts, labels from the simulated button, class balance, gesture durations, strike
geometry in the true body frame, idle takes, tracking dropout and the config hash."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from gfnn.behaviour.directions import ANGLES_DEG, LABELS, STRIKES
from gfnn.gesture.procedural import (PHASES, Player, StrikeGeneratorConfig, config_hash,
                                     config_json, generate_dataset, generate_take,
                                     generate_take_with_truth, sample_player)
from gfnn.gesture.recording import NONE, load_npz, progress_from_button, save_npz
from gfnn.motion import quat as Q

FPS = 90


@pytest.fixture(scope="module")
def take120():
    return generate_take_with_truth(np.random.default_rng(11), 120.0, name="t120")


@pytest.fixture(scope="module")
def pool():
    """Eight takes of eight different players."""
    return generate_dataset(2, 8, 30.0)


def _arrays(rec):
    return rec.positions, rec.rotations, rec.labels, rec.progress


def _gestures(rec):
    return [(lab, a, b) for lab, a, b in rec.segments() if lab != NONE]


def _angle_err(deg, nominal):
    return np.abs((np.asarray(deg) - nominal + 180.0) % 360.0 - 180.0)


def test_same_seed_same_take_different_seed_differs():
    a = generate_take(np.random.default_rng(5), 12.0)
    b = generate_take(np.random.default_rng(5), 12.0)
    c = generate_take(np.random.default_rng(6), 12.0)
    for x, y in zip(_arrays(a), _arrays(b)):
        assert np.array_equal(x, y)
    assert a.meta == b.meta
    assert not np.allclose(a.positions, c.positions)


def test_dataset_takes_are_independently_reproducible():
    ds = generate_dataset(3, 3, 8.0, prefix="p")
    assert [r.name for r in ds] == ["p_000", "p_001", "p_002"]
    again = generate_take(np.random.default_rng([3, 2]), 8.0)
    for x, y in zip(_arrays(ds[2]), _arrays(again)):
        assert np.array_equal(x, y)
    assert ds[2].meta["seed"] == [3, 2]
    # each take has its own player
    heights = {r.meta["player"]["height_cm"] for r in ds}
    assert len(heights) == 3


def test_shapes_dtypes_and_meta(take120, tmp_path):
    rec, truth = take120
    T = 120 * FPS
    assert len(rec) == T and rec.fps == 90.0 and rec.name == "t120"
    assert rec.positions.shape == (T, 3, 3) and rec.positions.dtype == np.float64
    assert rec.rotations.shape == (T, 3, 4)
    assert rec.labels.shape == (T,) and rec.labels.dtype == np.int64
    assert rec.progress.shape == (T,) and rec.valid.shape == (T, 3)
    assert truth.positions_body.shape == (T, 3, 3) and truth.body_yaw.shape == (T,)
    assert set(np.unique(truth.phase)) <= set(range(len(PHASES)))
    m = rec.meta
    assert m["config_hash"] == config_hash(StrikeGeneratorConfig())
    assert m["seconds"] == 120.0 and m["idle_only"] is False
    assert set(m["player"]) == {f.name for f in dataclasses.fields(Player)}
    json.dumps(m)  # JSON-serialisable
    back = load_npz(save_npz(rec, tmp_path / "t.npz"))
    assert np.array_equal(back.labels, rec.labels) and back.meta == json.loads(json.dumps(m))


def test_unit_quaternions_sign_continuous_and_finite(take120):
    rec, _ = take120
    assert np.isfinite(rec.positions).all() and np.isfinite(rec.rotations).all()
    assert rec.valid.all()
    assert np.allclose(np.linalg.norm(rec.rotations, axis=-1), 1.0, atol=1e-9)
    dots = np.sum(rec.rotations[1:] * rec.rotations[:-1], axis=-1)
    assert dots.min() > 0.9  # continuous sign and no jumps between frames


def test_labels_and_progress_come_from_one_button(take120):
    rec, truth = take120
    strikes = rec.meta["strikes"]
    gestures = _gestures(rec)
    assert len(gestures) == len(strikes) > 0
    assert np.all(rec.progress[rec.labels == NONE] == 0.0)
    for (lab, a, b), s in zip(gestures, strikes):
        assert LABELS[lab] == s["label"] and (a, b) == (s["start"], s["stop"])
        assert np.allclose(rec.progress[a:b], np.linspace(0.0, 1.0, b - a))
        assert b - a >= StrikeGeneratorConfig().min_press_frames
    # at least one No-gesture frame between gestures: the button alone reproduces everything
    assert all(b0 < a1 for (_, _, b0), (_, a1, _) in zip(gestures, gestures[1:]))
    run, prog = progress_from_button(rec.labels != NONE)
    assert run.max() + 1 == len(strikes)
    assert np.array_equal(prog, rec.progress)
    assert np.array_equal(truth.pressed, rec.labels != NONE)


def test_button_is_fuzzy_around_the_true_motion(pool):
    early, late = [], []
    for rec in pool:
        for s in rec.meta["strikes"]:
            early.append(s["start"] - s["motion_start"])
            late.append(s["stop"] - s["cut_end"])
    early, late = np.array(early) / FPS, np.array(late) / FPS
    for d in (early, late):  # human timing error: both signs, tens of milliseconds
        assert (d < 0).mean() > 0.15 and (d > 0).mean() > 0.15
        assert 0.02 < np.std(d) < 0.12 and np.abs(d).max() < 0.3


def test_classes_balanced_in_a_long_take(take120):
    rec, _ = take120
    counts = np.bincount([lab for lab, _, _ in _gestures(rec)], minlength=len(STRIKES))
    assert counts.shape == (len(STRIKES),)
    assert counts.min() >= 4 and counts.max() - counts.min() <= 1


def test_gesture_durations_mostly_under_700_ms(pool):
    d = np.array([b - a for rec in pool for _, a, b in _gestures(rec)]) / FPS
    assert len(d) > 60
    assert (d < 0.7).mean() > 0.95  # thesis line 3233
    assert np.median(d) > 0.25 and d.min() > 0.1


def test_cut_travels_in_the_labelled_direction_in_the_body_frame():
    errs, chord = [], []
    for i in range(4):
        rec, truth = generate_take_with_truth(np.random.default_rng([2, i]), 30.0)
        hand = truth.to_body(rec.positions[:, 2])
        # truth.to_body undoes the body motion: agrees with the stored body-frame path
        assert np.abs(hand - truth.positions_body[:, 2]).max() < 1.0
        for (lab, a, b), s in zip(_gestures(rec), rec.meta["strikes"]):
            d = hand[b - 1] - hand[(a + b) // 2]              # second half of the gesture
            errs.append(_angle_err(np.degrees(np.arctan2(d[1], -d[0])), ANGLES_DEG[LABELS[lab]]))
            c = hand[s["cut_end"] - 1] - hand[s["cut_start"] - 1]  # the true cut, S to E
            chord.append(_angle_err(np.degrees(np.arctan2(c[1], -c[0])), s["actual_deg"]))
    errs, chord = np.array(errs), np.array(chord)
    assert (errs < 35).mean() > 0.9
    assert np.median(chord) < 6 and np.percentile(chord, 95) < 15
    # not trivially clean either: neighbours are 45 degrees apart, some strikes stray
    assert np.percentile(errs, 90) > 10


def test_body_moves_and_head_leads_the_body_frame(take120):
    rec, truth = take120
    p = rec.meta["player"]
    head = truth.positions_body[:, 0]
    assert abs(np.median(head[:, 1]) - 0.93 * p["height_cm"]) < 3.0
    assert np.ptp(truth.body_yaw) > np.radians(20) or rec.meta["events"]["turns"] == 0
    # the head looks forward relative to the body most of the time (glances are brief)
    fwd = Q.qrot(rec.rotations[:, 0], np.array([0.0, 0.0, 1.0]))
    yaw_head = np.arctan2(fwd[:, 0], fwd[:, 2])
    off = np.abs(np.angle(np.exp(1j * (yaw_head - truth.body_yaw))))
    assert np.mean(off < np.radians(15)) > 0.7 and off.max() > np.radians(25)


def test_idle_only_take_has_no_gestures_but_distractors():
    rec, truth = generate_take_with_truth(np.random.default_rng(4), 40.0, idle_only=True)
    assert np.all(rec.labels == NONE) and np.all(rec.progress == 0.0)
    assert rec.meta["idle_only"] is True and rec.meta["strikes"] == []
    assert len(rec.meta["distractors"]) >= 3
    assert PHASES.index("cut") not in truth.phase
    speed = np.linalg.norm(np.diff(rec.positions[:, 2], axis=0), axis=-1) * FPS
    assert np.percentile(speed, 99) > 40  # the hands do move


def test_dropout_gives_nan_runs_and_invalid_samples():
    cfg = StrikeGeneratorConfig(dropout_rate=0.5)
    rec = generate_take(np.random.default_rng(9), 30.0, cfg)
    runs = rec.meta["dropouts"]
    assert len(runs) > 3
    for d, a, b in runs:
        assert 1 <= b - a <= 5
        assert not rec.valid[a:b, d].any() and np.isnan(rec.positions[a:b, d]).all()
    assert np.array_equal(~rec.valid, np.isnan(rec.positions).any(-1))
    assert rec.valid.mean() > 0.9
    ok = rec.valid
    assert np.allclose(np.linalg.norm(rec.rotations[ok], axis=-1), 1.0)


def test_left_handed_and_one_handed_players():
    cfg = StrikeGeneratorConfig(left_handed_prob=1.0)
    rec, truth = generate_take_with_truth(np.random.default_rng(1), 10.0, cfg)
    assert rec.meta["player"]["left_handed"] is True
    idle = truth.phase == PHASES.index("idle")
    # the left hand sits on top of the hilt (the blade points up in guard)
    assert np.median(truth.positions_body[idle, 1, 1] - truth.positions_body[idle, 2, 1]) > 3
    cfg1 = StrikeGeneratorConfig(one_handed_prob=1.0)
    rec1, truth1 = generate_take_with_truth(np.random.default_rng(1), 10.0, cfg1)
    gap = np.linalg.norm(truth1.positions_body[:, 1] - truth1.positions_body[:, 2], axis=-1)
    assert rec1.meta["player"]["one_handed"] is True and np.median(gap) > 20


def test_explicit_player_is_used():
    player = sample_player(np.random.default_rng(0))
    rec = generate_take(np.random.default_rng(1), 5.0, player=player)
    assert rec.meta["player"] == player.to_dict()


def test_config_hash_and_validation():
    base = StrikeGeneratorConfig()
    assert config_hash(base) == config_hash(StrikeGeneratorConfig()) == config_hash()
    assert len(config_hash(base)) == 64
    assert json.loads(config_json(base))["height_cm"] == [150.0, 195.0]
    for change in ({"direction_jitter_deg": 12.0}, {"height_cm": (150.0, 190.0)},
                   {"dropout_rate": 0.1}):
        assert config_hash(dataclasses.replace(base, **change)) != config_hash(base)
    with pytest.raises(ValueError, match="height_cm"):
        StrikeGeneratorConfig(height_cm=(190.0, 150.0))
    with pytest.raises(ValueError, match="combo_prob"):
        StrikeGeneratorConfig(combo_prob=1.5)
    with pytest.raises(ValueError):
        generate_take(np.random.default_rng(0), 0.0)


def test_sloppy_button_and_quick_combos_never_merge_gestures():
    cfg = StrikeGeneratorConfig(combo_prob=1.0, combo_gap_s=(0.1, 0.1), press_jitter_s=0.12,
                                release_jitter_s=0.12, press_bias_sd_s=0.1, speed=(1.2, 1.2))
    for seed in range(4):
        rec = generate_take(np.random.default_rng(seed), 20.0, cfg)
        gestures = _gestures(rec)
        assert len(gestures) == len(rec.meta["strikes"]) > 10
        assert all(b0 < a1 for (_, _, b0), (_, a1, _) in zip(gestures, gestures[1:]))
        assert min(b - a for _, a, b in gestures) >= cfg.min_press_frames
