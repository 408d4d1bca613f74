"""Procedural sword-fighting takes: our stand-in for the thesis's two-actor motion capture.

The thesis (§5.6.2, lines 3644-3686) records two actors, one playing the character and one
the player, with both swords' hilts and tips tracked: the character's *defensive* actions
("sword blocking animation data ... with no further manual labelling", line 3685; "approximately
15 minutes ... at 30 frames per second", §5.6.5 line 3830) train the animation model, and the
character's *attacks* are "split in individual strike clips classified by direction" and
replayed, blended with the model over 0.5 s (§5.6.1, lines 3624-3637, 3683). **We have no such
capture**, so this module synthesises what it would have recorded, as
:class:`~gfnn.sword.take.SwordTake` objects (character frame, cm, 30 fps). It is a model, not
data: every distribution is a field of :class:`SwordGeneratorConfig`, named in results by
:func:`config_hash`. ``docs/sword_generator.md`` has the long version and a check figure.

* **The player** is the simulated VR player of :mod:`gfnn.gesture.procedural` at a blockable
  tempo (strikes in eight directions with wind-up, cut and recovery; feints, guard
  adjustments, lowering the sword, glances): its devices are expressed in its true body frame,
  the body frame is put at distance ``D`` in front of the character facing it (a half turn,
  ``p_char = (-x_b, y_b, D - z_b)``), its sword runs from the top hand (the hilt) along the
  hand's blade axis (grip offset undone), its own steps and lunges are kept as a displacement
  that drifts back to ``D`` within seconds, and it is resampled to 30 fps.
* **The character** (:class:`Fighter`, one per take) is a 25-joint right-handed fencer with a
  two-handed grip (:mod:`gfnn.sword.skeleton`) who fights in place (feet planted: "the
  character ... will always stay in the same place", line 3711). It perceives the player's
  sword with a (slowly varying) reaction delay and extrapolates it over a prediction horizon.
  Two cues drive it: *threat* (the blade's distance to the protected volume, extrapolated,
  while it moves and closes in fast) and *anticipation* (how far the player's sword has left
  the player's own guard: a wind-up shows the side the cut will come from; a feint moves less
  and gets a twitch). The block target puts the blade across the incoming one (perpendicular
  to it and to its travel), contact a fraction along each blade, on the side the cut comes
  from and in front of the body, hilt within both arms' reach and the blade side chosen for
  comfort with hysteresis. The sword follows the targets through critically damped springs
  with the actor's speed and turn limits, kept out of line with the forearms (a fist cannot
  hold a blade along its forearm). The body follows the sword: chest yaw and lean, head
  looking at the player's sword, arms by two-bone IK to the two fists on the handle, legs by
  two-bone IK to planted feet, breathing and sway. Positions are forward kinematics of the
  rotations, so bones keep their lengths exactly.
* **Outcome**: a strike is *blocked* when the blades come within
  :data:`~gfnn.sword.geometry.BLOCK_CONTACT_CM` before the player's blade enters the body
  volume (:class:`~gfnn.sword.geometry.BodyVolume`), measured at sub-frame resolution. Where a
  strike was blocked, the player's blade is then stopped at the contact (a hold and a small
  rebound, then back into its own recovery), as real blades stop each other.
* **Attack clips** (:func:`generate_attack_clip`): guard, wind-up, cut in a direction label of
  the *character's* frame, recovery to exactly the guard pose the defence takes hold.

Not modelled: collision physics (outside a block the blades and bodies pass through each
other), footwork, the player's body beyond its sword, sword flex, fingers.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from dataclasses import asdict, dataclass, field

import numpy as np
from scipy.ndimage import gaussian_filter1d

from gfnn.behaviour.directions import ANGLES_DEG, STRIKES
from gfnn.fsutil import canonical_json
from gfnn.gesture.body import ema
from gfnn.gesture.procedural import StrikeGeneratorConfig, generate_take_with_truth
from gfnn.motion import quat as Q
from gfnn.motion.procedural.ik import frame_rotation, rotate_about, two_bone
from gfnn.sword.geometry import BLOCK_CONTACT_CM, BodyVolume, closest_points
from gfnn.sword.skeleton import HIPS_HEIGHT_RATIO, grip_geometry, humanoid_skeleton
from gfnn.sword.take import FPS, SWORD_HILT, SWORD_TIP, Strike, SwordTake

__all__ = ["SwordGeneratorConfig", "Fighter", "config_json", "config_hash", "sample_fighter",
           "guard_pose", "generate_defence_take", "generate_attack_clip",
           "generate_attack_library", "generate_dataset", "render_check_figure", "GUARD_STYLES",
           "FOREARM_CONE_DEG", "PlayerSwordTrack", "player_sword_track"]

#: The blade never runs closer than this to a forearm (degrees): the fist's limit, grip tilt
#: (:data:`gfnn.sword.skeleton.GRIP_TILT_DEG`) plus ulnar deviation.
FOREARM_CONE_DEG = 40.0

#: Guard styles of the character (per actor): where the hands are and how the blade points.
GUARD_STYLES: tuple[str, ...] = ("middle", "high", "low")

_X = np.array([1.0, 0.0, 0.0])
_Y = np.array([0.0, 1.0, 0.0])
_Z = np.array([0.0, 0.0, 1.0])
_EPS = 1e-9


def _default_player() -> StrikeGeneratorConfig:
    """The player actor of a defence session: the VR player model of
    :mod:`gfnn.gesture.procedural` at a blockable tempo (wind-ups 0.30-0.50 s instead of
    0.12-0.33 s, cuts 0.15-0.30 s, a little more time between strikes): the partner attacks
    so that the character can defend, as a mocap session for blocking data needs."""
    return StrikeGeneratorConfig(windup_s=(0.30, 0.50), cut_s=(0.15, 0.30), gap_s=(0.6, 2.5))


@dataclass(frozen=True)
class SwordGeneratorConfig:
    """Every distribution of the sword generator. Pairs ``(lo, hi)`` are uniform ranges,
    ``*_sd*`` standard deviations; per-actor values are drawn once per take
    (:func:`sample_fighter`). Lengths in cm, times in s, angles in degrees. Lengths of the
    character's body scale with its height relative to 175 cm where noted ("scaled")."""

    fps: float = FPS
    #: the simulated player (its own fps, usually 90 Hz, is resampled to ``fps``)
    player: StrikeGeneratorConfig = field(default_factory=_default_player)
    # --- placing the player in front of the character
    distance_cm: tuple[float, float] = (130.0, 160.0)       # body frame to body frame, per take
    distance_drift_cm: float = 4.0                          # slow drift around D
    player_sword_cm: tuple[float, float] = (85.0, 100.0)    # top hand to tip
    player_steps_keep: float = 1.0                          # fraction of the player's own steps kept
    player_return_s: float = 2.0                            # ... drifting back to D with this time constant
    player_offset_max_cm: float = 35.0
    # --- character body (per actor)
    height_cm: tuple[float, float] = (160.0, 192.0)
    sword_cm: tuple[float, float] = (88.0, 100.0)           # handle centre to tip
    stance_width_cm: tuple[float, float] = (22.0, 36.0)     # between the ankles (scaled)
    front_foot_cm: tuple[float, float] = (10.0, 24.0)       # left foot ahead (scaled)
    back_foot_cm: tuple[float, float] = (6.0, 18.0)         # right foot behind (scaled)
    front_toe_out_deg: tuple[float, float] = (5.0, 25.0)
    back_toe_out_deg: tuple[float, float] = (25.0, 55.0)
    crouch_cm: tuple[float, float] = (3.0, 8.0)             # hips below the straight-legged height
    hips_yaw_deg: tuple[float, float] = (-22.0, -8.0)       # pelvis turned toward the back foot
    chest_yaw_deg: tuple[float, float] = (-6.0, 4.0)        # chest heading at guard (global)
    chest_pitch_deg: tuple[float, float] = (2.0, 8.0)       # forward lean at guard
    # --- guard (per actor); hilt (x, y / height, z) in the character frame (x, z scaled)
    guard_style_weights: tuple[float, float, float] = (0.55, 0.25, 0.20)   # GUARD_STYLES
    guard_middle: tuple[tuple[float, float], ...] = ((-9.0, -1.0), (0.56, 0.62), (40.0, 50.0),
                                                      (28.0, 48.0), (0.0, 10.0))
    guard_high: tuple[tuple[float, float], ...] = ((-13.0, -4.0), (0.64, 0.71), (32.0, 42.0),
                                                    (55.0, 75.0), (5.0, 15.0))
    guard_low: tuple[tuple[float, float], ...] = ((-9.0, 0.0), (0.50, 0.55), (42.0, 52.0),
                                                   (5.0, 22.0), (0.0, 8.0))
    # (hilt x, hilt y ratio, hilt z, blade elevation deg, blade yaw toward +x deg)
    guard_sway_cm: tuple[float, float] = (0.5, 1.5)
    guard_sway_deg: tuple[float, float] = (1.0, 3.0)
    guard_track_gain: tuple[float, float] = (0.03, 0.12)     # guard point follows the player's sword
    # --- perception and reaction (per actor)
    reaction_delay_s: tuple[float, float] = (0.10, 0.22)
    delay_jitter_s: float = 0.025                           # slow variation of the delay
    predict_s: tuple[float, float] = (0.12, 0.22)           # velocity extrapolation horizon
    threat_far_cm: tuple[float, float] = (35.0, 55.0)       # predicted distance where threat starts
    threat_speed_cm_s: tuple[float, float] = (60.0, 250.0)  # blade speed ramp of the threat
    closing_cm_s: tuple[float, float] = (200.0, 700.0)      # ... and of its approach to the body
    anticipation: tuple[float, float] = (0.8, 1.0)          # fraction of the block a wind-up triggers
    anticipation_cm: tuple[float, float] = (12.0, 50.0)     # player's hand displacement ramp
    anticipation_lead: float = 0.5                          # of the prediction horizon, on the displacement
    anticipation_tau_s: float = 1.2                         # the player's guard reference (EMA)
    release_s: tuple[float, float] = (0.25, 0.45)           # block held after the threat fades
    # --- block geometry (per actor)
    contact_fraction: tuple[float, float] = (0.5, 0.67)     # along the character's blade
    player_contact_fraction: tuple[float, float] = (0.5, 0.67)   # along the player's blade
    block_depth_cm: tuple[float, float] = (42.0, 58.0)      # contact point in front (scaled)
    block_side_ratio: tuple[float, float, float] = (0.25, 0.24, 0.12)   # contact off centre: side, up, down / h
    block_error_cm: float = 3.0                             # slow misjudgement of the contact point
    switch_margin: float = 0.6                              # hysteresis of the blade-side choice
    # --- sword dynamics (per actor)
    omega: tuple[float, float] = (20.0, 30.0)               # spring rate toward a block (rad/s)
    return_omega_ratio: tuple[float, float] = (0.45, 0.7)   # ... back to guard
    max_speed_cm_s: tuple[float, float] = (400.0, 600.0)    # hilt
    max_turn_deg_s: tuple[float, float] = (600.0, 900.0)    # blade direction
    # --- body follows the sword (per actor)
    yaw_gain: tuple[float, float] = (0.35, 0.6)
    lean_gain: tuple[float, float] = (0.6, 1.0)
    head_gain: tuple[float, float] = (0.5, 0.85)
    hips_follow: tuple[float, float] = (0.15, 0.35)         # pelvis share of the chest yaw
    weight_shift_cm: tuple[float, float] = (2.0, 5.0)       # toward the block side
    sway_cm: tuple[float, float] = (0.4, 1.2)
    breath_hz: tuple[float, float] = (0.22, 0.35)
    breath_deg: tuple[float, float] = (0.5, 1.2)
    head_noise_deg: float = 1.5
    wrist_roll_sd_deg: float = 6.0
    tip_min_cm: float = 6.0                                 # the tip stays this far above the floor
    # --- attack clips (per actor; per clip jitter)
    attack_lead_s: tuple[float, float] = (0.1, 0.25)
    attack_windup_s: tuple[float, float] = (0.25, 0.42)
    attack_cut_s: tuple[float, float] = (0.18, 0.30)
    attack_hold_s: tuple[float, float] = (0.04, 0.12)
    attack_recovery_s: tuple[float, float] = (0.45, 0.7)
    attack_tail_s: tuple[float, float] = (0.12, 0.25)
    attack_radius_cm: tuple[float, float] = (26.0, 38.0)    # half the cut (scaled)
    attack_centre: tuple[tuple[float, float], ...] = ((-6.0, 2.0), (0.72, 0.80), (36.0, 48.0))
    attack_pullback_cm: tuple[float, float] = (0.0, 8.0)
    attack_bulge_cm: tuple[float, float] = (10.0, 22.0)
    attack_back_deg: tuple[float, float] = (100.0, 135.0)   # cocked blade, from forward toward -u
    attack_follow_deg: tuple[float, float] = (30.0, 60.0)   # final blade, from forward toward +u
    attack_direction_jitter_deg: float = 8.0
    attack_lean_cm: tuple[float, float] = (4.0, 9.0)        # hips forward into the cut
    version: str = "1"

    def __post_init__(self) -> None:
        bad = []
        for k, v in asdict(self).items():
            if k == "player":
                continue
            if isinstance(v, (tuple, list)) and len(v) == 2 and all(isinstance(a, (int, float)) for a in v):
                if not v[0] <= v[1]:
                    bad.append(k)
            if isinstance(v, (tuple, list)) and v and isinstance(v[0], (tuple, list)):
                if any(not a[0] <= a[1] for a in v):
                    bad.append(k)
        if not self.fps > 0:
            bad.append("fps")
        if len(self.guard_style_weights) != len(GUARD_STYLES) or min(self.guard_style_weights) < 0 \
                or sum(self.guard_style_weights) <= 0:
            bad.append("guard_style_weights")
        for k in ("guard_middle", "guard_high", "guard_low"):
            if len(getattr(self, k)) != 5:
                bad.append(k)
        if len(self.attack_centre) != 3:
            bad.append("attack_centre")
        if self.reaction_delay_s[0] < 0 or self.predict_s[0] < 0 or self.omega[0] <= 0:
            bad.append("reaction_delay_s/predict_s/omega")
        if self.distance_cm[0] <= 0 or self.player_return_s <= 0 or self.release_s[0] <= 0:
            bad.append("distance_cm/player_return_s/release_s")
        if not 0.0 <= self.player_steps_keep <= 1.0:
            bad.append("player_steps_keep")
        if bad:
            raise ValueError(f"SwordGeneratorConfig: invalid field(s) {sorted(set(bad))}")


def config_json(cfg: SwordGeneratorConfig | None = None) -> str:
    """Canonical JSON of a config (sorted keys, no spaces; the player's config nested)."""
    return canonical_json(SwordGeneratorConfig() if cfg is None else cfg)


def config_hash(cfg: SwordGeneratorConfig | None = None) -> str:
    """Stable sha256 (hex) of :func:`config_json` (default config if ``None``)."""
    return hashlib.sha256(config_json(cfg).encode("utf-8")).hexdigest()


# ------------------------------------------------------------------------------ the actor

@dataclass(frozen=True)
class Fighter:
    """One character actor (cm, s, degrees). Right-handed, two-handed grip (left hand below
    the right on the handle). Positions are in the character frame (x left, y up, z forward).
    """

    height_cm: float
    sword_cm: float
    # stance
    stance_width_cm: float
    front_foot_cm: float
    back_foot_cm: float
    front_toe_out_deg: float
    back_toe_out_deg: float
    crouch_cm: float
    hips_yaw_deg: float
    chest_yaw_deg: float
    chest_pitch_deg: float
    # guard
    guard_style: str
    guard_hilt: tuple[float, float, float]
    guard_elevation_deg: float
    guard_yaw_deg: float
    guard_sway_cm: float
    guard_sway_deg: float
    guard_track_gain: float
    # perception and reaction
    reaction_delay_s: float
    predict_s: float
    threat_far_cm: float
    threat_speed_cm_s: tuple[float, float]
    anticipation: float
    anticipation_cm: tuple[float, float]
    release_s: float
    # block geometry
    contact_fraction: float
    player_contact_fraction: float
    block_depth_cm: float
    # sword dynamics
    omega: float
    return_omega: float
    max_speed_cm_s: float
    max_turn_deg_s: float
    # body follows
    yaw_gain: float
    lean_gain: float
    head_gain: float
    hips_follow: float
    weight_shift_cm: float
    sway_cm: float
    breath_hz: float
    breath_deg: float
    wrist_roll_deg: tuple[float, float]          # right, left
    # attacks
    attack_radius_cm: float
    attack_centre: tuple[float, float, float]
    attack_pullback_cm: float
    attack_bulge_cm: float
    attack_back_deg: float
    attack_follow_deg: float
    attack_lean_cm: float

    def to_dict(self) -> dict:
        return json.loads(canonical_json(self))

    @classmethod
    def from_dict(cls, d: dict) -> Fighter:
        kw = {}
        for f in dataclasses.fields(cls):
            v = d[f.name]
            kw[f.name] = tuple(v) if isinstance(v, list) else v
        return cls(**kw)

    @property
    def scale(self) -> float:
        return self.height_cm / 175.0


def _u(rng: np.random.Generator, r) -> float:
    return float(rng.uniform(r[0], r[1]))


def sample_fighter(rng: np.random.Generator, cfg: SwordGeneratorConfig = SwordGeneratorConfig()) -> Fighter:
    """Draw one character actor from ``cfg``."""
    h = _u(rng, cfg.height_cm)
    s = h / 175.0
    w = np.asarray(cfg.guard_style_weights, dtype=np.float64)
    style = GUARD_STYLES[int(rng.choice(len(GUARD_STYLES), p=w / w.sum()))]
    g = {"middle": cfg.guard_middle, "high": cfg.guard_high, "low": cfg.guard_low}[style]
    omega = _u(rng, cfg.omega)
    ac = cfg.attack_centre
    return Fighter(
        height_cm=h, sword_cm=_u(rng, cfg.sword_cm),
        stance_width_cm=s * _u(rng, cfg.stance_width_cm), front_foot_cm=s * _u(rng, cfg.front_foot_cm),
        back_foot_cm=s * _u(rng, cfg.back_foot_cm), front_toe_out_deg=_u(rng, cfg.front_toe_out_deg),
        back_toe_out_deg=_u(rng, cfg.back_toe_out_deg), crouch_cm=_u(rng, cfg.crouch_cm),
        hips_yaw_deg=_u(rng, cfg.hips_yaw_deg), chest_yaw_deg=_u(rng, cfg.chest_yaw_deg),
        chest_pitch_deg=_u(rng, cfg.chest_pitch_deg),
        guard_style=style, guard_hilt=(s * _u(rng, g[0]), h * _u(rng, g[1]), s * _u(rng, g[2])),
        guard_elevation_deg=_u(rng, g[3]), guard_yaw_deg=_u(rng, g[4]),
        guard_sway_cm=_u(rng, cfg.guard_sway_cm), guard_sway_deg=_u(rng, cfg.guard_sway_deg),
        guard_track_gain=_u(rng, cfg.guard_track_gain),
        reaction_delay_s=_u(rng, cfg.reaction_delay_s), predict_s=_u(rng, cfg.predict_s),
        threat_far_cm=_u(rng, cfg.threat_far_cm), threat_speed_cm_s=tuple(cfg.threat_speed_cm_s),
        anticipation=_u(rng, cfg.anticipation), anticipation_cm=tuple(cfg.anticipation_cm),
        release_s=_u(rng, cfg.release_s),
        contact_fraction=_u(rng, cfg.contact_fraction),
        player_contact_fraction=_u(rng, cfg.player_contact_fraction),
        block_depth_cm=s * _u(rng, cfg.block_depth_cm),
        omega=omega, return_omega=omega * _u(rng, cfg.return_omega_ratio),
        max_speed_cm_s=_u(rng, cfg.max_speed_cm_s), max_turn_deg_s=_u(rng, cfg.max_turn_deg_s),
        yaw_gain=_u(rng, cfg.yaw_gain), lean_gain=_u(rng, cfg.lean_gain), head_gain=_u(rng, cfg.head_gain),
        hips_follow=_u(rng, cfg.hips_follow), weight_shift_cm=_u(rng, cfg.weight_shift_cm),
        sway_cm=_u(rng, cfg.sway_cm), breath_hz=_u(rng, cfg.breath_hz), breath_deg=_u(rng, cfg.breath_deg),
        wrist_roll_deg=tuple(float(v) for v in rng.normal(0.0, cfg.wrist_roll_sd_deg, 2)),
        attack_radius_cm=s * _u(rng, cfg.attack_radius_cm),
        attack_centre=(s * _u(rng, ac[0]), h * _u(rng, ac[1]), s * _u(rng, ac[2])),
        attack_pullback_cm=_u(rng, cfg.attack_pullback_cm), attack_bulge_cm=_u(rng, cfg.attack_bulge_cm),
        attack_back_deg=_u(rng, cfg.attack_back_deg), attack_follow_deg=_u(rng, cfg.attack_follow_deg),
        attack_lean_cm=_u(rng, cfg.attack_lean_cm),
    )


# ------------------------------------------------------------------------------ helpers

def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), _EPS)


def _perp(v, axis) -> np.ndarray:
    """``v`` without its component along unit ``axis``."""
    return v - np.sum(v * axis, axis=-1, keepdims=True) * axis


def _smoothstep(x) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def _minjerk(x) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * x * (10.0 - 15.0 * x + 6.0 * x * x)


def _lowpass(rng: np.random.Generator, T: int, dim: int, sigma_frames: float, sd: float) -> np.ndarray:
    """Gaussian-filtered white noise of standard deviation ``sd`` (T, dim)."""
    w = rng.standard_normal((T, dim))
    if sd <= 0:
        return np.zeros((T, dim))
    s = max(float(sigma_frames), 1e-3)
    return gaussian_filter1d(w, s, axis=0, mode="reflect") * (sd * math.sqrt(2.0 * math.sqrt(math.pi) * s))


def _ema(x: np.ndarray, alpha: float) -> np.ndarray:
    """Causal exponential moving average along axis 0 (starts at ``x[0]``): the gesture body
    filter's :func:`gfnn.gesture.body.ema`, in float64."""
    return ema(np.asarray(x, dtype=np.float64), alpha)


def _fill(x: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Invalid rows replaced by the last valid one (the first valid one before any)."""
    if valid.all():
        return x.copy()
    if not valid.any():
        return np.zeros_like(x)
    idx = np.where(valid, np.arange(len(valid)), 0)
    np.maximum.accumulate(idx, out=idx)
    first = int(np.argmax(valid))
    idx = np.where(np.arange(len(valid)) < first, first, idx)
    return x[idx]


def _interp(x: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Rows of ``x`` (T, ...) at fractional indices ``f`` (linear, clamped)."""
    T = len(x)
    f = np.clip(f, 0.0, T - 1.0)
    i0 = np.floor(f).astype(np.int64)
    i1 = np.minimum(i0 + 1, T - 1)
    a = (f - i0).reshape((-1,) + (1,) * (x.ndim - 1))
    return (1.0 - a) * x[i0] + a * x[i1]


def _vslerp(a: np.ndarray, b: np.ndarray, t) -> np.ndarray:
    """Spherical interpolation of unit vectors (a half turn goes about a perpendicular)."""
    t = np.asarray(t, dtype=np.float64)
    a, b = _unit(a), _unit(b)
    lead = np.broadcast_shapes(a.shape[:-1], b.shape[:-1], t.shape)
    a, b = np.broadcast_to(a, lead + (3,)), np.broadcast_to(b, lead + (3,))
    t = np.broadcast_to(t, lead)
    c = np.clip(np.sum(a * b, -1), -1.0, 1.0)
    ax = np.cross(a, b)
    n = np.linalg.norm(ax, axis=-1)
    fb = np.cross(a, np.where(np.abs(a[..., 1:2]) < 0.9, _Y, _X))
    ax = np.where((n < 1e-6)[..., None], fb, ax)
    ang = np.arctan2(n, c)
    return _unit(rotate_about(a, _unit(ax), t * ang))


def _q_axis(axis: np.ndarray, angle) -> np.ndarray:
    angle = np.asarray(angle, dtype=np.float64)
    return Q.q_from_axis_angle(np.broadcast_to(axis, angle.shape + (3,)), angle)


def _sign_continuous(q: np.ndarray) -> np.ndarray:
    d = np.sum(q[1:] * q[:-1], axis=-1)
    s = np.concatenate([np.ones((1,) + d.shape[1:]), np.where(d < 0, -1.0, 1.0)])
    return q * np.cumprod(s, axis=0)[..., None]


def _rotvec_q(rv_deg) -> np.ndarray:
    rv = np.deg2rad(np.asarray(rv_deg, dtype=np.float64))
    ang = np.linalg.norm(rv, axis=-1)
    return Q.q_from_axis_angle(np.where(ang[..., None] > 1e-12, rv, _Y), ang)


def _direction3(label: int, jitter_deg: float = 0.0) -> np.ndarray:
    """Blade travel of ``label`` (own frame: x right, y up) in the character frame (x left)."""
    a = math.radians(ANGLES_DEG[STRIKES[int(label)]] + jitter_deg)
    return np.array([-math.cos(a), math.sin(a), 0.0])


# ------------------------------------------------------------------------------ the player

@dataclass
class PlayerSwordTrack:
    """A simulated VR player's sword (and head) in the character frame, resampled.

    ``hilt``/``tip``/``head`` ``(T, 3)`` cm, NaN where the top hand (head) was untracked;
    ``valid`` ``(T,)`` the sword's samples that are finite; ``fps`` the output rate.
    """

    hilt: np.ndarray
    tip: np.ndarray
    head: np.ndarray
    valid: np.ndarray
    fps: float


def player_sword_track(recording, truth, distance_cm: float, sword_cm: float, fps_out: float = FPS, *,
                       drift_cm: np.ndarray | None = None, steps_keep: float = 1.0, return_s: float = 2.0,
                       offset_max_cm: float = 35.0, frames: int | None = None) -> PlayerSwordTrack:
    """The player of ``recording`` (:func:`gfnn.gesture.procedural.generate_take_with_truth`,
    with its ``truth``) as a sword in the character frame at ``fps_out``.

    Devices are expressed in the player's true body frame (``TakeTruth.to_body``: x left,
    y up, z forward) and that frame is put at ``distance_cm`` in front of the character,
    facing it: ``p_char = (-x_b, y_b, D + drift - z_b)``. The sword runs ``sword_cm`` from the
    top hand (the hilt) along the hand's blade axis (grip offset undone). The player's own
    translation (steps, lunges) is kept (times ``steps_keep``), high-passed with time constant
    ``return_s`` and limited to ``offset_max_cm``. ``drift_cm`` ``(T_rec,)``: a slow
    variation of the distance (default none). ``frames``: output length (default: the
    recording's duration at ``fps_out``). The raw track: nothing stops the blade.
    """
    rec = recording
    pm = rec.meta["player"]
    fps_p = float(rec.fps)
    T_p = rec.positions.shape[0]
    lefty = bool(pm["left_handed"])
    top = 1 if lefty else 2                                        # DEVICES = head, left, right
    grip_off = pm["grip_offset_left_deg"] if lefty else pm["grip_offset_right_deg"]
    pos_b = truth.to_body(rec.positions[:, top])                   # (Tp, 3)
    head_b = truth.to_body(rec.positions[:, 0])
    q_yaw_inv = _q_axis(_Y, -truth.body_yaw)
    q_hand = Q.qmul(q_yaw_inv, rec.rotations[:, top])
    q_sword = Q.qmul(q_hand, Q.qinv(_rotvec_q(grip_off)))          # undo the grip offset
    axis_b = Q.qrot(q_sword, np.broadcast_to(_Z, pos_b.shape))
    # the player's own translation, high-passed, in its body frame
    alpha = 1.0 - math.exp(-1.0 / (fps_p * return_s))
    o = truth.body_origin
    off = Q.qrot(q_yaw_inv, o - _ema(o, alpha)) * steps_keep
    off[:, 1] = 0.0
    n = np.linalg.norm(off, axis=-1, keepdims=True)
    off = off * np.minimum(1.0, offset_max_cm / np.maximum(n, _EPS))
    pos_b = pos_b + off
    head_b = head_b + off
    D = float(distance_cm)
    drift = np.zeros(T_p) if drift_cm is None else np.asarray(drift_cm, dtype=np.float64).reshape(T_p)
    hilt_c = np.stack([-pos_b[:, 0], pos_b[:, 1], D + drift - pos_b[:, 2]], axis=-1)
    head_c = np.stack([-head_b[:, 0], head_b[:, 1], D + drift - head_b[:, 2]], axis=-1)
    axis_c = np.stack([-axis_b[:, 0], axis_b[:, 1], -axis_b[:, 2]], axis=-1)
    # resample to the output rate
    fps = float(fps_out)
    T = max(2, int(round((T_p / fps_p) * fps))) if frames is None else int(frames)
    f = np.arange(T) * (fps_p / fps)
    hilt = _interp(hilt_c, f)
    axis = _unit(_interp(axis_c, f))
    tip = hilt + float(sword_cm) * axis
    head = _interp(head_c, f)
    valid = np.isfinite(hilt).all(-1) & np.isfinite(tip).all(-1)
    hilt[~valid] = np.nan
    tip[~valid] = np.nan
    return PlayerSwordTrack(hilt, tip, head, valid, fps)


@dataclass
class _PlayerTrack:
    hilt: np.ndarray          # (T, 3) character frame, NaN where untracked
    tip: np.ndarray
    valid: np.ndarray         # (T,)
    strikes: list             # (label, windup, cut, end) at fps
    recover: list             # recovery end of each strike
    distractors: list         # dicts (kind, start, stop) at fps
    meta: dict


def _player_track(rng: np.random.Generator, seconds: float, cfg: SwordGeneratorConfig, player=None,
                  distance_cm: float | None = None, idle: bool = False) -> _PlayerTrack:
    """The simulated VR player's sword in the character frame at ``cfg.fps``.

    Devices are expressed in the player's true body frame (``TakeTruth.to_body``: x left,
    y up, z forward) and that frame is put at ``D`` in front of the character, facing it:
    ``p_char = (-x_b, y_b, D - z_b)``. The player's own translation (steps, lunges) is kept,
    high-passed (it drifts back to ``D`` with time constant ``player_return_s``).
    """
    pcfg = cfg.player
    if idle:  # a player standing in guard while the character attacks
        pcfg = dataclasses.replace(pcfg, distractor_prob=0.0, step_rate_hz=0.0, turn_rate_hz=0.0,
                                   lunge_prob=0.0, glance_rate_hz=0.0)
    rec, truth = generate_take_with_truth(rng, seconds, pcfg, player=player, idle_only=idle, name="player")
    D = float(_u(rng, cfg.distance_cm) if distance_cm is None else distance_cm)
    L = _u(rng, cfg.player_sword_cm)
    drift = _lowpass(rng, rec.positions.shape[0], 1, 1.5 * float(pcfg.fps), cfg.distance_drift_cm)[:, 0]
    trk = player_sword_track(rec, truth, D, L, cfg.fps, drift_cm=drift, steps_keep=cfg.player_steps_keep,
                             return_s=cfg.player_return_s, offset_max_cm=cfg.player_offset_max_cm,
                             frames=max(2, int(round(seconds * float(cfg.fps)))))
    pm = rec.meta["player"]
    fps_p = float(pcfg.fps)
    fps = float(cfg.fps)
    T = len(trk.hilt)
    hilt, tip, valid = trk.hilt, trk.tip, trk.valid
    r = fps / fps_p

    def fr(x: int) -> int:
        return int(round(x * r))

    strikes, recover = [], []
    for s in rec.meta["strikes"]:
        w, c, e = fr(s["motion_start"]), fr(s["cut_start"]), fr(s["cut_end"])
        if e < T - 1 and w <= c <= e:
            strikes.append((STRIKES.index(s["label"]), w, c, e))
            recover.append(min(fr(s["recovery_end"]), T - 1))
    distractors = [{"kind": d["kind"], "start": fr(d["start"]), "stop": min(fr(d["stop"]), T - 1)}
                   for d in rec.meta["distractors"] if fr(d["start"]) < T - 1]
    meta = {"player": pm, "distance_cm": D, "player_sword_cm": L, "player_fps": fps_p,
            "player_config_hash": rec.meta["config_hash"]}
    return _PlayerTrack(hilt, tip, valid, strikes, recover, distractors, meta)


# ------------------------------------------------------------------------------ body

@dataclass
class _Rig:
    """Skeleton constants of one fighter."""

    f: Fighter
    sk: object
    off: np.ndarray
    idx: dict
    l_up: float
    l_fa: float
    l_thigh: float
    l_shin: float
    palm_r: np.ndarray
    palm_l: np.ndarray
    half: float
    tilt: float               # grip tilt (rad), skeleton.GRIP_TILT_DEG
    ankles: np.ndarray        # (2, 3) left, right
    foot_q: np.ndarray        # (2, 4)
    hips_base: np.ndarray     # (3,)

    @classmethod
    def build(cls, f: Fighter) -> _Rig:
        sk = humanoid_skeleton(f.height_cm, f.sword_cm)
        off = sk.offsets
        idx = {n: i for i, n in enumerate(sk.names)}
        pr, pl, half, tilt = grip_geometry(sk)
        h = f.height_cm
        ankle_y = h * HIPS_HEIGHT_RATIO + off[idx["LeftUpLeg"], 1] + off[idx["LeftLeg"], 1] + off[idx["LeftFoot"], 1]
        w = 0.5 * f.stance_width_cm
        ankles = np.array([[w, ankle_y, f.front_foot_cm], [-w, ankle_y, -f.back_foot_cm]])
        foot_q = np.stack([_q_axis(_Y, math.radians(f.front_toe_out_deg)),
                           _q_axis(_Y, -math.radians(f.back_toe_out_deg))])
        hips_base = np.array([0.5 * (ankles[0, 0] + ankles[1, 0]),
                              h * HIPS_HEIGHT_RATIO - f.crouch_cm,
                              0.5 * (ankles[0, 2] + ankles[1, 2])])
        nrm = lambda n: float(np.linalg.norm(off[idx[n]]))  # noqa: E731
        return cls(f, sk, off, idx, nrm("LeftForeArm"), nrm("LeftHand"), nrm("LeftLeg"), nrm("LeftFoot"),
                   pr, pl, half, tilt, ankles, foot_q, hips_base)


def _roll_filter(raw: np.ndarray, blade: np.ndarray, full: float = 0.6, max_deg: float = 15.0) -> np.ndarray:
    """Direction across the blade per frame, ``v_t = perp_b(w_t raw_t + (1 - w_t) v_{t-1})``:
    ``raw`` is the wanted direction across the blade and its length how well it is defined
    (``w_t`` grows with it and is 1 from ``full`` on), and the turn about the blade is limited
    to ``max_deg`` per frame (a wrist turns, it does not snap). Plain floats."""
    T = len(raw)
    out = np.empty((T, 3))
    rl, bl = raw.tolist(), blade.tolist()
    n0 = math.sqrt(sum(a * a for a in rl[0])) or 1.0
    px, py, pz = (a / n0 for a in rl[0])
    cmax = math.cos(math.radians(max_deg))
    smax = math.sin(math.radians(max_deg))
    for t in range(T):
        rx, ry, rz = rl[t]
        bx, by, bz = bl[t]
        d = px * bx + py * by + pz * bz                          # previous, carried across the blade
        qx, qy, qz = px - d * bx, py - d * by, pz - d * bz
        m = math.sqrt(qx * qx + qy * qy + qz * qz)
        if m < 1e-9:  # pragma: no cover - the blade turned onto the previous direction
            qx, qy, qz, m = rx, ry, rz, max(math.sqrt(rx * rx + ry * ry + rz * rz), 1e-12)
        qx, qy, qz = qx / m, qy / m, qz / m
        n = math.sqrt(rx * rx + ry * ry + rz * rz)
        x = min(n / full, 1.0)
        w = x * x * (3.0 - 2.0 * x)
        k = w / max(n, 1e-12)
        vx, vy, vz = k * rx + (1 - w) * qx, k * ry + (1 - w) * qy, k * rz + (1 - w) * qz
        d = vx * bx + vy * by + vz * bz
        vx, vy, vz = vx - d * bx, vy - d * by, vz - d * bz
        m = math.sqrt(vx * vx + vy * vy + vz * vz)
        if m < 1e-9:
            vx, vy, vz, m = qx, qy, qz, 1.0
        vx, vy, vz = vx / m, vy / m, vz / m
        if vx * qx + vy * qy + vz * qz < cmax:                 # turn from q toward v by max_deg
            sx, sy, sz = by * qz - bz * qy, bz * qx - bx * qz, bx * qy - by * qx     # b x q
            sgn = 1.0 if sx * vx + sy * vy + sz * vz >= 0.0 else -1.0
            vx, vy, vz = cmax * qx + sgn * smax * sx, cmax * qy + sgn * smax * sy, cmax * qz + sgn * smax * sz
        px, py, pz = vx, vy, vz
        out[t] = (px, py, pz)
    return out


def _solve_body(rig: _Rig, hilt: np.ndarray, blade: np.ndarray, look: np.ndarray,
                hips_extra: np.ndarray | None = None, noise: dict | None = None,
                tip_min_cm: float = 6.0) -> tuple[np.ndarray, np.ndarray]:
    """Global joint positions (T, J, 3) and rotations (T, J, 4) for a sword pose per frame.

    ``hilt`` (T, 3) and unit ``blade`` (T, 3) are the wanted sword (handle centre and blade
    direction); the hilt is moved toward the shoulders where an arm could not reach it, and
    the blade turned up where its tip would go below ``tip_min_cm``. ``look`` (T, 3): what the
    head looks at. ``hips_extra`` (T, 3): extra hips translation. ``noise``: dict of arrays
    ``sway`` (T, 3) cm, ``hips_rot`` (T, 3) deg (yaw, pitch, roll), ``breath`` (T,) deg,
    ``head`` (T, 2) deg (yaw, pitch); missing ones are zero.
    """
    f, off, ix = rig.f, rig.off, rig.idx
    T = len(hilt)
    J = len(rig.sk)
    par = rig.sk.parents
    noise = noise or {}
    h = f.height_cm
    hilt = np.array(hilt, dtype=np.float64)
    blade = _unit(np.array(blade, dtype=np.float64))
    g = np.asarray(f.guard_hilt)
    dh = hilt - g                                                  # hands away from the guard

    # ---------------------------------------------------------------- hips (root)
    R = np.empty((T, J, 4))
    P = np.zeros((T, J, 3))
    chest_yaw = math.radians(f.chest_yaw_deg) + f.yaw_gain * np.arctan2(dh[:, 0], 40.0 * f.scale)
    chest_yaw = np.clip(chest_yaw, -1.0, 1.0)
    hr = noise.get("hips_rot", np.zeros((T, 3)))
    hips_yaw = math.radians(f.hips_yaw_deg) + f.hips_follow * (chest_yaw - math.radians(f.chest_yaw_deg)) \
        + np.radians(hr[:, 0])
    side = np.clip(dh[:, 0] / (40.0 * f.scale), -1.0, 1.0)
    hips = np.broadcast_to(rig.hips_base, (T, 3)).copy()
    hips[:, 0] += f.weight_shift_cm * side
    hips[:, 2] += 0.08 * np.clip(dh[:, 2], -20.0, 30.0)
    hips[:, 1] -= 0.04 * np.clip(np.abs(dh[:, 0]) + np.maximum(-dh[:, 1], 0.0), 0.0, 60.0)
    if "sway" in noise:
        hips += noise["sway"]
    if hips_extra is not None:
        hips += hips_extra
    q_hips = Q.qmul(_q_axis(_Y, hips_yaw), Q.qmul(_q_axis(_X, np.radians(2.0 + hr[:, 1])),
                                                   _q_axis(_Z, np.radians(hr[:, 2]))))
    # legs must reach the planted ankles: lower the hips where they would not
    lmax = 0.995 * (rig.l_thigh + rig.l_shin)
    for _ in range(4):
        worst = np.zeros(T)
        for side_i, leg in enumerate(("LeftUpLeg", "RightUpLeg")):
            hip_j = hips + Q.qrot(q_hips, np.broadcast_to(off[ix[leg]], (T, 3)))
            d = rig.ankles[side_i] - hip_j
            dist = np.linalg.norm(d, axis=-1)
            horiz2 = d[:, 0] ** 2 + d[:, 2] ** 2
            need = np.sqrt(np.maximum(lmax ** 2 - horiz2, 1.0))   # vertical drop that just reaches
            worst = np.maximum(worst, np.where(dist > lmax, -d[:, 1] - need, 0.0))
        if not (worst > 1e-6).any():
            break
        hips[:, 1] -= worst + 1e-4
    R[:, 0] = q_hips
    P[:, 0] = hips

    def place(j: int) -> None:
        P[:, j] = P[:, par[j]] + Q.qrot(R[:, par[j]], np.broadcast_to(off[j], (T, 3)))

    # ---------------------------------------------------------------- spine
    breath = np.radians(noise.get("breath", np.zeros(T)))
    pitch = (math.radians(f.chest_pitch_deg) + breath
             + f.lean_gain * np.radians(-10.0 * np.clip(dh[:, 1] / (45.0 * f.scale), -1.2, 1.2)
                                         + 6.0 * np.clip(dh[:, 2] / (30.0 * f.scale), -1.0, 1.0)))
    roll = f.lean_gain * np.radians(-7.0) * side
    q_chest = Q.qmul(_q_axis(_Y, chest_yaw), Q.qmul(_q_axis(_X, pitch), _q_axis(_Z, roll)))
    for j, frac in (("Spine", 0.35), ("Spine1", 0.7), ("Spine2", 1.0)):
        R[:, ix[j]] = Q.qslerp(q_hips, q_chest, frac)
        place(ix[j])
    place(ix["Neck"])
    # ---------------------------------------------------------------- head looks at ``look``
    v = Q.qrot(Q.qinv(q_chest), look - P[:, ix["Neck"]])
    hn = np.radians(noise.get("head", np.zeros((T, 2))))
    yaw_h = np.clip(f.head_gain * np.arctan2(v[:, 0], np.maximum(v[:, 2], 1.0)), -1.1, 1.1) + hn[:, 0]
    pit_h = np.clip(f.head_gain * np.arctan2(-v[:, 1], np.hypot(v[:, 0], v[:, 2])), -0.5, 0.7) + hn[:, 1]
    R[:, ix["Neck"]] = Q.qmul(q_chest, Q.qmul(_q_axis(_Y, 0.4 * yaw_h), _q_axis(_X, 0.4 * pit_h)))
    R[:, ix["Head"]] = Q.qmul(q_chest, Q.qmul(_q_axis(_Y, yaw_h), _q_axis(_X, pit_h)))
    R[:, ix["HeadEnd"]] = R[:, ix["Head"]]
    place(ix["Head"])
    place(ix["HeadEnd"])

    # ---------------------------------------------------------------- clavicles
    arm_len = rig.l_up + rig.l_fa
    for s_i, (sh, arm) in enumerate((("LeftShoulder", "LeftArm"), ("RightShoulder", "RightArm"))):
        sgn = 1.0 if s_i == 0 else -1.0
        R[:, ix[sh]] = q_chest
        place(ix[sh])
        a0 = P[:, ix[sh]] + Q.qrot(q_chest, np.broadcast_to(off[ix[arm]], (T, 3)))
        grip = hilt - sgn * rig.half * blade
        elev = math.radians(14.0) * np.clip((grip[:, 1] - a0[:, 1]) / (45.0 * f.scale), -0.2, 1.0)
        reach = np.linalg.norm(grip - a0, axis=-1) / arm_len
        prot = math.radians(14.0) * _smoothstep((reach - 0.7) / 0.3)
        R[:, ix[sh]] = Q.qmul(q_chest, Q.qmul(_q_axis(_Z, sgn * elev), _q_axis(_Y, -sgn * prot)))
        place(ix[sh])
        place(ix[arm])
    sh_l, sh_r = P[:, ix["LeftArm"]], P[:, ix["RightArm"]]

    # ---------------------------------------------------------------- the sword within reach
    def above_floor(blade):
        # blade turned up where the tip would go through the floor
        tip_y = hilt[:, 1] + f.sword_cm * blade[:, 1]
        low = tip_y < tip_min_cm
        if low.any():
            want = np.clip((tip_min_cm - hilt[:, 1]) / f.sword_cm, -1.0, 0.99)
            hor = _unit(blade * np.array([1.0, 0.0, 1.0]) + 1e-6 * _Z)
            fixed = hor * np.sqrt(1.0 - want ** 2)[:, None] + want[:, None] * _Y
            blade = np.where(low[:, None], fixed, blade)
        return blade

    pole_l = Q.qrot(q_chest, np.broadcast_to(_unit([0.45, -1.0, -0.25]), (T, 3)))
    pole_r = Q.qrot(q_chest, np.broadcast_to(_unit([-0.45, -1.0, -0.25]), (T, 3)))
    pole2_l = Q.qrot(q_chest, np.broadcast_to(_unit([1.0, 0.0, -0.6]), (T, 3)))
    pole2_r = Q.qrot(q_chest, np.broadcast_to(_unit([-1.0, 0.0, -0.6]), (T, 3)))
    roll_r, roll_l = (math.radians(a) for a in f.wrist_roll_deg)

    # a weak reference for the fists' roll: the guard's finger directions carried along the
    # shortest turn of the blade from its guard direction (decides only where the forearm
    # runs along the blade, see ``across``)
    b_g = _guard_dir(f)
    swing = Q.q_between(np.broadcast_to(b_g, (T, 3)), blade)
    f_g_r = _unit(_perp(_unit([0.55, -0.25, 0.8]), b_g))
    f_g_l = _unit(_perp(_unit([-0.55, -0.25, 0.8]), b_g))
    tr_r = Q.qrot(swing, np.broadcast_to(f_g_r, (T, 3)))
    tr_l = Q.qrot(swing, np.broadcast_to(f_g_l, (T, 3)))

    def across(grip, elb, tr, roll):
        # the fist closes around the handle: its bone points across the blade (leaning toward
        # it by the grip tilt), toward the forearm's direction; where the blade runs along the
        # forearm that is ill defined and the previous frame's roll is kept (rate-limited)
        fa = _perp(_unit(grip - elb), blade) + 0.1 * tr
        return rotate_about(_roll_filter(fa, blade), blade, np.full(T, roll))

    cg, sg_ = math.cos(rig.tilt), math.sin(rig.tilt)

    def hand_frames(elb_r, elb_l):
        grip_r = hilt + rig.half * blade
        grip_l = hilt - rig.half * blade
        ar = across(grip_r, elb_r, tr_r, roll_r)
        al = across(grip_l, elb_l, tr_l, roll_l)
        xr = -(cg * ar + sg_ * blade)                           # right hand: bone along -x
        xl = cg * al + sg_ * blade                              # left hand: bone along +x
        zr = cg * blade - sg_ * ar
        zl = cg * blade - sg_ * al
        Mr = np.stack([xr, np.cross(zr, xr), zr], axis=-1)
        Ml = np.stack([xl, np.cross(zl, xl), zl], axis=-1)
        Ms = np.stack([-ar, np.cross(blade, -ar), blade], axis=-1)   # the sword (z along the blade)
        wr = grip_r - np.einsum("tij,j->ti", Mr, rig.palm_r)
        wl = grip_l - np.einsum("tij,j->ti", Ml, rig.palm_l)
        return Mr, Ml, Ms, wr, wl

    def arm_ik(a, w, pole, pole2):
        # elbow bend plane: the elbow points along ``pole`` (down and out), ``pole2`` (out and
        # back) keeps it defined where the wrist is right below the shoulder
        u = _unit(w - a)
        p = _unit(_perp(pole, u)) + 0.35 * _unit(_perp(pole2, u))
        normal = _unit(np.cross(p, u))
        mid, _ = two_bone(a, w, normal, rig.l_up, rig.l_fa, 1.0)
        return mid, normal

    blade = above_floor(blade)

    # the hands' roll comes from estimated elbows (IK to the grip points) rather than from the
    # final ones (IK to the wrists), so there is no loop from the roll through the palm offset
    # into the elbows and back; the roll itself is carried from frame to frame (_roll_filter)
    grip_r0, grip_l0 = hilt + rig.half * blade, hilt - rig.half * blade
    elb_r, _ = arm_ik(sh_r, grip_r0, pole_r, pole2_r)
    elb_l, _ = arm_ik(sh_l, grip_l0, pole_l, pole2_l)
    Mr, Ml, Ms, wr, wl = hand_frames(elb_r, elb_l)
    # move the whole sword toward the shoulders where a wrist is out of reach
    lim = 0.995 * arm_len
    for _ in range(4):
        ex_r = np.linalg.norm(wr - sh_r, axis=-1) - lim
        ex_l = np.linalg.norm(wl - sh_l, axis=-1) - lim
        if not (np.maximum(ex_r, ex_l) > 1e-6).any():
            break
        shift = np.where((ex_r > ex_l)[:, None], _unit(sh_r - wr) * np.maximum(ex_r, 0)[:, None],
                         _unit(sh_l - wl) * np.maximum(ex_l, 0)[:, None]) * 1.02
        hilt = hilt + shift
        wr, wl = wr + shift, wl + shift
    elb_r, n_r = arm_ik(sh_r, wr, pole_r, pole2_r)
    elb_l, n_l = arm_ik(sh_l, wl, pole_l, pole2_l)
    yl, yr = np.array([0.0, -1.0, 0.0]), np.array([0.0, 1.0, 0.0])
    R[:, ix["RightArm"]] = Q.q_from_matrix(frame_rotation(elb_r - sh_r, n_r, -_X, yr))
    R[:, ix["LeftArm"]] = Q.q_from_matrix(frame_rotation(elb_l - sh_l, n_l, _X, yl))
    # forearms: the hand's rotation swung (shortest arc) from the hand's bone onto the forearm,
    # so the wrist only bends (no twist) and the forearm carries the pronation
    qhr, qhl = Q.q_from_matrix(Mr), Q.q_from_matrix(Ml)
    R[:, ix["RightForeArm"]] = Q.qmul(Q.q_between(-Mr[:, :, 0], wr - elb_r), qhr)
    R[:, ix["LeftForeArm"]] = Q.qmul(Q.q_between(Ml[:, :, 0], wl - elb_l), qhl)
    qs = Q.q_from_matrix(Ms)
    R[:, ix["RightHand"]] = qhr
    R[:, ix["LeftHand"]] = qhl
    R[:, ix[SWORD_HILT]] = qs
    R[:, ix[SWORD_TIP]] = qs

    # ---------------------------------------------------------------- legs
    for s_i, (up, leg, foot, toe) in enumerate((("LeftUpLeg", "LeftLeg", "LeftFoot", "LeftToeBase"),
                                                ("RightUpLeg", "RightLeg", "RightFoot", "RightToeBase"))):
        place(ix[up])
        a = P[:, ix[up]]
        ank = np.broadcast_to(rig.ankles[s_i], (T, 3))
        toe_dir = Q.qrot(rig.foot_q[s_i], _Z)
        out = (1.0 if s_i == 0 else -1.0) * 0.15 * _X
        u = _unit(ank - a)
        normal = _unit(np.cross(_unit(_perp(np.broadcast_to(toe_dir + out, (T, 3)), u)), u))
        knee, _ = two_bone(a, ank, normal, rig.l_thigh, rig.l_shin, 1.0)
        R[:, ix[up]] = Q.q_from_matrix(frame_rotation(knee - a, normal, -_Y, _X))
        R[:, ix[leg]] = Q.q_from_matrix(frame_rotation(ank - knee, normal, -_Y, _X))
        R[:, ix[foot]] = rig.foot_q[s_i]
        R[:, ix[toe]] = rig.foot_q[s_i]

    # ---------------------------------------------------------------- exact forward kinematics
    R = _sign_continuous(Q.qnormalize(R))
    for j in range(1, J):
        place(j)
    return P, R


def _body_noise(rng: np.random.Generator, f: Fighter, T: int, fps: float, envelope: np.ndarray | None = None) -> dict:
    t = np.arange(T) / fps
    br = f.breath_deg * np.sin(2.0 * math.pi * f.breath_hz * t + rng.uniform(0, 2 * math.pi))
    nz = {"sway": _lowpass(rng, T, 3, 1.0 * fps, f.sway_cm) * np.array([1.0, 0.3, 0.7]),
          "hips_rot": _lowpass(rng, T, 3, 0.8 * fps, 1.0) * np.array([2.0, 0.8, 0.8]),
          "breath": br,
          "head": _lowpass(rng, T, 2, 0.4 * fps, 1.5)}
    if envelope is not None:
        nz = {k: v * (envelope if v.ndim == 1 else envelope[:, None]) for k, v in nz.items()}
    return nz


def _guard_dir(f: Fighter) -> np.ndarray:
    el, yw = math.radians(f.guard_elevation_deg), math.radians(f.guard_yaw_deg)
    return np.array([math.cos(el) * math.sin(yw), math.sin(el), math.cos(el) * math.cos(yw)])


def _neutral_look(f: Fighter) -> np.ndarray:
    """Where the fighter looks when nothing happens: an opponent's chest ~1.5 m away."""
    return np.array([0.0, 0.8 * f.height_cm, 150.0])


def guard_pose(fighter: Fighter, cfg: SwordGeneratorConfig = SwordGeneratorConfig()
               ) -> tuple[np.ndarray, np.ndarray]:
    """The fighter's neutral guard: global positions (J, 3) and rotations (J, 4).

    Defence takes hover around it when the player's sword is far (with sway, breathing and a
    slight tracking of the player's sword); attack clips start and end exactly in it.
    """
    rig = _Rig.build(fighter)
    P, R = _solve_body(rig, np.asarray(fighter.guard_hilt, dtype=np.float64)[None], _guard_dir(fighter)[None],
                       _neutral_look(fighter)[None], tip_min_cm=cfg.tip_min_cm)
    return P[0], R[0]


# ------------------------------------------------------------------------------ the defence

def _protected_axis(f: Fighter) -> tuple[np.ndarray, np.ndarray, float]:
    """Axis (two points) and radius of the volume the character protects (head, torso, arms
    in guard), a capsule around its centre line."""
    h = f.height_cm
    return np.array([0.0, 0.52 * h, 0.02 * h]), np.array([0.0, 0.97 * h, 0.03 * h]), 0.12 * h


def _spring_step(x, v, goal, w, dt):
    """Exact step of a critically damped spring ``x'' = w^2 (goal - x) - 2 w x'``."""
    j0 = x - goal
    j1 = v + j0 * w
    e = math.exp(-w * dt)
    return e * (j0 + j1 * dt) + goal, e * (v - j1 * w * dt)


@dataclass(frozen=True)
class _ArmRef:
    """What the sword spring needs to know of the arms: shoulder joints (guard pose), bone
    lengths and elbow poles, to keep the blade out of the forearms' cones."""

    shoulders: tuple       # right, left (3,) each
    l_up: float
    l_fa: float            # forearm plus most of the palm: elbow to fist
    half: float
    poles: tuple           # right, left (3,) each; and the out-back helpers
    poles2: tuple
    cos_cone: float
    pivot: tuple           # (x, z) of the vertical axis the chest turns about
    guard_x: float         # the chest turns with the hands' offset from the guard (_solve_body)
    yaw_gain: float
    yaw_ref_cm: float

    @classmethod
    def build(cls, f: Fighter) -> _ArmRef:
        rig = _Rig.build(f)
        P, _ = guard_pose(f)
        ix = rig.idx
        return cls((tuple(P[ix["RightArm"]]), tuple(P[ix["LeftArm"]])), rig.l_up,
                   rig.l_fa + 0.7 * float(np.linalg.norm(rig.palm_r)), rig.half,
                   (tuple(_unit([-0.45, -1.0, -0.25])), tuple(_unit([0.45, -1.0, -0.25]))),
                   (tuple(_unit([-1.0, 0.0, -0.6])), tuple(_unit([1.0, 0.0, -0.6]))),
                   math.cos(math.radians(FOREARM_CONE_DEG)), (float(P[0, 0]), float(P[0, 2])),
                   float(f.guard_hilt[0]), f.yaw_gain, 40.0 * f.scale)


def _follow(tgt_h: np.ndarray, tgt_d: np.ndarray, W: np.ndarray, omega: float, return_omega: float,
            max_speed: float, max_turn_deg: float, dt: float, arms: _ArmRef | None = None, sub: int = 2):
    """The sword follows its targets: critically damped springs (exact steps, ``sub`` per
    frame) on the hilt position and on the blade direction (a spring on the rotation vector
    from the current direction to the target), rate ``return_omega .. omega`` with the threat
    ``W``, hilt speed limited to ``max_speed`` (cm/s) and blade turn rate to ``max_turn_deg``
    (deg/s). With ``arms``, the blade is kept out of the cones of :data:`FOREARM_CONE_DEG`
    around both forearms, forward and back (elbows by two-bone IK to the fists): a fist cannot
    hold the blade in line with its forearm, so a blade swinging across goes round it, as a
    wrist makes it do.
    Plain floats: this is the one per-frame loop of the generator."""
    T = len(tgt_h)
    out_h = np.empty((T, 3))
    out_d = np.empty((T, 3))
    x = [float(a) for a in tgt_h[0]]
    v = [0.0, 0.0, 0.0]
    d = [float(a) for a in tgt_d[0]]
    w = [0.0, 0.0, 0.0]
    vmax = float(max_speed)
    tmax = math.radians(max_turn_deg)
    h = dt / sub
    smax, amax = vmax * h, tmax * h
    th, td, Wl = tgt_h.tolist(), tgt_d.tolist(), W.tolist()
    exp, sqrt, cos, sin, atan2 = math.exp, math.sqrt, math.cos, math.sin, math.atan2

    def unit(p):
        n = sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2])
        return [p[0] / n, p[1] / n, p[2] / n] if n > 1e-12 else [0.0, 0.0, 0.0]

    def forearm(sh, pole, pole2, g):
        # unit direction elbow -> fist of a two-bone arm from ``sh`` to ``g``
        dv = [g[0] - sh[0], g[1] - sh[1], g[2] - sh[2]]
        dd = sqrt(dv[0] * dv[0] + dv[1] * dv[1] + dv[2] * dv[2])
        u = [dv[0] / dd, dv[1] / dd, dv[2] / dd]
        l1, l2 = arms.l_up, arms.l_fa
        dc = min(max(dd, abs(l1 - l2) + 1e-3), (l1 + l2) * 0.999)
        ca = min(max((l1 * l1 + dc * dc - l2 * l2) / (2.0 * l1 * dc), -1.0), 1.0)
        sa = sqrt(1.0 - ca * ca)
        pu, qu = pole[0] * u[0] + pole[1] * u[1] + pole[2] * u[2], pole2[0] * u[0] + pole2[1] * u[1] + pole2[2] * u[2]
        p1 = unit([pole[i] - pu * u[i] for i in range(3)])
        p2 = unit([pole2[i] - qu * u[i] for i in range(3)])
        pp = unit([p1[i] + 0.35 * p2[i] for i in range(3)])
        e = [sh[i] + l1 * (ca * u[i] + sa * pp[i]) for i in range(3)]
        return unit([g[i] - e[i] for i in range(3)])

    for t in range(T):
        om = return_omega + (omega - return_omega) * Wl[t]
        e = exp(-om * h)
        gx, gd = th[t], td[t]
        for _ in range(sub):
            # hilt
            xn, vn = [0.0] * 3, [0.0] * 3
            for i in range(3):
                j0 = x[i] - gx[i]
                j1 = v[i] + j0 * om
                xn[i] = e * (j0 + j1 * h) + gx[i]
                vn[i] = e * (v[i] - j1 * om * h)
            st = [xn[i] - x[i] for i in range(3)]
            ns = sqrt(st[0] * st[0] + st[1] * st[1] + st[2] * st[2])
            if ns > smax:
                k = smax / ns
                xn = [x[i] + st[i] * k for i in range(3)]
            nv = sqrt(vn[0] * vn[0] + vn[1] * vn[1] + vn[2] * vn[2])
            if nv > vmax:
                vn = [a * vmax / nv for a in vn]
            x, v = xn, vn
            # blade direction: rotation vector r from d to the goal
            ax = (d[1] * gd[2] - d[2] * gd[1], d[2] * gd[0] - d[0] * gd[2], d[0] * gd[1] - d[1] * gd[0])
            sn = sqrt(ax[0] * ax[0] + ax[1] * ax[1] + ax[2] * ax[2])
            cs = d[0] * gd[0] + d[1] * gd[1] + d[2] * gd[2]
            ang = atan2(sn, cs)
            r = [a * ang / sn for a in ax] if sn > 1e-9 else [0.0, 0.0, 0.0]
            rn, wn = [0.0] * 3, [0.0] * 3
            for i in range(3):
                j0 = -r[i]
                j1 = w[i] + j0 * om
                rn[i] = e * (j0 + j1 * h) + r[i]
                wn[i] = e * (w[i] - j1 * om * h)
            a_n = sqrt(rn[0] * rn[0] + rn[1] * rn[1] + rn[2] * rn[2])
            if a_n > amax:
                rn = [a * amax / a_n for a in rn]
                a_n = amax
            if a_n > 1e-12:
                k = [a / a_n for a in rn]
                ca, sa = cos(a_n), sin(a_n)

                def rot(p):
                    kp = k[0] * p[0] + k[1] * p[1] + k[2] * p[2]
                    cx = (k[1] * p[2] - k[2] * p[1], k[2] * p[0] - k[0] * p[2], k[0] * p[1] - k[1] * p[0])
                    return [p[i] * ca + cx[i] * sa + k[i] * kp * (1.0 - ca) for i in range(3)]

                d, wn = rot(d), rot(wn)
            d = unit(d)
            if arms is not None:  # out of the forearms' cones
                yaw = min(max(arms.yaw_gain * atan2(x[0] - arms.guard_x, arms.yaw_ref_cm), -1.0), 1.0)
                cy, sy = cos(yaw), sin(yaw)
                for side, sgn in ((0, 1.0), (1, -1.0)):
                    g = [x[i] + sgn * arms.half * d[i] for i in range(3)]
                    s0 = arms.shoulders[side]
                    rx, rz = s0[0] - arms.pivot[0], s0[2] - arms.pivot[1]
                    sh = (arms.pivot[0] + cy * rx + sy * rz, s0[1], arms.pivot[1] - sy * rx + cy * rz)
                    pl, p2 = arms.poles[side], arms.poles2[side]
                    pole = (cy * pl[0] + sy * pl[2], pl[1], -sy * pl[0] + cy * pl[2])
                    pole2 = (cy * p2[0] + sy * p2[2], p2[1], -sy * p2[0] + cy * p2[2])
                    fa = forearm(sh, pole, pole2, g)
                    c = d[0] * fa[0] + d[1] * fa[1] + d[2] * fa[2]
                    # nor pointing back along it (the same cone around the elbow's direction)
                    if abs(c) > arms.cos_cone:
                        o = unit([d[i] - c * fa[i] for i in range(3)])
                        if o[0] == 0.0 and o[1] == 0.0 and o[2] == 0.0:  # pragma: no cover
                            o = unit([-fa[1], fa[0], 0.0])
                        sc = sqrt(1.0 - arms.cos_cone ** 2)
                        cc = arms.cos_cone if c > 0 else -arms.cos_cone
                        d = [cc * fa[i] + sc * o[i] for i in range(3)]
            nw = sqrt(wn[0] * wn[0] + wn[1] * wn[1] + wn[2] * wn[2])
            if nw > tmax:
                wn = [a * tmax / nw for a in wn]
            wd = wn[0] * d[0] + wn[1] * d[1] + wn[2] * d[2]
            w = [wn[i] - d[i] * wd for i in range(3)]
        out_h[t] = x
        out_d[t] = d
    return out_h, out_d


def _defence_drive(rng: np.random.Generator, f: Fighter, cfg: SwordGeneratorConfig, trk: _PlayerTrack):
    """Sword (hilt, blade) per frame from the perceived player's sword; plus cues."""
    fps = float(cfg.fps)
    dt = 1.0 / fps
    T = len(trk.hilt)
    valid = trk.valid
    H = _fill(trk.hilt, valid)
    S = _fill(trk.tip, valid)
    if not valid.any():  # nothing to see: a far-away sword
        H = np.broadcast_to([0.0, 120.0, 400.0], (T, 3)).copy()
        S = H + [0.0, 0.0, 90.0]
    vH = np.gradient(H, axis=0) * fps
    vS = np.gradient(S, axis=0) * fps
    # ----- perception: delayed (slowly varying delay), then extrapolated
    delay = np.clip(f.reaction_delay_s + _lowpass(rng, T, 1, 0.5 * fps, cfg.delay_jitter_s)[:, 0], 0.06, 0.4)
    fq = np.arange(T) - delay * fps
    Hd, Sd, vHd, vSd = (_interp(x, fq) for x in (H, S, vH, vS))
    k = f.player_contact_fraction
    Pk = Hd + k * (Sd - Hd)
    vk = vHd + k * (vSd - vHd)
    ad = _unit(Sd - Hd)
    speed = np.linalg.norm(vk, axis=-1)
    P = f.predict_s
    s = f.scale
    h = f.height_cm
    A, B, r_prot = _protected_axis(f)
    # ----- threat from the blade's approach: its distance to the protected volume,
    # extrapolated over the prediction horizon (a distance, not the points: a rotating blade's
    # tip extrapolated along a straight line flies off)
    near_pt, _, d_now = closest_points(Hd, Sd, np.broadcast_to(A, (T, 3)), np.broadcast_to(B, (T, 3)))
    d_now = d_now - r_prot
    d_rate = np.gradient(gaussian_filter1d(d_now, 1.0, mode="nearest")) * fps
    d_pred = d_now + P * np.minimum(d_rate, 0.0)
    v_lo, v_hi = f.threat_speed_cm_s
    w_app = (_smoothstep((f.threat_far_cm - d_pred) / f.threat_far_cm)
             * _smoothstep((speed - v_lo) / (v_hi - v_lo))
             * _smoothstep((-d_rate - cfg.closing_cm_s[0]) / (cfg.closing_cm_s[1] - cfg.closing_cm_s[0])))
    # ----- anticipation: the player's sword has left its own guard (a wind-up, a feint); the
    # side it went to is where the cut will come from
    a_ema = 1.0 - math.exp(-dt / cfg.anticipation_tau_s)
    e_k = Pk - _ema(Pk, a_ema) + cfg.anticipation_lead * P * vk   # extrapolated displacement
    e_h = Hd - _ema(Hd, a_ema) + cfg.anticipation_lead * P * vHd
    disp = np.maximum(np.linalg.norm(e_h, axis=-1), 0.4 * np.linalg.norm(e_k, axis=-1))
    a0, a1 = f.anticipation_cm
    w_ant = f.anticipation * _smoothstep((disp - a0) / (a1 - a0))
    w_raw = np.maximum(w_app, w_ant)
    # ----- block target: contact point and blade line
    lo = np.array([-0.30 * h, 0.45 * h, f.block_depth_cm])
    hi = np.array([0.30 * h, 1.06 * h, f.block_depth_cm + 25.0 * s])
    side_v = e_k * np.array([1.0, 1.0, 0.0])
    side_v = side_v / np.maximum(np.linalg.norm(side_v, axis=-1, keepdims=True), 10.0)
    # the cut's blade, mid-cut, points from the player's hands (at their guard, the slow
    # reference) toward the character's chest; it crosses the block depth there, offset toward
    # the side it comes from (a rising cut crosses low at the belly, a falling one at the head)
    hands_ref = _ema(Hd, a_ema)
    chest = np.array([-0.02 * h, 0.72 * h, 0.0])
    a_mid = _unit(chest - hands_ref)
    z_b = f.block_depth_cm + 5.0 * s
    base = hands_ref + a_mid * ((hands_ref[:, 2:3] - z_b) / np.maximum(-a_mid[:, 2:3], 0.2))
    up_down = np.where(side_v[:, 1:2] >= 0.0, cfg.block_side_ratio[1] * h, cfg.block_side_ratio[2] * h)
    off = np.concatenate([np.full((T, 1), cfg.block_side_ratio[0] * h), up_down, np.zeros((T, 1))], axis=1)
    c_ant = base + side_v * off
    c_ant[:, 2] = z_b
    c_trj = np.clip(near_pt, lo, hi)
    beta = _smoothstep(w_app / 0.8)[:, None]
    c = np.clip(c_ant + beta * (c_trj - c_ant) + _lowpass(rng, T, 3, 0.4 * fps, cfg.block_error_cm), lo, hi)
    line_ant = np.cross(-a_mid, side_v)
    line_trj = np.cross(ad, vk) / np.maximum(speed, 150.0)[:, None]
    sg = np.where(np.sum(line_ant * line_trj, -1) >= 0, 1.0, -1.0)[:, None]
    g_hilt = np.asarray(f.guard_hilt, dtype=np.float64)
    g_dir = _guard_dir(f)
    fb = _perp(np.broadcast_to(g_dir, (T, 3)), _Z)
    line = (1.0 - beta) * line_ant + beta * sg * line_trj
    line = _unit(line + 0.05 * np.where(np.sum(line * fb, -1, keepdims=True) >= 0, 1.0, -1.0) * fb)
    lam = f.contact_fraction * f.sword_cm
    comfort = g_hilt + np.array([-2.0 * s, 10.0 * s, 0.0])
    centre = np.array([-0.03 * h, 0.75 * h, 0.14 * h])
    radii = np.array([0.26 * h, 0.30 * h, 0.18 * h])

    def block_for(d):
        hb = c - lam * d
        # keep the hilt in the reach ellipsoid in front of the chest
        e = (hb - centre) / radii
        en = np.linalg.norm(e, axis=-1, keepdims=True)
        hb = np.where(en > 1.0, centre + e / np.maximum(en, _EPS) * radii, hb)
        hb[:, 2] = np.maximum(hb[:, 2], 0.10 * h)
        # where the hilt had to move, the blade points at the contact point instead
        to_c = c - hb
        dist = np.linalg.norm(to_c, axis=-1, keepdims=True)
        d2 = np.where(dist > 0.3 * f.sword_cm, to_c / np.maximum(dist, _EPS), d)
        cost = (np.sum((hb - comfort) ** 2, -1) / (25.0 * s) ** 2 + 4.0 * np.maximum(-d2[:, 1], 0.0)
                + 20.0 * (1.0 - np.abs(np.sum(d2 * line, -1))))
        return hb, d2, cost

    hb_p, d_p, cost_p = block_for(line)
    hb_m, d_m, cost_m = block_for(-line)
    # ----- per-frame loop: hold/release of the threat, hysteresis of the blade side
    W = np.empty(T)
    side = np.empty(T)
    decay = math.exp(-dt / f.release_s)
    wh, sd_ = 0.0, 1.0 if cost_p[0] <= cost_m[0] else -1.0
    margin = cfg.switch_margin
    for t in range(T):
        wh = max(float(w_raw[t]), wh * decay)
        W[t] = wh
        cp, cm = cost_p[t], cost_m[t]
        if sd_ > 0 and cm < cp - margin * (1.0 + 8.0 * wh):
            sd_ = -1.0
        elif sd_ < 0 and cp < cm - margin * (1.0 + 8.0 * wh):
            sd_ = 1.0
        side[t] = sd_
    pos_side = (side > 0)[:, None]
    hb = np.where(pos_side, hb_p, hb_m)
    db = np.where(pos_side, d_p, d_m)
    # ----- guard with sway and a slight tracking of the player's sword
    gs = _lowpass(rng, T, 3, 0.8 * fps, f.guard_sway_cm) + _lowpass(rng, T, 3, 0.2 * fps, 0.25 * f.guard_sway_cm)
    g_h = g_hilt + gs
    aim = _unit(0.5 * (Hd + Pk) - g_hilt)
    aim0 = _unit(np.array([0.0, 0.72 * h, 150.0]) - g_hilt)
    track = Q.q_between(np.broadcast_to(aim0, (T, 3)), aim)
    g_d = Q.qrot(Q.qslerp(Q.identity((T,)), track, np.full(T, f.guard_track_gain)), np.broadcast_to(g_dir, (T, 3)))
    rn = _lowpass(rng, T, 3, 0.6 * fps, f.guard_sway_deg)
    g_d = _unit(Q.qrot(_rotvec_q(rn), g_d))
    # ----- targets, then the spring
    wb = np.clip((W - 0.03) / 0.97, 0.0, 1.0)
    tgt_h = g_h + wb[:, None] * (hb - g_h)
    tgt_d = _vslerp(g_d, db, wb)
    hilt, blade = _follow(tgt_h, tgt_d, W, f.omega, f.return_omega, f.max_speed_cm_s, f.max_turn_deg_s, dt,
                          _ArmRef.build(f))
    look = _ema(0.5 * (Hd + Pk), 1.0 - math.exp(-dt / 0.08))
    return {"hilt": hilt, "blade": blade, "look": look, "W": W, "w_app": w_app, "w_ant": w_ant,
            "delay": delay, "contact": c, "block_hilt": hb, "block_dir": db}


# ------------------------------------------------------------------------------ outcomes

def _outcomes(P: np.ndarray, hilt1: np.ndarray, tip1: np.ndarray, trk: _PlayerTrack, trk_orig: _PlayerTrack,
              guard_P: np.ndarray, names: list[str], sub: int = 4, after_end: int = 6) -> list[dict]:
    """Per strike: did the blades meet before the player's blade entered the body volume?

    Looks at frames ``[cut - 2, end + after_end]`` at ``sub`` sub-steps per frame (linear
    interpolation of the joints and both blades), so a fast blade crossing between two frames
    still counts. *blocked*: the blades came within ``BLOCK_CONTACT_CM`` first; *hit*: the
    player's blade (``trk``) entered the body volume first; *miss*: neither. ``threat``: the
    player's original blade (``trk_orig``) would have entered the body volume of the fighter
    standing still in guard (``guard_P``).
    """
    vol = BodyVolume.from_names(names)
    out = []
    T = len(P)
    valid = trk.valid
    Hf, Sf = _fill(trk.hilt, valid), _fill(trk.tip, valid)
    Ho, So = _fill(trk_orig.hilt, trk_orig.valid), _fill(trk_orig.tip, trk_orig.valid)

    def body_dist(J, h2, s2):
        return np.minimum(closest_points(J[:, vol.hips], J[:, vol.neck], h2, s2)[2],
                          closest_points(J[:, vol.neck], J[:, vol.head_end], h2, s2)[2]) - vol.radius_cm

    for (label, w, c, e) in trk.strikes:
        a, b = max(c - 2, 0), min(e + after_end, T - 1)
        if b <= a:
            out.append({"threat": False, "outcome": "miss", "contact": None, "hit": None, "min_blade_cm": None})
            continue
        fq = np.linspace(a, b, (b - a) * sub + 1)
        ok = _interp(valid.astype(np.float64), fq) > 0.999
        h2, s2 = _interp(Hf, fq), _interp(Sf, fq)
        blade_d = closest_points(_interp(hilt1, fq), _interp(tip1, fq), h2, s2)[2]
        body = body_dist(_interp(P, fq), h2, s2)
        gq = np.broadcast_to(guard_P, (len(fq),) + guard_P.shape)
        body_g = body_dist(gq, _interp(Ho, fq), _interp(So, fq))
        touch = np.flatnonzero(ok & (blade_d < BLOCK_CONTACT_CM))
        hit = np.flatnonzero(ok & (body < 0.0))
        threat = bool((ok & (body_g < 0.0)).any())
        if touch.size and (not hit.size or touch[0] <= hit[0]):
            res = "blocked"
        elif hit.size:
            res = "hit"
        else:
            res = "miss"
        out.append({"threat": threat, "outcome": res,
                    "contact": None if not touch.size else round(float(fq[touch[0]]), 2),
                    "hit": None if not hit.size else round(float(fq[hit[0]]), 2),
                    "min_blade_cm": round(float(np.min(np.where(ok, blade_d, np.inf))), 2) if ok.any() else None})
    return out


def _stop_at_contact(trk: _PlayerTrack, res: list[dict], char_hilt: np.ndarray, char_tip: np.ndarray,
                     rng: np.random.Generator, fps: float) -> _PlayerTrack:
    """The player's blade after a block: stopped where it met the character's blade.

    The simulated player knows nothing of the character, so its blade would pass through the
    block. Real blades stop each other; we hold the player's blade at the contact pose for
    0.1-0.2 s with a small rebound (back toward the player and against the cut), then ease it
    (minimum jerk) into its own recovery, joining it at the recovery end. Only frames after
    the contact change, so the character's (delayed) perception before it is unaffected.
    """
    H, S = trk.hilt.copy(), trk.tip.copy()
    valid = trk.valid
    T = len(H)
    L = float(trk.meta["player_sword_cm"])
    for (lb, w, c, e), r_end, r in zip(trk.strikes, trk.recover, res):
        if r["contact"] is None or r["outcome"] != "blocked":
            continue
        tc = float(r["contact"])
        f0 = int(math.ceil(tc))
        if f0 >= T - 1 or not valid[min(int(tc), T - 1)]:
            continue
        hc = _interp(_fill(trk.hilt, valid), np.array([tc]))[0]
        sc = _interp(_fill(trk.tip, valid), np.array([tc]))[0]
        ac = _unit(sc - hc)
        before = _unit(_interp(_fill(trk.tip - trk.hilt, valid), np.array([max(tc - 1.5, 0.0)]))[0])
        n_hold = max(2, int(round(rng.uniform(0.10, 0.20) * fps)))
        back = rng.uniform(3.0, 7.0)
        f_hold = min(f0 + n_hold, T - 1)
        f_back = min(max(int(r_end), f_hold + int(round(0.25 * fps))), T - 1)
        k = np.arange(f0, f_hold + 1)
        u = _minjerk((k - tc) / max(f_hold - tc, 1e-6))
        hold_h = hc + (back * u)[:, None] * _Z
        hold_a = _vslerp(np.broadcast_to(ac, (len(k), 3)), before, 0.25 * u)
        H[k], S[k] = hold_h, hold_h + L * hold_a
        if f_back > f_hold:
            k2 = np.arange(f_hold + 1, f_back + 1)
            u2 = _minjerk((k2 - f_hold) / (f_back - f_hold))
            h_end, a_end = trk.hilt[f_back], _unit(trk.tip[f_back] - trk.hilt[f_back])
            if np.isfinite(h_end).all():
                hh = hold_h[-1] + u2[:, None] * (h_end - hold_h[-1])
                aa = _vslerp(np.broadcast_to(hold_a[-1], (len(k2), 3)), a_end, u2)
                H[k2], S[k2] = hh, hh + L * aa
        H[~valid], S[~valid] = np.nan, np.nan
    return dataclasses.replace(trk, hilt=H, tip=S)


def generate_defence_take(rng: np.random.Generator, seconds: float,
                          cfg: SwordGeneratorConfig = SwordGeneratorConfig(), name: str = "defence", *,
                          fighter: Fighter | None = None, player=None,
                          distance_cm: float | None = None) -> SwordTake:
    """One defence take of ``seconds`` (kind ``"defence"``): the character blocks the player.

    ``fighter`` (default: drawn from ``cfg``), ``player`` (a
    :class:`gfnn.gesture.procedural.Player`, default drawn) and ``distance_cm`` (default
    drawn from ``cfg.distance_cm``) fix parts of the take. ``strikes`` are the **player's**
    strikes: ``Strike.label`` is the player's label in the **player's own frame** (as the
    recogniser would report it; :func:`gfnn.behaviour.directions.to_character_frame` gives
    the character-frame label), frames ``windup``/``cut``/``end`` are the wind-up start, cut
    start and cut end, and ``blocked`` is this generator's geometric outcome.
    ``meta["strike_outcomes"]`` has per strike ``threat`` (the blade would have reached the
    fighter standing in guard), ``outcome`` (blocked / hit / miss) and the (fractional)
    frames of the first contact and hit.

    Two passes: the character reacts to the simulated player; where the blades met, the
    player's blade is then stopped at the block (:func:`_stop_at_contact`) and the character
    re-simulated on that track (identical up to the contact plus its reaction delay).
    """
    if not seconds > 0:
        raise ValueError(f"seconds must be positive, got {seconds}")
    f = sample_fighter(rng, cfg) if fighter is None else fighter
    trk0 = _player_track(rng, seconds, cfg, player=player, distance_cm=distance_cm)
    seeds = rng.integers(0, 2 ** 63, size=3)
    rig = _Rig.build(f)
    T = len(trk0.hilt)
    names = rig.sk.names
    ih, it = names.index(SWORD_HILT), names.index(SWORD_TIP)
    gP, _ = guard_pose(f, cfg)
    nz = _body_noise(np.random.default_rng(seeds[1]), f, T, cfg.fps)

    def simulate(trk):
        drv = _defence_drive(np.random.default_rng(seeds[0]), f, cfg, trk)
        P, R = _solve_body(rig, drv["hilt"], drv["blade"], drv["look"], noise=nz, tip_min_cm=cfg.tip_min_cm)
        return drv, P, R

    drv, P, R = simulate(trk0)
    res0 = _outcomes(P, P[:, ih], P[:, it], trk0, trk0, gP, names)
    trk = _stop_at_contact(trk0, res0, P[:, ih], P[:, it], np.random.default_rng(seeds[2]), cfg.fps)
    drv, P1, R = simulate(trk)
    res = _outcomes(P1, P1[:, ih], P1[:, it], trk, trk0, gP, names)
    # a contact of the first pass stands where the character moved the same up to it (the
    # second pass can only lose it to the changed interpolation between two frames)
    for k, (r0, (lb, w, c, e)) in enumerate(zip(res0, trk.strikes)):
        if r0["outcome"] == "blocked" and res[k]["outcome"] != "blocked":
            f1 = int(math.ceil(r0["contact"])) + 1
            same = np.abs(P1[max(c - 2, 0):f1, [ih, it]] - P[max(c - 2, 0):f1, [ih, it]]).max() < 1.0
            if same:
                res[k] = dict(r0, min_blade_cm=min(r0["min_blade_cm"], res[k]["min_blade_cm"] or np.inf))
    P = P1
    strikes = [Strike(lb, w, c, e, r["outcome"] == "blocked") for (lb, w, c, e), r in zip(trk.strikes, res)]
    W = drv["W"]
    meta = {
        "generator": "gfnn.sword.procedural",
        "config_hash": config_hash(cfg),
        "seconds": float(seconds),
        "fighter": f.to_dict(),
        **trk.meta,
        "strike_label_frame": "player",
        "strike_outcomes": res,
        "player_distractors": trk.distractors,
        "reaction": {"mean_threat": round(float(W.mean()), 4),
                     "delay_s": [round(float(drv["delay"].min()), 4), round(float(drv["delay"].max()), 4)]},
    }
    return SwordTake(rig.sk, P, R, trk.hilt, trk.tip, trk.valid, strikes, "defence", cfg.fps, name, meta)


# ------------------------------------------------------------------------------ attacks

def _attack_sword(rng: np.random.Generator, f: Fighter, cfg: SwordGeneratorConfig, label: int):
    """Hilt (T, 3), blade (T, 3) and phase frames of one strike of the character."""
    fps = float(cfg.fps)
    n = lambda sec: max(1, int(round(sec * fps)))  # noqa: E731
    lead, wind, cut = n(_u(rng, cfg.attack_lead_s)), n(_u(rng, cfg.attack_windup_s)), n(_u(rng, cfg.attack_cut_s))
    hold, rec, tail = n(_u(rng, cfg.attack_hold_s)), n(_u(rng, cfg.attack_recovery_s)), n(_u(rng, cfg.attack_tail_s))
    T = lead + wind + cut + hold + rec + tail
    u3 = _direction3(label, float(rng.normal(0.0, cfg.attack_direction_jitter_deg)))
    g_h = np.asarray(f.guard_hilt, dtype=np.float64)
    g_d = _guard_dir(f)
    C = np.asarray(f.attack_centre, dtype=np.float64) + rng.normal(0.0, 2.0, 3)
    Rr = f.attack_radius_cm * float(np.clip(1.0 + rng.normal(0.0, 0.08), 0.8, 1.2))
    Sx = C - Rr * u3 - f.attack_pullback_cm * _Z
    E = C + Rr * u3
    th0 = -math.radians(f.attack_back_deg + rng.normal(0.0, 6.0))
    th1 = math.radians(f.attack_follow_deg + rng.normal(0.0, 6.0))

    def blade_at(th):
        th = np.asarray(th, dtype=np.float64)[..., None]
        return _unit(np.cos(th) * _Z + np.sin(th) * u3)

    hilt = np.empty((T, 3))
    blade = np.empty((T, 3))
    f_w, f_c = lead, lead + wind
    f_e = f_c + cut
    f_r = f_e + hold
    f_g = f_r + rec
    hilt[:f_w], blade[:f_w] = g_h, g_d
    s = _minjerk((np.arange(f_w, f_c) - f_w + 1) / wind)
    # the wind-up lifts a little off the straight line (an arc away from the cut)
    arc = np.sin(np.pi * s)[:, None] * (0.15 * Rr) * _unit(-u3 + 0.3 * _Y - 0.2 * _Z)
    hilt[f_w:f_c] = g_h + s[:, None] * (Sx - g_h) + arc
    blade[f_w:f_c] = _vslerp(g_d, blade_at(th0), s)
    s = _minjerk((np.arange(f_c, f_e) - f_c + 1) / cut)
    hilt[f_c:f_e] = Sx + s[:, None] * (E - Sx) + np.sin(np.pi * s)[:, None] * (f.attack_bulge_cm * _Z)
    blade[f_c:f_e] = blade_at(th0 + s * (th1 - th0))
    hilt[f_e:f_r], blade[f_e:f_r] = E, blade_at(th1)
    s = _minjerk((np.arange(f_r, f_g) - f_r + 1) / rec)
    hilt[f_r:f_g] = E + s[:, None] * (g_h - E)
    blade[f_r:f_g] = _vslerp(blade_at(th1), g_d, s)
    hilt[f_g:], blade[f_g:] = g_h, g_d
    # the planned sword through the same spring (fast: a planned strike, no reaction), which also
    # keeps the blade out of the forearms' cones; it settles back onto the exact guard
    fh, fd = _follow(hilt, blade, np.ones(T), 45.0, 45.0, 2.0 * f.max_speed_cm_s, 1.6 * f.max_turn_deg_s,
                     1.0 / fps, _ArmRef.build(f))
    k = np.zeros(T)
    k[f_g:] = _smoothstep((np.arange(f_g, T) - f_g + 1) / max(T - f_g, 1))
    hilt = fh + k[:, None] * (hilt - fh)
    blade = _vslerp(fd, blade, k)
    # lean into the cut: hips forward and back with the strike
    lean = np.zeros(T)
    lean[f_w:f_e] = _minjerk((np.arange(f_w, f_e) - f_w + 1) / (f_e - f_w))
    lean[f_e:f_r] = 1.0
    lean[f_r:f_g] = 1.0 - _minjerk((np.arange(f_r, f_g) - f_r + 1) / rec)
    return hilt, blade, lean, (f_w, f_c, f_e), T


def generate_attack_clip(rng: np.random.Generator, label: int, cfg: SwordGeneratorConfig = SwordGeneratorConfig(),
                         fighter: Fighter | None = None, name: str | None = None, *,
                         distance_cm: float | None = None) -> SwordTake:
    """One strike of the character (kind ``"attack"``, thesis §5.6.1 lines 3624-3636).

    ``label`` indexes :data:`gfnn.behaviour.directions.LABELS` (0..7) in the **character's**
    own frame (the direction the blade travels, seen from the character). The clip holds the
    guard, winds up (hands to the side opposite to the cut, blade cocked back), cuts along the
    label's direction toward the player, follows through and recovers to **exactly** the guard
    pose of :func:`guard_pose` (first and last frame), ~1.2-2 s in all, so the framework can
    blend between clips and the defence model. The player's sword idles in guard at
    ``distance_cm``. One :class:`Strike` row: wind-up start, cut start, cut end.
    """
    label = int(label)
    if not 0 <= label < len(STRIKES):
        raise ValueError(f"label must be a strike index 0..{len(STRIKES) - 1}, got {label}")
    f = sample_fighter(rng, cfg) if fighter is None else fighter
    hilt, blade, lean, (f_w, f_c, f_e), T = _attack_sword(rng, f, cfg, label)
    fps = float(cfg.fps)
    rig = _Rig.build(f)
    # body noise fades in and out so that the clip starts and ends exactly in guard
    ramp = max(2, int(round(0.2 * fps)))
    env = np.minimum(1.0, np.minimum(np.arange(T), np.arange(T)[::-1]) / ramp)
    env = _smoothstep(env)
    nz = _body_noise(rng, f, T, fps, envelope=env)
    extra = (f.attack_lean_cm * lean)[:, None] * _Z - (0.25 * f.attack_lean_cm * lean)[:, None] * _Y
    look = np.broadcast_to(_neutral_look(f), (T, 3))
    P, R = _solve_body(rig, hilt, blade, look, hips_extra=extra, noise=nz, tip_min_cm=cfg.tip_min_cm)
    trk = _player_track(rng, T / fps + 1e-6, cfg, distance_cm=distance_cm, idle=True)
    hilt2, tip2, valid = trk.hilt[:T], trk.tip[:T], trk.valid[:T]
    meta = {"generator": "gfnn.sword.procedural", "config_hash": config_hash(cfg), "fighter": f.to_dict(),
            "label": STRIKES[label], "label_frame": "character", **trk.meta}
    return SwordTake(rig.sk, P, R, hilt2, tip2, valid, [Strike(label, f_w, f_c, f_e, None)], "attack", fps,
                     name or f"attack_{STRIKES[label]}", meta)


def generate_attack_library(seed: int, clips_per_label: int = 3, cfg: SwordGeneratorConfig = SwordGeneratorConfig(),
                            fighter: Fighter | None = None) -> dict[int, list[SwordTake]]:
    """``clips_per_label`` attack clips for each of the eight labels, all by one fighter
    (drawn from ``seed`` unless given), so every clip returns to the same guard.
    Clip ``k`` of label ``l`` comes from ``np.random.default_rng([seed, l, k])``."""
    f = sample_fighter(np.random.default_rng([int(seed), 0xA77]), cfg) if fighter is None else fighter
    out: dict[int, list[SwordTake]] = {}
    for lb in range(len(STRIKES)):
        out[lb] = [generate_attack_clip(np.random.default_rng([int(seed), lb, k]), lb, cfg, f,
                                        name=f"attack_{STRIKES[lb]}_{k}") for k in range(int(clips_per_label))]
        for k, t in enumerate(out[lb]):
            t.meta["seed"] = [int(seed), lb, k]
    return out


def generate_dataset(seed: int, n_takes: int, seconds: float,
                     cfg: SwordGeneratorConfig = SwordGeneratorConfig(), prefix: str = "defence") -> list[SwordTake]:
    """``n_takes`` independent defence takes, each with its own fighter, player and distance;
    take ``i`` comes from ``np.random.default_rng([seed, i])`` (reproducible one by one)."""
    out = []
    for i in range(int(n_takes)):
        t = generate_defence_take(np.random.default_rng([int(seed), i]), seconds, cfg, name=f"{prefix}_{i:03d}")
        t.meta["seed"] = [int(seed), i]
        out.append(t)
    return out


# ------------------------------------------------------------------------------ check figure

def render_check_figure(path, seed: int = 0, seconds: float = 40.0,
                        cfg: SwordGeneratorConfig = SwordGeneratorConfig()):
    """The doc's check figure (``docs/images/sword_generator.png``): one defence take of
    ``seconds`` (take 0 of :func:`generate_dataset`'s ``seed``): a blocked strike in four poses
    seen by the player (front) and from the side, a 12 s timeline of the distance between the
    blades with the player's strikes and their outcomes, and the character's own attack clips
    (Right, Down). Needs matplotlib."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from gfnn.behaviour.directions import DISPLAY
    from gfnn.fsutil import save_figure

    tk = generate_dataset(seed, 1, seconds, cfg)[0]
    P, par, names = tk.positions, tk.skeleton.parents, tk.skeleton.names
    oc = tk.meta["strike_outcomes"]
    pick = [i for i, o in enumerate(oc) if o["threat"] and o["outcome"] == "blocked"]
    si = pick[len(pick) // 3] if pick else 0
    s, o = tk.strikes[si], oc[si]
    fc = int(math.floor(o["contact"])) if o["contact"] is not None else (s.cut + s.end) // 2
    frames = [s.windup, s.cut, fc, min(s.end + 4, tk.num_frames - 1)]
    fig = plt.figure(figsize=(18, 15))
    gs = fig.add_gridspec(4, 4, height_ratios=[1.25, 1.25, 0.75, 1.1])

    def draw(ax, Pf, ph, pt, a, b):
        for j in range(1, len(par)):
            n = names[j]
            col = ("tab:green" if n == SWORD_TIP else "tab:red" if "Right" in n
                   else "tab:blue" if "Left" in n else "k")
            ax.plot([Pf[par[j], a], Pf[j, a]], [Pf[par[j], b], Pf[j, b]], color=col, lw=3 if n == SWORD_TIP else 2)
        if ph is not None and np.isfinite(ph).all():
            ax.plot([ph[a], pt[a]], [ph[b], pt[b]], color="m", lw=3)
            ax.plot([ph[a]], [ph[b]], "mo")
        ax.set_aspect("equal")
        ax.grid(alpha=0.3)

    phase = ("wind-up starts", "cut starts", "contact", "after the cut")
    # (row, horizontal axis, x limits, title, x label) of the front and side views
    views = ((0, 0, (-110, 110), "front (player's view), f{fr}: {phase}", "x (cm, character's left)"),
             (1, 2, (-60, 200), "side, f{fr}", "z (cm, toward the player)"))
    for k, fr in enumerate(frames):
        for row, a, xlim, title, xlabel in views:
            ax = fig.add_subplot(gs[row, k])
            for back, alpha in ((2, 0.2), (1, 0.4)):
                q = max(fr - back, 0)
                ax.plot([tk.player_hilt[q, a], tk.player_tip[q, a]], [tk.player_hilt[q, 1], tk.player_tip[q, 1]],
                        color="m", lw=2, alpha=alpha)
            draw(ax, P[fr], tk.player_hilt[fr], tk.player_tip[fr], a, 1)
            ax.set_xlim(*xlim)
            ax.set_ylim(0, 215)
            ax.set_title(title.format(fr=fr, phase=phase[k]))
            ax.set_xlabel(xlabel)
    fig.text(0.5, 0.985, f"player strike '{DISPLAY[STRIKES[s.label]]}' (player's frame) -> {o['outcome']}; "
             f"character blue = left, red = right, green = its sword; magenta = the player's sword "
             f"(faded: 1-2 frames earlier)", ha="center", va="top", fontsize=12)
    # timeline
    ax = fig.add_subplot(gs[2, :])
    t0 = max(0, s.windup - int(4 * tk.fps))
    t1 = min(tk.num_frames, t0 + int(12 * tk.fps))
    d = closest_points(tk.hilt, tk.tip, tk.player_hilt, tk.player_tip)[2]
    t = np.arange(tk.num_frames) / tk.fps
    ax.plot(t[t0:t1], d[t0:t1], color="k", lw=1.5, label="distance between the blades (cm)")
    ax.axhline(BLOCK_CONTACT_CM, color="tab:green", ls="--", lw=1, label=f"contact ({BLOCK_CONTACT_CM:g} cm)")
    colours = {"blocked": "tab:green", "hit": "tab:red", "miss": "tab:gray"}
    for st, oo in zip(tk.strikes, oc):
        if st.end < t0 or st.windup > t1:
            continue
        ax.axvspan(st.windup / tk.fps, st.end / tk.fps, color=colours[oo["outcome"]], alpha=0.15)
        ax.text(st.windup / tk.fps, ax.get_ylim()[1] * 0.9 if ax.get_ylim()[1] > 0 else 90,
                f"{DISPLAY[STRIKES[st.label]]}\n{oo['outcome']}", fontsize=8)
    ax.set_xlim(t[t0], t[t1 - 1])
    ax.set_ylim(0, max(100.0, float(np.nanpercentile(d[t0:t1], 98))))
    ax.set_xlabel("time (s)")
    ax.set_ylabel("cm")
    ax.set_title("player strikes (shaded wind-up to cut end; green blocked, red hit, grey missed)")
    ax.legend(loc="upper right", fontsize=9)
    # attack clips of the same fighter
    f = Fighter.from_dict(tk.meta["fighter"])
    for k, lb in enumerate((STRIKES.index("right"), STRIKES.index("down"))):
        clip = generate_attack_clip(np.random.default_rng([seed, 7, lb]), lb, cfg, f)
        cs = clip.strikes[0]
        ax = fig.add_subplot(gs[3, 2 * k])
        for fr, alpha in ((cs.cut, 0.35), ((cs.cut + cs.end) // 2, 0.6), (cs.end, 1.0)):
            ax.plot([clip.hilt[fr, 0], clip.tip[fr, 0]], [clip.hilt[fr, 1], clip.tip[fr, 1]], color="tab:green",
                    lw=3, alpha=alpha)
        draw(ax, clip.positions[(cs.cut + cs.end) // 2], None, None, 0, 1)
        ax.plot(clip.tip[:, 0], clip.tip[:, 1], color="tab:green", lw=1, ls=":")
        ax.set_xlim(-130, 130)
        ax.set_ylim(0, 230)
        ax.set_title(f"attack '{DISPLAY[STRIKES[lb]]}' (own frame): cut, tip path dotted", fontsize=10)
        ax = fig.add_subplot(gs[3, 2 * k + 1])
        draw(ax, clip.positions[0], None, None, 0, 1)
        draw(ax, clip.positions[-1], None, None, 0, 1)
        ax.set_xlim(-110, 110)
        ax.set_ylim(0, 215)
        ax.set_title("its first and last frame: the guard", fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.975))
    return save_figure(fig, path, dpi=70)
