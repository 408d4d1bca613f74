"""Procedural dog locomotion: the embedded default dataset (thesis §4.2, fig. 4-1).

Pipeline (every step vectorised over frames, except the cheap scalar control program):

1. :func:`~gfnn.motion.procedural.program.run_program` gives per-frame trunk speed, turn
   rate and gait (with hysteresis and same-speed gait switches).
2. Heading and trunk-centre path by integration; the Hips root sits
   ``TRUNK_CENTRE_AHEAD_CM`` behind the trunk centre, so spinning on the spot sweeps the
   root as in the real data.
3. Gait parameters are blended over a transition window (box filter applied twice to the
   one-hot gait track): duty factors and stride frequency linearly, footfall phase offsets
   on the unit circle. A global stride phase is integrated from the frequency; foot ``i``
   is down while ``frac(phi - offset_i) < duty_i``. Duty factors are capped so that the
   stance length ``v * duty / f`` stays within leg reach.
4. Feet are planted for the whole stance at the nominal foot position (under the girdle)
   of the mid-stance frame, and swing between consecutive footholds (minimum-jerk
   horizontally, a sine arch vertically).
5. Trunk bob, sway, pitch and roll; spine bend into turns; head look-around and nod;
   tail wag; all as blended per-gait amplitudes.
6. Three-bone leg IK (:mod:`.ik`) and bone rotations from (bone, leg-plane) frames; global
   positions by forward kinematics of those rotations, so bone lengths are exact.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.ndimage import gaussian_filter1d, uniform_filter1d

from gfnn.fsutil import atomic_path, atomic_write_text, canonical_json
from gfnn.motion import quat as Q
from gfnn.motion.procedural import ik
from gfnn.motion.procedural.gaits import (GAITS, LABEL_NAMES, Gait, gait_duty, gait_frequency,
                                          gait_offsets)
from gfnn.motion.procedural.program import ControlTrack, ProgramConfig, run_program
from gfnn.motion.procedural.skeleton_dog import (DOG_JOINTS, DOG_PARENTS, FEET, HIPS_REST_HEIGHT_CM,
                                                 LEG_CHAINS, TRUNK_CENTRE_AHEAD_CM, dog_offsets,
                                                 dog_skeleton)

__all__ = ["GeneratorConfig", "GeneratedLabels", "GeneratedMotion", "config_hash", "generate",
           "synthesize"]


@dataclass(frozen=True)
class GeneratorConfig:
    """Frozen, hashable generator configuration (:func:`config_hash` names it in results)."""

    fps: float = 24.0
    program: ProgramConfig = field(default_factory=ProgramConfig)
    gaits: tuple[Gait, ...] = GAITS
    transition_s: float = 0.35          # gait blending window (box filter, applied twice)
    min_stance_s: float = 0.08
    min_swing_s: float = 0.12
    ik_passes: int = 4                  # replan footholds where a stance end is out of reach
    contact_tolerance_cm: float = 0.2   # planted-foot IK error that triggers a replan
    pitch_pivot_ahead_cm: float = 10.0  # trunk pitches about this point ahead of Hips
    girdle_radius_cm: float = 24.0      # girdles' distance from the trunk centre (turning)
    reach_margin: float = 0.95          # stance length <= 2 * margin * horizontal reach
    hips_height_cm: float = HIPS_REST_HEIGHT_CM
    fore_track_cm: float = 12.2         # lateral distance between fore feet in stance
    hind_track_cm: float = 9.6
    fore_foot_ahead_cm: float = 41.0    # nominal foothold ahead of Hips (body frame)
    hind_foot_ahead_cm: float = -8.0
    fore_ground_cm: float = 1.5         # Site height when planted
    hind_ground_cm: float = 0.5
    tail_wag_hz: float = 1.8
    look_around_s: float = 0.2          # time scale of head look-around noise (gaussian sigma)
    spine_bend_per_turn: float = 0.06   # deg of spine yaw per deg/s of turn rate
    lean_per_turn: float = 0.015        # deg of roll per (m/s * deg/s)
    version: str = "1"

    def __post_init__(self) -> None:
        checks = {"fps": self.fps > 0, "transition_s": self.transition_s > 0,
                  "min_stance_s": self.min_stance_s >= 0, "min_swing_s": self.min_swing_s >= 0,
                  "ik_passes": self.ik_passes >= 1, "reach_margin": 0 < self.reach_margin <= 1,
                  "gaits": any(g.label == "idle" for g in self.gaits)
                  and any(g.label == "walk" for g in self.gaits)}
        bad = [k for k, ok in checks.items() if not ok]
        if bad:
            raise ValueError(f"GeneratorConfig: invalid field(s) {bad}: "
                             f"{ {k: getattr(self, k) for k in bad} }")


def config_json(cfg: GeneratorConfig) -> str:
    """Canonical JSON of a config (sorted keys, no spaces)."""
    return canonical_json(cfg)


def config_hash(cfg: GeneratorConfig | None = None) -> str:
    """Stable sha256 (hex) of the canonical JSON of ``cfg`` (default config if ``None``)."""
    cfg = GeneratorConfig() if cfg is None else cfg
    return hashlib.sha256(config_json(cfg).encode("utf-8")).hexdigest()


@dataclass
class GeneratedLabels:
    """Per-frame labels of a generated clip (T frames, feet ordered ``FEET``)."""

    gait: np.ndarray            # (T,) int index into ``gait_names`` (LABEL_NAMES)
    gait_names: tuple[str, ...]
    lead: np.ndarray            # (T,) int8: 0 none, 1 left lead, 2 right lead
    phase: np.ndarray           # (T, 4) intended foot phase in [0, 1), 0 = touchdown
    contacts: np.ndarray        # (T, 4) bool intended contacts (after cleaning)
    duty: np.ndarray            # (T, 4) intended duty factors
    stride_phase: np.ndarray    # (T,) global stride phase (unwrapped, cycles)
    speed: np.ndarray           # (T,) trunk-centre speed cm/s
    turn: np.ndarray            # (T,) turn rate deg/s (+ve left)
    heading: np.ndarray         # (T,) heading rad (0 = +z, +ve towards +x)
    gait_weights: np.ndarray    # (T, G) blending weights over the internal gaits
    feet: tuple[str, ...] = FEET

    def gait_name(self, t: int) -> str:
        return self.gait_names[int(self.gait[t])]

    def to_arrays(self) -> dict[str, np.ndarray]:
        """Plain arrays (no object dtype) for ``np.savez``."""
        return {
            "gait": self.gait, "gait_names": np.asarray(self.gait_names, dtype=str),
            "lead": self.lead, "phase": self.phase.astype(np.float32),
            "contacts": self.contacts, "duty": self.duty.astype(np.float32),
            "stride_phase": self.stride_phase, "speed": self.speed.astype(np.float32),
            "turn": self.turn.astype(np.float32), "heading": self.heading,
            "feet": np.asarray(self.feet, dtype=str),
        }


@dataclass
class GeneratedMotion:
    motion: object              # gfnn.motion.Motion
    labels: GeneratedLabels
    config: GeneratorConfig
    seed: int

    @property
    def config_hash(self) -> str:
        return config_hash(self.config)

    def save(self, out_dir: str | Path, stem: str = "procedural_dog", bvh: bool = True
             ) -> dict[str, Path]:
        """Write ``<stem>.bvh`` (optional), ``<stem>_labels.npz`` and ``<stem>.json``."""
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        paths: dict[str, Path] = {}
        if bvh:
            from gfnn.motion.bvh import save_bvh

            p = out / f"{stem}.bvh"
            save_bvh(self.motion, p)      # atomic itself
            paths["bvh"] = p
        p = out / f"{stem}_labels.npz"
        with atomic_path(p, suffix=".npz") as tmp:
            np.savez_compressed(tmp, **self.labels.to_arrays())
        paths["labels"] = p
        meta = {"seed": self.seed, "fps": self.motion.fps, "frames": self.motion.num_frames,
                "config_hash": self.config_hash, "config": json.loads(config_json(self.config)),
                "feet": list(FEET), "gait_names": list(self.labels.gait_names)}
        p = out / f"{stem}.json"
        atomic_write_text(p, json.dumps(meta, indent=1))
        paths["json"] = p
        return paths


# ----------------------------------------------------------------------------- helpers
def _rot(axis: tuple[float, float, float], angle: np.ndarray) -> np.ndarray:
    ax = np.broadcast_to(np.asarray(axis, dtype=np.float64), np.shape(angle) + (3,))
    return Q.q_to_matrix(Q.q_from_axis_angle(ax, angle))


def _rx(a):
    return _rot((1.0, 0.0, 0.0), a)


def _ry(a):
    return _rot((0.0, 1.0, 0.0), a)


def _rz(a):
    return _rot((0.0, 0.0, 1.0), a)


def _smooth_noise(rng: np.random.Generator, n: int, sigma_frames: float) -> np.ndarray:
    """Unit-variance smooth noise (gaussian-filtered white noise)."""
    m = max(n, int(8 * sigma_frames) + 1)           # long enough to have unit variance
    x = gaussian_filter1d(rng.standard_normal(m), max(sigma_frames, 0.5), mode="wrap")
    x = x / max(float(np.std(x)), 1e-9)
    return x[:n] - float(np.mean(x))


def _runs(b: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Run-length encoding of a 1-D bool array: (starts, lengths, values)."""
    n = b.shape[0]
    change = np.flatnonzero(b[1:] != b[:-1]) + 1
    starts = np.concatenate([[0], change])
    lengths = np.diff(np.concatenate([starts, [n]]))
    return starts, lengths, b[starts]


def _drop_short(b: np.ndarray, value: bool, min_len: int) -> np.ndarray:
    """Flip interior runs of ``value`` shorter than ``min_len`` frames."""
    if min_len <= 1:
        return b
    starts, lengths, vals = _runs(b)
    interior = np.ones_like(vals, dtype=bool)
    interior[0] = interior[-1] = False
    flip = (vals == value) & (lengths < min_len) & interior
    mask = np.repeat(flip, lengths)
    out = b.copy()
    out[mask] = not value
    return out


def _lengthen_swings(b: np.ndarray, min_swing: int, min_stance: int) -> np.ndarray:
    """Lengthen interior swing runs shorter than ``min_swing`` by starting them earlier
    (taking frames from the preceding stance, which keeps ``min_stance`` frames)."""
    starts, lengths, vals = _runs(b)
    k = np.flatnonzero((~vals) & (lengths < min_swing))
    k = k[(k > 0) & (k < vals.size - 1)]
    if k.size == 0:
        return b
    need = min_swing - lengths[k]
    avail = np.maximum(lengths[k - 1] - min_stance, 0)
    new_start = starts[k] - np.minimum(need, avail)
    delta = np.zeros(b.shape[0] + 1, dtype=np.int64)
    np.add.at(delta, new_start, 1)
    np.add.at(delta, starts[k], -1)
    out = b.copy()
    out[np.cumsum(delta)[:-1] > 0] = False
    return out


def _min_jerk(u: np.ndarray) -> np.ndarray:
    return u * u * u * (10.0 - 15.0 * u + 6.0 * u * u)


def _plan_feet(contact: np.ndarray, nominal: np.ndarray, clearance: np.ndarray
               ) -> np.ndarray:
    """Foot targets ``(T, 3)`` for one foot: planted at the mid-stance nominal position.

    ``contact (T,)`` bool, ``nominal (T, 3)`` the foothold the body would choose at each
    frame, ``clearance (T,)`` the swing height. Vectorised with ``searchsorted``.
    """
    T = contact.shape[0]
    t = np.arange(T)
    prev = np.concatenate([[False], contact[:-1]])
    nxt = np.concatenate([contact[1:], [False]])
    starts = np.flatnonzero(contact & ~prev)
    ends = np.flatnonzero(contact & ~nxt)
    out = nominal.copy()
    if starts.size == 0:
        return out
    mids = (starts + ends) // 2
    P = nominal[mids]                                   # (K, 3) footholds
    seg = np.cumsum(contact & ~prev) - 1
    out[contact] = P[seg[contact]]
    sw = ~contact
    ts = t[sw]
    k_prev = np.searchsorted(ends, ts, side="right") - 1   # last stance ended before t
    k_next = k_prev + 1
    has_prev = k_prev >= 0
    has_next = k_next < starts.size
    e = np.where(has_prev, ends[np.clip(k_prev, 0, None)], -1)
    s = np.where(has_next, starts[np.clip(k_next, None, starts.size - 1)], T)
    p0 = np.where(has_prev[:, None], P[np.clip(k_prev, 0, None)], nominal[0])
    p1 = np.where(has_next[:, None], P[np.clip(k_next, None, starts.size - 1)], nominal[-1])
    u = (ts - e) / np.maximum(s - e, 1)
    m = _min_jerk(u)[:, None]
    pos = p0 + (p1 - p0) * m
    step = np.linalg.norm((p1 - p0)[:, [0, 2]], axis=-1)
    h = np.minimum(clearance[ts], 1.5 + 0.35 * step)
    pos[:, 1] = p0[:, 1] + (p1[:, 1] - p0[:, 1]) * u + h * np.sin(np.pi * u)
    out[sw] = pos
    return out


def _scapula_reach(R_s1: np.ndarray, shoulder: np.ndarray, target: np.ndarray,
                   arm_off: np.ndarray, scap: np.ndarray, chain: float) -> np.ndarray:
    """Scapula angle (about the trunk's lateral axis): ``scap``, turned towards the foot
    target when the target nears the end of the leg's reach (the scapula adds reach)."""
    t_loc = np.einsum("tji,tj->ti", R_s1, target - shoulder)      # R^T (target - shoulder)
    ang_t = np.arctan2(t_loc[:, 2], t_loc[:, 1])
    ang_o = np.arctan2(arm_off[2], arm_off[1])
    beta_opt = (ang_t - ang_o + np.pi) % (2 * np.pi) - np.pi
    arm = shoulder + np.einsum("tij,tjk,k->ti", R_s1, _rx(scap), arm_off)
    d0 = np.linalg.norm(target - arm, axis=-1)
    s = np.clip((d0 - 0.86 * chain) / (0.12 * chain), 0.0, 1.0)
    s = s * s * (3 - 2 * s)
    return scap + s * np.clip(beta_opt - scap, -np.radians(60), np.radians(60))


# ----------------------------------------------------------------------------- synthesis
def synthesize(track: ControlTrack, cfg: GeneratorConfig, rng: np.random.Generator):
    """Motion and labels from a control track (see module docstring for the steps)."""
    from gfnn.motion.skeleton import Motion

    fps = cfg.fps
    dt = 1.0 / fps
    T = track.speed.shape[0]
    gaits = cfg.gaits
    G = len(gaits)
    v = track.speed
    w_deg = track.turn
    # --- 2. heading and trunk path
    heading = np.concatenate([[0.0], np.cumsum(np.radians(w_deg[:-1]) * dt)])
    fwd = np.stack([np.sin(heading), np.zeros(T), np.cos(heading)], axis=-1)
    left = np.stack([np.cos(heading), np.zeros(T), -np.sin(heading)], axis=-1)
    step = v[:, None] * fwd * dt
    centre = np.concatenate([np.zeros((1, 3)), np.cumsum(step[:-1], axis=0)])
    base = centre - TRUNK_CENTRE_AHEAD_CM * fwd                 # Hips path, no sway

    # --- 3. gait blending
    onehot = np.zeros((T, G))
    onehot[np.arange(T), track.gait] = 1.0
    win = max(1, int(round(cfg.transition_s * fps)))
    wts = uniform_filter1d(uniform_filter1d(onehot, win, axis=0, mode="nearest"),
                           win, axis=0, mode="nearest")
    wts /= wts.sum(axis=1, keepdims=True)
    idle_idx = [i for i, g in enumerate(gaits) if g.label == "idle"]
    freq = np.zeros(T)
    duty = np.zeros((T, 4))
    z = np.zeros((T, 4), dtype=np.complex128)
    # girdle speed: trunk speed plus the sweep of the girdles when turning
    v_eff = np.sqrt(v * v + (np.radians(w_deg) * cfg.girdle_radius_cm) ** 2)
    for i, g in enumerate(gaits):
        wi = wts[:, i]
        if i in idle_idx:
            duty += wi[:, None] * 1.0
            continue
        freq += wi * gait_frequency(g, v_eff)
        duty += wi[:, None] * gait_duty(g, v)
        z += wi[:, None] * np.exp(2j * np.pi * gait_offsets(g, v))
    w_idle = wts[:, idle_idx].sum(axis=1)
    walk = next(g for g in gaits if g.label == "walk")
    z += w_idle[:, None] * np.exp(2j * np.pi * gait_offsets(walk, np.zeros(T)))
    offsets = (np.angle(z) / (2 * np.pi)) % 1.0

    def amp(attr: str) -> np.ndarray:
        return sum(wts[:, i] * getattr(g, attr) for i, g in enumerate(gaits))

    drop = amp("drop_cm")
    # reach-limited duty: stance length v*duty/f <= 2 * margin * horizontal reach
    lengths = dog_offsets()
    jn = {n: i for i, n in enumerate(DOG_JOINTS)}
    L = np.linalg.norm(lengths, axis=1)
    chain_f = L[jn["LeftForeArm"]] + L[jn["LeftHand"]] + L[jn["LeftHandSite"]]
    chain_h = L[jn["LeftLeg"]] + L[jn["LeftFoot"]] + L[jn["LeftFootSite"]]
    rest_g = dog_skeleton().rest_global_positions()
    h_fore = cfg.hips_height_cm + rest_g[jn["LeftArm"], 1] - cfg.fore_ground_cm - drop
    h_hind = cfg.hips_height_cm + rest_g[jn["LeftUpLeg"], 1] - cfg.hind_ground_cm - drop
    # girdle height margin: bob and the girdle's rise under trunk pitch (about the centre);
    # the fore leg also gains reach from the scapula (``_scapula_reach``)
    bobs = amp("bob1_cm") + amp("bob2_cm")
    sin_p = np.sin(np.radians(amp("pitch_deg")))
    rise_f = 0.5 + 0.5 * bobs + 25.0 * sin_p
    rise_h = 0.5 + 0.5 * bobs + 12.0 * sin_p
    reach_f = np.sqrt(np.clip((0.985 * chain_f + 4.0) ** 2 - (h_fore + rise_f) ** 2, 1.0, None))
    reach_h = np.sqrt(np.clip((0.985 * chain_h) ** 2 - (h_hind + rise_h) ** 2, 1.0, None))
    cap = np.stack([reach_f, reach_f, reach_h, reach_h], -1) * 2 * cfg.reach_margin
    duty_cap = cap * np.maximum(freq, 1e-6)[:, None] / np.maximum(v_eff, 1e-6)[:, None]
    duty = np.minimum(duty, np.maximum(duty_cap, 0.15))

    # stride phase and intended contacts
    phi = np.concatenate([[0.0], np.cumsum(freq[:-1] * dt)])
    phase = (phi[:, None] - offsets) % 1.0
    contacts = phase < duty - 1e-9
    min_st = max(1, int(round(cfg.min_stance_s * fps)))
    min_sw = max(1, int(round(cfg.min_swing_s * fps)))
    for f in range(4):
        c = _drop_short(contacts[:, f], True, min_st)
        c = _lengthen_swings(c, min_sw, min_st)
        contacts[:, f] = _drop_short(c, False, min_sw)

    # --- 5. trunk
    moving = np.clip(v / 40.0, 0.0, 1.0)
    tp = 2 * np.pi * phi
    mid_hind = amp("duty_hind") / 2.0
    bob = moving * (-amp("bob1_cm") * np.cos(tp - 2 * np.pi * mid_hind)
                    - amp("bob2_cm") * np.cos(2 * tp - 4 * np.pi * mid_hind))
    breathe = 0.25 * np.sin(2 * np.pi * 0.3 * np.arange(T) * dt)
    hips_y = cfg.hips_height_cm - drop + bob + breathe
    sway = moving * amp("sway_cm") * np.sin(tp)
    pitch = np.radians(moving * amp("pitch_deg") * np.sin(tp + 0.5 * np.pi))
    roll_p = np.radians(moving * amp("pelvis_roll_deg") * np.sin(tp))
    lp = offsets[:, 0]
    roll_s = np.radians(moving * amp("shoulder_roll_deg") * np.sin(tp - 2 * np.pi * lp))
    lean = np.radians(-cfg.lean_per_turn * (v / 100.0) * w_deg)
    flex = np.radians(moving * amp("spine_flex_deg") * np.sin(tp))
    bend = np.radians(np.clip(cfg.spine_bend_per_turn * w_deg, -12.0, 12.0))

    R = np.zeros((T, len(DOG_JOINTS), 3, 3))
    R_h = _ry(heading) @ _rx(pitch) @ _rz(roll_p + lean)
    pivot = base + cfg.pitch_pivot_ahead_cm * fwd + sway[:, None] * left
    pivot[:, 1] = hips_y
    hips_pos = pivot - cfg.pitch_pivot_ahead_cm * R_h[:, :, 2]   # trunk pitch pivot
    R[:, jn["Hips"]] = R_h
    R[:, jn["Spine"]] = R_h @ _ry(bend) @ _rx(-flex)
    R_s1 = R[:, jn["Spine"]] @ _ry(0.5 * bend) @ _rz(roll_s - roll_p) @ _rx(-0.5 * flex)
    R[:, jn["Spine1"]] = R_s1

    # head: look-around noise + turn anticipation + stride nod, stabilised against pitch
    look = amp("head_yaw_deg") * _smooth_noise(rng, T, cfg.look_around_s * fps)
    look = look + np.clip(0.12 * w_deg, -20, 20)
    sniff = 10.0 * _smooth_noise(rng, T, 0.4 * fps) * np.clip(1.0 - v / 150.0, 0.0, 1.0)
    nod = amp("head_pitch_deg") * np.sin(2 * tp)
    neck_pitch = np.radians(0.5 * sniff + 0.6 * nod) - pitch
    head_pitch = np.radians(0.5 * sniff + 0.4 * nod + 11.0 - 6.0 * (1 - moving))
    R[:, jn["Neck"]] = R_s1 @ _ry(np.radians(0.4 * look)) @ _rx(neck_pitch)
    R[:, jn["Head"]] = R[:, jn["Neck"]] @ _ry(np.radians(0.6 * look)) @ _rx(head_pitch)
    R[:, jn["HeadSite"]] = R[:, jn["Head"]]

    # tail: wag (own frequency, amplitude per gait), pitch oscillation
    wag_phase = 2 * np.pi * np.cumsum(np.full(T, cfg.tail_wag_hz * dt)) + rng.uniform(0, 6.3)
    wag_var = np.clip(_smooth_noise(rng, T, 2 * fps), -1.5, 1.5)
    wag_amp = amp("tail_yaw_deg") * (0.8 + 0.2 * wag_var)
    tail_pitch = (amp("tail_pitch_deg") * np.sin(tp + 1.0) + 42.0
                  + 6.0 * _smooth_noise(rng, T, 2 * fps))
    R[:, jn["Tail"]] = R_h @ _ry(np.radians(0.6 * wag_amp * np.sin(wag_phase))) @ _rx(
        np.radians(tail_pitch))
    R[:, jn["Tail1"]] = (R[:, jn["Tail"]]
                         @ _ry(np.radians(0.6 * wag_amp * np.sin(wag_phase - 0.8)))
                         @ _rx(np.radians(0.3 * amp("tail_pitch_deg") * np.sin(tp))))
    R[:, jn["Tail1Site"]] = R[:, jn["Tail1"]]

    # --- 4. footholds
    offs = lengths
    nominal_body = {
        "LF": (0.5 * cfg.fore_track_cm, cfg.fore_ground_cm, cfg.fore_foot_ahead_cm),
        "RF": (-0.5 * cfg.fore_track_cm, cfg.fore_ground_cm, cfg.fore_foot_ahead_cm),
        "LH": (0.5 * cfg.hind_track_cm, cfg.hind_ground_cm, cfg.hind_foot_ahead_cm),
        "RH": (-0.5 * cfg.hind_track_cm, cfg.hind_ground_cm, cfg.hind_foot_ahead_cm),
    }
    clearance = amp("clearance_cm")
    noms = []
    for foot in FEET:
        x, y, zf = nominal_body[foot]
        nom = base + x * left + zf * fwd
        nom[:, 1] = y
        noms.append(nom)

    # --- 6. FK of the trunk (legs and scapulae below), then leg IK
    P = np.zeros((T, len(DOG_JOINTS), 3))
    P[:, 0] = hips_pos
    par = DOG_PARENTS
    leg_joints = {j for chain in LEG_CHAINS.values() for j in chain[:3]}

    def place(j: int) -> None:
        P[:, j] = P[:, par[j]] + np.einsum("tij,j->ti", R[:, par[j]], offs[j])

    for j in range(1, len(DOG_JOINTS)):
        name = DOG_JOINTS[j]
        if name in leg_joints or name.endswith("HandSite") or name.endswith("FootSite"):
            continue
        place(j)
    n_rest = np.array([1.0, 0.0, 0.0])
    tol = cfg.contact_tolerance_cm
    targets = np.zeros((T, 4, 3))
    for f, foot in enumerate(FEET):
        top, mid, low, site = (jn[n] for n in LEG_CHAINS[foot])
        fore = foot.endswith("F")
        lens = (L[mid], L[low], L[site])
        toe_rest = offs[site] / np.linalg.norm(offs[site])
        toe0 = np.einsum("tij,j->ti", _ry(heading), toe_rest)
        ph = phase[:, f]
        d_f = np.maximum(duty[:, f], 1e-3)
        swing_u = np.clip((ph - d_f) / np.maximum(1.0 - d_f, 1e-3), 0.0, 1.0)
        for it in range(cfg.ik_passes):
            s = _plan_feet(contacts[:, f], noms[f], clearance)
            if fore:      # scapula (Shoulder joint) turns to add reach when needed
                sh = par[top]
                scap = np.radians(8.0 * moving * np.cos(2 * np.pi * ph))
                scap = _scapula_reach(R_s1, P[:, sh], s, offs[top], scap, chain_f)
                R[:, sh] = R_s1 @ _rx(scap)
            place(top)                                  # Arm / UpLeg joint from its girdle
            a = P[:, top]
            # leg-plane normal: the body's lateral axis made perpendicular to the leg. (The
            # cross product of forward and the leg flips sign when a reaching fore leg
            # points along the body axis, twisting the joints by 180 deg in one frame.)
            lat = (R_s1 if fore else R_h)[:, :, 0]
            d = ik.normalize(s - a)
            normal = ik.normalize(lat - np.sum(lat * d, axis=-1, keepdims=True) * d)
            # toe bone direction: rest direction (yaw only) folded back during swing
            u_sw = np.where(contacts[:, f], 0.0, 1.0)
            fold = np.radians(95.0 if fore else 35.0) * np.sin(np.pi * swing_u) * u_sw * moving
            # a re-planned (shortened) swing ends the fold abruptly: spread it over 5 frames
            fold = uniform_filter1d(fold, size=5, mode="nearest")
            toe = ik.rotate_about(toe0, normal, fold)
            j1, j2, end = ik.three_bone(a, s, normal, lens, toe, bend=-1.0 if fore else 1.0)
            miss = contacts[:, f] & (np.linalg.norm(end - s, axis=-1) > tol)
            if not miss.any() or it == cfg.ik_passes - 1:
                break
            # out of reach at the ends of a stance: lift earlier / land later, replan
            c = contacts[:, f] & ~miss
            c = _drop_short(c, True, min_st)
            contacts[:, f] = _drop_short(c, False, min_sw)
        contacts[:, f] &= ~miss     # labels say planted only where the foot truly is
        targets[:, f] = s
        P[:, mid], P[:, low], P[:, site] = j1, j2, end
        for j, c in ((top, mid), (mid, low), (low, site)):
            R[:, j] = ik.frame_rotation(P[:, c] - P[:, j], normal, offs[c], n_rest)
        R[:, site] = R[:, low]
    # exact FK from the rotations (removes any drift; bone lengths exact)
    P2 = np.zeros_like(P)
    P2[:, 0] = hips_pos
    for j in range(1, len(DOG_JOINTS)):
        P2[:, j] = P2[:, par[j]] + np.einsum("tij,j->ti", R[:, par[j]], offs[j])
    grot = Q.q_from_matrix(R)
    motion = Motion.from_global(dog_skeleton(), fps, P2, grot, name="procedural_dog")

    label_idx = np.asarray([LABEL_NAMES.index(g.label) for g in gaits])[track.gait]
    lead = np.asarray([1 if g.name.endswith("_l") else 2 if g.name.endswith("_r") else 0
                       for g in gaits], dtype=np.int8)[track.gait]
    labels = GeneratedLabels(
        gait=label_idx.astype(np.int16), gait_names=LABEL_NAMES, lead=lead, phase=phase,
        contacts=contacts, duty=duty, stride_phase=phi, speed=v.copy(), turn=w_deg.copy(),
        heading=heading, gait_weights=wts)
    return motion, labels, targets


def generate(minutes: float = 25.0, seed: int = 0, config: GeneratorConfig | None = None,
             progress=None) -> GeneratedMotion:
    """Generate ``minutes`` of procedural dog motion (deterministic by ``seed``).

    ``progress``: optional callable ``progress(stage: str, fraction: float)``.
    """
    cfg = GeneratorConfig() if config is None else config
    if not minutes > 0:
        raise ValueError(f"generate: minutes must be positive, got {minutes}")
    T = max(int(round(minutes * 60.0 * cfg.fps)), 2)
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x90D]))
    if progress:
        progress("control program", 0.0)
    track = run_program(cfg.program, T, cfg.fps, rng, cfg.gaits)
    if progress:
        progress("synthesis", 0.3)
    motion, labels, _ = synthesize(track, cfg, rng)
    if progress:
        progress("done", 1.0)
    return GeneratedMotion(motion, labels, cfg, int(seed))
