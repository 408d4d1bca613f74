"""Procedural VR sword-fighting recordings: our stand-in for the thesis's gesture data.

The thesis (§5.4.1-5.4.2, lines 2937-2997) records about twelve minutes of real players in a
VR data-collection environment: shown a strike direction (Up, Up-right, ..., Up-left), the
participant performs it while holding a controller button from its start to its end; the
environment stores head and hand poses at 90 Hz, the label and a progress value linear
between press and release. **We have no such recordings**, so this module synthesises them:
:func:`generate_take` returns a :class:`~gfnn.gesture.recording.Recording` of a simulated
player that looks like what the thesis's environment would have stored. It is a model, not
data; every distribution is a field of :class:`StrikeGeneratorConfig` and named by
:func:`config_hash` in results.

Model of a player (one :class:`Player` per take, drawn by :func:`sample_player`):

* **Body in the scene.** The player stands somewhere in a play area with a random facing,
  occasionally steps (10-60 cm over ~0.5 s), turns (sometimes by up to 90 degrees; over a
  minute the player may face any direction) and lunges into some strikes. Scene coordinates
  alone therefore do not identify a strike; the recogniser needs its body-frame estimate.
* **Head** at ~0.93 x height, a few cm in front of the body origin, looking forward (at the
  opponent) with small sway and breathing, occasional quick glances to the side (30-70
  degrees), and a lean of a few cm into each strike.
* **Guard.** Between strikes both hands hold one sword hilt in front of the chest (blade up
  and forward), with slow sway and drifts.
* **Strike** in direction ``u`` (unit vector in the performer's right/up plane, from
  :func:`~gfnn.behaviour.directions.direction_vector`, plus a per-player bias and per-strike
  jitter): minimum-jerk wind-up from the current pose to ``S = C - R u`` (pulled back), the
  cut from ``S`` to ``E = C + R u`` along an arc that bulges forward, and a recovery to guard.
  The blade cocks back opposite the cut during the wind-up and sweeps through along ``u``.
* **Labels.** The simulated button is pressed at the wind-up start and released at the cut
  end, each with human timing error (per-player bias plus per-press jitter), so gesture
  boundaries are as fuzzy as a person's button presses; recovery is *No gesture*. Labels and
  progress come from :func:`~gfnn.gesture.recording.progress_from_button`.
* **Idle distractors** in *No gesture* time: guard re-adjustments, feints toward a chamber
  position without a cut, lowering the sword to the hip and raising it again, glances,
  steps and turns. They make *No gesture* hard and let us measure false triggers.
* Optional **tracking faults** (``dropout_rate``): short NaN runs of one device.

Frames and axes (scene: cm, y up; quaternions xyzw, :mod:`gfnn.motion.quat`):

* **Body frame** (:class:`TakeTruth`): origin on the floor under the player, local
  ``+z`` forward, ``+y`` up, ``+x = y x z`` the player's *left* (gfnn's facing-``+z``
  convention, as :mod:`gfnn.gesture.body`). Body yaw ``psi`` about ``+y``; ``psi = 0`` faces
  scene ``+z``. The performer's right is ``-x``, so a label direction ``(ux, uy)`` (x right,
  y up) is the body-frame vector ``(-ux, uy, 0)``.
* **Head** local axes: ``+z`` the look direction, ``+y`` up, ``+x`` left.
* **Hands (the sword).** Local ``+z`` points along the blade from the hilt to the tip,
  ``+y`` is the blade's back (the cutting edge faces ``-y``), ``+x = y x z``. The identity
  is therefore "sword pointing forward at the opponent, edge down". Each hand's rotation is
  the sword's rotation times a fixed per-player grip offset of a few degrees (each controller
  sits differently in the hand). The top hand (right for right-handers) is at the grip point,
  the other one ``grip_spacing_cm`` further down the hilt.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import asdict, dataclass

import numpy as np
from scipy.ndimage import gaussian_filter1d

from gfnn.behaviour.directions import ANGLES_DEG, LABELS, STRIKES
from gfnn.gesture.recording import FPS, NONE, Recording, progress_from_button
from gfnn.fsutil import canonical_json
from gfnn.motion import quat as Q

__all__ = ["StrikeGeneratorConfig", "Player", "TakeTruth", "config_json", "config_hash",
           "sample_player", "generate_take", "generate_take_with_truth", "generate_dataset",
           "PHASES"]

#: Names of the per-frame motion phases in :attr:`TakeTruth.phase`.
PHASES: tuple[str, ...] = ("idle", "windup", "cut", "recovery", "distractor")

# body-frame unit vectors (x left, y up, z forward)
_R = np.array([-1.0, 0.0, 0.0])   # performer's right
_U = np.array([0.0, 1.0, 0.0])    # up
_F = np.array([0.0, 0.0, 1.0])    # forward
_Y = np.array([0.0, 1.0, 0.0])


@dataclass(frozen=True)
class StrikeGeneratorConfig:
    """Every distribution of the generator. Pairs ``(lo, hi)`` are uniform ranges; ``*_sd``
    are standard deviations. Per-player values are drawn once per take (:class:`Player`),
    per-strike values for every strike."""

    fps: float = FPS
    # --- body size (per player)
    height_cm: tuple[float, float] = (150.0, 195.0)
    reach_ratio: tuple[float, float] = (0.42, 0.46)       # arm reach / height
    reference_reach_cm: float = 75.0                      # reach at which radius_cm applies
    left_handed_prob: float = 0.1
    one_handed_prob: float = 0.0                          # off hand off the hilt, by the hip
    grip_spacing_cm: tuple[float, float] = (8.0, 12.0)    # top hand above the other along the hilt
    grip_offset_sd_deg: float = 8.0                       # controller-in-hand rotation, per axis
    # --- strike timing (per strike; divided by the player's speed factor)
    speed: tuple[float, float] = (0.85, 1.2)              # per-player speed factor
    windup_s: tuple[float, float] = (0.12, 0.33)
    cut_s: tuple[float, float] = (0.12, 0.30)
    recovery_s: tuple[float, float] = (0.25, 0.6)
    # --- strike geometry (per player unless noted; body frame, cm)
    radius_cm: tuple[float, float] = (30.0, 55.0)         # half the cut length, at reference reach
    radius_jitter: float = 0.12                           # per strike, relative sd
    bulge_cm: tuple[float, float] = (5.0, 20.0)           # forward extension mid-cut
    pullback_cm: tuple[float, float] = (0.0, 15.0)        # chamber drawn back toward the body
    sag_sd_cm: float = 4.0                                # in-plane arc curvature (player bias)
    sag_jitter_cm: float = 3.0                            # ... per strike
    centre_up_ratio: tuple[float, float] = (0.70, 0.80)   # cut centre height / player height
    centre_forward_cm: tuple[float, float] = (35.0, 55.0)
    centre_right_cm: tuple[float, float] = (-5.0, 10.0)   # mirrored for left-handers
    centre_jitter_cm: float = 4.0                         # per strike, per axis
    direction_jitter_deg: float = 11.0                    # per strike, around nominal
    player_tilt_sd_deg: float = 4.0                       # one rotation of all a player's strikes
    player_direction_bias_sd_deg: float = 5.0             # per player and direction
    blade_back_deg: tuple[float, float] = (110.0, 150.0)  # cocked blade, from forward toward -u
    blade_follow_deg: tuple[float, float] = (40.0, 75.0)  # final blade, from forward toward +u
    blade_tilt_sd_deg: float = 10.0                       # out of the cut plane, per strike
    edge_leading_prob: float = 0.3                        # rolls the wrist so the true edge leads
    # --- guard pose (per player)
    guard_up_ratio: tuple[float, float] = (0.64, 0.74)
    guard_forward_cm: tuple[float, float] = (30.0, 45.0)
    guard_right_cm: tuple[float, float] = (0.0, 12.0)     # mirrored for left-handers
    guard_tilt_deg: tuple[float, float] = (20.0, 55.0)    # blade forward of vertical
    guard_lean_deg: tuple[float, float] = (-15.0, 15.0)   # blade sideways
    guard_return_sd_cm: float = 2.0                       # where each recovery ends, per axis
    # --- the button (thesis §5.4.2): press at motion start, release at cut end
    press_jitter_s: float = 0.05
    release_jitter_s: float = 0.05
    press_bias_sd_s: float = 0.03                         # per player, press and release each
    jitter_clip_sd: float = 2.5
    min_press_frames: int = 4
    # --- pacing
    initial_idle_s: tuple[float, float] = (0.3, 1.5)
    gap_s: tuple[float, float] = (0.4, 2.5)               # recovery end to next wind-up
    gap_scale: tuple[float, float] = (0.8, 1.25)          # per player
    combo_prob: float = 0.15
    combo_gap_s: tuple[float, float] = (0.1, 0.3)         # cut end to next wind-up (no recovery)
    lunge_prob: float = 0.25
    lunge_cm: tuple[float, float] = (8.0, 25.0)
    lunge_back_prob: float = 0.6
    # --- idle distractors (hands)
    distractor_prob: float = 0.55                         # per idle slot, times the player's fidget
    fidget: tuple[float, float] = (0.5, 1.5)              # per player
    adjust_weight: float = 0.4
    feint_weight: float = 0.35
    lower_weight: float = 0.25
    adjust_cm: float = 4.0
    adjust_deg: float = 8.0
    adjust_s: tuple[float, float] = (0.3, 0.8)
    feint_cm: tuple[float, float] = (10.0, 20.0)
    feint_cock: tuple[float, float] = (0.2, 0.5)          # fraction of the way to the chamber rotation
    feint_out_s: tuple[float, float] = (0.12, 0.25)
    feint_hold_s: tuple[float, float] = (0.0, 0.15)
    feint_back_s: tuple[float, float] = (0.2, 0.4)
    lower_s: tuple[float, float] = (0.5, 0.9)
    lower_hold_s: tuple[float, float] = (0.5, 3.0)
    idle_hold_s: tuple[float, float] = (0.3, 1.2)         # a slot without a distractor
    # --- body and head events (per second of idle time)
    step_rate_hz: float = 0.08
    step_cm: tuple[float, float] = (10.0, 60.0)
    step_s: tuple[float, float] = (0.4, 0.7)
    turn_rate_hz: float = 0.1
    turn_big_prob: float = 0.35
    turn_big_deg: tuple[float, float] = (45.0, 90.0)
    turn_small_sd_deg: float = 20.0
    turn_s_per_90deg: float = 0.8                         # plus 0.3 s
    arena_radius_cm: float = 150.0
    start_area_cm: float = 100.0
    glance_rate_hz: float = 0.15
    glance_deg: tuple[float, float] = (30.0, 70.0)
    glance_go_s: tuple[float, float] = (0.15, 0.25)
    glance_hold_s: tuple[float, float] = (0.3, 1.0)
    # --- head (per player)
    head_height_ratio: float = 0.93
    head_forward_cm: tuple[float, float] = (4.0, 10.0)
    head_pitch_deg: tuple[float, float] = (-10.0, 5.0)    # + looks down
    lean_cm: tuple[float, float] = (2.0, 6.0)             # into each strike
    step_dip_cm: tuple[float, float] = (0.5, 2.5)
    # --- noise
    hand_sway_cm: tuple[float, float] = (0.5, 2.5)        # per player, slow drift sd
    head_sway_cm: tuple[float, float] = (0.3, 1.2)
    breath_hz: tuple[float, float] = (0.2, 0.33)
    breath_cm: tuple[float, float] = (0.2, 0.6)
    rotation_noise_deg: float = 3.0
    head_rotation_noise_deg: float = 2.0
    tracking_noise_cm: float = 0.05
    tracking_noise_deg: float = 0.2
    smooth_s: float = 0.02                                # gaussian smoothing of the hand path
    # --- tracking faults (off by default)
    dropout_rate: float = 0.0                             # NaN runs per device per second
    dropout_frames: tuple[int, int] = (1, 5)
    version: str = "1"

    def __post_init__(self) -> None:
        bad = []
        for k, v in asdict(self).items():
            if isinstance(v, (tuple, list)) and len(v) == 2 and not v[0] <= v[1]:
                bad.append(k)
            if k.endswith("_prob") and not 0.0 <= v <= 1.0:
                bad.append(k)
            if (k.endswith("_sd") or k.endswith("_sd_deg") or k.endswith("_sd_cm")
                    or k.endswith("_rate_hz") or k == "dropout_rate") and v < 0:
                bad.append(k)
        if not self.fps > 0:
            bad.append("fps")
        if self.windup_s[0] <= 0 or self.cut_s[0] <= 0 or self.recovery_s[0] <= 0:
            bad.append("windup_s/cut_s/recovery_s")
        if self.dropout_frames[0] < 1 or self.min_press_frames < 1:
            bad.append("dropout_frames/min_press_frames")
        if bad:
            raise ValueError(f"StrikeGeneratorConfig: invalid field(s) {sorted(set(bad))}")


def config_json(cfg: StrikeGeneratorConfig | None = None) -> str:
    """Canonical JSON of a config (sorted keys, no spaces)."""
    cfg = StrikeGeneratorConfig() if cfg is None else cfg
    return canonical_json(cfg)


def config_hash(cfg: StrikeGeneratorConfig | None = None) -> str:
    """Stable sha256 (hex) of :func:`config_json` (default config if ``None``)."""
    return hashlib.sha256(config_json(cfg).encode("utf-8")).hexdigest()


# ------------------------------------------------------------------------------ player

@dataclass(frozen=True)
class Player:
    """One simulated player (lengths in cm, angles in degrees, times in seconds).

    Positions ``*_pos`` are body-frame ``(right, up, forward)`` triples (note: *right*, not
    the body frame's ``+x`` = left), already mirrored for left-handers.
    """

    height_cm: float
    reach_cm: float
    left_handed: bool
    one_handed: bool
    grip_spacing_cm: float
    grip_offset_left_deg: tuple[float, float, float]   # rotation vector, degrees
    grip_offset_right_deg: tuple[float, float, float]
    speed: float
    radius_cm: float
    bulge_cm: float
    pullback_cm: float
    sag_cm: float
    centre_pos: tuple[float, float, float]
    guard_pos: tuple[float, float, float]
    guard_tilt_deg: float
    guard_lean_deg: float
    blade_back_deg: float
    blade_follow_deg: float
    edge_leading: bool
    tilt_deg: float
    direction_bias_deg: tuple[float, ...]              # per STRIKES entry
    press_bias_s: float
    release_bias_s: float
    gap_scale: float
    fidget: float
    head_forward_cm: float
    head_pitch_deg: float
    lean_cm: float
    step_dip_cm: float
    hand_sway_cm: float
    head_sway_cm: float
    breath_hz: float
    breath_cm: float

    def to_dict(self) -> dict:
        return json.loads(canonical_json(self))


def _u(rng: np.random.Generator, r: tuple[float, float]) -> float:
    return float(rng.uniform(r[0], r[1]))


def sample_player(rng: np.random.Generator, cfg: StrikeGeneratorConfig = StrikeGeneratorConfig()
                  ) -> Player:
    """Draw one player from ``cfg``."""
    h = _u(rng, cfg.height_cm)
    reach = h * _u(rng, cfg.reach_ratio)
    lefty = bool(rng.random() < cfg.left_handed_prob)
    side = -1.0 if lefty else 1.0
    g = cfg.grip_offset_sd_deg
    return Player(
        height_cm=h, reach_cm=reach, left_handed=lefty,
        one_handed=bool(rng.random() < cfg.one_handed_prob),
        grip_spacing_cm=_u(rng, cfg.grip_spacing_cm),
        grip_offset_left_deg=tuple(float(v) for v in rng.normal(0, g, 3)),
        grip_offset_right_deg=tuple(float(v) for v in rng.normal(0, g, 3)),
        speed=_u(rng, cfg.speed),
        radius_cm=_u(rng, cfg.radius_cm) * reach / cfg.reference_reach_cm,
        bulge_cm=_u(rng, cfg.bulge_cm), pullback_cm=_u(rng, cfg.pullback_cm),
        sag_cm=float(rng.normal(0, cfg.sag_sd_cm)),
        centre_pos=(side * _u(rng, cfg.centre_right_cm), h * _u(rng, cfg.centre_up_ratio),
                    _u(rng, cfg.centre_forward_cm)),
        guard_pos=(side * _u(rng, cfg.guard_right_cm), h * _u(rng, cfg.guard_up_ratio),
                   _u(rng, cfg.guard_forward_cm)),
        guard_tilt_deg=_u(rng, cfg.guard_tilt_deg), guard_lean_deg=side * _u(rng, cfg.guard_lean_deg),
        blade_back_deg=_u(rng, cfg.blade_back_deg), blade_follow_deg=_u(rng, cfg.blade_follow_deg),
        edge_leading=bool(rng.random() < cfg.edge_leading_prob),
        tilt_deg=float(rng.normal(0, cfg.player_tilt_sd_deg)),
        direction_bias_deg=tuple(float(v) for v in rng.normal(0, cfg.player_direction_bias_sd_deg,
                                                              len(STRIKES))),
        press_bias_s=float(rng.normal(0, cfg.press_bias_sd_s)),
        release_bias_s=float(rng.normal(0, cfg.press_bias_sd_s)),
        gap_scale=_u(rng, cfg.gap_scale), fidget=_u(rng, cfg.fidget),
        head_forward_cm=_u(rng, cfg.head_forward_cm), head_pitch_deg=_u(rng, cfg.head_pitch_deg),
        lean_cm=_u(rng, cfg.lean_cm), step_dip_cm=_u(rng, cfg.step_dip_cm),
        hand_sway_cm=_u(rng, cfg.hand_sway_cm), head_sway_cm=_u(rng, cfg.head_sway_cm),
        breath_hz=_u(rng, cfg.breath_hz), breath_cm=_u(rng, cfg.breath_cm),
    )


# ------------------------------------------------------------------------------ helpers

def _minjerk(x):
    """5th-order smoothstep on [0, 1] (zero velocity and acceleration at both ends)."""
    x = np.clip(x, 0.0, 1.0)
    return x * x * x * (10.0 - 15.0 * x + 6.0 * x * x)


def _body(v3) -> np.ndarray:
    """Body-frame vector from a (right, up, forward) triple."""
    r, u, f = v3
    return r * _R + u * _U + f * _F


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def _frame_q(blade, back) -> np.ndarray:
    """Quaternion of the sword frame: local +z along ``blade``, +y toward ``back``
    (orthogonalised), +x = y x z. Broadcasts over leading dimensions."""
    z = _unit(blade)
    back = np.asarray(back, dtype=np.float64)
    y = _unit(back - np.sum(back * z, -1, keepdims=True) * z)
    x = np.cross(y, z)
    return Q.q_from_matrix(np.stack([x, y, z], axis=-1))


#: Preferred direction of the sword's local +x (the body's left, a little up): a player who
#: does not roll the wrist keeps it on this side (see :func:`_cut_frames`).
_X_REF = _unit(-_R + 0.3 * _U)


def _cut_frames(u3: np.ndarray, theta: np.ndarray, tilt: float, edge_leading: bool) -> np.ndarray:
    """Sword rotations along a cut in direction ``u3`` (body frame) at blade angles ``theta``
    (rad, from forward toward +u, in the plane spanned by forward and u), tilted out of that
    plane by ``tilt`` (rad).

    The blade sweeps in the plane, so the sword's local x axis is the plane normal up to a
    sign that is fixed for the whole strike: ``edge_leading`` players roll the wrist so that
    the cutting edge (-y) leads the sweep in every direction; the others keep x on the side of
    :data:`_X_REF` (no wrist roll; the back of the blade leads some cuts).
    """
    th = np.asarray(theta, dtype=np.float64)[..., None]
    n = _unit(np.cross(u3, _F))
    b_in = np.cos(th) * _F + np.sin(th) * u3
    blade = math.cos(tilt) * b_in + math.sin(tilt) * n
    lead = -np.sin(th) * _F + np.cos(th) * u3      # direction of travel of the blade
    # with back = -lead, x = back x blade = -n (for tilt 0)
    sign = 1.0 if edge_leading or float(np.dot(-n, _X_REF)) >= 0 else -1.0
    return _frame_q(blade, -sign * lead)


def _guard_q(p: Player, lean_extra_deg: float = 0.0) -> np.ndarray:
    a = math.radians(p.guard_tilt_deg)
    blade = math.cos(a) * _U + math.sin(a) * _F
    edge = -math.sin(a) * _U + math.cos(a) * _F     # edge toward the opponent
    q = _frame_q(blade, -edge)
    lean = Q.q_from_axis_angle(_F, math.radians(p.guard_lean_deg + lean_extra_deg))
    return Q.qmul(lean, q)


def _rest_q(p: Player) -> np.ndarray:
    side = -1.0 if p.left_handed else 1.0
    blade = _unit(-0.7 * _U + _F + 0.25 * side * _R)
    return _frame_q(blade, _F + _U)


def _rotvec_q(rv_deg) -> np.ndarray:
    rv = np.deg2rad(np.asarray(rv_deg, dtype=np.float64))
    ang = np.linalg.norm(rv, axis=-1)
    return Q.q_from_axis_angle(np.where(ang[..., None] > 1e-12, rv, _Y), ang)


def _lowpass(rng: np.random.Generator, T: int, dim: int, sigma_frames: float, sd: float):
    """Gaussian-filtered white noise with standard deviation ``sd`` (expected)."""
    if sd <= 0:
        return np.zeros((T, dim))
    w = rng.standard_normal((T, dim))
    s = max(sigma_frames, 1e-3)
    y = gaussian_filter1d(w, s, axis=0, mode="reflect")
    return y * (sd * math.sqrt(2.0 * math.sqrt(math.pi) * s))


def _sign_continuous(q: np.ndarray) -> np.ndarray:
    """Flip quaternions along axis 0 so consecutive ones have a non-negative dot product."""
    d = np.sum(q[1:] * q[:-1], axis=-1)
    s = np.concatenate([np.ones((1,) + d.shape[1:]), np.where(d < 0, -1.0, 1.0)])
    return q * np.cumprod(s, axis=0)[..., None]


class _Ramps:
    """Sum of smooth (minimum-jerk) steps ``delta * s((f - f0) / n)``, vectorised per event."""

    def __init__(self, T: int, dim: int):
        self.T, self.out, self.jumps = T, np.zeros((T, dim)), np.zeros((T + 1, dim))

    def add(self, f0: int, n: int, delta) -> None:
        n = max(int(n), 1)
        f0 = int(f0)
        lo, hi = max(f0, 0), min(f0 + n, self.T)
        if hi > lo:
            j = np.arange(lo, hi)
            self.out[lo:hi] += _minjerk((j - f0 + 1) / n)[:, None] * np.asarray(delta)
        self.jumps[min(max(f0 + n, 0), self.T)] += delta

    def bump(self, f0: int, n_go: int, n_hold: int, n_back: int, delta) -> None:
        self.add(f0, n_go, delta)
        self.add(f0 + n_go + n_hold, n_back, -np.asarray(delta, dtype=np.float64))

    def value(self) -> np.ndarray:
        return self.out + np.cumsum(self.jumps, axis=0)[: self.T]


# ------------------------------------------------------------------------------ outputs

@dataclass
class TakeTruth:
    """Ground truth behind a generated take (not available from a real recording).

    body_origin: (T, 3) scene cm, the floor point under the player.
    body_yaw: (T,) rad about +y (0 faces scene +z).
    positions_body: (T, 3, 3) devices (head, left, right) in the body frame (x left, y up,
        z forward), before tracking noise and dropout.
    phase: (T,) int index into :data:`PHASES` (the true motion, independent of the button).
    pressed: (T,) bool, the simulated button.
    """

    body_origin: np.ndarray
    body_yaw: np.ndarray
    positions_body: np.ndarray
    phase: np.ndarray
    pressed: np.ndarray

    def to_body(self, scene_points: np.ndarray) -> np.ndarray:
        """Scene points (T, ..., 3) expressed in the true body frame."""
        qb = Q.q_from_axis_angle(np.broadcast_to(_Y, self.body_yaw.shape + (3,)), -self.body_yaw)
        extra = scene_points.ndim - 2
        qb = qb.reshape(qb.shape[:1] + (1,) * extra + (4,))
        o = self.body_origin.reshape(self.body_origin.shape[:1] + (1,) * extra + (3,))
        return Q.qrot(np.broadcast_to(qb, scene_points.shape[:-1] + (4,)), scene_points - o)


@dataclass
class _Strike:
    label: int
    nominal_deg: float
    actual_deg: float
    f_windup: int
    n_windup: int
    n_cut: int
    n_recovery: int
    combo: bool = False
    lunge: bool = False
    press: int = 0
    release: int = 0

    @property
    def f_cut(self) -> int:
        return self.f_windup + self.n_windup

    @property
    def f_end(self) -> int:
        return self.f_cut + self.n_cut


class _Planner:
    """Builds the per-take event lists (Python loops over gestures and events only)."""

    def __init__(self, rng, cfg: StrikeGeneratorConfig, p: Player, T: int):
        self.rng, self.cfg, self.p, self.T = rng, cfg, p, T
        self.fps = cfg.fps
        self.moves: list[tuple] = []          # ("move", f0, n, pos, q, phase) / ("cut", ...)
        self.turns: list[tuple] = []          # (f0, n, dyaw)
        self.steps: list[tuple] = []          # (f0, n, (right, forward) cm in the body frame)
        self.glances: list[tuple] = []        # (f0, n_go, n_hold, n_back, dyaw)
        self.leans: list[tuple] = []          # (f0, n_go, n_back, body vector)
        self.dips: list[tuple] = []           # (f0, n, cm)
        self.distractors: list[dict] = []
        self.guard = _body(p.guard_pos)
        self.q_guard = _guard_q(p)

    def frames(self, seconds: float) -> int:
        return max(1, int(round(seconds * self.fps)))

    # -- strikes
    def strike_moves(self, s: _Strike, u3: np.ndarray) -> None:
        rng, cfg, p = self.rng, self.cfg, self.p
        R = p.radius_cm * max(0.5, 1.0 + rng.normal(0, cfg.radius_jitter))
        C = _body(p.centre_pos) + rng.normal(0, cfg.centre_jitter_cm, 3)
        S = C - R * u3 - p.pullback_cm * _F
        E = C + R * u3
        n_plane = _unit(np.cross(u3, _F))           # in the frontal plane, perpendicular to u
        sag = (p.sag_cm + rng.normal(0, cfg.sag_jitter_cm)) * n_plane
        bulge = (p.bulge_cm + 0.5 * p.pullback_cm) * _F
        th0 = -math.radians(p.blade_back_deg + rng.normal(0, 8.0))
        th1 = math.radians(p.blade_follow_deg + rng.normal(0, 8.0))
        tilt = math.radians(rng.normal(0, cfg.blade_tilt_sd_deg))
        q0 = _cut_frames(u3, np.array(th0), tilt, p.edge_leading)
        self.moves.append(("move", s.f_windup, s.n_windup, S, q0, 1))
        self.moves.append(("cut", s.f_cut, s.n_cut, S, E, bulge, sag, u3, th0, th1, tilt,
                           p.edge_leading))
        back = self.guard + rng.normal(0, cfg.guard_return_sd_cm, 3)
        self.moves.append(("move", s.f_end, s.n_recovery, back, self.q_guard, 3))
        lean = p.lean_cm * u3 + 0.5 * p.lean_cm * _F
        self.leans.append((s.f_windup, s.n_windup + s.n_cut, s.n_recovery, lean))
        if s.lunge:
            d = _u(rng, cfg.lunge_cm)
            self.steps.append((s.f_windup, s.n_windup + s.n_cut, (0.0, d)))
            self.dips.append((s.f_windup, s.n_windup + s.n_cut + s.n_recovery, 0.5 * p.step_dip_cm))
            if rng.random() < cfg.lunge_back_prob:
                self.steps.append((s.f_end, s.n_recovery + self.frames(0.2), (0.0, -d)))

    # -- idle time
    def fill_idle(self, t0: float, t1: float) -> None:
        """Distractors, glances, steps and turns in the idle interval [t0, t1) seconds."""
        rng, cfg, p = self.rng, self.cfg, self.p
        span = t1 - t0
        if span <= 0.05:
            return
        t = t0 + _u(rng, (0.05, 0.4))
        weights = np.array([cfg.adjust_weight, cfg.feint_weight, cfg.lower_weight])
        while t < t1 - 0.3:
            if weights.sum() > 0 and rng.random() < min(1.0, cfg.distractor_prob * p.fidget):
                kind = ("adjust", "feint", "lower")[int(rng.choice(3, p=weights / weights.sum()))]
                dur = self._distractor(kind, t, t1 - 0.1)
                if dur is None:
                    t += _u(rng, cfg.idle_hold_s)
                    continue
                t += dur + _u(rng, (0.1, 0.6))
            else:
                t += _u(rng, cfg.idle_hold_s)
        for rate, kind in ((cfg.glance_rate_hz, "glance"), (cfg.step_rate_hz, "step"),
                           (cfg.turn_rate_hz, "turn")):
            for _ in range(int(rng.poisson(rate * span))):
                self._body_event(kind, t0, t1)

    def _distractor(self, kind: str, t: float, t_max: float) -> float | None:
        rng, cfg, p = self.rng, self.cfg, self.p
        f0 = self.frames(t)
        home = self.guard + rng.normal(0, 0.5 * cfg.guard_return_sd_cm, 3)
        if kind == "adjust":
            dur = _u(rng, cfg.adjust_s)
            if t + dur > t_max:
                return None
            pos = self.guard + rng.normal(0, cfg.adjust_cm, 3)
            q = Q.qmul(_rotvec_q(rng.normal(0, cfg.adjust_deg, 3)), self.q_guard)
            self.moves.append(("move", f0, self.frames(dur), pos, q, 4))
        elif kind == "feint":
            out, hold, back = (_u(rng, cfg.feint_out_s), _u(rng, cfg.feint_hold_s),
                               _u(rng, cfg.feint_back_s))
            dur = out + hold + back
            if t + dur > t_max:
                return None
            a = rng.uniform(0, 2 * math.pi)
            u3 = math.cos(a) * _R + math.sin(a) * _U
            S = _body(p.centre_pos) - p.radius_cm * u3 - p.pullback_cm * _F
            pos = self.guard + _u(rng, cfg.feint_cm) * _unit(S - self.guard)
            q_ch = _cut_frames(u3, np.array(-math.radians(p.blade_back_deg)), 0.0, p.edge_leading)
            q = Q.qslerp(self.q_guard, q_ch, _u(rng, cfg.feint_cock))
            n_out = self.frames(out)
            self.moves.append(("move", f0, n_out, pos, q, 4))
            self.moves.append(("move", f0 + n_out + self.frames(hold), self.frames(back), home,
                               self.q_guard, 4))
        else:  # lower the sword to the hip, hold, raise it again
            down, hold, up = _u(rng, cfg.lower_s), _u(rng, cfg.lower_hold_s), _u(rng, cfg.lower_s)
            if t + down + up + 0.2 > t_max:
                return None
            hold = min(hold, t_max - t - down - up)
            dur = down + hold + up
            side = -1.0 if p.left_handed else 1.0
            h = p.height_cm
            rest = _body((side * rng.uniform(12, 25), h * rng.uniform(0.48, 0.56), rng.uniform(10, 22)))
            n_down = self.frames(down)
            self.moves.append(("move", f0, n_down, rest, _rest_q(p), 4))
            self.moves.append(("move", f0 + n_down + self.frames(hold), self.frames(up), home,
                               self.q_guard, 4))
        self.distractors.append({"kind": kind, "start": f0, "stop": f0 + self.frames(dur)})
        return dur

    def _body_event(self, kind: str, t0: float, t1: float) -> None:
        """One glance, step or turn placed uniformly where it fits in [t0, t1) (else none)."""
        rng, cfg, p = self.rng, self.cfg, self.p

        def place(dur: float) -> int | None:
            return None if dur > t1 - t0 else self.frames(_u(rng, (t0, t1 - dur)))

        if kind == "glance":
            go, hold, back = (_u(rng, cfg.glance_go_s), _u(rng, cfg.glance_hold_s),
                              _u(rng, cfg.glance_go_s) * 1.2)
            hold = min(hold, max(0.0, t1 - t0 - go - back))
            if (f0 := place(go + hold + back)) is None:
                return
            d = math.radians(_u(rng, cfg.glance_deg)) * (1 if rng.random() < 0.5 else -1)
            self.glances.append((f0, self.frames(go), self.frames(hold), self.frames(back), d))
        elif kind == "step":
            dur = _u(rng, cfg.step_s)
            if (f0 := place(dur)) is None:
                return
            a = rng.uniform(0, 2 * math.pi)
            d = _u(rng, cfg.step_cm)
            self.steps.append((f0, self.frames(dur), (d * math.cos(a), d * math.sin(a))))
            self.dips.append((f0, self.frames(dur), p.step_dip_cm))
        else:
            if rng.random() < cfg.turn_big_prob:
                d = _u(rng, cfg.turn_big_deg) * (1 if rng.random() < 0.5 else -1)
            else:
                d = float(np.clip(rng.normal(0, cfg.turn_small_sd_deg), -90, 90))
            dur = 0.3 + cfg.turn_s_per_90deg * abs(d) / 90.0
            if (f0 := place(dur)) is None:
                return
            self.turns.append((f0, self.frames(dur), math.radians(d)))


def _eval_moves(moves: list[tuple], T: int, pos0: np.ndarray, q0: np.ndarray):
    """Sword grip position and rotation (body frame) from time-ordered moves.

    Each move starts from the pose at the frame before it (so a move that begins while an
    earlier one is still running interrupts it) and reaches its target at its last frame.
    """
    pos = np.empty((T, 3))
    rot = np.empty((T, 4))
    phase = np.zeros(T, dtype=np.int64)
    done = 0  # frames [0, done) are final unless overwritten by a later move
    last_p, last_q = pos0, q0
    for m in sorted(moves, key=lambda m: m[1]):
        kind, f0, n = m[0], int(m[1]), max(int(m[2]), 1)
        if f0 >= T:
            break
        f0 = max(f0, 0)
        if f0 > done:  # hold the last pose until this move begins
            pos[done:f0], rot[done:f0], phase[done:f0] = last_p, last_q, 0
        p_start = pos[f0 - 1] if f0 > 0 else pos0
        q_start = rot[f0 - 1] if f0 > 0 else q0
        hi = min(f0 + n, T)
        s = _minjerk((np.arange(f0, hi) - f0 + 1) / n)
        if kind == "move":
            _, _, _, target, q_target, ph = m
            pos[f0:hi] = p_start + s[:, None] * (target - p_start)
            rot[f0:hi] = Q.qslerp(np.broadcast_to(q_start, (hi - f0, 4)), q_target, s)
            phase[f0:hi] = ph
            last_p, last_q = target, q_target
        else:
            _, _, _, S, E, bulge, sag, u3, th0, th1, tilt, edge = m
            arc = np.sin(np.pi * s)[:, None]
            pos[f0:hi] = S + s[:, None] * (E - S) + arc * (bulge + sag)
            rot[f0:hi] = _cut_frames(u3, th0 + s * (th1 - th0), tilt, edge)
            phase[f0:hi] = 2
            last_p, last_q = E + 0.0, _cut_frames(u3, np.array(th1), tilt, edge)
        if hi < f0 + n:  # cut short by the end of the take
            last_p, last_q = pos[hi - 1], rot[hi - 1]
        done = hi
    if done < T:
        pos[done:], rot[done:], phase[done:] = last_p, last_q, 0
    return pos, rot, phase


def _strike_order(rng: np.random.Generator):
    """Endless shuffled cycles of the eight strikes (balanced classes)."""
    while True:
        yield from rng.permutation(len(STRIKES)).tolist()


def generate_take_with_truth(rng: np.random.Generator, seconds: float,
                             cfg: StrikeGeneratorConfig = StrikeGeneratorConfig(),
                             player: Player | None = None, idle_only: bool = False,
                             name: str = "take") -> tuple[Recording, TakeTruth]:
    """:func:`generate_take` plus the :class:`TakeTruth` behind it."""
    if not seconds > 0:
        raise ValueError(f"seconds must be positive, got {seconds}")
    fps = cfg.fps
    T = max(2, int(round(seconds * fps)))
    p = sample_player(rng, cfg) if player is None else player
    plan = _Planner(rng, cfg, p, T)
    frames = plan.frames

    # ------------------------------------------------------------ schedule strikes
    strikes: list[_Strike] = []
    idle: list[tuple[float, float]] = []
    if idle_only:
        idle.append((0.0, seconds))
    else:
        order = _strike_order(rng)
        t = _u(rng, cfg.initial_idle_s)
        idle_from = 0.0
        while True:
            w = _u(rng, cfg.windup_s) / p.speed
            c = _u(rng, cfg.cut_s) / p.speed
            r = _u(rng, cfg.recovery_s) / p.speed
            if t + w + c + 0.2 > seconds:
                break
            k = next(order)
            nominal = ANGLES_DEG[STRIKES[k]]
            actual = nominal + p.tilt_deg + p.direction_bias_deg[k] + rng.normal(0, cfg.direction_jitter_deg)
            s = _Strike(k, nominal, float(actual), frames(t), frames(w), frames(c), frames(r),
                        lunge=bool(rng.random() < cfg.lunge_prob))
            if t - idle_from > 0.05:
                idle.append((idle_from, t))
            strikes.append(s)
            if rng.random() < cfg.combo_prob:
                s.combo = True
                t_next = (s.f_end / fps) + _u(rng, cfg.combo_gap_s)
            else:
                t_next = (s.f_end + s.n_recovery) / fps + _u(rng, cfg.gap_s) * p.gap_scale
            idle_from = (s.f_end + s.n_recovery) / fps
            t = t_next
        if seconds - idle_from > 0.05:
            idle.append((idle_from, seconds))
    for a, b in idle:
        plan.fill_idle(a, b)
    for s in strikes:
        a = math.radians(s.actual_deg)
        plan.strike_moves(s, math.cos(a) * _R + math.sin(a) * _U)

    # ------------------------------------------------------------ button and labels
    clip = cfg.jitter_clip_sd
    for s in strikes:
        jp = p.press_bias_s + float(np.clip(rng.normal(0, 1), -clip, clip)) * cfg.press_jitter_s
        jr = p.release_bias_s + float(np.clip(rng.normal(0, 1), -clip, clip)) * cfg.release_jitter_s
        s.press = s.f_windup + int(round(jp * fps))
        s.release = max(s.f_end + int(round(jr * fps)), s.press + cfg.min_press_frames)
    m = cfg.min_press_frames
    for s0, s1 in zip(strikes, strikes[1:]):  # at least one unpressed frame between presses
        if s0.release >= s1.press:  # overlapping presses (a quick combo): split in the middle
            mid = (s0.release + s1.press) // 2
            s0.release, s1.press = mid, mid + 1
        if s0.release - s0.press < m:  # ... but keep every press at least m frames long
            s0.release = s0.press + m
            s1.press = max(s1.press, s0.release + 1)
        s1.release = max(s1.release, s1.press + m)
    pressed = np.zeros(T, dtype=bool)
    for s in strikes:
        s.press, s.release = min(max(s.press, 0), T), min(max(s.release, 0), T)
        pressed[s.press:s.release] = True
    run, progress = progress_from_button(pressed)
    kept = [s for s in strikes if s.release > s.press]
    if run.max() + 1 != len(kept):  # pragma: no cover - guarded by the loop above
        raise RuntimeError("generate_take: button runs do not match the strikes one to one")
    lab_of_run = np.array([s.label for s in kept] + [NONE], dtype=np.int64)
    labels = np.where(run >= 0, lab_of_run[run], NONE)
    progress = np.where(labels == NONE, 0.0, progress)

    # ------------------------------------------------------------ body in the scene
    yaw0 = rng.uniform(-math.pi, math.pi)
    turn = _Ramps(T, 1)
    for f0, n, d in plan.turns:
        turn.add(f0, n, [d])
    yaw = yaw0 + turn.value()[:, 0]
    origin0 = np.array([rng.uniform(-1, 1) * cfg.start_area_cm, 0.0,
                        rng.uniform(-1, 1) * cfg.start_area_cm])
    move = _Ramps(T, 3)
    where = origin0.copy()
    for f0, n, (dr, df) in sorted(plan.steps, key=lambda e: e[0]):
        psi = yaw[min(max(f0 + n // 2, 0), T - 1)]
        fwd = np.array([math.sin(psi), 0.0, math.cos(psi)])
        right = np.array([-math.cos(psi), 0.0, math.sin(psi)])
        d = dr * right + df * fwd
        if np.linalg.norm(where + d) > cfg.arena_radius_cm:  # stay in the play area
            d = -d if np.linalg.norm(where - d) < np.linalg.norm(where + d) else -0.5 * where
        move.add(f0, n, d)
        where = where + d
    origin = origin0 + move.value()
    q_body = Q.q_from_axis_angle(np.broadcast_to(_Y, (T, 3)), yaw)

    # ------------------------------------------------------------ hands (body frame)
    grip, q_sword, phase = _eval_moves(plan.moves, T, plan.guard, plan.q_guard)
    q_sword = _sign_continuous(q_sword)
    if cfg.smooth_s > 0:  # removes the kinks where one move interrupts another
        sig = cfg.smooth_s * fps
        grip = gaussian_filter1d(grip, sig, axis=0, mode="nearest")
        q_sword = Q.qnormalize(gaussian_filter1d(q_sword, sig, axis=0, mode="nearest"))
    t_s = np.arange(T) / fps
    grip = (grip + _lowpass(rng, T, 3, 0.6 * fps, p.hand_sway_cm)
            + _lowpass(rng, T, 3, 0.15 * fps, 0.3 * p.hand_sway_cm))
    grip[:, 1] += 0.5 * p.breath_cm * np.sin(2 * np.pi * p.breath_hz * t_s + rng.uniform(0, 6.3))
    rnoise = _lowpass(rng, T, 3, 0.3 * fps, cfg.rotation_noise_deg)
    q_sword = Q.qmul(_rotvec_q(rnoise), q_sword)
    blade = Q.qrot(q_sword, np.broadcast_to(_F, (T, 3)))
    low = grip - p.grip_spacing_cm * blade
    top_is_right = not p.left_handed
    right_pos, left_pos = (grip, low) if top_is_right else (low, grip)
    q_right = Q.qmul(q_sword, _rotvec_q(p.grip_offset_right_deg))
    q_left = Q.qmul(q_sword, _rotvec_q(p.grip_offset_left_deg))
    if p.one_handed:  # the off hand rests by the hip, swaying
        side = 1.0 if top_is_right else -1.0
        rest = _body((-side * 18.0, 0.52 * p.height_cm, 12.0))
        off_pos = rest + _lowpass(rng, T, 3, 0.5 * fps, 1.5 * p.hand_sway_cm)
        off_q = Q.qmul(_rotvec_q(_lowpass(rng, T, 3, 0.5 * fps, 6.0)), _rest_q(p))
        if top_is_right:
            left_pos, q_left = off_pos, off_q
        else:
            right_pos, q_right = off_pos, off_q
    left_pos = left_pos + _lowpass(rng, T, 3, 0.1 * fps, 0.2)
    right_pos = right_pos + _lowpass(rng, T, 3, 0.1 * fps, 0.2)

    # ------------------------------------------------------------ head (body frame)
    head_off = _Ramps(T, 3)
    for f0, n_go, n_back, v in plan.leans:
        head_off.bump(f0, n_go, 0, n_back, v)
    for f0, n, cm in plan.dips:
        half = max(n // 2, 1)
        head_off.bump(f0, half, 0, n - half, -cm * _U)
    head = (np.array([0.0, cfg.head_height_ratio * p.height_cm, p.head_forward_cm])
            + head_off.value() + _lowpass(rng, T, 3, 0.8 * fps, p.head_sway_cm))
    head[:, 1] += p.breath_cm * np.sin(2 * np.pi * p.breath_hz * t_s + rng.uniform(0, 6.3))
    glance = _Ramps(T, 1)
    for f0, n_go, n_hold, n_back, d in plan.glances:
        glance.bump(f0, n_go, n_hold, n_back, [d])
    hn = _lowpass(rng, T, 3, 0.4 * fps, math.radians(cfg.head_rotation_noise_deg))
    head_yaw = glance.value()[:, 0] + hn[:, 0]
    head_pitch = math.radians(p.head_pitch_deg) + hn[:, 1]
    q_head = Q.qmul(Q.q_from_axis_angle(np.broadcast_to(_Y, (T, 3)), head_yaw),
                    Q.qmul(Q.q_from_axis_angle(np.broadcast_to([1.0, 0, 0], (T, 3)), head_pitch),
                           Q.q_from_axis_angle(np.broadcast_to(_F, (T, 3)), hn[:, 2])))

    # ------------------------------------------------------------ to the scene
    pos_body = np.stack([head, left_pos, right_pos], axis=1)
    rot_body = np.stack([q_head, q_left, q_right], axis=1)
    qb = np.broadcast_to(q_body[:, None], (T, 3, 4))
    positions = origin[:, None] + Q.qrot(qb, pos_body)
    rotations = Q.qmul(qb, rot_body)
    positions = positions + rng.normal(0, cfg.tracking_noise_cm, positions.shape)
    rotations = Q.qmul(_rotvec_q(rng.normal(0, cfg.tracking_noise_deg, (T, 3, 3))), rotations)
    rotations = _sign_continuous(Q.qnormalize(rotations))

    dropouts = []
    if cfg.dropout_rate > 0:
        lo, hi = cfg.dropout_frames
        for d in range(3):
            for _ in range(int(rng.poisson(cfg.dropout_rate * seconds))):
                a = int(rng.integers(0, T))
                b = min(T, a + int(rng.integers(lo, hi + 1)))
                positions[a:b, d] = np.nan
                rotations[a:b, d] = np.nan
                dropouts.append([d, a, b])

    meta = {
        "generator": "gfnn.gesture.procedural",
        "config_hash": config_hash(cfg),
        "seconds": float(seconds),
        "idle_only": bool(idle_only),
        "player": p.to_dict(),
        "start": {"origin_cm": [float(v) for v in origin0], "yaw_deg": math.degrees(yaw0)},
        "strikes": [{
            "label": STRIKES[s.label], "nominal_deg": float(s.nominal_deg),
            "actual_deg": round(float(s.actual_deg), 3),
            "start": int(s.press), "stop": int(s.release),
            "motion_start": int(s.f_windup), "cut_start": int(s.f_cut), "cut_end": int(s.f_end),
            "recovery_end": int(s.f_end + s.n_recovery), "combo": s.combo, "lunge": s.lunge,
            "body_yaw_deg": round(math.degrees(float(yaw[min(s.f_cut, T - 1)])), 3),
        } for s in kept],
        "distractors": plan.distractors,
        "events": {"steps": len(plan.steps), "turns": len(plan.turns), "glances": len(plan.glances)},
        "dropouts": dropouts,
    }
    rec = Recording(positions, rotations, labels, progress, fps=fps, name=name, meta=meta)
    truth = TakeTruth(body_origin=origin, body_yaw=yaw, positions_body=pos_body, phase=phase,
                      pressed=pressed)
    return rec, truth


def generate_take(rng: np.random.Generator, seconds: float,
                  cfg: StrikeGeneratorConfig = StrikeGeneratorConfig(),
                  player: Player | None = None, idle_only: bool = False,
                  name: str = "take") -> Recording:
    """One simulated take of ``seconds`` (see the module docstring for the model).

    ``player`` defaults to one drawn from ``cfg`` with ``rng``. ``idle_only``: no strikes at
    all, only guard, distractors and body/head events (for false-trigger measurements).
    """
    return generate_take_with_truth(rng, seconds, cfg, player, idle_only, name)[0]


def generate_dataset(seed: int, n_takes: int, seconds: float,
                     cfg: StrikeGeneratorConfig = StrikeGeneratorConfig(),
                     idle_only: bool = False, prefix: str = "take") -> list[Recording]:
    """``n_takes`` takes, each with its own player, take ``i`` drawn from
    ``np.random.default_rng([seed, i])`` (reproducible one by one)."""
    out = []
    for i in range(int(n_takes)):
        rec = generate_take(np.random.default_rng([seed, i]), seconds, cfg, idle_only=idle_only,
                            name=f"{prefix}_{i:03d}")
        rec.meta["seed"] = [int(seed), i]
        out.append(rec)
    return out
