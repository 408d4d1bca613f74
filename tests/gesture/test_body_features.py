"""Body frame (eq. 5.1), features (eq. 5.2 + app. B), augmentation (§5.4.3) and recordings."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gfnn.gesture.augment import AugmentConfig, augment, augment_all, time_scale
from gfnn.gesture.body import TAU_THESIS, BodyFilter, alpha_from_tau, body_frame, fill_missing
from gfnn.gesture.features import LAYOUT, recording_features
from gfnn.gesture.recording import (NONE, Recording, RecordingError, load_csv, load_npz,
                                    progress_from_button, save_npz, CSV_POSE_COLUMNS)
from gfnn.motion.quat import q_from_axis_angle, qconj, qmul, qrot


def wander(T: int, seed: int, gestures: bool = True) -> Recording:
    """A random but smooth take: head walking and turning, hands moving in front."""
    r = np.random.default_rng(seed)
    t = np.arange(T) / 90.0
    yaw = np.cumsum(r.normal(0, 0.02, T))
    up = np.array([0.0, 1.0, 0.0])
    qy = q_from_axis_angle(np.broadcast_to(up, (T, 3)), yaw)
    base = np.cumsum(r.normal(0, 0.3, (T, 3)) * [1, 0, 1], 0)
    head = base + [0, 165, 0] + 3 * np.sin(t[:, None] * [1.3, 2.1, 0.7])
    local = np.stack([np.zeros((T, 3)) + [0, -5, 5],
                      [12, -45, 35] + 20 * np.sin(t[:, None] * [2.0, 3.1, 1.7] + 1),
                      [-12, -40, 38] + 20 * np.sin(t[:, None] * [2.0, 3.1, 1.7])], 1)
    pos = head[:, None] + qrot(qy[:, None], local)
    ax = r.normal(size=(3, 3))
    ax /= np.linalg.norm(ax, axis=-1, keepdims=True)
    loc_rot = q_from_axis_angle(np.broadcast_to(ax, (T, 3, 3)), 0.4 * np.sin(t[:, None] * [0.9, 1.4, 2.2]))
    rot = qmul(qy[:, None], loc_rot)
    lab = np.full(T, NONE)
    prog = np.zeros(T)
    if gestures:
        for k, a in enumerate(range(40, T - 50, 120)):
            lab[a:a + 45] = k % 8
            prog[a:a + 45] = np.linspace(0, 1, 45)
    return Recording(pos, rot, lab, prog, name=f"wander{seed}")


# ---------------------------------------------------------------------------- body frame

def test_alpha_reading_matches_thesis_weight():
    # 0.9 read as the weight of the previous estimate at 90 Hz
    assert alpha_from_tau(TAU_THESIS, 90.0) == pytest.approx(0.1)
    assert alpha_from_tau(0.0, 90.0) == 1.0
    assert alpha_from_tau(0.2, 90.0) < alpha_from_tau(0.1, 90.0)
    with pytest.raises(ValueError):
        alpha_from_tau(-1.0, 90.0)


@settings(max_examples=15, deadline=None)
@given(st.integers(0, 10_000), st.sampled_from(["yaw", "full"]))
def test_streaming_filter_equals_offline(seed, rotation):
    rec = wander(200, seed)
    o, f = body_frame(rec.positions[:, 0], rec.rotations[:, 0], fps=90.0, rotation=rotation)
    flt = BodyFilter(rotation=rotation)
    for t in range(len(rec)):
        so, sf = flt.step(rec.positions[t, 0], rec.rotations[t, 0])
        np.testing.assert_allclose(so, o[t], atol=1e-9)
        np.testing.assert_allclose(sf, f[t], atol=1e-9)
    # orthonormal, right-handed frames; yaw frames keep world up
    np.testing.assert_allclose(np.einsum("tji,tjk->tik", f, f), np.broadcast_to(np.eye(3), f.shape), atol=1e-9)
    np.testing.assert_allclose(np.linalg.det(f), 1.0, atol=1e-9)
    if rotation == "yaw":
        np.testing.assert_allclose(f[:, :, 1], np.broadcast_to([0, 1, 0], (len(f), 3)), atol=1e-12)


def test_filter_smooths_a_glance_and_follows_a_turn():
    T = 270
    yaw = np.zeros(T)
    yaw[90:99] = np.deg2rad(60)  # a 0.1 s glance
    yaw[180:] = np.deg2rad(90)  # a real turn
    q = q_from_axis_angle(np.broadcast_to([0.0, 1.0, 0.0], (T, 3)), yaw)
    _, f = body_frame(np.zeros((T, 3)) + [0, 160, 0], q)
    heading = np.rad2deg(np.arctan2(f[:, 0, 2], f[:, 2, 2]))
    assert heading[98] == pytest.approx(60 * (1 - 0.9**9), abs=4)  # damped (chordal ~ slerp)
    assert heading[179] < 2  # and forgotten
    assert heading[-1] == pytest.approx(90, abs=1)  # a turn is followed within a second


def test_missing_head_samples_hold_the_last_valid():
    rec = wander(120, 3)
    pos, rot = rec.positions[:, 0].copy(), rec.rotations[:, 0].copy()
    pos[30:50] = np.nan
    rot[30:50] = np.nan
    valid = np.isfinite(pos).all(-1)
    o, f = body_frame(pos, rot, valid)
    assert np.isfinite(o).all() and np.isfinite(f).all()
    flt = BodyFilter()
    for t in range(120):
        so, sf = flt.step(pos[t], rot[t], valid[t])
        np.testing.assert_allclose(so, o[t], atol=1e-9)
        np.testing.assert_allclose(sf, f[t], atol=1e-9)
    assert np.array_equal(fill_missing(np.array([[np.nan], [1.0], [np.nan], [3.0]]),
                                       np.array([False, True, False, True])), [[1.0], [1.0], [1.0], [3.0]])


# ------------------------------------------------------------------------------ features

@settings(max_examples=20, deadline=None)
@given(st.floats(-np.pi, np.pi), st.floats(-300, 300), st.floats(-300, 300), st.integers(0, 1000))
def test_features_invariant_to_where_the_player_stands(angle, dx, dz, seed):
    """Turning and moving the whole scene about the vertical leaves every feature unchanged."""
    rec = wander(150, seed)
    q = q_from_axis_angle(np.array([0.0, 1.0, 0.0]), angle)
    moved = Recording(qrot(q, rec.positions) + [dx, 0.0, dz], qmul(np.broadcast_to(q, rec.rotations.shape),
                                                                   rec.rotations), rec.labels, rec.progress)
    a, b = recording_features(rec), recording_features(moved)
    a[:, LAYOUT.slice("hand_phi")] = np.angle(np.exp(1j * a[:, LAYOUT.slice("hand_phi")]))
    b[:, LAYOUT.slice("hand_phi")] = np.angle(np.exp(1j * b[:, LAYOUT.slice("hand_phi")]))
    np.testing.assert_allclose(a, b, atol=2e-3)


def test_feature_values_of_a_known_motion():
    """Still head facing +z; the right hand moves at 90 cm/s to the player's left (+x)."""
    T = 20
    head = np.zeros((T, 3)) + [0, 160, 0]
    hand = np.stack([np.arange(T) * 1.0 + 10, np.full(T, 120.0), np.full(T, 40.0)], -1)
    pos = np.stack([head, hand, hand], 1)
    rot = np.zeros((T, 3, 4))
    rot[..., 3] = 1
    f = recording_features(Recording(pos, rot, np.full(T, NONE), np.zeros(T)))
    assert f.shape == (T, 12)
    np.testing.assert_allclose(f[5, LAYOUT.slice("hand_pos")], [15, -40, 40], atol=1e-4)
    np.testing.assert_allclose(f[5:, LAYOUT.slice("hand_speed")], 90.0, rtol=1e-5)
    np.testing.assert_allclose(f[5:, LAYOUT.slice("hand_accel")], 0.0, atol=1e-2)
    np.testing.assert_allclose(f[:, LAYOUT.slice("hand_rot")], np.broadcast_to([0, 0, 0, 1], (T, 4)), atol=1e-6)
    assert f[0, LAYOUT.slice("hand_speed")] == 0.0
    rho, theta, phi = f[5, 9:12]
    assert rho == pytest.approx(np.sqrt(15**2 + 40**2 + 40**2), rel=1e-5)
    assert theta > np.pi / 2  # below the head
    assert phi > 0  # toward the player's left (+x)


def test_features_finite_under_tracking_loss():
    rec = wander(200, 1)
    pos = rec.positions.copy()
    pos[50:60, 2] = np.nan
    pos[100:103, 0] = np.nan
    f = recording_features(Recording(pos, rec.rotations, rec.labels, rec.progress))
    assert np.isfinite(f).all()


# ---------------------------------------------------------------------------- augmentation

def test_time_scale_resamples_and_keeps_linear_progress():
    rec = wander(600, 2)
    assert time_scale(rec, 1.0).positions.shape == rec.positions.shape
    np.testing.assert_allclose(time_scale(rec, 1.0).positions, rec.positions)
    fast = time_scale(rec, 1.15)
    assert len(fast) == int((len(rec) - 1) / 1.15) + 1
    for lab, a, b in fast.segments():
        if lab != NONE:
            np.testing.assert_allclose(fast.progress[a:b], np.linspace(0, 1, b - a))
            assert abs((b - a) - 45 / 1.15) <= 2
        else:
            assert (fast.progress[a:b] == 0).all()
    assert np.allclose(np.linalg.norm(fast.rotations, axis=-1), 1)


def test_scale_only_scales_the_body_frame_geometry():
    rec = wander(300, 4, gestures=False)
    cfg = AugmentConfig(scale=(1.1, 1.1), pos_amplitude=(0, 0), rot_amplitude=(0, 0), time_scale=(1, 1))
    big = augment(rec, np.random.default_rng(0), cfg)
    # horizontal offsets of the hands from the (smoothed) head grow by 10 %, rotations untouched
    d0 = (rec.positions[:, 2] - rec.positions[:, 0])[:, [0, 2]]
    d1 = (big.positions[:, 2] - big.positions[:, 0])[:, [0, 2]]
    np.testing.assert_allclose(d1, 1.1 * d0, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(big.rotations, rec.rotations, atol=1e-12)


def test_augment_all_is_deterministic_and_perturbs_within_range():
    recs = [wander(400, 5), wander(400, 6)]
    a, b = augment_all(recs, 0), augment_all(recs, 0)
    assert len(a) == 2 * 7
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x.positions, y.positions)
    # both hands receive the same position and rotation perturbation: the grip stays rigid
    rigid = AugmentConfig(scale=(1, 1), time_scale=(1, 1), copies=1)
    r0 = recs[0]
    y = augment(r0, np.random.default_rng(3), rigid)
    np.testing.assert_allclose(y.positions[:, 2] - y.positions[:, 1], r0.positions[:, 2] - r0.positions[:, 1],
                               atol=1e-9)
    assert not np.allclose(y.positions[:, 2], r0.positions[:, 2])
    rel0 = qmul(qconj(r0.rotations[:, 1]), r0.rotations[:, 2])
    rel1 = qmul(qconj(y.rotations[:, 1]), y.rotations[:, 2])
    # one rotation in both hands' local frames conjugates their relative rotation: same angle
    np.testing.assert_allclose(np.abs(rel1[:, 3]), np.abs(rel0[:, 3]), atol=1e-6)
    for x in a[2:]:
        orig = recs[0] if x.name == recs[0].name else recs[1]
        assert 0.85 <= x.meta["augmented"]["scale"] <= 1.15
        assert 0.85 <= x.meta["augmented"]["time_scale"] <= 1.15
        assert len(x) == pytest.approx(len(orig) / x.meta["augmented"]["time_scale"], abs=2)


# ------------------------------------------------------------------------------ recordings

def test_progress_from_button():
    run, prog = progress_from_button(np.array([0, 1, 1, 1, 0, 1, 0, 1, 1], bool))
    assert run.tolist() == [-1, 0, 0, 0, -1, 1, -1, 2, 2]
    np.testing.assert_allclose(prog, [0, 0, 0.5, 1, 0, 1, 0, 0, 1])


def test_recording_validation_names_the_field():
    T = 5
    rot = np.zeros((T, 3, 4))
    rot[..., 3] = 1
    with pytest.raises(RecordingError, match="positions"):
        Recording(np.zeros((T, 2, 3)), rot, np.zeros(T, int), np.zeros(T))
    with pytest.raises(RecordingError, match="labels"):
        Recording(np.zeros((T, 3, 3)), rot, np.full(T, 9), np.zeros(T))
    bad = rot.copy()
    bad[2, 1] = [0, 0, 0, 2]
    with pytest.raises(RecordingError, match="frame 2, left"):
        Recording(np.zeros((T, 3, 3)), bad, np.zeros(T, int), np.zeros(T))


def test_npz_round_trip(tmp_path):
    rec = wander(100, 7)
    back = load_npz(save_npz(rec, tmp_path / "a.npz"))
    np.testing.assert_allclose(back.positions, rec.positions, rtol=1e-6)
    assert back.labels.tolist() == rec.labels.tolist() and back.name == rec.name
    with pytest.raises(RecordingError, match="b.npz"):
        load_npz(tmp_path / "b.npz")


def _csv(rows, cols=("t", *CSV_POSE_COLUMNS, "label", "button")):
    return ",".join(cols) + "\n" + "".join(",".join(str(v) for v in r) + "\n" for r in rows)


def test_csv_loader(tmp_path):
    pose = [0, 160, 0, 0, 0, 0, 1] + [10, 120, 40, 0, 0, 0, 1] * 2
    rows = [[i / 90, *pose, "Up-right" if 2 <= i <= 5 else "none", int(3 <= i <= 5)] for i in range(10)]
    p = tmp_path / "take.csv"
    p.write_text(_csv(rows))
    rec = load_csv(p)
    assert rec.fps == pytest.approx(90)
    assert rec.labels.tolist() == [NONE] * 3 + [1] * 3 + [NONE] * 4
    np.testing.assert_allclose(rec.progress[3:6], [0, 0.5, 1])
    rows[4][5] = ""  # a missing head sample
    p.write_text(_csv(rows))
    assert not load_csv(p).valid[4, 0]
    rows[6][3] = "abc"
    p.write_text(_csv(rows))
    with pytest.raises(RecordingError, match=r"line 8: column 'head_pz'"):
        load_csv(p)
    rows[6][3] = "0"
    rows[7][-2] = "sideways"
    p.write_text(_csv(rows))
    with pytest.raises(RecordingError, match=r"line 9: column 'label'"):
        load_csv(p)
    p.write_text("t,label\n0,none\n")
    with pytest.raises(RecordingError, match="missing column"):
        load_csv(p)


def test_csv_loader_rejects_malformed_files(tmp_path):
    """Truncated rows, non-finite times and non-UTF-8 bytes raise RecordingError naming the
    file and the (physical) line; a spreadsheet's byte order mark is accepted."""
    pose = [0, 160, 0, 0, 0, 0, 1] + [10, 120, 40, 0, 0, 0, 1] * 2
    rows = [[i / 90, *pose, "none", 0] for i in range(6)]
    text = _csv(rows)
    p = tmp_path / "take.csv"
    p.write_bytes(b"\xef\xbb\xbf" + text.encode())
    assert len(load_csv(p)) == 6
    p.write_text(text[: len(text) - 30])  # cut inside the last row, as a crashed recorder leaves it
    with pytest.raises(RecordingError, match=r"take\.csv: line 7: \d+ cells, the header has 24"):
        load_csv(p)
    rows[3][0] = "nan"
    p.write_text(_csv(rows))
    with pytest.raises(RecordingError, match=r"take\.csv: line 5: column 't' must be a finite number"):
        load_csv(p)
    rows[3][0] = 3 / 90
    lines = _csv(rows).splitlines()
    p.write_text("\n".join([lines[0], "", "", *lines[1:3], lines[2], *lines[3:]]) + "\n")  # blank lines, a repeat
    with pytest.raises(RecordingError, match=r"take\.csv: line 6: column 't' must increase"):
        load_csv(p)
    p.write_bytes(text.encode() + b"\xff\n")
    with pytest.raises(RecordingError, match=r"take\.csv: not UTF-8"):
        load_csv(p)
    (tmp_path / "cut.npz").write_bytes(b"PK\x03\x04 truncated")
    (tmp_path / "empty.npz").write_bytes(b"")
    for name in ("cut.npz", "empty.npz"):
        with pytest.raises(RecordingError, match=rf"{name}: not a readable gesture recording"):
            load_npz(tmp_path / name)


def test_a_take_in_the_wrong_unit_is_warned_about(tmp_path):
    """Hands a median 0.57 "cm" from the head are a take in metres read as cm: load_takes
    warns and says --units m; read in metres, the same take is a person's reach (no warning).
    The check is the head-to-hand distance, so a tracking origin above the floor does not matter."""
    import warnings

    from gfnn.gesture.dataset import load_takes
    from gfnn.gesture.recording import RecordingWarning, scale_problem

    pose_m = [0, 1.6, 0, 0, 0, 0, 1] + [0.1, 1.2, 0.4, 0, 0, 0, 1] * 2   # metres: hands 0.574 from the head
    rows = [[i / 90, *pose_m, "none", 0] for i in range(10)]
    (tmp_path / "take.csv").write_text(_csv(rows))
    with pytest.warns(RecordingWarning, match=r"take\.csv: the hands are a median 0\.574 cm .* --units m"):
        load_takes(tmp_path)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        (rec,) = load_takes(tmp_path, units="m")
    assert scale_problem(rec) is None
    far = Recording(rec.positions * 100, rec.rotations, rec.labels, rec.progress, name="far")   # cm read as m
    assert "far: the hands are a median 5.74e+03 cm" in scale_problem(far) and "--units cm" in scale_problem(far)
    high = Recording(rec.positions + [0.0, -160.0, 0.0], rec.rotations, rec.labels, rec.progress)  # origin moved
    assert scale_problem(high) is None
    lost = Recording(rec.positions, rec.rotations, rec.labels, rec.progress, valid=np.zeros((10, 3), bool))
    assert scale_problem(lost) is None                              # nothing tracked: nothing to judge


def test_a_take_with_no_tracked_frame_is_refused(tmp_path):
    """Every pose NaN, or every quaternion of norm 5: accepted and plotted before (exit 0)."""
    for name, pose in (("nan", ["nan"] * 21), ("norm5", [0, 160, 0, 0, 0, 3, 4] + [10, 120, 40, 0, 0, 3, 4] * 2)):
        p = tmp_path / f"{name}.csv"
        p.write_text(_csv([[i / 90, *pose, "none", 0] for i in range(10)]))
        with pytest.raises(RecordingError, match=rf"{name}\.csv: no frame has a valid head and hand sample \(10 frames"):
            load_csv(p)


def test_a_button_csv_missing_its_button_column_is_warned_about(tmp_path):
    """A button-scheme take names the gesture shown on every frame; without its ``button``
    column every frame reads as a strike, and load_takes says what to add. With the column
    (or idle frames labelled 'none'), or under 2 s, nothing is said."""
    import warnings

    from gfnn.gesture.dataset import load_takes
    from gfnn.gesture.recording import RecordingWarning

    pose = [0, 160, 0, 0, 0, 0, 1] + [10, 120, 40, 0, 0, 0, 1] * 2
    rows = [[i / 90, *pose, "Up", int(90 <= i < 150)] for i in range(270)]           # 3 s, one strike
    (tmp_path / "take.csv").write_text(_csv(rows))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        (rec,) = load_takes(tmp_path)
    assert (rec.labels == NONE).sum() == 210
    (tmp_path / "take.csv").write_text(_csv([r[:-1] for r in rows], cols=("t", *CSV_POSE_COLUMNS, "label")))
    with pytest.warns(RecordingWarning, match=r"take\.csv: every frame of its 3\.0 s is labelled a strike.*'button' column"):
        load_takes(tmp_path)
    (tmp_path / "take.csv").write_text(_csv([r[:-1] for r in rows[:120]], cols=("t", *CSV_POSE_COLUMNS, "label")))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        load_takes(tmp_path)                                                         # 1.3 s: too short to judge


def test_a_dropped_csv_row_is_named_with_its_fix(tmp_path):
    """A row missing from a 90 Hz CSV (a dropped tracking frame) is an uneven step: the error
    says how many frames are missing and that empty pose cells stand for them; an irregular
    step asks for resampling."""
    pose = [0, 160, 0, 0, 0, 0, 1] + [10, 120, 40, 0, 0, 0, 1] * 2
    rows = [[i / 90, *pose, "none", 0] for i in range(12) if i != 6]
    p = tmp_path / "take.csv"
    p.write_text(_csv(rows))
    with pytest.raises(RecordingError, match=r"line 8: uneven time step .*about 1 missing frame\(s\) here: add"):
        load_csv(p)
    rows = [[i / 90 + (0.004 if i == 6 else 0), *pose, "none", 0] for i in range(12)]
    p.write_text(_csv(rows))
    with pytest.raises(RecordingError, match="resample the recording"):
        load_csv(p)
