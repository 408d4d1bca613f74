"""Real dog loaders (skip without ../shared/data/dog): conventions, FK accuracy, dedupe, split."""

from __future__ import annotations

import numpy as np
import pytest

from gfnn.motion import dog, load_bvh
from gfnn.motion import quat as Q
from gfnn.motion.dataset import root_trajectory
from gfnn.motion.render import foot_contacts


def test_layout_constants():
    from gfnn.motion import Skeleton
    sk = Skeleton(list(dog.DOG_JOINTS), np.array(dog.DOG_PARENTS), np.ones((27, 3)))
    mm = sk.mirror_map()
    assert dog.DOG_JOINTS[mm[dog.DOG_JOINTS.index("LeftHandSite")]] == "RightHandSite"
    assert mm[0] == 0 and mm[dog.DOG_JOINTS.index("Tail1")] == dog.DOG_JOINTS.index("Tail1")


def test_motion_from_positions_recovers_a_known_motion():
    """Positions produced by FK of random local rotations are reproduced; bone directions
    and Kabsch joints are exact, so FK of the derived rotations matches to ~1e-9."""
    from gfnn.motion import Motion, Skeleton
    rng = np.random.default_rng(0)
    off = rng.normal(scale=10, size=(27, 3))
    off[0] = off[1] = 0
    sk = Skeleton(list(dog.DOG_JOINTS), np.array(dog.DOG_PARENTS), off)
    rot = Q.qnormalize(rng.normal(size=(5, 27, 4)))
    pos = np.broadcast_to(off, (5, 27, 3)).copy()
    pos[:, 0] = rng.normal(scale=30, size=(5, 3))
    m = Motion(sk, 60, rot, pos)
    g = m.global_positions()
    back = dog.motion_from_positions(sk, 60, g)
    np.testing.assert_allclose(back.global_positions(), g, atol=1e-8)
    # twist-free: single-child joints' local rotation axis is perpendicular to the bone
    j = dog.DOG_JOINTS.index("LeftForeArm")
    child = dog.DOG_JOINTS.index("LeftHand")
    axis, ang = Q.q_to_axis_angle(back.rotations[:, j])
    cos = np.abs(axis @ (off[child] / np.linalg.norm(off[child])))
    assert np.all(cos[ang > 1e-6] < 1e-6)


def test_npz_quaternions_are_global_xyzw(dog_dir):
    d = dog.read_npz(dog_dir / "npz" / "D1_008_KAN01_001.npz")
    P, G, par = d["positions"], d["quaternions"], d["parents"]
    local = Q.qrot(Q.qinv(G[:, par[1:]]), P[:, 1:] - P[:, par[1:]])
    assert np.abs(local - local[0]).max() < 1e-5  # constant offsets in the parent frame
    wxyz = G[..., [1, 2, 3, 0]]  # reading them as w, x, y, z instead breaks it
    bad = Q.qrot(Q.qinv(wxyz[:, par[1:]]), P[:, 1:] - P[:, par[1:]])
    assert np.abs(bad - bad[0]).max() > 0.05
    m = dog.load_npz(dog_dir / "npz" / "D1_008_KAN01_001.npz", fps=None)
    np.testing.assert_allclose(m.global_positions(), P * 100, atol=1e-3)  # cm
    assert np.allclose(np.abs(np.sum(m.global_rotations() * G, -1)), 1, atol=1e-5)


def test_joint_pos_rotations_reproduce_positions(dog_dir):
    f = dog_dir / "joint_pos" / "dog_trot_joint_pos.txt"
    raw = dog.read_joint_pos(f)
    m = dog.load_joint_pos(f, fps=None)
    assert m.fps == 60.0 and m.num_frames == raw.shape[0]
    err = np.abs(m.global_positions() - raw * 100).max()
    assert err < 0.05, err  # cm
    # rigid: bone lengths constant
    g = m.global_positions()
    par = m.skeleton.parents
    L = np.linalg.norm(g[:, 1:] - g[:, par[1:]], axis=-1)
    assert np.ptp(L, axis=0).max() < 1e-6


def test_duplicates_match_and_are_dropped(dog_dir):
    names = [t.name for t in dog.list_takes(dog_dir)]
    assert not set(dog.NPZ_DUPLICATES) & set(names)
    assert set(dog.NPZ_DUPLICATES.values()) <= set(names)
    allnames = [t.name for t in dog.list_takes(dog_dir, dedupe=False)]
    assert set(dog.NPZ_DUPLICATES) <= set(allnames)
    a = dog.read_joint_pos(dog_dir / "joint_pos" / "dog_walk01_joint_pos.txt")
    b = dog.read_npz(dog_dir / "npz" / "D1_008_KAN01_001.npz")["positions"]
    d = b - a
    assert np.abs(d - d[:1, :1]).max() < 1e-4  # same take up to a translation


def test_split_by_take_is_deterministic_and_disjoint(dog_dir):
    train, test = dog.dog_split(root=dog_dir)
    assert train == dog.dog_split(root=dog_dir)[0]
    assert not set(train) & set(test) and test
    assert set(train) | set(test) == {t.name for t in dog.list_takes(dog_dir)}
    assert dog.dog_split(root=dog_dir, seed=1) != (train, test)


def test_dog_at_24fps_facing_and_contacts(dog_dir):
    clips = dog.load_dog(dog_dir, names=["dog_trot", "dog_walk01"])
    m = clips["dog_walk01"]
    assert m.fps == 24.0
    assert m.num_frames == int(np.floor((1072 - 1) * 24 / 60 + 1e-9)) + 1
    assert clips["dog_trot"].skeleton is m.skeleton or np.allclose(
        clips["dog_trot"].skeleton.offsets, m.skeleton.offsets)
    tr = root_trajectory(m, dog.DOG_ROLES)
    sp = np.linalg.norm(tr["velocity"], axis=-1)
    moving = sp > 30  # cm/s
    assert moving.sum() > 50
    # the dog walks forwards: velocity along the derived facing direction
    assert np.mean(np.sum(tr["velocity"] * tr["direction"], -1)[moving] > 0) > 0.9
    c = foot_contacts(m, dog.DOG_FEET)
    assert c.shape == (m.num_frames, 4)
    assert 0.3 < c[moving].mean() < 0.9  # walking duty factors


def test_convert_dog_writes_bvh(dog_dir, tmp_path, monkeypatch):
    # convert two takes only, to stay fast
    real = dog.list_takes

    def few(root=None, dedupe=True):
        return [t for t in real(root, dedupe) if t.name in ("dog_trot", "dog_pace")]

    monkeypatch.setattr(dog, "list_takes", few)
    paths = dog.convert_dog(tmp_path, dog_dir)
    assert sorted(p.stem for p in paths) == ["dog_pace", "dog_trot"]
    m = load_bvh(tmp_path / "dog_trot.bvh")
    assert m.fps == pytest.approx(24.0) and m.skeleton.names == list(dog.DOG_JOINTS)
    ref = dog.load_dog(dog_dir, names=["dog_trot"])["dog_trot"]
    np.testing.assert_allclose(m.global_positions(), ref.global_positions(), atol=1e-4)
    assert (tmp_path / "split.json").exists()


def test_shared_rest_pose_is_symmetric_so_mirror_keeps_the_skeleton(dog_dir):
    m = dog.load_dog(dog_dir, names=["dog_trot"])["dog_trot"]
    sk = m.skeleton
    mm = sk.mirror_map()
    np.testing.assert_allclose(sk.offsets, sk.offsets[mm] * [-1, 1, 1], atol=1e-9)
    assert sk.is_symmetric() and not dog.dog_skeleton(
        dog.read_joint_pos(dog_dir / "joint_pos" / "dog_trot_joint_pos.txt")[0] * 100,
        symmetric=False).is_symmetric()
    # rest pose: standing, facing +z, feet well below the hips
    rest = sk.rest_global_positions()
    assert rest[sk.index("Head"), 2] > 30 and rest[sk.index("Tail1Site"), 2] < -20
    assert rest[sk.index("LeftFootSite"), 1] < -40 and rest[sk.index("LeftHandSite"), 0] > 0
    mir = m.mirror()
    np.testing.assert_allclose(mir.skeleton.offsets, sk.offsets, atol=1e-9)
    np.testing.assert_allclose(mir.global_positions(),
                               m.global_positions()[:, mm] * [-1, 1, 1], atol=1e-9)
    raw = dog.read_joint_pos(dog_dir / "joint_pos" / "dog_walk01_joint_pos.txt") * 100
    w = dog.load_joint_pos(dog_dir / "joint_pos" / "dog_walk01_joint_pos.txt", fps=None,
                           skeleton=sk)
    assert np.abs(w.global_positions() - raw).max() < 0.05  # still exact to < 0.5 mm


def _dog_npz(path, **over):
    """A small synthetic clip in the npz layout (no real data needed), fields overridden."""
    T = 3
    d = {"positions": np.zeros((T, 27, 3)), "quaternions": np.tile([0.0, 0.0, 0.0, 1.0], (T, 27, 1)),
         "bone_names": np.array(dog.DOG_JOINTS), "parent_indices": np.array(dog.DOG_PARENTS),
         "framerate": np.array(60.0)}
    d.update(over)
    np.savez(path, **d)
    return path


def test_bad_npz_clips_raise_naming_file_and_field(tmp_path):
    """Malformed npz clips raise ValueError naming the file and the field; none returns NaN
    or a non-positive frame rate, and no numpy/zipfile error escapes."""
    assert dog.read_npz(_dog_npz(tmp_path / "good.npz"))["fps"] == 60.0
    pos = np.zeros((3, 27, 3))
    pos[1, 4, 2] = np.nan
    cases = {
        "nanpos": ({"positions": pos}, r"'positions' is not finite at frame 1, joint 'Head'"),
        "zeroquat": ({"quaternions": np.zeros((3, 27, 4))}, "'quaternions' is zero"),
        "fpsnan": ({"framerate": np.array(np.nan)}, "'framerate' must be one positive number"),
        "fps0": ({"framerate": np.array(0.0)}, "'framerate' must be one positive number"),
        "fpsvec": ({"framerate": np.array([60.0, 60.0])}, "'framerate'"),
        "pos0d": ({"positions": np.array(1.0)}, r"'positions' has shape \(\)"),
        "posstr": ({"positions": np.full((3, 27, 3), "a")}, "'positions'.*dtype <U1"),
        "noframes": ({"positions": np.zeros((0, 27, 3)), "quaternions": np.zeros((0, 27, 4))}, "T >= 1"),
        "parents2d": ({"parent_indices": np.zeros((27, 2), int)}, "'parent_indices'"),
    }
    for name, (over, match) in cases.items():
        f = _dog_npz(tmp_path / f"{name}.npz", **over)
        with pytest.raises(ValueError, match=rf"{name}\.npz: .*{match}"):
            dog.read_npz(f)
    good = (tmp_path / "good.npz").read_bytes()
    for name, data in (("truncated", good[: len(good) // 2]), ("empty", b""), ("text", b"hello")):
        (tmp_path / f"{name}.npz").write_bytes(data)
        with pytest.raises(ValueError, match=rf"{name}\.npz: not a readable \.npz clip"):
            dog.read_npz(tmp_path / f"{name}.npz")
    np.save(tmp_path / "array.npy", np.zeros(3))
    with pytest.raises(ValueError, match=r"array\.npy: not a readable \.npz clip"):
        dog.read_npz(tmp_path / "array.npy")


def test_bad_text_clips_name_file_and_line(tmp_path):
    line = ",".join(["0.1"] * 81)
    f = tmp_path / "a_joint_pos.txt"
    f.write_text(line + "\n\n" + line.replace("0.1", "nan", 1) + "\n")
    with pytest.raises(ValueError, match=r"a_joint_pos\.txt, line 3: 'nan' is not finite"):
        dog.read_joint_pos(f)
    f.write_bytes(b"\xff\xfe" + line.encode())
    with pytest.raises(ValueError, match=r"a_joint_pos\.txt: not a text clip"):
        dog.read_joint_pos(f)
    f.write_text(line + "\n" + line + "\n")                 # all 27 joints at one point: no skeleton
    with pytest.raises(ValueError, match=r"a_joint_pos\.txt: every joint is at one point in every frame \(2 frames\)"):
        dog.read_joint_pos(f)
    f.write_text(line + "\n" + line.replace("0.1", "0.2", 3) + "\n")   # the fast path reads a good clip
    assert dog.read_joint_pos(f).shape == (2, 27, 3)
    f.write_text(line + "\n" + ",".join(["0.1"] * 80) + "\n")          # a short row: the slow path names it
    with pytest.raises(ValueError, match=r"a_joint_pos\.txt, line 2: 80 values, expected 81"):
        dog.read_joint_pos(f)
