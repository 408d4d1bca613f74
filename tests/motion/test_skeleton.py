"""Skeleton validation, forward kinematics, inverse (from_global), resample, mirror, edits."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gfnn.motion import Motion, Skeleton, mirror_map_from_names
from gfnn.motion import quat as Q

from .conftest import random_motion, toy_skeleton


def test_skeleton_validation():
    with pytest.raises(ValueError, match="parent"):
        Skeleton(["a", "b"], [-1, 2], np.zeros((2, 3)))
    with pytest.raises(ValueError, match="root"):
        Skeleton(["a", "b"], [0, -1], np.zeros((2, 3)))
    with pytest.raises(ValueError, match="duplicate"):
        Skeleton(["a", "a"], [-1, 0], np.zeros((2, 3)))
    with pytest.raises(ValueError, match="offsets"):
        Skeleton(["a", "b"], [-1, 0], np.zeros((3, 3)))
    sk = toy_skeleton()
    assert sk.index("Head") == 2
    with pytest.raises(KeyError, match="Nope"):
        sk.index("Nope")
    assert sk.children(0) == [1, 5, 7]
    np.testing.assert_allclose(sk.bone_lengths()[6], np.linalg.norm([1, -20, 0.5]))


def test_mirror_map_conventions():
    names = ["Hips", "LeftFoot", "RightFoot", "Hand_L", "Hand_R", "L_Toe", "R_Toe",
             "arm.L", "arm.R", "Spine", "LThumb", "RThumb", "leftEye", "rightEye", "Left"]
    mm = mirror_map_from_names(names)
    pairs = {names[i]: names[j] for i, j in enumerate(mm)}
    assert pairs["LeftFoot"] == "RightFoot" and pairs["RightFoot"] == "LeftFoot"
    assert pairs["Hand_L"] == "Hand_R" and pairs["L_Toe"] == "R_Toe"
    assert pairs["arm.R"] == "arm.L" and pairs["LThumb"] == "RThumb"
    assert pairs["leftEye"] == "rightEye"
    assert pairs["Hips"] == "Hips" and pairs["Spine"] == "Spine" and pairs["Left"] == "Left"
    assert np.array_equal(mm[mm], np.arange(len(names)))


def test_fk_rest_pose_and_single_rotation():
    sk = toy_skeleton()
    m = Motion.rest(sk, 3)
    np.testing.assert_allclose(m.global_positions()[1], sk.rest_global_positions())
    # rotate the root 90 degrees about +y: the spine offset (0, 10, 1) -> (1, 10, 0)
    rot = m.rotations.copy()
    rot[:, 0] = Q.q_from_axis_angle([0, 1.0, 0], np.pi / 2)
    g = Motion(sk, 24, rot, m.positions).global_positions()
    np.testing.assert_allclose(g[0, 1], [1, 10, 0], atol=1e-12)


def test_fk_matches_per_frame_matrices():
    m = random_motion(T=4, seed=5, nonroot_pos=True)
    gp = m.global_positions()
    sk = m.skeleton
    for t in range(4):
        mats = [None] * len(sk)
        for j in range(len(sk)):
            local = np.eye(4)
            local[:3, :3] = Q.q_to_matrix(m.rotations[t, j])
            local[:3, 3] = m.positions[t, j]
            mats[j] = local if j == 0 else mats[sk.parents[j]] @ local
            np.testing.assert_allclose(gp[t, j], mats[j][:3, 3], atol=1e-9)


@settings(max_examples=20, deadline=None)
@given(st.integers(0, 10_000), st.booleans())
def test_from_global_inverts_fk(seed, nonroot):
    m = random_motion(T=5, seed=seed, nonroot_pos=nonroot)
    grot, gpos = m.global_transforms()
    back = Motion.from_global(m.skeleton, m.fps, gpos, grot)
    np.testing.assert_allclose(back.positions, m.positions, atol=1e-9)
    assert np.allclose(np.abs(np.sum(back.rotations * m.rotations, -1)), 1, atol=1e-9)
    np.testing.assert_allclose(back.global_positions(), gpos, atol=1e-9)


def test_bone_lengths_constant_under_fk():
    m = random_motion(T=20, seed=1)
    gp = m.global_positions()
    par = m.skeleton.parents
    lengths = np.linalg.norm(gp[:, 1:] - gp[:, par[1:]], axis=-1)
    np.testing.assert_allclose(lengths, np.broadcast_to(m.skeleton.bone_lengths()[1:],
                                                        lengths.shape), atol=1e-9)


@settings(max_examples=20, deadline=None)
@given(st.integers(0, 10_000), st.sampled_from(["x", "y", "z"]))
def test_mirror_is_an_involution_and_reflects(seed, axis):
    m = random_motion(T=6, seed=seed, nonroot_pos=True)
    mm = m.mirror(axis).mirror(axis)
    np.testing.assert_allclose(mm.rotations, m.rotations, atol=0)
    np.testing.assert_allclose(mm.positions, m.positions, atol=0)
    np.testing.assert_allclose(mm.skeleton.offsets, m.skeleton.offsets, atol=0)
    # the mirrored clip's global positions are the reflected positions of the partner joint
    s = np.ones(3)
    s["xyz".index(axis)] = -1
    perm = m.skeleton.mirror_map()
    np.testing.assert_allclose(m.mirror(axis).global_positions(),
                               m.global_positions()[:, perm] * s, atol=1e-9)
    assert set(m.mirror(axis).skeleton.end_sites) == {2, 8}


def test_mirror_rejects_inconsistent_map():
    m = random_motion(T=2)
    bad = np.arange(len(m.skeleton))
    bad[[3, 5]] = [5, 3]  # LeftArm <-> LeftLeg: parents differ
    with pytest.raises(ValueError, match="hierarchy"):
        m.mirror(mirror_map=bad)


def test_resample_keeps_keyframes_and_interpolates():
    m = random_motion(T=11, seed=2, fps=30.0)
    up = m.resample(60.0)
    assert up.num_frames == 21 and up.fps == 60.0
    np.testing.assert_allclose(up.global_positions()[::2], m.global_positions(), atol=1e-9)
    np.testing.assert_allclose(up.positions[1, 0], 0.5 * (m.positions[0, 0] + m.positions[1, 0]))
    assert up.duration == pytest.approx(m.duration)
    down = m.resample(12.0)  # 30 -> 12 fps: frames at 0, 2.5, 5, 7.5, 10
    assert down.num_frames == 5
    np.testing.assert_allclose(down.positions[2], m.positions[5], atol=1e-12)
    mid = Q.qslerp(m.rotations[2], m.rotations[3], 0.5)
    assert np.allclose(np.abs(np.sum(down.rotations[1] * mid, -1)), 1, atol=1e-9)


def test_resample_60_to_24_frame_count():
    m = random_motion(T=61, fps=60.0)  # exactly one second
    r = m.resample(24.0)
    assert r.num_frames == 25
    np.testing.assert_allclose(r.positions[-1], m.positions[-1], atol=1e-9)


def test_trim_concatenate_and_shapes():
    m = random_motion(T=10)
    a, b = m.trim(0, 4), m.trim(4)
    assert a.num_frames == 4 and b.num_frames == 6
    c = a.concatenate(b)
    np.testing.assert_array_equal(c.rotations, m.rotations)
    np.testing.assert_array_equal(c.positions, m.positions)
    assert m.duration == pytest.approx(9 / 30)
    with pytest.raises(ValueError, match="fps"):
        a.concatenate(b.resample(60))
    with pytest.raises(ValueError, match="rotations"):
        Motion(m.skeleton, 30, np.zeros((3, 2, 4)), np.zeros((3, 2, 3)))
    with pytest.raises(ValueError, match="fps"):
        Motion(m.skeleton, 0, m.rotations, m.positions)


def test_frame_rates_are_bounded_where_clips_are_read_and_resampled(tmp_path):
    """A corrupt or mis-scaled rate is refused where it is read (BVH frame time, dog npz, gesture
    and sword takes), and a resample that would make an absurd number of frames says so
    instead of allocating terabytes."""
    from gfnn.gesture.procedural import generate_dataset
    from gfnn.gesture.recording import Recording, RecordingError
    from gfnn.motion import load_bvh, save_bvh
    from gfnn.motion.skeleton import FPS_RANGE, MAX_RESAMPLED_FRAMES, check_fps

    assert check_fps(90, "x") == 90.0 and FPS_RANGE == (1.0, 10_000.0)
    for bad in (0.5, 1e300, 1e-300, float("nan"), True, "fast"):
        with pytest.raises(ValueError, match=r"where: field"):
            check_fps(bad, "where", "field")

    class LoaderError(ValueError):
        pass

    with pytest.raises(LoaderError, match=r"where: fps 0 is outside"):   # a loader's own error class
        check_fps(0, "where", error=LoaderError)
    p = save_bvh(random_motion(T=4), tmp_path / "a.bvh")
    text = p.read_text()
    line = next(ln for ln in text.splitlines() if ln.startswith("Frame Time:"))
    (tmp_path / "slow.bvh").write_text(text.replace(line, "Frame Time: 3600"))
    with pytest.raises(ValueError, match=r"slow\.bvh.*Frame Time: '3600' is outside \[0\.0001, 1\] seconds"):
        load_bvh(tmp_path / "slow.bvh")
    m = random_motion(T=100, fps=1.0)
    with pytest.raises(ValueError, match=f"more than {MAX_RESAMPLED_FRAMES:,}"):
        m.resample(200_000.0)
    assert m.resample(2.0).num_frames == 199
    rec = generate_dataset(0, 1, 2.0)[0]
    with pytest.raises(RecordingError, match=r"fps 1e\+300 is outside"):
        Recording(rec.positions, rec.rotations, rec.labels, rec.progress, fps=1e300, name="r")
