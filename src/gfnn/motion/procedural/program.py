"""Random control program: speed / turn targets over time and the gait state machine.

The program is a sequence of random segments (stop, turn on the spot, locomote in a gait
at a speed with a turn rate, change gait at the same speed). Per frame a cheap scalar loop
(one float update per frame, no arrays) applies acceleration limits, the speed-dependent
turning envelope (sharp turns only when slow, ``gait_stats.md`` §1 / thesis fig. 4-4) and a
gait state machine with hysteresis: a gait is *chosen* inside its ``speed_range`` but
*kept* anywhere inside its wider ``keep_range``, and a requested gait change at the same
speed (walk <-> pace, pace <-> trot, trot <-> canter ...) is honoured when the speed lies in
both keep ranges. The gait is therefore not a function of (speed, turn rate).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from gfnn.motion.procedural.gaits import GAITS, Gait

__all__ = ["ProgramConfig", "ControlTrack", "run_program", "turn_envelope"]


@dataclass(frozen=True)
class ProgramConfig:
    """Knobs of the random control program (speeds cm/s, angles deg, times s)."""

    segment_s: tuple[float, float] = (1.5, 6.0)
    p_idle: float = 0.10
    p_turn_in_place: float = 0.06
    p_same_speed_switch: float = 0.18
    gait_weights: tuple[tuple[str, float], ...] = (
        ("walk", 0.26), ("pace", 0.22), ("trot", 0.2), ("canter", 0.11), ("gallop", 0.21))
    p_straight: float = 0.35
    turn_fraction: tuple[float, float] = (0.3, 1.0)   # squared, of the envelope
    accel_cm_s2: float = 250.0
    decel_cm_s2: float = 350.0
    turn_accel_deg_s2: float = 300.0
    min_dwell_s: float = 0.5
    idle_turn_deg_s: float = 12.0
    # turning envelope |omega|max(v) on trunk-centre speed (below the real p99/max)
    envelope_speed_cm_s: tuple[float, ...] = (0, 20, 40, 60, 85, 110, 150, 200, 300, 450)
    envelope_turn_deg_s: tuple[float, ...] = (200, 200, 170, 140, 110, 85, 55, 35, 30, 25)
    end_idle_s: float = 2.0
    start_idle_s: float = 1.0


def turn_envelope(cfg: ProgramConfig, speed_cm_s: np.ndarray | float) -> np.ndarray:
    """Largest |turn rate| (deg/s) allowed at ``speed_cm_s``."""
    return np.interp(speed_cm_s, cfg.envelope_speed_cm_s, cfg.envelope_turn_deg_s)


@dataclass
class ControlTrack:
    """Per-frame output of the program (T frames)."""

    speed: np.ndarray         # (T,) trunk-centre speed, cm/s
    turn: np.ndarray          # (T,) turn rate, deg/s (+ve = left)
    gait: np.ndarray          # (T,) int index into GAITS (internal names, leads apart)
    target_speed: np.ndarray  # (T,) program targets
    target_turn: np.ndarray
    segments: list[tuple[int, str, float, float]] = field(default_factory=list)


def _label_groups(gaits: tuple[Gait, ...]) -> dict[str, list[int]]:
    out: dict[str, list[int]] = {}
    for i, g in enumerate(gaits):
        out.setdefault(g.label, []).append(i)
    return out


def run_program(cfg: ProgramConfig, num_frames: int, fps: float, rng: np.random.Generator,
                gaits: tuple[Gait, ...] = GAITS) -> ControlTrack:
    """Run the random program for ``num_frames`` frames (deterministic given ``rng``)."""
    dt = 1.0 / fps
    groups = _label_groups(gaits)
    labels = [g.label for g in gaits]
    idle = groups["idle"][0]
    walk = groups["walk"][0]
    names = [n for n, _ in cfg.gait_weights]
    wts = np.asarray([w for _, w in cfg.gait_weights], dtype=np.float64)
    wts = wts / wts.sum()
    env_v = list(cfg.envelope_speed_cm_s)
    env_w = list(cfg.envelope_turn_deg_s)
    speed_lo = [g.speed_range[0] for g in gaits]
    speed_hi = [g.speed_range[1] for g in gaits]
    keep_lo = [g.keep_range[0] for g in gaits]
    keep_hi = [g.keep_range[1] for g in gaits]

    sp = np.zeros(num_frames)
    tr = np.zeros(num_frames)
    ga = np.zeros(num_frames, dtype=np.int64)
    tsp = np.zeros(num_frames)
    ttr = np.zeros(num_frames)
    segments: list[tuple[int, str, float, float]] = []

    start_idle = int(round(cfg.start_idle_s * fps))
    end_idle = num_frames - int(round(cfg.end_idle_s * fps))
    v = 0.0
    w = 0.0
    g = idle
    dwell = 0.0
    lead = 0  # 0 left, 1 right
    req_label = "idle"
    v_tgt = 0.0
    w_tgt = 0.0
    seg_end = start_idle
    segments.append((0, "idle", 0.0, 0.0))

    def pick_lead_variant(label: str) -> int:
        opts = groups[label]
        return opts[min(lead, len(opts) - 1)]

    for t in range(num_frames):
        if t >= seg_end and t < end_idle:
            dur = rng.uniform(*cfg.segment_s)
            seg_end = t + max(1, int(round(dur * fps)))
            r = rng.random()
            if r < cfg.p_idle:
                req_label, v_tgt, w_tgt = "idle", 0.0, 0.0
            elif r < cfg.p_idle + cfg.p_turn_in_place:
                req_label, v_tgt = "walk", 0.0
                w_tgt = float(rng.choice([-1.0, 1.0]) * rng.uniform(60.0, 170.0))
            elif r < cfg.p_idle + cfg.p_turn_in_place + cfg.p_same_speed_switch and v > 30:
                # change gait, keep the speed: any gait whose keep range holds v
                cands = [lab for lab in names
                         if any(keep_lo[i] <= v <= keep_hi[i] for i in groups[lab])
                         and lab != labels[g]]
                if cands:
                    req_label = str(rng.choice(cands))
                v_tgt = v
            else:
                req_label = str(rng.choice(names, p=wts))
                i0 = groups[req_label][0]
                v_tgt = float(rng.uniform(speed_lo[i0], speed_hi[i0]))
                if rng.random() < cfg.p_straight:
                    w_tgt = 0.0
                else:
                    frac = rng.uniform(*cfg.turn_fraction)
                    env_t = _interp(v_tgt, env_v, env_w)
                    w_tgt = float(rng.choice([-1.0, 1.0]) * frac * frac * env_t * 1.15)
            if req_label in ("canter", "gallop") and labels[g] not in ("canter", "gallop"):
                lead = int(rng.integers(0, 2))
            segments.append((t, req_label, v_tgt, w_tgt))
        if t == end_idle:
            req_label, v_tgt, w_tgt = "idle", 0.0, 0.0
            seg_end = num_frames
            segments.append((t, "idle", 0.0, 0.0))

        # speed and turn dynamics (acceleration limits, turning envelope)
        dv = v_tgt - v
        v += min(max(dv, -cfg.decel_cm_s2 * dt), cfg.accel_cm_s2 * dt)
        env = _interp(v, env_v, env_w)
        wt = min(max(w_tgt, -env), env)
        dw = wt - w
        w += min(max(dw, -cfg.turn_accel_deg_s2 * dt), cfg.turn_accel_deg_s2 * dt)
        w = min(max(w, -env), env)

        # gait state machine with hysteresis
        dwell += dt
        turning = abs(w) > cfg.idle_turn_deg_s
        new = g
        if g == idle:
            if v > keep_hi[idle] or turning or (req_label != "idle" and v > speed_hi[idle]):
                new = -1
        else:
            lo = 0.0 if (g == walk and turning) else keep_lo[g]
            if not (lo <= v <= keep_hi[g]):
                new = -1
            elif req_label == "idle" and v < speed_hi[idle] and not turning:
                new = idle
            elif (req_label != labels[g] and req_label != "idle" and dwell > cfg.min_dwell_s):
                j = pick_lead_variant(req_label)
                jlo = 0.0 if (j == walk and turning) else keep_lo[j]
                if jlo <= v <= keep_hi[j]:
                    new = j
        if new == -1:
            if v <= speed_hi[idle] and not turning:
                new = idle
            else:
                j = pick_lead_variant(req_label) if req_label != "idle" else walk
                if speed_lo[j] <= v <= speed_hi[j] or (j == walk and v <= speed_hi[j]):
                    new = j
                else:
                    # nearest gait (by chosen speed range) to the current speed
                    best, bd = walk, 1e9
                    for lab in names:
                        i = pick_lead_variant(lab)
                        d = max(speed_lo[i] - v, v - speed_hi[i], 0.0)
                        if lab == "walk":
                            d = max(v - speed_hi[i], 0.0)
                        if d < bd:
                            best, bd = i, d
                    new = best
        if new != g:
            if labels[new] in ("canter", "gallop") and labels[g] not in ("canter", "gallop"):
                lead = int(rng.integers(0, 2))
                new = pick_lead_variant(labels[new])
            g = new
            dwell = 0.0
        sp[t], tr[t], ga[t], tsp[t], ttr[t] = v, w, g, v_tgt, w_tgt
    return ControlTrack(sp, tr, ga, tsp, ttr, segments)


def _interp(x: float, xs: list[float], ys: list[float]) -> float:
    if x <= xs[0]:
        return ys[0]
    for k in range(1, len(xs)):
        if x <= xs[k]:
            a = (x - xs[k - 1]) / (xs[k] - xs[k - 1])
            return ys[k - 1] + a * (ys[k] - ys[k - 1])
    return ys[-1]


def steady_track(gait: str, speed_cm_s: float, seconds: float, fps: float = 24.0,
                 turn_deg_s: float = 0.0, ramp_s: float = 1.0,
                 gaits: tuple[Gait, ...] = GAITS) -> ControlTrack:
    """A constant-gait track (idle for ``ramp_s``, then ``gait`` at constant speed/turn).

    For tests and figures: every frame after the ramp is labelled ``gait`` (an internal
    name such as ``trot`` or ``gallop_l``).
    """
    names = [g.name for g in gaits]
    if gait not in names:
        raise KeyError(f"steady_track: unknown gait {gait!r}; known: {names}")
    T = int(round(seconds * fps))
    n0 = min(int(round(ramp_s * fps)), T)
    t = np.arange(T) / fps
    sp = np.clip((t - ramp_s + 0.5) / 0.5, 0.0, 1.0) * speed_cm_s
    ga = np.full(T, names.index(gait), dtype=np.int64)
    ga[:n0] = names.index("idle")
    tr = np.where(t >= ramp_s, turn_deg_s, 0.0)
    return ControlTrack(sp, tr, ga, sp.copy(), tr.copy(), [(0, "idle", 0.0, 0.0),
                                                          (n0, gait, speed_cm_s, turn_deg_s)])
