"""Rotation conversions: agreement with scipy, round trips, batched == per item."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.spatial.transform import Rotation as R

from gfnn.motion import quat as Q
from gfnn.motion import quat_torch as QT

ORDERS = ["XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX", "xyz", "zyx", "yxz", "zxy"]

finite = st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False)
quats = arrays(np.float64, (5, 4), elements=st.floats(-1, 1)).filter(
    lambda a: np.all(np.linalg.norm(a, axis=-1) > 1e-3)).map(Q.qnormalize)


def same_rot(a, b, atol=1e-9):
    return np.allclose(np.abs(np.sum(a * b, -1)), 1.0, atol=atol)


@pytest.fixture
def rots():
    return R.random(500, random_state=3)


def test_matrix_and_rotation_match_scipy(rots):
    q = rots.as_quat()  # scipy is x, y, z, w too
    np.testing.assert_allclose(Q.q_to_matrix(q), rots.as_matrix(), atol=1e-12)
    assert same_rot(Q.q_from_matrix(rots.as_matrix()), q)
    v = np.random.default_rng(0).normal(size=(500, 3))
    np.testing.assert_allclose(Q.qrot(q, v), rots.apply(v), atol=1e-12)
    r2 = R.random(500, random_state=4)
    assert same_rot(Q.qmul(q, r2.as_quat()), (rots * r2).as_quat())
    assert same_rot(Q.qinv(q), rots.inv().as_quat())


def test_eq_b3_matrix_literal():
    # eq. B.3 entry (0, 1) = 2(qx qy - qz qw) and (2, 1) = 2(qy qz + qx qw)
    q = Q.qnormalize(np.array([0.1, 0.2, 0.3, 0.9]))
    x, y, z, w = q
    m = Q.q_to_matrix(q)
    assert m[0, 1] == pytest.approx(2 * (x * y - z * w))
    assert m[2, 1] == pytest.approx(2 * (y * z + x * w))


@pytest.mark.parametrize("order", ORDERS)
def test_euler_matches_scipy(rots, order):
    ang = rots.as_euler(order)
    assert same_rot(Q.q_from_euler(ang, order), rots.as_quat())
    np.testing.assert_allclose(Q.q_to_euler(rots.as_quat(), order), ang, atol=1e-9)
    deg = rots.as_euler(order, degrees=True)
    assert same_rot(Q.q_from_euler(deg, order, degrees=True), rots.as_quat())


@pytest.mark.parametrize("order", ["XYZ", "ZXY", "zyx"])
def test_euler_gimbal_lock_round_trip(order):
    ang = np.array([[0.3, np.pi / 2, -0.7], [1.1, -np.pi / 2, 0.2]])
    q = Q.q_from_euler(ang, order)
    assert same_rot(Q.q_from_euler(Q.q_to_euler(q, order), order), q)


def test_axis_angle_and_bad_orders(rots):
    rv = rots.as_rotvec()
    ang = np.linalg.norm(rv, axis=-1)
    q = Q.q_from_axis_angle(rv, ang)
    assert same_rot(q, rots.as_quat())
    axis, a = Q.q_to_axis_angle(q)
    np.testing.assert_allclose(axis * a[:, None], rv, atol=1e-9)
    for bad, why in [("XYX", "distinct axes"), ("XY", "3 letters"), ("XyZ", "mixes upper"), ("ABC", "x, y or z")]:
        with pytest.raises(ValueError, match=why):
            Q.q_from_euler(np.zeros(3), bad)


@settings(max_examples=60, deadline=None)
@given(quats)
def test_round_trips(q):
    assert same_rot(Q.q_from_matrix(Q.q_to_matrix(q)), q)
    assert same_rot(Q.q_from_6d(Q.q_to_6d(q)), q)
    for order in ("ZYX", "yzx"):
        assert same_rot(Q.q_from_euler(Q.q_to_euler(q, order), order), q, atol=1e-8)
    assert same_rot(Q.qmul(q, Q.qinv(q)), Q.identity((5,)))


@settings(max_examples=60, deadline=None)
@given(arrays(np.float64, (2, 3), elements=finite))
def test_q_between_maps_u_to_v(uv):
    u, v = uv
    assume(np.linalg.norm(u) >= 1e-3 and np.linalg.norm(v) >= 1e-3)
    q = Q.q_between(u, v)
    np.testing.assert_allclose(np.linalg.norm(q), 1.0, atol=1e-12)
    np.testing.assert_allclose(Q.qrot(q, u / np.linalg.norm(u)), v / np.linalg.norm(v),
                               atol=1e-6)
    # shortest arc: the angle equals the angle between u and v
    c = np.clip(u @ v / np.linalg.norm(u) / np.linalg.norm(v), -1, 1)
    assert Q.q_angle(q) == pytest.approx(np.arccos(c), abs=1e-6)


def test_q_between_opposite_and_zero():
    u = np.array([[1.0, 0, 0], [0, 2.0, 0], [0, 0, 0]])
    q = Q.q_between(u, -u)
    np.testing.assert_allclose(Q.qrot(q[:2], u[:2]), -u[:2], atol=1e-12)
    np.testing.assert_allclose(q[2], [0, 0, 0, 1])


def test_slerp_matches_scipy(rots):
    from scipy.spatial.transform import Slerp
    a, b = rots[:50].as_quat(), rots[50:100].as_quat()
    t = np.linspace(0, 1, 50)
    ours = Q.qslerp(a, b, t)
    for i in (0, 7, 25, 49):
        s = Slerp([0, 1], R.from_quat([a[i], b[i]]))([t[i]]).as_quat()[0]
        assert same_rot(ours[i], s, atol=1e-9)
    assert same_rot(Q.qslerp(a, b, 0.0), a)
    assert same_rot(Q.qslerp(a, b, 1.0), b)
    # constant angular speed: half-way is half the angle
    half = Q.qslerp(a, b, 0.5)
    np.testing.assert_allclose(Q.q_angle(Q.qmul(Q.qinv(a), half)) * 2,
                               Q.q_angle(Q.qmul(Q.qinv(a), b)), atol=1e-9)


def test_6d_is_first_two_columns_and_gram_schmidt(rots):
    q = rots.as_quat()
    r6 = Q.q_to_6d(q)
    m = rots.as_matrix()
    np.testing.assert_allclose(r6[:, :3], m[:, :, 0], atol=1e-12)
    np.testing.assert_allclose(r6[:, 3:], m[:, :, 1], atol=1e-12)
    # non-orthonormal input (scaled, skewed) maps to the nearest-by-GS rotation
    noisy = r6 * 3.0
    noisy[:, 3:] += 0.2 * r6[:, :3]
    assert same_rot(Q.q_from_6d(noisy), q)


def test_batched_equals_per_item(rots):
    q = rots.as_quat()[:100].reshape(5, 10, 2, 4)
    v = np.random.default_rng(1).normal(size=(5, 10, 2, 3))
    batched = {"rot": Q.qrot(q, v), "m": Q.q_to_matrix(q), "e": Q.q_to_euler(q, "ZXY"),
               "6d": Q.q_to_6d(q), "mul": Q.qmul(q, q[::-1])}
    qf, vf = q.reshape(-1, 4), v.reshape(-1, 3)
    qr = q[::-1].reshape(-1, 4)
    for i in range(0, 100, 17):
        idx = np.unravel_index(i, (5, 10, 2))
        np.testing.assert_allclose(batched["rot"][idx], Q.qrot(qf[i], vf[i]), atol=1e-12)
        np.testing.assert_allclose(batched["m"][idx], Q.q_to_matrix(qf[i]), atol=1e-12)
        np.testing.assert_allclose(batched["e"][idx], Q.q_to_euler(qf[i], "ZXY"), atol=1e-12)
        np.testing.assert_allclose(batched["6d"][idx], Q.q_to_6d(qf[i]), atol=1e-12)
        np.testing.assert_allclose(batched["mul"][idx], Q.qmul(qf[i], qr[i]), atol=1e-12)


def test_spherical_y_up():
    p = np.array([[0, 1.0, 0], [0, 0, 2.0], [3.0, 0, 0], [0, -1.0, 0], [1.0, 1.0, -1.0]])
    s = Q.to_spherical(p)
    np.testing.assert_allclose(s[0], [1, 0, 0], atol=1e-12)          # straight up
    np.testing.assert_allclose(s[1], [2, np.pi / 2, 0], atol=1e-12)  # forward +z
    np.testing.assert_allclose(s[2], [3, np.pi / 2, np.pi / 2], atol=1e-12)  # +x
    assert s[3, 1] == pytest.approx(np.pi)                            # theta in [0, pi]
    np.testing.assert_allclose(Q.from_spherical(s), p, atol=1e-12)
    # azimuth is the yaw angle about +y: rotating +z by phi about y gives the direction
    yaw = Q.q_from_axis_angle([0, 1.0, 0], s[4, 2])
    d = Q.qrot(yaw, [0, 0, 1.0])
    np.testing.assert_allclose(d, [p[4, 0], 0, p[4, 2]] / np.hypot(1, 1), atol=1e-12)


def test_torch_twins_match_numpy(rots):
    q = rots.as_quat()
    v = np.random.default_rng(2).normal(size=(500, 3))
    qt, vt = torch.tensor(q), torch.tensor(v)
    np.testing.assert_allclose(QT.qrot(qt, vt).numpy(), Q.qrot(q, v), atol=1e-12)
    np.testing.assert_allclose(QT.qmul(qt, qt.flip(0)).numpy(), Q.qmul(q, q[::-1]), atol=1e-12)
    np.testing.assert_allclose(QT.q_to_6d(qt).numpy(), Q.q_to_6d(q), atol=1e-12)
    r6 = Q.q_to_6d(q) + np.random.default_rng(3).normal(scale=0.1, size=(500, 6))
    np.testing.assert_allclose(QT.q_from_6d(torch.tensor(r6)).numpy(), Q.q_from_6d(r6),
                               atol=1e-10)
    np.testing.assert_allclose(QT.q_to_matrix(qt).numpy(), Q.q_to_matrix(q), atol=1e-12)
    # differentiable
    x = torch.tensor(r6[:4], requires_grad=True)
    QT.q_from_6d(x).sum().backward()
    assert torch.isfinite(x.grad).all()
