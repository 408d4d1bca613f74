"""Rotations as free functions over ``[..., 4]`` numpy arrays (thesis appendix B.1-B.2).

Conventions (fixed for the whole of ``gfnn``):

* Quaternion component order is **x, y, z, w** (scalar last), as in glTF, three.js,
  Unity and ``scipy.spatial.transform.Rotation`` (eq. B.2-B.4 of the thesis use the same
  tuple ``(qx, qy, qz, qw)``).
* Quaternions are Hamilton quaternions acting on column vectors: ``qrot(q, v)`` is
  ``q v q*`` and ``q_to_matrix(q) @ v``; ``qmul(a, b)`` applies ``b`` first, then ``a``
  (``q_to_matrix(qmul(a, b)) == q_to_matrix(a) @ q_to_matrix(b)``), eq. B.3.
* Euler orders follow scipy: upper case (``"ZXY"``) is *intrinsic* (rotations about the
  moving axes, the BVH convention: ``R = Rz @ Rx @ Ry``), lower case (``"zxy"``) is
  extrinsic (about the fixed axes, ``R = Ry @ Rx @ Rz``). Only Tait-Bryan orders (three
  distinct axes) are supported.
* The two-axis 6-D representation (eq. B.5) is ``[M e_x, M e_y]``: the first two columns of
  the rotation matrix, concatenated to ``[..., 6]``; it is mapped back by Gram-Schmidt.
* Spherical coordinates (eq. B.6) are given in the *y-up, +z-forward* frame of ``gfnn``
  (the thesis writes them z-up and prints ``theta in [-pi, pi)`` where ``[0, pi]`` is
  meant): ``rho = |p|``, ``theta = arccos(p_y / rho)`` in ``[0, pi]`` (inclination from
  up), ``phi = atan2(p_x, p_z)`` in ``(-pi, pi]`` (azimuth from forward +z, positive
  towards +x, i.e. a positive rotation about +y).

Every function broadcasts over leading dimensions; nothing loops over samples. A torch
twin of the functions training needs lives in :mod:`gfnn.motion.quat_torch`.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "identity",
    "qmul",
    "qinv",
    "qconj",
    "qrot",
    "qnormalize",
    "qabs",
    "q_from_matrix",
    "q_to_matrix",
    "q_from_axis_angle",
    "q_to_axis_angle",
    "q_from_euler",
    "q_to_euler",
    "q_between",
    "qslerp",
    "q_angle",
    "q_to_6d",
    "q_from_6d",
    "matrix_from_6d",
    "to_spherical",
    "from_spherical",
]

_EPS = 1e-12
_AXES = {"x": 0, "y": 1, "z": 2}


def _arr(a) -> np.ndarray:
    a = np.asarray(a)
    if not np.issubdtype(a.dtype, np.floating):
        a = a.astype(np.float64)
    return a


def identity(shape: tuple[int, ...] = (), dtype=np.float64) -> np.ndarray:
    """Identity quaternions of shape ``shape + (4,)``."""
    q = np.zeros(tuple(shape) + (4,), dtype=dtype)
    q[..., 3] = 1.0
    return q


def qmul(a, b) -> np.ndarray:
    """Hamilton product ``a * b`` (apply ``b`` first, then ``a``)."""
    a, b = _arr(a), _arr(b)
    ax, ay, az, aw = np.moveaxis(a, -1, 0)
    bx, by, bz, bw = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ],
        axis=-1,
    )


def qconj(q) -> np.ndarray:
    """Conjugate ``(-x, -y, -z, w)``."""
    q = _arr(q)
    return np.concatenate([-q[..., :3], q[..., 3:]], axis=-1)


def qinv(q) -> np.ndarray:
    """Inverse; equals the conjugate for unit quaternions (general quaternions supported)."""
    q = _arr(q)
    n2 = np.sum(q * q, axis=-1, keepdims=True)
    return qconj(q) / np.maximum(n2, _EPS)


def qnormalize(q) -> np.ndarray:
    """Unit quaternion in the direction of ``q`` (zero quaternions become the identity)."""
    q = _arr(q)
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    out = q / np.maximum(n, _EPS)
    zero = n[..., 0] < _EPS
    if np.any(zero):
        out = np.where(zero[..., None], identity(dtype=out.dtype), out)
    return out


def qabs(q) -> np.ndarray:
    """Canonical sign: the representative with ``w >= 0`` (``q`` and ``-q`` are one rotation)."""
    q = _arr(q)
    return np.where(q[..., 3:] < 0, -q, q)


def qrot(q, v) -> np.ndarray:
    """Rotate vectors ``v [..., 3]`` by unit quaternions ``q [..., 4]``."""
    q, v = _arr(q), _arr(v)
    u = q[..., :3]
    w = q[..., 3:]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def q_to_matrix(q) -> np.ndarray:
    """Rotation matrices ``[..., 3, 3]`` of unit quaternions (eq. B.3)."""
    q = _arr(q)
    x, y, z, w = np.moveaxis(q, -1, 0)
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    xw, yw, zw = x * w, y * w, z * w
    m = np.stack(
        [
            1 - 2 * (yy + zz), 2 * (xy - zw), 2 * (xz + yw),
            2 * (xy + zw), 1 - 2 * (xx + zz), 2 * (yz - xw),
            2 * (xz - yw), 2 * (yz + xw), 1 - 2 * (xx + yy),
        ],
        axis=-1,
    )
    return m.reshape(q.shape[:-1] + (3, 3))


def q_from_matrix(m) -> np.ndarray:
    """Unit quaternions (``w >= 0``) of rotation matrices ``[..., 3, 3]``.

    Shepperd's method: for each matrix the best-conditioned of the four candidate
    formulas (largest of ``w, x, y, z``) is used, chosen per element without loops.
    """
    m = _arr(m)
    m00, m01, m02 = m[..., 0, 0], m[..., 0, 1], m[..., 0, 2]
    m10, m11, m12 = m[..., 1, 0], m[..., 1, 1], m[..., 1, 2]
    m20, m21, m22 = m[..., 2, 0], m[..., 2, 1], m[..., 2, 2]
    tr = m00 + m11 + m22
    cand = np.stack(
        [
            # x largest
            np.stack([1 + m00 - m11 - m22, m01 + m10, m02 + m20, m21 - m12], -1),
            # y largest
            np.stack([m01 + m10, 1 - m00 + m11 - m22, m12 + m21, m02 - m20], -1),
            # z largest
            np.stack([m02 + m20, m12 + m21, 1 - m00 - m11 + m22, m10 - m01], -1),
            # w largest
            np.stack([m21 - m12, m02 - m20, m10 - m01, 1 + tr], -1),
        ],
        axis=-2,
    )
    key = np.stack([m00, m11, m22, tr], axis=-1)
    best = np.argmax(key, axis=-1)
    q = np.take_along_axis(cand, best[..., None, None], axis=-2)[..., 0, :]
    return qabs(qnormalize(q))


def q_from_axis_angle(axis, angle) -> np.ndarray:
    """Quaternion of a rotation by ``angle`` (radians) about ``axis`` (eq. B.4).

    ``axis [..., 3]`` need not be unit length; ``angle [...]`` broadcasts against it.
    """
    axis = _arr(axis)
    angle = _arr(angle)
    n = np.linalg.norm(axis, axis=-1, keepdims=True)
    unit = axis / np.maximum(n, _EPS)
    half = 0.5 * angle[..., None]
    return np.concatenate(
        [unit * np.sin(half), np.broadcast_to(np.cos(half), unit.shape[:-1] + (1,))], -1
    )


def q_to_axis_angle(q) -> tuple[np.ndarray, np.ndarray]:
    """``(axis [..., 3], angle [...])`` with ``angle in [0, pi]`` (axis x for identity)."""
    q = qabs(qnormalize(q))
    s = np.linalg.norm(q[..., :3], axis=-1)
    angle = 2.0 * np.arctan2(s, q[..., 3])
    axis = np.where(
        (s > _EPS)[..., None], q[..., :3] / np.maximum(s, _EPS)[..., None], [1.0, 0.0, 0.0]
    )
    return axis, angle


def q_angle(q) -> np.ndarray:
    """Rotation angle in ``[0, pi]`` of (unit) quaternions."""
    return q_to_axis_angle(q)[1]


def _parse_order(order: str) -> tuple[list[int], bool]:
    if not isinstance(order, str) or len(order) != 3:
        raise ValueError(f"Euler order must be 3 letters from xyz/XYZ, got {order!r}")
    if order.isupper():
        intrinsic = True
    elif order.islower():
        intrinsic = False
    else:
        raise ValueError(f"Euler order {order!r} mixes upper (intrinsic) and lower case")
    try:
        idx = [_AXES[c] for c in order.lower()]
    except KeyError:
        raise ValueError(f"Euler order {order!r}: letters must be x, y or z") from None
    if len(set(idx)) != 3:
        raise ValueError(f"Euler order {order!r}: only Tait-Bryan orders (distinct axes)")
    return idx, intrinsic


def _basis_quat(axis: int, angle: np.ndarray) -> np.ndarray:
    half = 0.5 * angle
    q = np.zeros(angle.shape + (4,), dtype=angle.dtype)
    q[..., axis] = np.sin(half)
    q[..., 3] = np.cos(half)
    return q


def q_from_euler(angles, order: str = "XYZ", degrees: bool = False) -> np.ndarray:
    """Quaternions from Euler angles ``[..., 3]`` given in the order of ``order``.

    Intrinsic (upper case) ``"ABC"`` means ``R = R_A(a) @ R_B(b) @ R_C(c)``; extrinsic
    (lower case) ``"abc"`` means ``R = R_C(c) @ R_B(b) @ R_A(a)`` (scipy semantics).
    """
    idx, intrinsic = _parse_order(order)
    angles = _arr(angles)
    if angles.shape[-1] != 3:
        raise ValueError(f"angles must have a last dimension of 3, got {angles.shape}")
    if degrees:
        angles = np.deg2rad(angles)
    q = [_basis_quat(idx[k], angles[..., k]) for k in range(3)]
    if intrinsic:
        return qmul(qmul(q[0], q[1]), q[2])
    return qmul(qmul(q[2], q[1]), q[0])


def q_to_euler(q, order: str = "XYZ", degrees: bool = False) -> np.ndarray:
    """Euler angles ``[..., 3]`` (in the order of ``order``) of quaternions.

    The middle angle lies in ``[-pi/2, pi/2]``, the others in ``(-pi, pi]``. At gimbal
    lock (middle angle +-pi/2) the third angle is set to 0.
    """
    idx, intrinsic = _parse_order(order)
    if not intrinsic:
        # extrinsic "abc" == intrinsic "CBA" with the angles reversed
        rev = order[::-1].upper()
        return q_to_euler(q, rev, degrees)[..., ::-1]
    i, j, k = idx
    e = 1.0 if (j - i) % 3 == 1 else -1.0  # parity of the permutation (i, j, k)
    m = q_to_matrix(qnormalize(q))
    s = np.clip(e * m[..., i, k], -1.0, 1.0)
    b = np.arcsin(s)
    a = np.arctan2(-e * m[..., j, k], m[..., k, k])
    c = np.arctan2(-e * m[..., i, j], m[..., i, i])
    lock = np.abs(s) > 1.0 - 1e-10
    if np.any(lock):
        a_lock = np.arctan2(e * m[..., k, j], m[..., j, j])
        a = np.where(lock, a_lock, a)
        c = np.where(lock, 0.0, c)
    out = np.stack([a, b, c], axis=-1)
    return np.rad2deg(out) if degrees else out


def q_between(u, v) -> np.ndarray:
    """Shortest-arc unit quaternion rotating direction ``u`` onto direction ``v``.

    Neither needs to be unit length. For opposite directions a half turn about an axis
    perpendicular to ``u`` is returned; zero vectors give the identity.
    """
    u, v = _arr(u), _arr(v)
    u, v = np.broadcast_arrays(u, v)
    nu = np.linalg.norm(u, axis=-1, keepdims=True)
    nv = np.linalg.norm(v, axis=-1, keepdims=True)
    un = u / np.maximum(nu, _EPS)
    vn = v / np.maximum(nv, _EPS)
    d = np.sum(un * vn, axis=-1, keepdims=True)
    c = np.cross(un, vn)
    q = np.concatenate([c, 1.0 + d], axis=-1)
    opposite = (d[..., 0] < -1.0 + 1e-9) & (np.linalg.norm(c, axis=-1) < 1e-6)
    if np.any(opposite):
        # any axis perpendicular to u: cross with the least-aligned basis vector
        basis = np.eye(3)[np.argmin(np.abs(un), axis=-1)]
        perp = np.cross(un, basis)
        perp = perp / np.maximum(np.linalg.norm(perp, axis=-1, keepdims=True), _EPS)
        half = np.concatenate([perp, np.zeros_like(d)], axis=-1)
        q = np.where(opposite[..., None], half, q)
    degenerate = (nu[..., 0] < _EPS) | (nv[..., 0] < _EPS)
    if np.any(degenerate):
        q = np.where(degenerate[..., None], identity(dtype=q.dtype), q)
    return qnormalize(q)


def qslerp(q0, q1, t) -> np.ndarray:
    """Spherical linear interpolation along the shortest arc (Shoemake 1985).

    ``t`` broadcasts against the leading dimensions of ``q0`` and ``q1``; ``t = 0`` gives
    ``q0`` and ``t = 1`` gives ``q1`` or ``-q1`` (same rotation). Falls back to normalised
    lerp when the quaternions are almost equal.
    """
    q0, q1 = qnormalize(q0), qnormalize(q1)
    t = _arr(t)[..., None]
    d = np.sum(q0 * q1, axis=-1, keepdims=True)
    q1 = np.where(d < 0, -q1, q1)
    d = np.abs(d)
    theta = np.arccos(np.clip(d, -1.0, 1.0))
    sin_t = np.sin(theta)
    small = sin_t < 1e-6
    safe = np.where(small, 1.0, sin_t)
    w0 = np.where(small, 1.0 - t, np.sin((1.0 - t) * theta) / safe)
    w1 = np.where(small, t, np.sin(t * theta) / safe)
    return qnormalize(w0 * q0 + w1 * q1)


def q_to_6d(q) -> np.ndarray:
    """Two-axis 6-D representation ``[M e_x, M e_y]`` of ``[..., 6]`` (eq. B.5)."""
    m = q_to_matrix(q)
    return np.concatenate([m[..., :, 0], m[..., :, 1]], axis=-1)


def matrix_from_6d(r6) -> np.ndarray:
    """Rotation matrices from (not necessarily orthonormal) 6-D vectors, by Gram-Schmidt.

    ``x' = normalise(a)``, ``y' = normalise(b - (x'.b) x')``, ``z' = x' x y'``; the columns
    of the result are ``x', y', z'`` (eq. B.5).
    """
    r6 = _arr(r6)
    if r6.shape[-1] != 6:
        raise ValueError(f"6-D rotations need a last dimension of 6, got {r6.shape}")
    a, b = r6[..., :3], r6[..., 3:]
    x = a / np.maximum(np.linalg.norm(a, axis=-1, keepdims=True), _EPS)
    b = b - np.sum(x * b, axis=-1, keepdims=True) * x
    y = b / np.maximum(np.linalg.norm(b, axis=-1, keepdims=True), _EPS)
    z = np.cross(x, y)
    return np.stack([x, y, z], axis=-1)


def q_from_6d(r6) -> np.ndarray:
    """Unit quaternions (``w >= 0``) from 6-D vectors (Gram-Schmidt, then eq. B.3 inverted)."""
    return q_from_matrix(matrix_from_6d(r6))


def to_spherical(p) -> np.ndarray:
    """``[..., 3]`` Cartesian (y up, z forward) -> ``[..., 3]`` ``(rho, theta, phi)`` (eq. B.6, adapted to y-up).

    ``theta = arccos(y / rho)`` in ``[0, pi]``; ``phi = atan2(x, z)`` in ``(-pi, pi]``.
    The origin maps to ``(0, 0, 0)``.
    """
    p = _arr(p)
    rho = np.linalg.norm(p, axis=-1)
    theta = np.arccos(np.clip(p[..., 1] / np.maximum(rho, _EPS), -1.0, 1.0))
    theta = np.where(rho < _EPS, 0.0, theta)
    phi = np.arctan2(p[..., 0], p[..., 2])
    return np.stack([rho, theta, phi], axis=-1)


def from_spherical(s) -> np.ndarray:
    """Inverse of :func:`to_spherical`: ``(rho, theta, phi)`` -> ``(x, y, z)``."""
    s = _arr(s)
    rho, theta, phi = s[..., 0], s[..., 1], s[..., 2]
    st = np.sin(theta)
    return np.stack([rho * st * np.sin(phi), rho * np.cos(theta), rho * st * np.cos(phi)], -1)
