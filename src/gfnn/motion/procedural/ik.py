"""Analytic leg inverse kinematics, vectorised over frames (thesis §4.2 data; feet planted).

A dog leg below its girdle joint is a three-bone chain (hind: hip -> stifle -> hock -> toe,
fore: shoulder -> elbow -> carpus -> toe). We fix the direction of the last (toe) bone,
solve the first two bones analytically by the law of cosines in the leg plane, and, where
the target is out of reach, turn the toe bone towards the straight-leg direction (bisection,
fixed iteration count) so that the chain reaches it. Bone rotations are built from
(bone direction, leg-plane normal) frames, so bones keep their lengths exactly.
"""

from __future__ import annotations

import numpy as np

__all__ = ["normalize", "rotate_about", "two_bone", "three_bone", "frame_rotation"]

_EPS = 1e-9


def normalize(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.maximum(n, _EPS)


def rotate_about(v: np.ndarray, axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rodrigues rotation of ``v [..., 3]`` about unit ``axis [..., 3]`` by ``angle`` rad."""
    angle = np.asarray(angle)[..., None]
    c, s = np.cos(angle), np.sin(angle)
    return (v * c + np.cross(axis, v) * s
            + axis * np.sum(axis * v, axis=-1, keepdims=True) * (1.0 - c))


def two_bone(a: np.ndarray, target: np.ndarray, normal: np.ndarray, l1: float, l2: float,
             bend: float) -> tuple[np.ndarray, np.ndarray]:
    """Middle joint and reached end of a two-bone chain from ``a`` towards ``target``.

    The chain bends in the plane orthogonal to ``normal``; the middle joint lies on the side
    ``bend * cross(u, normal)`` (``u`` = unit root->target). Returns ``(mid, end)``; ``end``
    equals ``target`` when reachable, else the closest reachable point on the same ray.
    """
    d_vec = target - a
    d = np.linalg.norm(d_vec, axis=-1)
    u = d_vec / np.maximum(d, _EPS)[..., None]
    dmax = (l1 + l2) * (1.0 - 1e-7)
    dmin = abs(l1 - l2) + 1e-6
    dc = np.clip(d, dmin, dmax)
    w = normalize(bend * np.cross(u, normal))
    cos_a = np.clip((l1 * l1 + dc * dc - l2 * l2) / (2.0 * l1 * dc), -1.0, 1.0)
    sin_a = np.sqrt(1.0 - cos_a * cos_a)
    mid = a + l1 * (cos_a[..., None] * u + sin_a[..., None] * w)
    end = a + dc[..., None] * u
    return mid, end


def three_bone(a: np.ndarray, target: np.ndarray, normal: np.ndarray,
               lengths: tuple[float, float, float], last_dir: np.ndarray, bend: float,
               iters: int = 12) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Joints ``(j1, j2, end)`` of a three-bone chain rooted at ``a`` reaching ``target``.

    ``last_dir`` is the wanted unit direction of the last bone (j2 -> end). Where
    ``target - last_dir * l3`` is out of the two-bone reach, the last bone is turned towards
    the straight direction ``(target - a)`` just enough to reach (bisection on the blend).
    """
    l1, l2, l3 = lengths
    dmax = (l1 + l2) * 0.999
    straight = normalize(target - a)

    def hock(t):
        m = normalize((1.0 - t)[..., None] * last_dir + t[..., None] * straight)
        return target - l3 * m, m

    t_lo = np.zeros(target.shape[:-1])
    h0, m0 = hock(t_lo)
    bad = np.linalg.norm(h0 - a, axis=-1) > dmax
    if np.any(bad):
        t_hi = np.ones_like(t_lo)
        lo = t_lo.copy()
        for _ in range(iters):
            mid_t = 0.5 * (lo + t_hi)
            h, _ = hock(mid_t)
            too_far = np.linalg.norm(h - a, axis=-1) > dmax
            lo = np.where(too_far, mid_t, lo)
            t_hi = np.where(too_far, t_hi, mid_t)
        t_use = np.where(bad, t_hi, 0.0)
        h0, m0 = hock(t_use)
    j1, j2 = two_bone(a, h0, normal, l1, l2, bend)
    end = j2 + l3 * m0
    return j1, j2, end


def frame_rotation(bone_world: np.ndarray, normal_world: np.ndarray, bone_rest: np.ndarray,
                   normal_rest: np.ndarray) -> np.ndarray:
    """Rotation matrices ``[..., 3, 3]`` taking (rest bone, rest normal) to (world ones).

    Frames are ``[b, n_perp, b x n_perp]``; the rotation maps the rest bone direction
    exactly onto the world bone direction, and the rest normal into the world bone-normal
    plane (this fixes the twist).
    """
    def frame(b, n):
        b = normalize(b)
        n = normalize(n - np.sum(n * b, axis=-1, keepdims=True) * b)
        return np.stack([b, n, np.cross(b, n)], axis=-1)

    fw = frame(bone_world, normal_world)
    fr = frame(np.broadcast_to(bone_rest, bone_world.shape),
               np.broadcast_to(normal_rest, bone_world.shape))
    return fw @ np.swapaxes(fr, -1, -2)
