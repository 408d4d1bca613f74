"""Geometry of the sword-fighting features and metrics (thesis §5.6.3 and eq. 5.12).

Pure batched numpy functions, no torch:

* :func:`closest_points`: the closest pair of points ``c_1, c_2`` of two 3-D segments and
  their distance ``d`` (§5.6.3, lines 3720-3725: "the pair of closest points in the 3D
  segments defined by the swords ... as well as the distance between them"). Exact for every
  configuration, parallel and degenerate segments included (the clamped-parameter method of
  Ericson, *Real-Time Collision Detection* §5.1.9, vectorised).
* :func:`triangle_area` and :func:`pose_difference` (eq. 5.12, lines 3870-3916): for every
  bone ``(i, j)`` the skew quadrilateral spanned by the bone in the data and in the prediction,
  measured as the four triangles it makes with its centroid ``m_ij``.
* :func:`blade_contact` and :func:`strike_outcomes`: whether the character's blade met the
  player's before the player's blade reached the character's body - the *block* the thesis
  describes qualitatively ("as long as the sword is within the range of positions where it
  does effectively block", line 3928) and which SPEC's ``block_rate`` measures.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["closest_points", "triangle_area", "pose_difference", "bones", "BodyVolume",
           "body_distance", "blade_contact", "strike_outcomes", "BLOCK_CONTACT_CM"]

_EPS = 1e-12

#: Blades closer than this (cm) are in contact: a few cm, the width of two blades plus the
#: slack of mocap markers (ours; the thesis gives no threshold).
BLOCK_CONTACT_CM = 6.0


def closest_points(p1, q1, p2, q2) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Closest points of segments ``p1 q1`` and ``p2 q2`` (each ``[..., 3]``).

    Returns ``(c1, c2, d)``: ``c1`` on the first segment, ``c2`` on the second, ``d = |c1 - c2|``.
    """
    p1, q1, p2, q2 = (np.asarray(a, dtype=np.float64) for a in (p1, q1, p2, q2))
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a = np.sum(d1 * d1, -1)
    e = np.sum(d2 * d2, -1)
    f = np.sum(d2 * r, -1)
    c = np.sum(d1 * r, -1)
    b = np.sum(d1 * d2, -1)
    denom = a * e - b * b
    deg1, deg2 = a <= _EPS, e <= _EPS
    # general case: s from the unclamped solution (or 0 when parallel), then t, then re-clamp s
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(denom > _EPS * np.maximum(a * e, _EPS), (b * f - c * e) / np.where(denom == 0, 1, denom), 0.0)
        s = np.clip(s, 0.0, 1.0)
        t = (b * s + f) / np.where(deg2, 1.0, e)
        s_lo = np.clip(-c / np.where(deg1, 1.0, a), 0.0, 1.0)
        s_hi = np.clip((b - c) / np.where(deg1, 1.0, a), 0.0, 1.0)
    s = np.where(t < 0, s_lo, np.where(t > 1, s_hi, s))
    t = np.clip(t, 0.0, 1.0)
    # degenerate segments (points)
    with np.errstate(divide="ignore", invalid="ignore"):
        s_pt = np.clip(-c / np.where(deg1, 1.0, a), 0.0, 1.0)        # second is a point
        t_pt = np.clip(f / np.where(deg2, 1.0, e), 0.0, 1.0)         # first is a point
    s = np.where(deg1, 0.0, np.where(deg2, s_pt, s))
    t = np.where(deg2, 0.0, np.where(deg1, t_pt, t))
    c1 = p1 + d1 * s[..., None]
    c2 = p2 + d2 * t[..., None]
    return c1, c2, np.linalg.norm(c1 - c2, axis=-1)


def triangle_area(a, b, c) -> np.ndarray:
    """Area of the triangles ``(a, b, c)`` (``[..., 3]`` each) -> ``[...]``."""
    a = np.asarray(a, dtype=np.float64)
    return 0.5 * np.linalg.norm(np.cross(np.asarray(b) - a, np.asarray(c) - a), axis=-1)


def bones(parents) -> np.ndarray:
    """The bones ``S = {(i, j) | i is the parent of j}`` as an ``(J - 1, 2)`` index array."""
    parents = np.asarray(parents)
    j = np.flatnonzero(parents >= 0)
    return np.stack([parents[j], j], axis=1)


def pose_difference(p, p_hat, parents, per_bone: bool = False) -> np.ndarray:
    """Eq. 5.12: ``D(P, P^) = sum over bones (i, j) of the four triangle areas``
    ``A(p_i, p_j, m) + A(p^_i, p^_j, m) + A(p_i, p^_i, m) + A(p_j, p^_j, m)``, with
    ``m = (p_i + p_j + p^_i + p^_j) / 4``.

    ``p``, ``p_hat``: joint positions ``[..., J, 3]`` (units u) -> ``[...]`` in u^2, or with
    ``per_bone`` ``[..., J - 1]`` (bone ``k`` = row ``k`` of :func:`bones`, named by its child).
    """
    p = np.asarray(p, dtype=np.float64)
    p_hat = np.asarray(p_hat, dtype=np.float64)
    if p.shape != p_hat.shape or p.shape[-1] != 3:
        raise ValueError(f"pose_difference: p and p_hat need one shape [..., J, 3], got {p.shape} and {p_hat.shape}")
    s = bones(parents)
    pi, pj = p[..., s[:, 0], :], p[..., s[:, 1], :]
    qi, qj = p_hat[..., s[:, 0], :], p_hat[..., s[:, 1], :]
    m = 0.25 * (pi + pj + qi + qj)
    d = triangle_area(pi, pj, m) + triangle_area(qi, qj, m) + triangle_area(pi, qi, m) + triangle_area(pj, qj, m)
    return d if per_bone else d.sum(-1)


# ---------------------------------------------------------------------- blocks
@dataclass(frozen=True)
class BodyVolume:
    """The character's vulnerable volume: capsules of radius ``radius_cm`` around the segments
    ``Hips -> Neck`` (torso) and ``Neck -> HeadEnd`` (head), joint indices given."""

    hips: int
    neck: int
    head_end: int
    radius_cm: float = 15.0

    @classmethod
    def from_names(cls, names, radius_cm: float = 15.0) -> BodyVolume:
        names = list(names)
        try:
            head = "HeadEnd" if "HeadEnd" in names else "Head"
            return cls(names.index("Hips"), names.index("Neck"), names.index(head), radius_cm)
        except ValueError as e:
            raise ValueError(f"BodyVolume: skeleton needs joints Hips, Neck and Head/HeadEnd ({e})") from None


def body_distance(positions, hilt, tip, volume: BodyVolume) -> np.ndarray:
    """Distance (T,) from a blade ``hilt -> tip`` (T, 3) to the body capsules' surface
    (negative inside)."""
    pos = np.asarray(positions, dtype=np.float64)
    d_torso = closest_points(pos[:, volume.hips], pos[:, volume.neck], hilt, tip)[2]
    d_head = closest_points(pos[:, volume.neck], pos[:, volume.head_end], hilt, tip)[2]
    return np.minimum(d_torso, d_head) - volume.radius_cm


def blade_contact(char_hilt, char_tip, player_hilt, player_tip) -> np.ndarray:
    """Distance (T,) between the two blades (segments hilt -> tip)."""
    return closest_points(char_hilt, char_tip, player_hilt, player_tip)[2]


def strike_outcomes(positions, char_hilt, char_tip, player_hilt, player_tip, strikes, volume: BodyVolume,
                    contact_cm: float = BLOCK_CONTACT_CM, after_end: int = 6) -> list[str]:
    """Per strike: ``"blocked"``, ``"hit"`` or ``"miss"``.

    Looking at frames ``[cut, end + after_end]`` (the cut and a short follow-through):
    *hit* if the player's blade enters the body volume before the blades touched
    (distance < ``contact_cm``); *blocked* if they touched first (the player's blade is
    stopped there in reality, so what follows in the recording does not count); *miss* if
    neither happened (the strike did not reach the character). Frames where the player's
    sword is untracked (NaN) count as neither.
    """
    blade = blade_contact(char_hilt, char_tip, player_hilt, player_tip)
    body = body_distance(positions, player_hilt, player_tip, volume)
    t_max = len(blade) - 1
    out = []
    for s in strikes:
        a, b = int(s.cut), min(int(s.end) + after_end, t_max)
        touch = np.flatnonzero(np.nan_to_num(blade[a:b + 1], nan=np.inf) < contact_cm)
        hit = np.flatnonzero(np.nan_to_num(body[a:b + 1], nan=np.inf) < 0.0)
        if touch.size and (not hit.size or touch[0] <= hit[0]):
            out.append("blocked")
        elif hit.size:
            out.append("hit")
        else:
            out.append("miss")
    return out
