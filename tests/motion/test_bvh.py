"""BVH reader/writer: round trips, channel layouts, error messages, fuzzing, real files."""

from __future__ import annotations

import tracemalloc

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gfnn.motion import BVHError, Motion, load_bvh, save_bvh
from gfnn.motion import quat as Q
from gfnn.motion.bvh import dumps_bvh, loads_bvh

from .conftest import random_motion

SMALL = """HIERARCHY
ROOT Hips
{
\tOFFSET 0 0 0
\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
\tJOINT Chest
\t{
\t\tOFFSET 0 10 0
\t\tCHANNELS 6 Yrotation Xposition Xrotation Yposition Zposition Zrotation
\t\tJOINT Head {
\t\t\tOFFSET 0 5 1
\t\t\tCHANNELS 3 Xrotation Zrotation Yrotation
\t\t\tEnd Site
\t\t\t{
\t\t\t\tOFFSET 0 3 0
\t\t\t}
\t\t}
\t}
\tJOINT Leg
\t{
\t\tOFFSET 2 -1 0
\t\tCHANNELS 1 Xrotation
\t}
}
MOTION
Frames: 2
Frame Time: 0.0333333
1 2 3 90 0 0   0 4 0 0 5 6   0 0 0   0
1 2 3 0 0 0   90 0 0 0 0 0   10 20 30   45
"""


def same_rot(a, b, atol=1e-7):
    return np.allclose(np.abs(np.sum(a * b, -1)), 1.0, atol=atol)


def test_reads_mixed_channels_orders_and_end_sites():
    m = loads_bvh(SMALL)
    assert m.skeleton.names == ["Hips", "Chest", "Head", "Leg"]
    assert list(m.skeleton.parents) == [-1, 0, 1, 0]
    assert m.fps == 30.0 and m.num_frames == 2
    np.testing.assert_allclose(m.skeleton.end_sites[2], [0, 3, 0])
    np.testing.assert_allclose(m.positions[:, 0], [[1, 2, 3], [1, 2, 3]])
    # non-root position channels replace the offset, in the declared channel order
    np.testing.assert_allclose(m.positions[0, 1], [4, 0, 5])
    np.testing.assert_allclose(m.positions[:, 2], [[0, 5, 1]] * 2)
    # root Zrotation 90 in frame 0
    assert same_rot(m.rotations[0, 0], Q.q_from_euler([90, 0, 0], "ZXY", degrees=True))
    # Head: X Z Y order, intrinsic
    assert same_rot(m.rotations[1, 2], Q.q_from_euler([10, 20, 30], "XZY", degrees=True))
    assert same_rot(m.rotations[1, 3], Q.q_from_euler([45, 0, 0], "XYZ", degrees=True))
    # Chest frame 1: Yrotation 90 first, then X and Z 0
    assert same_rot(m.rotations[1, 1], Q.q_from_axis_angle([0, 1.0, 0], np.pi / 2))
    # global position of Head in frame 0: root rotated 90 deg about z
    g = m.global_positions()
    chest = np.array([1, 2, 3]) + Q.qrot(m.rotations[0, 0], [4, 0, 5])
    np.testing.assert_allclose(g[0, 1], chest, atol=1e-9)


def test_crlf_and_cr_and_brace_variants():
    a = loads_bvh(SMALL)
    for text in (SMALL.replace("\n", "\r\n"), SMALL.replace("\n", "\r"),
                 SMALL.replace("Frames: 2", "Frames:2").replace("\t", "  ")):
        b = loads_bvh(text)
        np.testing.assert_allclose(b.global_positions(), a.global_positions())


@pytest.mark.parametrize("order", ["ZYX", "XYZ", "YZX"])
@pytest.mark.parametrize("nonroot", [False, True])
def test_round_trip_generated(tmp_path, order, nonroot):
    m = random_motion(T=12, seed=7, nonroot_pos=nonroot)
    p = save_bvh(m, tmp_path / "clip.bvh", order=order)
    back = load_bvh(p)
    assert back.skeleton.names == m.skeleton.names
    np.testing.assert_array_equal(back.skeleton.parents, m.skeleton.parents)
    assert back.fps == pytest.approx(m.fps)
    np.testing.assert_allclose(back.global_positions(), m.global_positions(), atol=1e-5)
    assert same_rot(back.global_rotations(), m.global_rotations(), atol=1e-10)
    np.testing.assert_allclose(back.skeleton.end_sites[6], m.skeleton.end_sites[6])
    text = p.read_text()
    assert ("CHANNELS 6" in text.split("JOINT Spine")[1].split("\n")[3]) == nonroot
    # and once more: a second save of the loaded clip is identical text
    assert dumps_bvh(back, order=order) == text


def test_non_depth_first_skeleton_is_reordered_by_name():
    m = random_motion(T=3, seed=4)
    perm = [0, 5, 6, 1, 2, 3, 4, 7, 8]  # legs before the spine: not depth-first
    inv = np.argsort(perm)
    par = np.array([-1 if p < 0 else inv[p] for p in m.skeleton.parents[perm]])
    from gfnn.motion import Skeleton
    sk = Skeleton([m.skeleton.names[i] for i in perm], par, m.skeleton.offsets[perm])
    m2 = Motion(sk, m.fps, m.rotations[:, perm], m.positions[:, perm])
    back = loads_bvh(dumps_bvh(m2))
    idx = [back.skeleton.index(n) for n in sk.names]
    np.testing.assert_allclose(back.global_positions()[:, idx], m2.global_positions(),
                               atol=1e-5)


def test_round_trip_gimbal_lock(tmp_path):
    m = random_motion(T=3, seed=1)
    m.rotations[:, 1] = Q.q_from_euler([[30, 90, 10], [0, -90, 0], [5, 89.99999, 3]],
                                       "ZYX", degrees=True)
    back = loads_bvh(dumps_bvh(m, order="ZYX"))
    np.testing.assert_allclose(back.global_positions(), m.global_positions(), atol=1e-5)


def _bad(text: str, match: str, line: int | None = None):
    with pytest.raises(BVHError, match=match) as ei:
        loads_bvh(text, source="t.bvh")
    assert "t.bvh" in str(ei.value)
    if line is not None:
        assert ei.value.line == line, str(ei.value)
    return ei.value


def test_errors_name_line_and_problem():
    lines = SMALL.splitlines()
    # truncated inside the hierarchy
    _bad("\n".join(lines[:9]), "unexpected end of file")
    # truncated frame data
    e = _bad("\n".join(lines[:-1]), "truncated")
    assert "declares 2" in str(e)
    # a frame line with too few values (line 28)
    bad = SMALL.replace("1 2 3 0 0 0   90 0 0 0 0 0   10 20 30   45", "1 2 3 0 0 0 90")
    _bad(bad, "7 values, expected 16", line=29)
    # non-numeric value
    _bad(SMALL.replace("10 20 30   45", "10 abc 30   45"), r"\('abc'\) is not a number", line=29)
    _bad(SMALL.replace("10 20 30   45", "10 nan 30   45"), "not finite", line=29)
    # wrong channel count in the hierarchy
    _bad(SMALL.replace("CHANNELS 3 Xrotation", "CHANNELS 4 Xrotation"), "unknown channel 'End' on 'Head' .*line 12 declares 4",
         line=13)
    _bad(SMALL.replace("CHANNELS 1 Xrotation", "CHANNELS 9 Xrotation"), "9 channels", line=22)
    _bad(SMALL.replace("CHANNELS 3 Xrotation", "CHANNELS 2 Xrotation"), r"after 'Head''s 2 declared channels "
         r"\(CHANNELS count too small\?\)")
    _bad(SMALL.replace("CHANNELS 1 Xrotation", "CHANNELS x Xrotation"), "not an integer")
    # absurd or inconsistent frame counts: no allocation happens, the count is checked first
    _bad(SMALL.replace("Frames: 2", "Frames: 999999999999"), "exceeds the limit")
    _bad(SMALL.replace("Frames: 2", "Frames: 100000"), "declares 100000 frames but 2")
    _bad(SMALL.replace("Frames: 2", "Frames: -3"), "negative")
    _bad(SMALL.replace("Frame Time: 0.0333333", "Frame Time: 0"), "positive")
    _bad(SMALL.replace("Frame Time: 0.0333333", "Frame Time: 1e-320"), "outside")
    _bad(SMALL.replace("10 20 30   45", "10 20 30 1e300"), "out of range", line=29)
    _bad(SMALL.replace("OFFSET 0 5 1", "OFFSET 0 5 -1e13"), "out of range", line=11)
    _bad(SMALL.replace("OFFSET 0 5 1", "OFFSET 0 five 1"), "not a number", line=11)
    _bad(SMALL.replace("HIERARCHY", "HIERARCHX"), "HIERARCHY", line=1)
    _bad(SMALL.replace("JOINT Leg", "JOINT Chest"), "duplicate joint name")
    _bad(SMALL.replace("MOTION", "}\nMOTION"), "unbalanced")
    _bad("", "unexpected end of file")


def test_error_is_a_value_error():
    assert issubclass(BVHError, ValueError)


def test_byte_order_mark_and_empty_file(tmp_path):
    """A UTF-8 byte order mark (Windows exporters write one) is not content; an empty file's
    error points at line 1, not line 0."""
    f = tmp_path / "bom.bvh"
    f.write_bytes(b"\xef\xbb\xbf" + SMALL.encode())
    m = load_bvh(f)
    assert m.num_frames == 2 and m.skeleton.names[0] == "Hips"
    (tmp_path / "empty.bvh").write_bytes(b"")
    with pytest.raises(BVHError, match=r"empty\.bvh, line 1: unexpected end of file") as ei:
        load_bvh(tmp_path / "empty.bvh")
    assert ei.value.line == 1


def test_absurd_frame_count_does_not_allocate():
    text = SMALL.replace("Frames: 2", "Frames: 1999999")
    tracemalloc.start()
    with pytest.raises(BVHError):
        loads_bvh(text)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak < 5_000_000


_ALPHABET = st.sampled_from(list("0123456789.-e {}\n\r\t") +
                            ["JOINT", "End", "Site", "OFFSET", "CHANNELS", "ROOT", "MOTION",
                             "Frames:", "Frame Time:", "Xrotation", "Yposition", "nan",
                             "1e999", "99999999999999999999", "\x00", "é"])


@pytest.mark.timeout(120)
@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.data())
def test_fuzz_only_bvherror(data):
    text = SMALL
    for _ in range(data.draw(st.integers(1, 4))):
        op = data.draw(st.sampled_from(["cut", "replace", "insert", "delete"]))
        i = data.draw(st.integers(0, len(text)))
        if op == "cut":
            text = text[:i]
        elif op == "replace":
            j = data.draw(st.integers(i, min(len(text), i + 12)))
            text = text[:i] + data.draw(_ALPHABET) + text[j:]
        elif op == "insert":
            text = text[:i] + data.draw(_ALPHABET) + text[i:]
        else:
            text = text[:i] + text[i + data.draw(st.integers(1, 8)):]
    tracemalloc.start()
    try:
        m = loads_bvh(text)
    except BVHError:
        return
    finally:
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        assert peak < 20_000_000  # bounded: the text is < 2 kB
    assert isinstance(m, Motion)
    assert np.all(np.isfinite(m.global_positions()))


@pytest.mark.timeout(120)
@settings(max_examples=50, deadline=None)
@given(st.text(max_size=300))
def test_fuzz_random_text(text):
    try:
        loads_bvh("HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\n" + text)
    except BVHError:
        pass


def test_bandai_real_files_round_trip(bandai_dir, tmp_path):
    files = sorted(bandai_dir.glob("*.bvh"))
    for f in files[:6]:
        m = load_bvh(f)
        assert len(m.skeleton) == 22 and m.fps == 30.0 and m.num_frames > 10
        assert m.name == f.stem
        # 6 channels on every joint: non-root positions are read (differ from OFFSETs a bit)
        g = m.global_positions()
        assert np.all(np.isfinite(g))
        assert 100 < g[0, :, 1].max() < 250  # a standing human, in the file's cm
        back = load_bvh(save_bvh(m, tmp_path / f.name))
        np.testing.assert_allclose(back.global_positions(), g, atol=1e-5)
        assert same_rot(back.global_rotations(), m.global_rotations(), atol=1e-10)
    mm = m.skeleton.mirror_map()
    assert m.skeleton.names[mm[m.skeleton.index("Hand_L")]] == "Hand_R"


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 12), st.integers(0, 2**31 - 1),
       st.sampled_from(["XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX"]),
       st.sampled_from(["auto", "root", "all"]))
def test_round_trip_random_trees(n_joints, seed, order, positions):
    from gfnn.motion import Skeleton
    rng = np.random.default_rng(seed)
    # random tree in depth-first order: each new joint hangs below a joint of the current
    # root-to-leaf path, which keeps the numbering depth-first
    parents, path = [-1], [0]
    for j in range(1, n_joints):
        k = int(rng.integers(0, len(path)))
        path = path[:k + 1]
        parents.append(path[-1])
        path.append(j)
    off = rng.normal(scale=10, size=(n_joints, 3))
    off[0] = 0
    ends = {j: rng.normal(size=3) for j in range(n_joints) if rng.random() < 0.3}
    sk = Skeleton([f"j{j}" for j in range(n_joints)], np.array(parents), off, ends)
    T = int(rng.integers(1, 6))
    rot = Q.qnormalize(rng.normal(size=(T, n_joints, 4)))
    pos = np.broadcast_to(off, (T, n_joints, 3)).copy()
    pos[:, 0] = rng.normal(scale=100, size=(T, 3))
    m = Motion(sk, float(rng.choice([24.0, 30.0, 60.0, 120.0])), rot, pos)
    back = loads_bvh(dumps_bvh(m, order=order, positions=positions))
    assert back.skeleton.names == sk.names
    np.testing.assert_array_equal(back.skeleton.parents, sk.parents)
    assert set(back.skeleton.end_sites) == set(ends)
    assert back.fps == pytest.approx(m.fps)
    np.testing.assert_allclose(back.global_positions(), m.global_positions(), atol=1e-5)
