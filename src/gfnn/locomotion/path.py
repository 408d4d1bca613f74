"""The closed evaluation path and its requested-speed profile (thesis §4.5.1, fig. 4-6a).

The thesis shows its path only as a picture and gives no coordinates or speeds; ours is
fixed here, before any reported training (``docs/results/locomotion_protocol.md``), and
never tuned on a model's results.

* Geometry: a closed periodic Catmull-Rom curve through :data:`CONTROL_POINTS_M` (metres,
  world ``(x, z)``, y up), resampled every 2 cm by arc length: a 130.7 m lap of
  straights, S-bends and sharp turns (radii down to ~1.1 m); the character starts at
  progress 0, at the origin, facing the tangent (+z) and follows the points' order.
* Speed: :data:`SPEED_PROFILE` gives the requested speed (cm/s) at fractions of the
  lap's arc length, linear in between; the requested speed at a frame is the profile at the
  character's *current progress* (a deviation: the thesis's request varies with time,
  lines 2430-2432, which is why its fig. 4-7 curves do not align; ours follow the character,
  not the clock, fixed in protocol §6 before any run). It goes from a walk (60) to a gallop (300), holds and
  changes speed on straights, and asks for high speed in three sharp turns (at about 27 %,
  54 % and 87 % of the lap: radius 1.8 m at 200 cm/s, 1.1 m at ~230 cm/s, 2.1 m at ~260
  cm/s), where the data has no examples (fig. 4-4), as the thesis's path does. At the
  requested speeds a lap takes about 95 s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["ClosedPath", "SpeedProfile", "CONTROL_POINTS_M", "SPEED_PROFILE", "evaluation_path",
           "evaluation_speed_profile", "catmull_rom_closed"]

#: Control points of the evaluation path, metres, world (x, z).
CONTROL_POINTS_M: tuple[tuple[float, float], ...] = (
    (0.0, 0.0), (0.0, 10.0), (1.5, 16.0), (6.0, 18.0), (11.0, 16.5), (12.0, 11.0),
    (9.5, 7.5), (11.0, 3.5), (16.0, 2.5), (20.0, 6.0), (20.5, 13.0), (18.5, 19.0),
    (21.0, 23.5), (16.0, 26.5), (9.0, 24.0), (2.0, 26.0), (-4.0, 23.0), (-6.5, 15.0),
    (-3.5, 9.5), (-6.0, 4.0), (-4.5, -1.5),
)

#: (progress fraction of the lap, requested speed cm/s); closed: speed(1) = speed(0).
SPEED_PROFILE: tuple[tuple[float, float], ...] = (
    (0.00, 60.0), (0.06, 60.0), (0.10, 120.0), (0.18, 120.0), (0.22, 200.0), (0.30, 200.0),
    (0.34, 90.0), (0.40, 250.0), (0.46, 300.0), (0.52, 300.0), (0.56, 150.0), (0.60, 280.0),
    (0.66, 280.0), (0.70, 60.0), (0.74, 180.0), (0.80, 300.0), (0.86, 300.0), (0.90, 100.0),
    (0.95, 60.0), (1.00, 60.0),
)


def catmull_rom_closed(ctrl: np.ndarray, samples_per_segment: int = 200) -> np.ndarray:
    """Dense points of the closed (uniform) Catmull-Rom curve through ``ctrl`` (K, 2)."""
    P = np.asarray(ctrl, dtype=np.float64)
    K = len(P)
    if K < 3:
        raise ValueError("a closed path needs at least 3 control points")
    u = np.arange(samples_per_segment) / samples_per_segment
    u2, u3 = u * u, u * u * u
    out = []
    for i in range(K):
        p0, p1, p2, p3 = P[(i - 1) % K], P[i], P[(i + 1) % K], P[(i + 2) % K]
        out.append(0.5 * ((2 * p1)[None] + (-p0 + p2)[None] * u[:, None]
                          + (2 * p0 - 5 * p1 + 4 * p2 - p3)[None] * u2[:, None]
                          + (-p0 + 3 * p1 - 3 * p2 + p3)[None] * u3[:, None]))
    return np.concatenate(out)


@dataclass
class ClosedPath:
    """A closed planar path, world ``(x, z)`` cm, sampled uniformly by arc length."""

    points: np.ndarray      # (M, 2), the last point is not repeated
    spacing: float

    @classmethod
    def from_control_points(cls, ctrl_cm: np.ndarray, spacing: float = 2.0) -> ClosedPath:
        dense = catmull_rom_closed(ctrl_cm)
        loop = np.concatenate([dense, dense[:1]])
        seg = np.linalg.norm(np.diff(loop, axis=0), axis=1)
        s = np.concatenate([[0.0], np.cumsum(seg)])
        L = s[-1]
        n = max(int(round(L / spacing)), 3)
        q = np.arange(n) * (L / n)
        pts = np.stack([np.interp(q, s, loop[:, 0]), np.interp(q, s, loop[:, 1])], axis=1)
        return cls(pts, L / n)

    @property
    def length(self) -> float:
        return self.spacing * len(self.points)

    def point_at(self, s) -> np.ndarray:
        """Point(s) at arc length ``s`` (cm, wraps)."""
        s = np.asarray(s, dtype=np.float64) % self.length
        f = s / self.spacing
        i0 = np.floor(f).astype(np.int64) % len(self.points)
        i1 = (i0 + 1) % len(self.points)
        a = (f - np.floor(f))[..., None]
        return (1 - a) * self.points[i0] + a * self.points[i1]

    def tangent_at(self, s) -> np.ndarray:
        d = self.point_at(np.asarray(s) + self.spacing) - self.point_at(np.asarray(s) - self.spacing)
        return d / np.maximum(np.linalg.norm(d, axis=-1, keepdims=True), 1e-12)

    def yaw_at(self, s) -> np.ndarray:
        """Heading of the tangent (0 = +z, + towards +x), the character's yaw convention."""
        t = self.tangent_at(s)
        return np.arctan2(t[..., 0], t[..., 1])

    def nearest(self, p, s_hint: float | None = None, behind: float = 100.0, ahead: float = 400.0
                ) -> tuple[float, float]:
        """``(s, distance)`` of the nearest path point to ``p`` (2,): globally, or within
        ``[s_hint - behind, s_hint + ahead]`` (unwrapped s, so progress counts laps)."""
        p = np.asarray(p, dtype=np.float64)
        if s_hint is None:
            d = np.linalg.norm(self.points - p, axis=1)
            i = int(np.argmin(d))
            return i * self.spacing, float(d[i])
        k0 = int(np.floor((s_hint - behind) / self.spacing))
        k1 = int(np.ceil((s_hint + ahead) / self.spacing))
        k = np.arange(k0, k1 + 1)
        pts = self.points[k % len(self.points)]
        d = np.linalg.norm(pts - p, axis=1)
        i = int(np.argmin(d))
        # refine on the two neighbouring segments
        best_s, best_d = k[i] * self.spacing, float(d[i])
        for j in (i - 1, i):
            if 0 <= j < len(k) - 1:
                a, b = pts[j], pts[j + 1]
                ab = b - a
                t = float(np.clip(np.dot(p - a, ab) / max(np.dot(ab, ab), 1e-12), 0.0, 1.0))
                dd = float(np.linalg.norm(a + t * ab - p))
                if dd < best_d:
                    best_s, best_d = (k[j] + t) * self.spacing, dd
        return best_s, best_d

    def distance(self, p) -> np.ndarray:
        """Distance of each point (N, 2) to the path (global nearest segment)."""
        p = np.asarray(p, dtype=np.float64).reshape(-1, 2)
        a = self.points
        b = np.roll(self.points, -1, axis=0)
        ab = b - a
        out = np.empty(len(p))
        for i0 in range(0, len(p), 256):
            q = p[i0:i0 + 256]
            ap = q[:, None] - a[None]
            t = np.clip((ap * ab[None]).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-12)[None], 0, 1)
            d = np.linalg.norm(ap - t[..., None] * ab[None], axis=-1)
            out[i0:i0 + 256] = d.min(axis=1)
        return out

    def curvature_radius(self, s) -> np.ndarray:
        """Radius of curvature (cm) at ``s`` from the tangent's turn over +-50 cm."""
        h = 50.0
        dy = np.unwrap(np.stack([self.yaw_at(np.asarray(s) - h), self.yaw_at(np.asarray(s) + h)]), axis=0)
        ang = np.abs(dy[1] - dy[0])
        return np.where(ang > 1e-9, 2 * h / np.maximum(ang, 1e-9), np.inf)


@dataclass(frozen=True)
class SpeedProfile:
    """Requested speed (cm/s) as a function of lap progress in [0, 1) (wraps)."""

    knots: tuple[tuple[float, float], ...] = SPEED_PROFILE

    def __call__(self, progress) -> np.ndarray:
        k = np.asarray(self.knots, dtype=np.float64)
        return np.interp(np.asarray(progress, dtype=np.float64) % 1.0, k[:, 0], k[:, 1])


def evaluation_path(spacing: float = 2.0) -> ClosedPath:
    """The fixed evaluation path (module docstring)."""
    return ClosedPath.from_control_points(np.asarray(CONTROL_POINTS_M) * 100.0, spacing)


def evaluation_speed_profile() -> SpeedProfile:
    return SpeedProfile(SPEED_PROFILE)
