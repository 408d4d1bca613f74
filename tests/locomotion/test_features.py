"""§4.2 layout and features of hand-made motions with known values."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gfnn.locomotion.features import (LocomotionSpec, extract_features, input_layout, output_layout,
                                      pack_input, pack_output, unpack_input, unpack_output, yaw_quat)
from gfnn.motion import quat as Q
from gfnn.motion.procedural import dog_skeleton
from gfnn.motion.skeleton import Motion


def test_layout_sizes_are_the_thesis_210_and_351():
    assert input_layout().size == 210
    assert output_layout().size == 351
    assert input_layout().block_names == ["traj_pos", "traj_dir", "joint_pos", "joint_vel"]
    assert output_layout().block_names == ["root_disp", "root_turn", "traj_pos", "traj_dir",
                                           "joint_pos", "joint_vel", "joint_rot"]


def test_offsets_follow_from_the_blocks_and_the_spec():
    s = LocomotionSpec()
    lay = input_layout(s)
    expect = np.cumsum([0, 2 * 12, 2 * 12, 3 * 27])
    assert [lay.offset(n) for n in lay.block_names] == expect.tolist()
    out = output_layout(s)
    assert out.offset("joint_rot") == 2 + 1 + 12 + 12 + 81 + 81
    # another spec changes every size consistently
    s2 = LocomotionSpec(past=3, future=4, step=2)
    assert input_layout(s2).size == 4 * 7 + 6 * 27
    assert output_layout(s2).size == 3 + 4 * 4 + 12 * 27


def _clip(T=80, speed=120.0, turn_deg_s=0.0, yaw0=0.0, origin=(0.0, 0.0), fps=24.0):
    """Rest-pose dog whose root moves at ``speed`` (cm/s) along its facing while turning at
    ``turn_deg_s`` (about the root), starting at world ``origin`` with yaw ``yaw0``."""
    sk = dog_skeleton()
    m = Motion.rest(sk, T, fps)
    t = np.arange(T) / fps
    yaw = yaw0 + np.radians(turn_deg_s) * t
    if turn_deg_s == 0.0:
        x = origin[0] + speed * t * np.sin(yaw0)
        z = origin[1] + speed * t * np.cos(yaw0)
    else:
        w = np.radians(turn_deg_s)
        x = origin[0] + speed / w * (np.cos(yaw0) - np.cos(yaw))
        z = origin[1] + speed / w * (np.sin(yaw) - np.sin(yaw0))
    m.positions[:, 0] = np.stack([x, np.full(T, 46.5), z], axis=1)
    m.rotations[:, 0] = yaw_quat(yaw)
    return m


def test_straight_walk_has_the_known_features():
    v, fps = 120.0, 24.0
    f = extract_features(_clip(speed=v))
    s = LocomotionSpec()
    assert len(f) == 80 - 24 - 21
    x = unpack_input(f.x)
    i = np.arange(-6, 6)
    np.testing.assert_allclose(x["traj_pos"][..., 0], np.broadcast_to(i * 4 * v / fps, (len(f), 12)), atol=1e-3)
    np.testing.assert_allclose(x["traj_pos"][..., 1], 0.0, atol=1e-3)
    np.testing.assert_allclose(x["traj_dir"], np.broadcast_to([1.0, 0.0], (len(f), 12, 2)), atol=1e-6)
    # every joint moves at v along the character's forward axis (z)
    np.testing.assert_allclose(x["joint_vel"], np.broadcast_to([0.0, 0.0, v], (len(f), 27, 3)), atol=1e-3)
    # joint positions: the rest pose relative to the root on the ground
    rest = dog_skeleton().rest_global_positions() + np.array([0.0, 46.5, 0.0])
    np.testing.assert_allclose(x["joint_pos"][0], rest, atol=1e-3)
    y = unpack_output(f.y)
    np.testing.assert_allclose(y["root_disp"], np.broadcast_to([v / fps, 0.0], (len(f), 2)), atol=1e-4)
    np.testing.assert_allclose(y["root_turn"], 0.0, atol=1e-6)
    np.testing.assert_allclose(y["traj_pos"][:, 0], 0.0, atol=1e-9)      # r^{t+1}_1 is the current point
    np.testing.assert_allclose(y["traj_pos"][:, -1, 0], 20 * v / fps, atol=1e-3)
    # the root joint's rotation relative to the character frame is the identity
    np.testing.assert_allclose(y["joint_rot"][:, 0], np.broadcast_to([1, 0, 0, 0, 1, 0], (len(f), 6)), atol=1e-6)
    assert s.num_traj == 12


def test_turning_on_a_circle_has_the_known_turn_and_directions():
    w, fps = 40.0, 24.0
    f = extract_features(_clip(speed=80.0, turn_deg_s=w))
    x = unpack_input(f.x)
    dpsi = np.radians(w) * np.arange(-6, 6) * 4 / fps
    np.testing.assert_allclose(x["traj_dir"][3], np.stack([np.cos(dpsi), np.sin(dpsi)], 1), atol=2e-3)
    y = unpack_output(f.y)
    np.testing.assert_allclose(y["root_turn"], np.radians(w) / fps, atol=1e-4)
    # a left turn puts future points on the left (+ second component)
    assert (x["traj_pos"][:, -1, 1] > 0).all()


@settings(max_examples=15, deadline=None)
@given(yaw0=st.floats(-3.1, 3.1), ox=st.floats(-500, 500), oz=st.floats(-500, 500),
       turn=st.sampled_from([0.0, 25.0, -60.0]))
def test_features_do_not_depend_on_where_the_clip_is_in_the_world(yaw0, ox, oz, turn):
    a = extract_features(_clip(T=60, turn_deg_s=turn))
    b = extract_features(_clip(T=60, turn_deg_s=turn, yaw0=yaw0, origin=(ox, oz)))
    np.testing.assert_allclose(a.x, b.x, atol=2e-3)
    np.testing.assert_allclose(a.y, b.y, atol=2e-3)


def test_pack_unpack_roundtrip(small_data):
    x, y = small_data.x_train[:7], small_data.y_train[:7]
    u = unpack_input(x)
    np.testing.assert_array_equal(pack_input(u["traj_pos"], u["traj_dir"], u["joint_pos"], u["joint_vel"]), x)
    o = unpack_output(y)
    np.testing.assert_array_equal(pack_output(*(o[k] for k in ("root_disp", "root_turn", "traj_pos", "traj_dir",
                                                               "joint_pos", "joint_vel", "joint_rot"))), y)


def test_rotation_block_is_the_two_axis_form_of_the_global_rotation(small_data):
    # a clip with known joint rotations: Tail (child of the root) turned 0.5 rad about x, Tail1
    # 0.3 rad about y below it (its end site inherits both); the block holds each joint's global rotation in the character
    # frame (the root's yaw removed) as its matrix's first two columns
    m = _clip(T=60, yaw0=0.7)
    names = list(m.skeleton.names)
    tail, tail1 = names.index("Tail"), names.index("Tail1")
    rx, ry = Q.q_from_axis_angle([1.0, 0.0, 0.0], 0.5), Q.q_from_axis_angle([0.0, 1.0, 0.0], 0.3)
    m.rotations[:, tail], m.rotations[:, tail1] = rx, ry
    rot = unpack_output(extract_features(m).y)["joint_rot"]
    expect = np.broadcast_to(Q.q_to_6d(Q.identity()), rot.shape).copy()
    expect[:, tail] = Q.q_to_6d(rx)
    expect[:, [tail1, names.index("Tail1Site")]] = Q.q_to_6d(Q.qmul(rx, ry))
    np.testing.assert_allclose(rot, expect, atol=1e-5)
    # on real examples both stored axes are unit length and orthogonal (an orthonormal frame's columns)
    o = unpack_output(small_data.y_train[:50])["joint_rot"]
    a, b = o[..., :3], o[..., 3:]
    np.testing.assert_allclose(np.linalg.norm(a, axis=-1), 1.0, atol=1e-5)
    np.testing.assert_allclose(np.linalg.norm(b, axis=-1), 1.0, atol=1e-5)
    np.testing.assert_allclose(np.sum(a * b, axis=-1), 0.0, atol=1e-5)


def test_wrong_rate_or_skeleton_is_rejected():
    m = _clip()
    with pytest.raises(ValueError, match="fps"):
        extract_features(m.resample(30.0))
    short = extract_features(_clip(T=40))
    assert len(short) == 0 and short.x.shape == (0, 210)
