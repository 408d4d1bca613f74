"""Mocap clips as tracked takes (gfnn.gesture.mocap)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from gfnn.behaviour.directions import LABELS
from gfnn.gesture.features import recording_features
from gfnn.gesture.mocap import read_segments, recording_from_motion
from gfnn.gesture.recording import NONE, RecordingError
from gfnn.motion import Motion
from gfnn.motion.skeleton import Skeleton

BANDAI = Path(os.environ.get("GFNN_DATA", Path(__file__).resolve().parents[2].parent / "shared" / "data")) / "bvh" / "bandai"


def test_joints_units_rate_and_facing(arms):
    rec = recording_from_motion(arms(), units="cm")
    assert rec.meta["joints"] == ["Head", "Hand_L", "Hand_R"]
    assert rec.fps == 90.0 and len(rec) == 29 * 3 + 1
    np.testing.assert_allclose(rec.positions[0, 0], [0, 210, 0], atol=1e-6)
    # facing from the arms: left (+x) minus right gives +z forward, so rest devices are identity
    np.testing.assert_allclose(np.abs(rec.rotations[:, :, 3]), 1.0, atol=1e-9)
    m = recording_from_motion(arms(), units="m")
    np.testing.assert_allclose(m.positions, 100 * rec.positions)
    assert np.isfinite(recording_features(rec)).all()


def test_segments_label_with_linear_progress(tmp_path, arms):
    p = tmp_path / "seg.csv"
    p.write_text("start_s,end_s,label\n0.1,0.4,Down-left\n")
    rec = recording_from_motion(arms(), segments=p)
    lab = rec.labels
    assert (lab[9:37] == 5).all() and lab[8] == NONE and lab[37] == NONE
    np.testing.assert_allclose(rec.progress[9:37], np.linspace(0, 1, 28))
    p.write_text("start_s,end_s,label\n0.1,0.4,sideways\n")
    with pytest.raises(RecordingError, match="line 2: column 'label'"):
        read_segments(p)
    p.write_text("start_s,end_s,label\n0.1,0.4,up\n0.3,0.5,up\n")
    with pytest.raises(RecordingError, match="overlap"):
        read_segments(p)


def test_a_folder_mixing_mocap_and_tracked_takes_is_warned_about(tmp_path, arms):
    """Mocap takes express device rotations against the first frame, tracked ones as the
    devices report them: a folder holding both trains, with a warning naming one of each."""
    import warnings

    from gfnn.gesture.dataset import load_takes
    from gfnn.gesture.procedural import generate_take
    from gfnn.gesture.recording import RecordingWarning, save_npz

    save_npz(recording_from_motion(arms(T=60), units="cm"), tmp_path / "a_mocap.npz")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert len(load_takes(tmp_path)) == 1                       # one source: no warning
    save_npz(generate_take(np.random.default_rng(0), 2.0), tmp_path / "b_tracked.npz")
    with pytest.warns(RecordingWarning, match=r"1 take\(s\) from motion capture \(e\.g\. a_mocap\.npz\) beside 1 from "
                                               r"tracked devices \(e\.g\. b_tracked\.npz\).*one source"):
        assert len(load_takes(tmp_path)) == 2


def test_segments_file_errors_name_the_physical_line(tmp_path):
    """Infinite times, non-UTF-8 bytes are named errors; blank lines do not shift the line
    numbers; a byte order mark is not part of the first column's name."""
    p = tmp_path / "seg.csv"
    p.write_text("start_s,end_s,label\n0,inf,up\n")
    with pytest.raises(RecordingError, match=r"seg\.csv: line 2: need 0 <= start_s < end_s"):
        read_segments(p)
    p.write_text("start_s,end_s,label\n\n\n0,x,up\n")
    with pytest.raises(RecordingError, match=r"seg\.csv: line 4: need numeric columns"):
        read_segments(p)
    p.write_bytes(b"start_s,end_s,label\n0,1,\xff\n")
    with pytest.raises(RecordingError, match=r"seg\.csv: not UTF-8"):
        read_segments(p)
    p.write_bytes(b"\xef\xbb\xbfstart_s,end_s,label\n0,1,up\n")
    assert read_segments(p) == [(0.0, 1.0, 0)]
    p.write_text("4,5,Left\n6,7,Up\n")   # no header: said so, not "line 2: need numeric columns"
    with pytest.raises(RecordingError, match=r"seg\.csv: line 1: the header must name the columns start_s,end_s,label"):
        read_segments(p)


def test_a_segment_past_the_clips_end_is_an_error(tmp_path, arms):
    """A time typo (200 s on a 1 s clip) once labelled nothing, silently."""
    p = tmp_path / "seg.csv"
    p.write_text("start_s,end_s,label\n0.1,200,up\n")
    with pytest.raises(RecordingError, match=r"seg\.csv: segment 0\.1-200 s ends after the clip \(0\.97 s long\)"):
        recording_from_motion(arms(), segments=p)
    assert recording_from_motion(arms(), segments=[(0.1, 0.97, "up")]).meta["segments"] == 1   # to the last frame
    with pytest.warns(UserWarning, match=r"segments: segment 0\.5-0\.5 s is shorter than two frames at 90 Hz"):
        rec = recording_from_motion(arms(), segments=[(0.5, 0.5, "up"), (0.1, 0.3, "left")])   # was dropped silently
    assert set(rec.labels.tolist()) == {LABELS.index("left"), LABELS.index("none")}


def test_missing_joint_is_named(arms):
    m = arms()
    sk = Skeleton(["Hips", "Spine"], np.array([-1, 0]), np.zeros((2, 3)))
    bare = Motion.rest(sk, 5, 30.0)
    with pytest.raises(RecordingError, match="no head joint"):
        recording_from_motion(bare)
    assert recording_from_motion(m, head="Spine").meta["joints"][0] == "Spine"


@pytest.mark.realdata
@pytest.mark.skipif(not BANDAI.exists(), reason=f"real mocap not found at {BANDAI} (set GFNN_DATA)")
def test_real_slash_clip():
    from gfnn.motion import load_bvh

    rec = recording_from_motion(load_bvh(BANDAI / "dataset-1_slash_normal_001.bvh"))
    assert rec.meta["joints"] == ["Head", "Hand_L", "Hand_R"]
    feats = recording_features(rec)
    assert np.isfinite(feats).all()
    speed = feats[:, 7]
    assert 150 < np.percentile(speed, 99) < 2000  # a slash: hands at metres per second
    assert 100 < np.median(rec.positions[:, 0, 1]) < 200  # head height in cm
