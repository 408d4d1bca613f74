"""Grid coordinates of the locomotion GFNN: velocity and direction, thesis eq. 4.1-4.3
(lines 2127-2210).

From the future trajectory ``r^t_0 .. r^t_{TF-1}`` of the input (planar ``(forward,
left)``, cm, relative to the current character frame; ``r^t_0 = 0``):

* eq. 4.1: ``V = sum_{i=1}^{TF-1} |r_i - r_{i-1}| / (delta (TF - 1) TS)`` (cm/s, ``delta =
  1 / fps``);
* eq. 4.2: ``A = atan2(r_{TF-1}.left, r_{TF-1}.forward + eps)`` in ``[-pi, pi]`` (+ = left).
  ``eps = 1e-3`` cm is ours: eq. 4.2 is undefined at ``r_{TF-1} = 0`` (standing still), and
  without it a signed zero (``-0.0`` from a rotation) sends ``A`` to ``pi`` on some idle
  frames and to ``0`` on others; with it standing still is "straight ahead" and nothing
  farther than a few hundredths of a millimetre changes;
* eq. 4.3: ``gamma_1 = (A + pi) / (2 pi)``, ``gamma_2 = min(V / VMax, 1)``, ``VMax = 300
  cm/s`` by default.

The direction axis (``periodic`` of the grid, not of this function): the thesis does not
say. We use a **clamped (non-periodic)** direction axis by default. Reasons:

1. With 3 clamped knots the experts sit at ``A = -pi, 0, +pi``: one expert owns straight
   ahead, where most of the data lies (fig. 4-4f), and one each the extreme right and left
   turns. With 3 *periodic* knots they sit at ``A = -pi, -pi/3, +pi/3``: no expert is
   straight ahead, straight locomotion is always a 50/50 blend of the two turning experts
   with a negative (-1/8 in total) Catmull-Rom weight on the "turn around" expert, and
   left/right symmetric motions are not symmetric in the grid.
2. ``A = +pi`` and ``A = -pi`` are the same *angle* but not the same *motion*: turning
   around over the left shoulder mirrors turning over the right one. A clamped axis keeps
   them on different experts; a periodic one forces them to share. The discontinuity the
   clamped axis has at ``A = +-pi`` is where a dog must commit to a side anyway, and data
   there is rare (turns on the spot).

``gfnn.locomotion.gamma.expert_angles`` gives the knot angles of either choice (tested).

Ours, beyond eq. 4.3 (protocol amendments): a narrower fixed span ``a_max``
(:func:`fitted_axes`) and a span that depends on the speed, ``a_envelope``
(:func:`fitted_envelope`, :func:`envelope_at`): the data's sharpest turn at each speed.
The function is registered as gamma ``"locomotion"`` in :mod:`gfnn.runtime.gamma`, so a
model file carries it and the numpy runtime, the torch Predictor and ONNX exports compute
it from the raw input row.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from gfnn.runtime.gamma import GammaFunction, register_gamma

__all__ = ["VMAX_CM_S", "EPS_CM", "velocity_direction", "grid_coordinates", "LocomotionGamma",
           "locomotion_gamma", "expert_angles", "velocity_direction_torch", "gamma_support", "clamp_to_support",
           "fitted_axes", "fitted_envelope", "envelope_at", "check_envelope", "check_support"]

VMAX_CM_S = 300.0


EPS_CM = 1e-3


def velocity_direction(future_pos: np.ndarray, step: int = 4, fps: float = 24.0,
                       eps: float = EPS_CM) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 4.1-4.2: ``(V (...,) cm/s, A (...,) rad)`` from future positions (..., TF, 2)."""
    r = np.asarray(future_pos, dtype=np.float64)
    if r.ndim < 2 or r.shape[-1] != 2 or r.shape[-2] < 2:
        raise ValueError(f"future positions must have shape (..., TF >= 2, 2), got {r.shape}")
    tf = r.shape[-2]
    seg = np.linalg.norm(np.diff(r, axis=-2), axis=-1).sum(axis=-1)
    V = seg * fps / ((tf - 1) * step)
    A = np.arctan2(r[..., -1, 1], r[..., -1, 0] + eps)
    return V, A


def grid_coordinates(V, A, v_max: float = VMAX_CM_S, a_max: float = math.pi,
                     a_envelope: dict | None = None) -> np.ndarray:
    """Eq. 4.3: ``gamma (..., 2) = ((A + pi) / 2 pi, min(V / VMax, 1))`` (V >= 0).

    ``a_max`` < pi (ours, entry ``gfnn_cubic_3x3_fit``): the direction axis spans
    ``[-a_max, a_max]`` instead, ``gamma_1 = clip(1/2 + A / (2 a_max), 0, 1)``; at
    ``a_max = pi`` this is eq. 4.3 exactly.

    ``a_envelope`` ``{"v": [...], "a": [...]}`` (ours, entry ``gfnn_cubic_3x3_env``): the
    span depends on the speed, ``gamma_1 = clip(1/2 + A / (2 a_env(V)), 0, 1)`` with
    ``a_env`` piecewise linear over the knots ``v`` (constant beyond them,
    :func:`envelope_at`); it replaces ``a_max``."""
    V = np.asarray(V, dtype=np.float64)
    A = np.asarray(A, dtype=np.float64)
    if a_envelope is not None:
        g1 = np.clip(0.5 + A / (2.0 * envelope_at(V, a_envelope)), 0.0, 1.0)
    elif a_max == math.pi:
        g1 = (A + np.pi) / (2.0 * np.pi)
    else:
        g1 = np.clip(0.5 + A / (2.0 * float(a_max)), 0.0, 1.0)
    g2 = np.minimum(V / float(v_max), 1.0)
    return np.stack([g1, g2], axis=-1)


def _knot_table(table, name: str, knots: str, *values: str) -> list[np.ndarray]:
    """The arrays ``table[knots], table[values...]`` of a piecewise-linear table stored in a
    model file, checked once: numeric, 1-D of one length >= 1, finite, knots increasing.
    Errors name the table (``name``) and its keys."""
    keys = (knots, *values)
    quoted = ", ".join(f"'{k}'" for k in keys)
    try:
        arrs = [np.asarray(table[k], dtype=np.float64) for k in keys]
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"{name} needs numeric {quoted} lists ({exc})") from None
    if not (all(a.ndim == 1 for a in arrs) and len({a.shape for a in arrs}) == 1 and len(arrs[0]) >= 1):
        raise ValueError(f"{name}: {quoted} must be 1-D of one length >= 1, got "
                         f"{', '.join(str(a.shape) for a in arrs)}")
    if not all(np.isfinite(a).all() for a in arrs):
        raise ValueError(f"{name} has non-finite values")
    if (np.diff(arrs[0]) <= 0).any():
        raise ValueError(f"{name}: knots '{knots}' must increase, got {arrs[0].tolist()}")
    return arrs


def check_envelope(env) -> dict:
    """A direction envelope ``{"v": knots (cm/s, increasing), "a": spans (rad, in (0, pi])}``
    checked once; returns it with plain-float lists (JSON-ready)."""
    v, a = _knot_table(env, "a_envelope", "v", "a")
    if (a <= 0).any() or (a > math.pi + 1e-12).any():
        raise ValueError(f"a_envelope: spans 'a' must be in (0, pi] radians, got {a.tolist()}")
    return {**{k: val for k, val in env.items() if k not in ("v", "a")}, "v": v.tolist(), "a": a.tolist()}


def envelope_at(V, env: dict) -> np.ndarray:
    """The envelope's direction span (rad) at speeds ``V``: linear between knots, constant
    beyond the first and last."""
    return np.interp(np.asarray(V, dtype=np.float64), env["v"], env["a"])


def fitted_envelope(x: np.ndarray, spec=None, v_max: float = VMAX_CM_S, bands: int = 10,
                    quantile: float = 0.99, floor_deg: float = 5.0) -> dict:
    """The data's direction envelope (entry ``gfnn_cubic_3x3_env``, protocol amendment of
    2026-12-13 21:11): eq. 4.1's V over the rows of ``x`` in ``bands`` equal bands of
    ``[0, v_max]`` (faster rows in the last band); per band the ``quantile`` of |A| (eq. 4.2)
    rounded up to 5 deg, at least ``floor_deg``, at most 180 deg; knots at the band centres;
    an empty band takes the nearest non-empty band's span (the lower one on a tie)."""
    from gfnn.locomotion.features import LocomotionSpec, future_columns

    s = spec or LocomotionSpec()
    r = np.asarray(x)[:, future_columns(s)].astype(np.float64).reshape(len(x), -1, 2)
    if not len(r):
        raise ValueError("fitted_envelope needs at least one row")
    V, A = velocity_direction(r, s.step, s.fps)
    band = np.clip((V / float(v_max) * bands).astype(np.int64), 0, bands - 1)
    have = np.unique(band)
    deg = np.full(bands, np.nan)
    for b in have:
        q = np.degrees(np.quantile(np.abs(A[band == b]), quantile))
        deg[b] = min(180.0, max(float(floor_deg), math.ceil(q / 5.0) * 5.0))
    for b in range(bands):
        if b not in have:
            deg[b] = deg[have[np.argmin(np.abs(have - b))]]
    return {"v": ((np.arange(bands) + 0.5) * float(v_max) / bands).tolist(),
            "a": [math.pi if d >= 180.0 else math.radians(d) for d in deg],
            "quantile": quantile, "rows_per_band": np.bincount(band, minlength=bands).tolist()}


def fitted_axes(x: np.ndarray, spec=None, quantile: float = 0.99) -> dict:
    """Grid axes fitted to a dataset (entry ``gfnn_cubic_3x3_fit``, protocol amendment of
    2026-12-13 18:38): ``v_max`` = the ``quantile`` of eq. 4.1's V over the rows of ``x``,
    rounded up to 10 cm/s; ``a_max`` = the ``quantile`` of |A| (eq. 4.2), rounded up to 5 deg,
    at most 180 deg."""
    from gfnn.locomotion.features import LocomotionSpec, future_columns

    s = spec or LocomotionSpec()
    r = np.asarray(x)[:, future_columns(s)].astype(np.float64).reshape(len(x), -1, 2)
    V, A = velocity_direction(r, s.step, s.fps)
    v = float(math.ceil(np.quantile(V, quantile) / 10.0) * 10.0)
    a_deg = min(180.0, float(math.ceil(np.degrees(np.quantile(np.abs(A), quantile)) / 5.0) * 5.0))
    return {"v_max": max(v, 10.0), "a_max": math.radians(max(a_deg, 5.0)) if a_deg < 180.0 else math.pi,
            "quantile": quantile}


def velocity_direction_torch(future_pos, step: int = 4, fps: float = 24.0, eps: float = EPS_CM):
    """Torch twin of :func:`velocity_direction` (traceable: diff, norm, atan2)."""
    import torch

    tf = future_pos.shape[-2]
    d = future_pos[..., 1:, :] - future_pos[..., :-1, :]
    seg = torch.sqrt((d * d).sum(-1)).sum(-1)
    V = seg * (fps / ((tf - 1) * step))
    A = torch.atan2(future_pos[..., -1, 1], future_pos[..., -1, 0] + eps)
    return V, A


def expert_angles(n: int = 3, periodic: bool = False) -> np.ndarray:
    """Control directions A (rad) at which the ``n`` experts of the direction axis sit
    (knots ``i / (n - 1)`` clamped, ``i / n`` periodic, mapped back through eq. 4.3)."""
    from gfnn.grid import knots

    k = np.asarray(knots([n], [periodic]), dtype=np.float64).reshape(-1)
    return k * 2.0 * np.pi - np.pi


@register_gamma("locomotion")
class LocomotionGamma(GammaFunction):
    """Gamma of eq. 4.1-4.3 read from the raw input's future trajectory columns.

    ``columns``: the 2 TF input columns of ``r^t_0 .. r^t_{TF-1}`` (point-major, (forward,
    left)); ``step``/``fps``: TS and the frame rate; ``v_max``: VMax (cm/s).
    Output order ``(gamma_direction, gamma_velocity)``: grid dimension 0 is direction.
    """

    def __init__(self, columns: Sequence[int], step: int = 4, fps: float = 24.0,
                 v_max: float = VMAX_CM_S, a_max: float = math.pi, a_envelope: dict | None = None):
        cols = [int(c) for c in columns]
        if len(cols) < 4 or len(cols) % 2:
            raise ValueError(f"locomotion gamma needs an even number (>= 4) of columns, got {len(cols)}")
        if any(c < 0 for c in cols):
            raise ValueError(f"columns must be >= 0, got {cols}")
        if not (math.isfinite(float(v_max)) and float(v_max) > 0):
            raise ValueError(f"v_max must be a positive number, got {v_max}")
        if int(step) < 1 or not float(fps) > 0:
            raise ValueError(f"step must be >= 1 and fps > 0, got step={step}, fps={fps}")
        if not (math.isfinite(float(a_max)) and 0.0 < float(a_max) <= math.pi):
            raise ValueError(f"a_max must be in (0, pi], got {a_max}")
        self.columns = cols
        self.step, self.fps, self.v_max = int(step), float(fps), float(v_max)
        self.a_max = float(a_max)
        self.a_envelope = check_envelope(a_envelope) if a_envelope is not None else None
        if self.a_envelope is not None:
            v, a = self.a_envelope["v"], self.a_envelope["a"]
            # piecewise-linear span as a + sum_i slope_i (clamp(V, v_i, v_i+1) - v_i): no interp op (ONNX)
            self._env = (a[0], [(v[i], v[i + 1], (a[i + 1] - a[i]) / (v[i + 1] - v[i])) for i in range(len(v) - 1)])
        self.dims = 2

    def params(self):
        p = {"columns": list(self.columns), "step": self.step, "fps": self.fps, "v_max": self.v_max}
        if self.a_max != math.pi:  # eq. 4.3's axis writes no a_max (older files stay identical)
            p["a_max"] = self.a_max
        if self.a_envelope is not None:
            p["a_envelope"] = {"v": list(self.a_envelope["v"]), "a": list(self.a_envelope["a"])}
        return p

    def numpy(self, x_raw, x_norm):
        x_raw = np.asarray(x_raw)
        if x_raw.shape[0] == 1:  # one frame (the controller): plain float math, no array temporaries
            return self._one_row(x_raw[0, self.columns].tolist())
        r = x_raw[:, self.columns].astype(np.float64).reshape(len(x_raw), -1, 2)
        V, A = velocity_direction(r, self.step, self.fps)
        return grid_coordinates(V, A, self.v_max, self.a_max, self.a_envelope).astype(np.float32)

    def _one_row(self, r: list) -> np.ndarray:
        """Eq. 4.1-4.3 for one row of future positions (flat ``[f0, l0, f1, l1, ...]``); equal
        to the batched path (tested)."""
        n = len(r) // 2
        seg = 0.0
        for i in range(1, n):
            seg += math.hypot(r[2 * i] - r[2 * i - 2], r[2 * i + 1] - r[2 * i - 1])
        V = seg * self.fps / ((n - 1) * self.step)
        A = math.atan2(r[-1], r[-2] + EPS_CM)
        if self.a_envelope is not None:
            a0, pieces = self._env
            span = a0 + sum(k * (min(max(V, lo), hi) - lo) for lo, hi, k in pieces)
            g1 = min(max(0.5 + A / (2.0 * span), 0.0), 1.0)
        elif self.a_max == math.pi:
            g1 = (A + math.pi) / (2.0 * math.pi)
        else:
            g1 = min(max(0.5 + A / (2.0 * self.a_max), 0.0), 1.0)
        return np.array([[g1, min(V / self.v_max, 1.0)]], np.float32)

    def torch(self, x_raw, x_norm):
        import torch

        r = x_raw[:, self.columns].reshape(x_raw.shape[0], -1, 2)
        V, A = velocity_direction_torch(r, self.step, self.fps)
        if self.a_envelope is not None:
            a0, pieces = self._env
            span = torch.full_like(V, a0)
            for lo, hi, k in pieces:
                span = span + k * (torch.clamp(V, lo, hi) - lo)
            g1 = torch.clamp(0.5 + A / (2.0 * span), 0.0, 1.0)
        elif self.a_max == math.pi:
            g1 = (A + math.pi) / (2.0 * math.pi)
        else:
            g1 = torch.clamp(0.5 + A / (2.0 * self.a_max), 0.0, 1.0)
        g2 = torch.clamp(V / self.v_max, max=1.0)
        return torch.stack([g1, g2], dim=-1)


def locomotion_gamma(spec=None, v_max: float = VMAX_CM_S, a_max: float = math.pi,
                     a_envelope: dict | None = None) -> LocomotionGamma:
    """The gamma function of a :class:`~gfnn.locomotion.features.LocomotionSpec`."""
    from gfnn.locomotion.features import LocomotionSpec, future_columns

    s = spec or LocomotionSpec()
    return LocomotionGamma(future_columns(s), s.step, s.fps, v_max, a_max, a_envelope)


def gamma_support(gamma: np.ndarray, bands: int = 10) -> dict:
    """The data's support of the direction coordinate per speed band (protocol amendment
    2026-12-13 18:12, setting ``clamped``): ``gamma_1``'s minimum and maximum over the rows of
    ``gamma`` (N, 2) in each of ``bands`` equal bands of ``gamma_2`` over [0, 1]; an empty
    band takes the nearest non-empty band's range. JSON-ready (band centres, lo, hi)."""
    g = np.asarray(gamma, dtype=np.float64)
    if g.ndim != 2 or g.shape[1] != 2 or not len(g):
        raise ValueError(f"gamma must have shape (N > 0, 2), got {g.shape}")
    g = g[np.isfinite(g).all(1)]
    if not len(g):
        raise ValueError("gamma has no finite row")
    band = np.clip((g[:, 1] * bands).astype(np.int64), 0, bands - 1)
    have = np.unique(band)
    lo = np.full(bands, np.nan)
    hi = np.full(bands, np.nan)
    for b in have:
        lo[b], hi[b] = g[band == b, 0].min(), g[band == b, 0].max()
    for b in range(bands):
        if b not in have:
            near = have[np.argmin(np.abs(have - b))]
            lo[b], hi[b] = lo[near], hi[near]
    centres = (np.arange(bands) + 0.5) / bands
    return {"speed_centres": centres.tolist(), "lo": lo.tolist(), "hi": hi.tolist(),
            "examples_per_band": np.bincount(band, minlength=bands).tolist()}


def check_support(sup) -> dict:
    """A grid-coordinate support (:func:`gamma_support`, the ``clamped`` setting) checked once:
    keys, equal lengths, finite values, increasing ``speed_centres``, ``lo <= hi``."""
    c, lo, hi = _knot_table(sup, "gamma_support", "speed_centres", "lo", "hi")
    if (lo > hi).any():
        raise ValueError("gamma_support needs lo <= hi")
    return {**sup, "speed_centres": c.tolist(), "lo": lo.tolist(), "hi": hi.tolist()}


def clamp_to_support(gamma: np.ndarray, support: dict) -> np.ndarray:
    """``gamma`` (N, 2) with ``gamma_1`` clipped into ``[lo(gamma_2), hi(gamma_2)]`` of
    :func:`gamma_support` (linear between band centres, constant beyond); ``gamma_2`` kept."""
    g = np.array(gamma, dtype=np.float32, copy=True)
    c = np.asarray(support["speed_centres"], dtype=np.float64)
    lo = np.interp(g[:, 1], c, np.asarray(support["lo"], dtype=np.float64))
    hi = np.interp(g[:, 1], c, np.asarray(support["hi"], dtype=np.float64))
    g[:, 0] = np.clip(g[:, 0], lo, hi)
    return g
