"""Torch twins of :mod:`gfnn.motion.quat` for what training needs (thesis appendix B.1).

Same names, same conventions (x, y, z, w quaternions; Hamilton product; 6-D = the first two
matrix columns, eq. B.5), differentiable, batched over leading dimensions.
"""

from __future__ import annotations

import torch

__all__ = ["qmul", "qconj", "qinv", "qrot", "qnormalize", "q_to_matrix", "q_to_6d",
           "matrix_from_6d", "q_from_6d", "q_from_matrix"]

_EPS = 1e-12


def qmul(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Hamilton product ``a * b`` (apply ``b`` first, then ``a``)."""
    ax, ay, az, aw = a.unbind(-1)
    bx, by, bz, bw = b.unbind(-1)
    return torch.stack(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ],
        dim=-1,
    )


def qconj(q: torch.Tensor) -> torch.Tensor:
    return torch.cat([-q[..., :3], q[..., 3:]], dim=-1)


def qinv(q: torch.Tensor) -> torch.Tensor:
    return qconj(q) / (q * q).sum(-1, keepdim=True).clamp_min(_EPS)


def qnormalize(q: torch.Tensor) -> torch.Tensor:
    return q / q.norm(dim=-1, keepdim=True).clamp_min(_EPS)


def qrot(q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """Rotate vectors ``v [..., 3]`` by unit quaternions ``q [..., 4]``."""
    u = q[..., :3]
    w = q[..., 3:]
    u, v = torch.broadcast_tensors(u, v)
    t = 2.0 * torch.linalg.cross(u, v, dim=-1)
    return v + w * t + torch.linalg.cross(u, t, dim=-1)


def q_to_matrix(q: torch.Tensor) -> torch.Tensor:
    x, y, z, w = q.unbind(-1)
    m = torch.stack(
        [
            1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w),
            2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w),
            2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y),
        ],
        dim=-1,
    )
    return m.reshape(q.shape[:-1] + (3, 3))


def q_to_6d(q: torch.Tensor) -> torch.Tensor:
    """``[M e_x, M e_y]`` as ``[..., 6]`` (eq. B.5)."""
    m = q_to_matrix(q)
    return torch.cat([m[..., :, 0], m[..., :, 1]], dim=-1)


def matrix_from_6d(r6: torch.Tensor) -> torch.Tensor:
    """Gram-Schmidt: columns ``x' = a/|a|``, ``y'`` = b orthogonalised, ``z' = x' x y'``."""
    a, b = r6[..., :3], r6[..., 3:]
    x = a / a.norm(dim=-1, keepdim=True).clamp_min(_EPS)
    b = b - (x * b).sum(-1, keepdim=True) * x
    y = b / b.norm(dim=-1, keepdim=True).clamp_min(_EPS)
    z = torch.linalg.cross(x, y, dim=-1)
    return torch.stack([x, y, z], dim=-1)


def q_from_matrix(m: torch.Tensor) -> torch.Tensor:
    """Unit quaternions (``w >= 0``) of rotation matrices (Shepperd, branch-free select)."""
    m00, m01, m02 = m[..., 0, 0], m[..., 0, 1], m[..., 0, 2]
    m10, m11, m12 = m[..., 1, 0], m[..., 1, 1], m[..., 1, 2]
    m20, m21, m22 = m[..., 2, 0], m[..., 2, 1], m[..., 2, 2]
    tr = m00 + m11 + m22
    cand = torch.stack(
        [
            torch.stack([1 + m00 - m11 - m22, m01 + m10, m02 + m20, m21 - m12], -1),
            torch.stack([m01 + m10, 1 - m00 + m11 - m22, m12 + m21, m02 - m20], -1),
            torch.stack([m02 + m20, m12 + m21, 1 - m00 - m11 + m22, m10 - m01], -1),
            torch.stack([m21 - m12, m02 - m20, m10 - m01, 1 + tr], -1),
        ],
        dim=-2,
    )
    best = torch.stack([m00, m11, m22, tr], -1).argmax(-1)
    idx = best[..., None, None].expand(best.shape + (1, 4))
    q = torch.gather(cand, -2, idx).squeeze(-2)
    q = qnormalize(q)
    return torch.where(q[..., 3:] < 0, -q, q)


def q_from_6d(r6: torch.Tensor) -> torch.Tensor:
    return q_from_matrix(matrix_from_6d(r6))
