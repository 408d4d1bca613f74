"""Estimated body frame of a VR player: the head pose, low-pass filtered (thesis eq. 5.1).

VR tracking gives head and hands only; the recogniser needs a frame that moves with the
player's body, not with quick head turns. Eq. 5.1 (lines 2998-3022) filters the head pose
with an exponential smoothing rule, ``p_F^t = Lerp(p_F^{t-1}, p_H^t, alpha_P)`` and
``r_F^t = Slerp(r_F^{t-1}, r_H^t, alpha_R)``.

**Our reading of alpha** (a SPEC slip): taken literally (and as lines 3017-3022 define it:
alpha = 1 makes the estimate "always match the head"), ``alpha = 0.9`` moves the estimate
90 % of the way to the head every frame, a ~5 ms time constant at 90 Hz, i.e. no smoothing
at all, which defeats the filter's stated purpose (ignore glances). We read 0.9 as the weight
of the *previous estimate* (``alpha_toward_head = 0.1`` per frame at 90 Hz), a ~105 ms time
constant, and parametrise the filter by that time constant, ``tau``, so it means the same at
any frame rate: the per-frame step toward the head is ``a = 1 - exp(-dt / tau)``
(:func:`alpha_from_tau`, :data:`TAU_THESIS`).

Other choices, each documented in ``docs/gesture.md``:

* ``rotation="yaw"`` (default): the body frame turns only about the vertical axis, following
  the head's horizontal heading. With the full head rotation (``"full"``, the thesis's
  literal SO(3) filter) a player who looks down at an incoming blade tilts the whole frame
  and the same strike yields different features.
* The filter is run in its chordal form: the heading vector (yaw) or the forward and up
  columns of the head's rotation matrix (full) are filtered linearly and re-orthonormalised
  (Gram-Schmidt, :func:`gfnn.motion.quat.matrix_from_6d`). Per frame this differs from Slerp
  by terms of second order in the per-frame rotation, and it lets the offline path run as one
  linear filter (``scipy.signal.lfilter``) that equals the streaming :class:`BodyFilter`.
* The estimate starts at the first valid head sample (the thesis starts from the scene
  origin and identity, which only adds a start-up transient).
* A missing head sample (tracking loss) is replaced by the last valid one, so the estimate
  keeps converging toward where the head was last seen and never becomes NaN.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.signal import lfilter

from gfnn.motion.quat import matrix_from_6d, q_to_matrix

#: The thesis's alpha = 0.9 at 90 Hz read as the weight of the previous estimate (seconds).
TAU_THESIS: float = -1.0 / (90.0 * math.log(0.9))
ROTATIONS = ("yaw", "full")


def alpha_from_tau(tau: float, fps: float) -> float:
    """Per-frame step toward the head, ``1 - exp(-1 / (fps tau))``; ``tau = 0`` gives 1."""
    if tau < 0 or fps <= 0:
        raise ValueError(f"tau must be >= 0 and fps > 0, got tau={tau}, fps={fps}")
    return 1.0 if tau == 0 else 1.0 - math.exp(-1.0 / (fps * tau))


def fill_missing(x: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Replace invalid rows of ``x`` (T, ...) by the last valid row (the first valid one
    before any). All rows invalid: zeros (and the caller's ``valid`` says so)."""
    x = np.asarray(x, dtype=np.float64)
    valid = np.asarray(valid, dtype=bool)
    if valid.all():
        return x.copy()
    if not valid.any():
        return np.zeros_like(x)
    idx = np.where(valid, np.arange(len(valid)), 0)
    np.maximum.accumulate(idx, out=idx)
    idx = np.where(np.arange(len(valid)) < np.argmax(valid), np.argmax(valid), idx)
    return x[idx]


def _heading_columns(head_rot: np.ndarray, rotation: str) -> np.ndarray:
    """(T, 6) filter state: the head's heading (yaw: horizontal forward, world up) or the
    forward and up columns of its rotation (full)."""
    m = q_to_matrix(head_rot)
    fwd, up = m[..., :, 2], m[..., :, 1]
    if rotation == "yaw":
        f = fwd * np.array([1.0, 0.0, 1.0])
        n = np.linalg.norm(f, axis=-1, keepdims=True)
        # looking straight up or down: the head's up vector (or back) gives the heading
        alt = -np.sign(fwd[..., 1:2]) * up * np.array([1.0, 0.0, 1.0])
        f = np.where(n > 1e-3, f, alt)
        f = f / np.maximum(np.linalg.norm(f, axis=-1, keepdims=True), 1e-9)
        return np.concatenate([f, np.broadcast_to([0.0, 1.0, 0.0], f.shape)], -1)
    return np.concatenate([fwd, up], -1)


def _frame_from_columns(c: np.ndarray) -> np.ndarray:
    """Rotation matrices (columns x, y, z) from filtered (forward, up) columns."""
    fwd, up = c[..., :3], c[..., 3:]
    # matrix_from_6d orthonormalises its first vector first: give it up, then forward
    m = matrix_from_6d(np.concatenate([up, fwd], -1))  # columns: up, forward', up x forward'
    return np.stack([m[..., 2], m[..., 0], m[..., 1]], -1)  # x = up x fwd, y = up, z = fwd


def body_frame(head_pos, head_rot, valid=None, fps: float = 90.0, tau: float = TAU_THESIS,
               tau_rot: float | None = None, rotation: str = "yaw") -> tuple[np.ndarray, np.ndarray]:
    """Body frame of a whole take: ``(origin (T, 3), rotation matrices (T, 3, 3))``.

    ``head_pos`` (T, 3) cm, ``head_rot`` (T, 4) xyzw, scene frame; ``valid`` (T,) marks
    usable head samples (default: finite ones). ``tau``/``tau_rot``: time constants of the
    location and rotation filters (``tau_rot`` defaults to ``tau``). The body frame's z axis
    is the player's forward direction, y up (yaw mode: exactly world up).
    """
    if rotation not in ROTATIONS:
        raise ValueError(f"rotation must be one of {ROTATIONS}, got {rotation!r}")
    head_pos = np.asarray(head_pos, dtype=np.float64)
    head_rot = np.asarray(head_rot, dtype=np.float64)
    if valid is None:
        valid = np.isfinite(head_pos).all(-1) & np.isfinite(head_rot).all(-1)
    pos = fill_missing(head_pos, valid)
    rot = fill_missing(head_rot, valid)
    if not np.asarray(valid).any():
        rot[..., 3] = 1.0
    cols = _heading_columns(rot, rotation)
    origin = ema(pos, alpha_from_tau(tau, fps))
    cols = ema(cols, alpha_from_tau(tau if tau_rot is None else tau_rot, fps))
    return origin, _frame_from_columns(cols)


def ema(x: np.ndarray, a: float) -> np.ndarray:
    """Causal exponential moving average along axis 0: ``y_0 = x_0``,
    ``y_t = (1 - a) y_{t-1} + a x_t`` (one ``lfilter`` call; also the sword generator's)."""
    if a >= 1.0:
        return x.copy()
    zi = ((1.0 - a) * x[0])[None]
    y, _ = lfilter([a], [1.0, -(1.0 - a)], x, axis=0, zi=zi)
    return y


class BodyFilter:
    """Streaming twin of :func:`body_frame`: ``step(head_pos, head_rot, valid)`` per frame.

    Returns ``(origin (3,), rotation (3, 3))``; identical to the offline result frame by frame
    (tested). Before the first valid head sample it returns the scene origin and identity.
    """

    def __init__(self, fps: float = 90.0, tau: float = TAU_THESIS, tau_rot: float | None = None,
                 rotation: str = "yaw"):
        if rotation not in ROTATIONS:
            raise ValueError(f"rotation must be one of {ROTATIONS}, got {rotation!r}")
        self.rotation = rotation
        self.a_pos = alpha_from_tau(tau, fps)
        self.a_rot = alpha_from_tau(tau if tau_rot is None else tau_rot, fps)
        self.reset()

    def reset(self) -> None:
        self._pos: np.ndarray | None = None
        self._cols: np.ndarray | None = None
        self._last = (None, None)

    def step(self, head_pos, head_rot, valid: bool = True) -> tuple[np.ndarray, np.ndarray]:
        hp = np.asarray(head_pos, dtype=np.float64)
        hr = np.asarray(head_rot, dtype=np.float64)
        ok = bool(valid) and np.isfinite(hp).all() and np.isfinite(hr).all() and np.linalg.norm(hr) > 0.5
        if ok:
            self._last = (hp, hr / np.linalg.norm(hr))
        elif self._last[0] is None:
            return np.zeros(3), np.eye(3)
        hp, hr = self._last
        cols = _heading_columns(hr[None], self.rotation)[0]
        if self._pos is None:
            self._pos, self._cols = hp.copy(), cols
        else:
            self._pos = (1.0 - self.a_pos) * self._pos + self.a_pos * hp
            self._cols = (1.0 - self.a_rot) * self._cols + self.a_rot * cols
        return self._pos.copy(), _frame_from_columns(self._cols[None])[0]
