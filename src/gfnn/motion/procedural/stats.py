"""Gait statistics of any quadruped clip, by the method of the real-dog reference.

Reproduces, as code, the method section of ``../shared/data/dog/stats/gait_stats.md``
(the realism targets of issue 4; thesis §4.2 footfall patterns, fig. 4-1, and the
speed/turn observation of fig. 4-4) so that generated and real motion are measured the
same way. Works on global joint positions ``(T, J, 3)`` in centimetres, y up, with the dog
joint names (Hips, Spine1, *HandSite, *FootSite, ...), at any frame rate: every window
given in frames at 60 fps by the reference is converted to seconds.

Outputs mirror the keys of ``gait_stats.json`` (``per_gait``, ``speed_turn``,
``bone_lengths_m``, ``body_dims``) and its units (speeds cm/s, stride length m, Hips
amplitudes m, angles deg).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from scipy.ndimage import uniform_filter1d

__all__ = ["StatsParams", "clip_stats", "pooled_stats", "motion_stats", "FOOT_SITES"]

FOOT_SITES = {"LF": "LeftHandSite", "RF": "RightHandSite", "LH": "LeftFootSite",
              "RH": "RightFootSite"}
_FEET = ("LF", "RF", "LH", "RH")
SPEED_BINS = (0, 10, 25, 50, 75, 100, 150, 200, 300, 600)
GAIT_ORDER = ("walk", "pace", "trot", "walk_DS", "canter/gallop", "irregular")


@dataclass(frozen=True)
class StatsParams:
    """The reference method's parameters (``gait_stats.json`` ``params``), in seconds."""

    smoothing_s: float = 31 / 60
    upright_min_height_cm: float = 30.0
    upright_min_run_s: float = 0.5
    ground_percentile: float = 1.0
    contact_height_cm: float = 3.0
    contact_speed_abs_cm_s: float = 15.0
    contact_speed_rel_body: float = 0.5
    foot_smoothing_s: float = 3 / 60
    contact_gap_fill_s: float = 2 / 60
    contact_min_s: float = 2 / 60
    stride_min_s: float = 0.2
    stride_max_s: float = 1.5
    stride_min_speed_cm_s: float = 20.0
    stride_max_hips_height_cm: float = 60.0
    window_shift_frac: float = 0.15
    symmetric_tol: float = 0.125
    pair_in_phase_tol: float = 0.1
    gallop_max_mean_duty: float = 0.4
    gallop_min_flight: float = 0.05


def _frames(seconds: float, fps: float, odd: bool = False) -> int:
    n = max(1, int(round(seconds * fps)))
    if odd and n % 2 == 0:
        n += 1
    return n


def _box(x: np.ndarray, n: int) -> np.ndarray:
    return uniform_filter1d(x, n, axis=0, mode="nearest") if n > 1 else x


def _runs(b: np.ndarray):
    n = b.shape[0]
    if n == 0:
        return np.zeros(0, int), np.zeros(0, int), np.zeros(0, bool)
    change = np.flatnonzero(b[1:] != b[:-1]) + 1
    starts = np.concatenate([[0], change])
    lengths = np.diff(np.concatenate([starts, [n]]))
    return starts, lengths, b[starts]


def _set_runs(b: np.ndarray, value: bool, max_len: int, interior_only: bool) -> np.ndarray:
    """Flip runs of ``value`` with length <= max_len."""
    starts, lengths, vals = _runs(b)
    flip = (vals == value) & (lengths <= max_len)
    if interior_only and flip.size:
        flip[0] = flip[-1] = False
    out = b.copy()
    out[np.repeat(flip, lengths)] = not value
    return out


def _circ_mean(x: np.ndarray) -> tuple[float, float]:
    if len(x) == 0:
        return float("nan"), float("nan")
    z = np.exp(2j * np.pi * np.asarray(x)).mean()
    r = min(abs(z), 1.0)
    sd = np.sqrt(-2 * np.log(max(r, 1e-12))) / (2 * np.pi)
    return float((np.angle(z) / (2 * np.pi)) % 1.0), float(sd)


def _pct(x) -> dict:
    x = np.asarray(x, dtype=np.float64)
    if x.size == 0:
        return {"n": 0}
    out = {f"p{p}": float(np.percentile(x, p)) for p in (0, 5, 25, 50, 75, 95, 100)}
    out.update(mean=float(x.mean()), sd=float(x.std()), n=int(x.size))
    return out


def _msd(x) -> dict:
    x = np.asarray(x, dtype=np.float64)
    return {"mean": float(x.mean()) if x.size else float("nan"),
            "sd": float(x.std()) if x.size else float("nan"), "n": int(x.size)}


def _half_p2p(x: np.ndarray) -> float:
    t = np.arange(x.shape[0])
    if x.shape[0] < 3:
        return 0.0
    a, b = np.polyfit(t, x, 1)
    r = x - (a * t + b)
    return float(0.5 * (r.max() - r.min()))


def _wrap_deg(a: np.ndarray) -> np.ndarray:
    return (a + 180.0) % 360.0 - 180.0


def _pitch(v: np.ndarray) -> np.ndarray:
    return np.degrees(np.arctan2(v[..., 1], np.linalg.norm(v[..., [0, 2]], axis=-1)))


def _yaw(v: np.ndarray) -> np.ndarray:
    return np.arctan2(v[..., 0], v[..., 2])


# ----------------------------------------------------------------------------- one clip
def clip_stats(pos: np.ndarray, names: list[str], fps: float,
               params: StatsParams | None = None) -> dict:
    """Per-frame signals and per-stride statistics of one clip (positions in cm)."""
    p = StatsParams() if params is None else params
    pos = np.asarray(pos, dtype=np.float64)
    T = pos.shape[0]
    j = {n: i for i, n in enumerate(names)}
    hips = pos[:, j["Hips"]]
    spine1 = pos[:, j["Spine1"]]
    w_s = _frames(p.smoothing_s, fps, odd=True)
    # upright mask
    up = (hips[:, 1] >= p.upright_min_height_cm) & (spine1[:, 1] >= p.upright_min_height_cm)
    up = _set_runs(up, True, _frames(p.upright_min_run_s, fps) - 1, interior_only=False)
    # root speed and trunk-centre speed
    vel = np.gradient(hips[:, [0, 2]], axis=0) * fps
    speed = np.linalg.norm(_box(vel, w_s), axis=-1)
    trunk = pos[:, [j["LeftUpLeg"], j["RightUpLeg"], j["LeftArm"], j["RightArm"]]].mean(axis=1)
    tspeed = np.linalg.norm(_box(np.gradient(trunk[:, [0, 2]], axis=0) * fps, w_s), axis=-1)
    # heading and turn rate
    hv = spine1 - hips
    heading = np.unwrap(_yaw(hv))
    turn = np.degrees(np.gradient(_box(heading, w_s)) * fps)
    # contacts
    w_f = _frames(p.foot_smoothing_s, fps, odd=True)
    gap = int(round(p.contact_gap_fill_s * fps))
    cmin = int(round(p.contact_min_s * fps))
    contacts = np.zeros((T, 4), dtype=bool)
    ground = {}
    for f, foot in enumerate(_FEET):
        s = pos[:, j[FOOT_SITES[foot]]]
        g = float(np.percentile(s[up, 1], p.ground_percentile)) if up.any() else 0.0
        ground[foot] = g
        fs = np.linalg.norm(np.gradient(_box(s, w_f), axis=0) * fps, axis=-1)
        thr = np.maximum(p.contact_speed_abs_cm_s, p.contact_speed_rel_body * speed)
        c = (s[:, 1] < g + p.contact_height_cm) & (fs < thr) & up
        if gap > 0:
            c = _set_runs(c, False, gap, interior_only=True)
        if cmin > 1:
            c = _set_runs(c, True, cmin - 1, interior_only=False)
        contacts[:, f] = c
    # events (not censored: previous frame upright too)
    prev_up = np.concatenate([[False], up[:-1]])
    nxt_up = np.concatenate([up[1:], [False]])
    prev_c = np.vstack([np.zeros((1, 4), bool), contacts[:-1]])
    nxt_c = np.vstack([contacts[1:], np.zeros((1, 4), bool)])
    td = contacts & ~prev_c & (up & prev_up)[:, None]
    lo = contacts & ~nxt_c & (up & nxt_up)[:, None]
    td_idx = [np.flatnonzero(td[:, f]) for f in range(4)]
    lo_idx = [np.flatnonzero(lo[:, f]) for f in range(4)]

    strides = []
    rejects: dict[str, int] = {}
    lh = td_idx[2]
    for k in range(len(lh) - 1):
        t0, t1 = int(lh[k]), int(lh[k + 1])
        dur = (t1 - t0) / fps
        reason = None
        if not p.stride_min_s <= dur <= p.stride_max_s:
            reason = "duration"
        elif not up[t0:t1 + 1].all():
            reason = "not_upright"
        elif hips[t0:t1, 1].max() >= p.stride_max_hips_height_cm:
            reason = "rearing"
        elif speed[t0:t1].mean() < p.stride_min_speed_cm_s:
            reason = "slow"
        elif np.count_nonzero((lo_idx[2] >= t0) & (lo_idx[2] < t1)) != 1:
            reason = "LH_liftoffs"
        phases = {"LH": 0.0}
        if reason is None:
            n_fr = t1 - t0
            for f, foot in ((0, "LF"), (1, "RF"), (3, "RH")):
                found = None
                for shift in (0.0, p.window_shift_frac, -p.window_shift_frac):
                    a = t0 + shift * n_fr
                    b = t1 + shift * n_fr
                    sel = td_idx[f][(td_idx[f] >= a) & (td_idx[f] < b)]
                    if sel.size == 1:
                        found = int(sel[0])
                        break
                if found is None:
                    reason = f"{foot}_touchdowns"
                    break
                phases[foot] = ((found - t0) / n_fr) % 1.0
        if reason is not None:
            rejects[reason] = rejects.get(reason, 0) + 1
            continue
        seg = contacts[t0:t1]
        duty = {foot: float(seg[:, f].mean()) for f, foot in enumerate(_FEET)}
        nd = seg.sum(axis=1)
        support = {str(i): float((nd == i).mean()) for i in range(5)}
        v = float(speed[t0:t1].mean())
        strides.append({
            "t0": t0, "t1": t1, "duration_s": dur, "freq_hz": 1.0 / dur, "speed_cm_s": v,
            "stride_length_m": v * dur / 100.0, "duty": duty, "phase": phases,
            "support": support, "flight": support["0"],
            "secondary": _secondary(pos, j, heading, t0, t1, fps),
        })
    for s in strides:
        s["gait"], s["subtype"], s["limb_phase"] = _classify(s, p)
    return {"fps": fps, "frames": T, "upright": up, "speed": speed, "trunk_speed": tspeed,
            "turn": turn, "heading": heading, "contacts": contacts, "ground_cm": ground,
            "strides": strides, "rejects": rejects, "n_lh_cycles": max(len(lh) - 1, 0),
            "pos": pos, "names": list(names)}


def _secondary(pos, j, heading, t0, t1, fps) -> dict:
    sl = slice(t0, t1 + 1)
    hips = pos[sl, j["Hips"]]
    h = heading[sl]
    chord = hips[-1, [0, 2]] - hips[0, [0, 2]]
    cn = np.linalg.norm(chord)
    if cn > 1e-6:
        nrm = np.array([-chord[1], chord[0]]) / cn
        lat = (hips[:, [0, 2]] - hips[0, [0, 2]]) @ nrm
    else:
        lat = np.zeros(hips.shape[0])

    def seg(a, b):
        return pos[sl, j[b]] - pos[sl, j[a]]

    def yaw_rel(v):
        return _wrap_deg(np.degrees(_yaw(v) - h))

    def roll(a, b):
        v = pos[sl, j[a]] - pos[sl, j[b]]
        return np.degrees(np.arctan2(v[:, 1], np.linalg.norm(v[:, [0, 2]], axis=-1)))

    y = hips[:, 1]
    n = y.shape[0] - 1
    yy = y[:n] - np.polyval(np.polyfit(np.arange(n), y[:n], 1), np.arange(n))
    spec = np.abs(np.fft.rfft(yy)) * 2 / max(n, 1)
    head = seg("Head", "HeadSite")
    tail = seg("Tail", "Tail1Site")
    return {
        "hips_vert_amp": _half_p2p(y) / 100.0,
        "hips_lat_amp": _half_p2p(lat) / 100.0,
        "head_pitch_amp": _half_p2p(_pitch(head)),
        "head_yaw_amp": _half_p2p(np.unwrap(np.radians(yaw_rel(head))) * 180 / np.pi),
        "neck_pitch_amp": _half_p2p(_pitch(seg("Neck", "Head"))),
        "tail_yaw_amp": _half_p2p(np.unwrap(np.radians(yaw_rel(tail))) * 180 / np.pi),
        "tail_pitch_amp": _half_p2p(_pitch(tail)),
        "trunk_pitch_amp": _half_p2p(_pitch(seg("Hips", "Spine1"))),
        "pelvis_roll_amp": _half_p2p(roll("LeftUpLeg", "RightUpLeg")),
        "shoulder_roll_amp": _half_p2p(roll("LeftArm", "RightArm")),
        "head_pitch_mean": float(_pitch(head).mean()),
        "tail_pitch_mean": float(_pitch(tail).mean()),
        "hips_height_mean": float(y.mean()) / 100.0,
        "hips_vert_h1_cm": float(spec[1]) if spec.size > 1 else 0.0,
        "hips_vert_h2_cm": float(spec[2]) if spec.size > 2 else 0.0,
    }


def _cdist(a: float, b: float) -> float:
    d = abs(a - b) % 1.0
    return min(d, 1.0 - d)


def _classify(s: dict, p: StatsParams) -> tuple[str, str, float]:
    ph = s["phase"]
    lp, _ = _circ_mean(np.array([ph["LF"], (ph["RF"] - ph["RH"]) % 1.0]))
    sym = (abs(ph["RH"] - 0.5) <= p.symmetric_tol
           and abs(((ph["RF"] - ph["LF"]) % 1.0) - 0.5) <= p.symmetric_tol)
    if sym:
        if lp < 0.125 or lp > 0.875:
            return "pace", "pace", lp
        if lp < 0.375:
            return "walk", "lateral-sequence walk", lp
        if lp < 0.625:
            return "trot", "trot", lp
        return "walk_DS", "diagonal-sequence walk", lp
    tol = p.pair_in_phase_tol
    hind_pair = _cdist(0.0, ph["RH"]) <= tol
    fore_pair = _cdist(ph["LF"], ph["RF"]) <= tol
    diag = _cdist(0.0, ph["RF"]) <= tol or _cdist(ph["RH"], ph["LF"]) <= tol
    if hind_pair and fore_pair:
        sub = "bound"
    elif hind_pair or fore_pair:
        sub = "half-bound"
    elif diag:
        sub = "canter"
    else:
        # hind lead = the hind that lands second; rotary if the first fore to land after
        # it is on the same side as the hind lead
        hind_lead = "LH" if ph["RH"] > 0.5 else "RH"
        t_lead = 0.0 if hind_lead == "LH" else ph["RH"]
        first_fore = min(("LF", "RF"), key=lambda f: (ph[f] - t_lead) % 1.0)
        sub = "rotary gallop" if first_fore[0] == hind_lead[0] else "transverse gallop"
    mean_duty = float(np.mean(list(s["duty"].values())))
    if mean_duty >= p.gallop_max_mean_duty and s["flight"] < p.gallop_min_flight:
        return "irregular", f"irregular ({sub} pattern)", lp
    return "canter/gallop", sub, lp


# ----------------------------------------------------------------------------- pooling
def _fit(v: np.ndarray, y: np.ndarray) -> dict:
    from scipy.stats import theilslopes

    if v.size < 3 or np.ptp(v) < 1e-9:
        return {"n": int(v.size)}
    b, a = np.polyfit(v, y, 1)
    r2 = 1.0 - np.sum((y - (a + b * v)) ** 2) / max(np.sum((y - y.mean()) ** 2), 1e-12)
    ts = theilslopes(y, v)
    return {"model": "y = a + b * v_m_s", "a": float(a), "b": float(b), "r2": float(r2),
            "theil_sen_a": float(ts[1]), "theil_sen_b": float(ts[0]), "n": int(v.size)}


def pooled_stats(clips: list[dict]) -> dict:
    """Pool clips as the reference does: per-gait stride tables, speed/turn envelopes,
    secondary-motion amplitudes, body dimensions."""
    strides = [s for c in clips for s in c["strides"]]
    per_gait = {}
    for g in GAIT_ORDER:
        ss = [s for s in strides if s["gait"] == g]
        if not ss:
            continue
        v = np.array([s["speed_cm_s"] for s in ss])
        f = np.array([s["freq_hz"] for s in ss])
        ln = np.array([s["stride_length_m"] for s in ss])
        duty = {ft: _msd([s["duty"][ft] for s in ss]) for ft in _FEET}
        fore = [(s["duty"]["LF"] + s["duty"]["RF"]) / 2 for s in ss]
        hind = [(s["duty"]["LH"] + s["duty"]["RH"]) / 2 for s in ss]
        lpm, lps = _circ_mean(np.array([s["limb_phase"] for s in ss]))
        ph = {}
        for ft in ("RH", "LF", "RF"):
            m, sd = _circ_mean(np.array([s["phase"][ft] for s in ss]))
            ph[ft] = {"circ_mean": m, "circ_sd": sd}
        sub: dict[str, int] = {}
        for s in ss:
            sub[s["subtype"]] = sub.get(s["subtype"], 0) + 1
        sec_keys = ss[0]["secondary"].keys()
        per_gait[g] = {
            "n": len(ss), "speed_cm_s": _pct(v), "stride_freq_hz": _pct(f),
            "stride_length_m": _pct(ln), "duty": duty, "duty_fore": _msd(fore),
            "duty_hind": _msd(hind), "limb_phase": {"circ_mean": lpm, "circ_sd": lps},
            "phase_rel_LH": ph,
            "support_fraction": {str(i): float(np.mean([s["support"][str(i)] for s in ss]))
                                 for i in range(5)},
            "flight_fraction": float(np.mean([s["flight"] for s in ss])),
            "subtypes": sub,
            "freq_vs_speed_fit": _fit(v / 100.0, f),
            "stride_length_vs_speed_fit": _fit(v / 100.0, ln),
            "secondary": {k: _msd([s["secondary"][k] for s in ss]) for k in sec_keys},
        }
    rejects: dict[str, int] = {}
    for c in clips:
        for k, n in c["rejects"].items():
            rejects[k] = rejects.get(k, 0) + n
    gait = {"n_strides_total": sum(c["n_lh_cycles"] for c in clips), "n_valid": len(strides),
            "reject_reason_counts": rejects, "per_gait": per_gait,
            "speed_range_overlaps": _overlaps(per_gait),
            "gait_mix_by_speed_bin": _gait_mix(strides)}
    return {"gait": gait, "speed_turn": _speed_turn(clips, "speed"),
            "speed_turn_trunk_centre_speed": _speed_turn(clips, "trunk_speed"),
            "bone_lengths_m": _bones(clips), "body_dims": _body(clips)}


def _overlaps(per_gait: dict) -> dict:
    out = {}
    gs = [g for g in GAIT_ORDER if g in per_gait]
    for i, a in enumerate(gs):
        for b in gs[i + 1:]:
            sa, sb = per_gait[a]["speed_cm_s"], per_gait[b]["speed_cm_s"]
            r = {}
            for lo, hi, key in (("p5", "p95", "p5_p95"), ("p0", "p100", "min_max")):
                lo_v, hi_v = max(sa[lo], sb[lo]), min(sa[hi], sb[hi])
                r[key] = [lo_v, hi_v] if lo_v < hi_v else None
            out[f"{a}|{b}"] = r
    return out


def _gait_mix(strides: list[dict]) -> list[dict]:
    edges = (0, 50, 75, 100, 125, 150, 175, 200, 250, 300, 400, 600)
    out = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        ss = [s for s in strides if lo <= s["speed_cm_s"] < hi]
        out.append({"speed_bin_cm_s": [lo, hi], "n": len(ss),
                    **{g: sum(s["gait"] == g for s in ss) for g in GAIT_ORDER}})
    return out


def _speed_turn(clips: list[dict], key: str) -> dict:
    sp = np.concatenate([c[key][c["upright"]] for c in clips])
    tr = np.abs(np.concatenate([c["turn"][c["upright"]] for c in clips]))
    bins = []
    for lo, hi in zip(SPEED_BINS[:-1], SPEED_BINS[1:]):
        m = (sp >= lo) & (sp < hi)
        b = {"speed_bin_cm_s": [lo, hi], "n": int(m.sum())}
        if m.any():
            x = tr[m]
            b.update({f"abs_turn_p{q}": float(np.percentile(x, q)) for q in (50, 90, 95, 99)})
            b["abs_turn_p100"] = float(x.max())
            b["frac_abs_turn_gt_90"] = float((x > 90).mean())
            mv = m & (tr > 1.0)
            if mv.any():
                rad = sp[mv] / 100.0 / np.radians(tr[mv])
                b["turn_radius_m_p5"] = float(np.percentile(rad, 5))
        bins.append(b)
    moving = sp > 20
    from scipy.stats import spearmanr

    rho = float(spearmanr(sp[moving], tr[moving])[0]) if moving.sum() > 3 else float("nan")
    fast = tr > 90
    return {"n_frames": int(sp.size), "speed_cm_s": _pct(sp), "abs_turn_deg_s": _pct(tr),
            "abs_turn_by_speed_bin": bins, "spearman_speed_vs_abs_turn_moving": rho,
            "speed_cm_s_when_abs_turn_gt_90": _pct(sp[fast])}


def _bones(clips: list[dict]) -> dict:
    c = clips[0]
    names = c["names"]
    from gfnn.motion.procedural.skeleton_dog import DOG_PARENTS

    out = {}
    for i in range(1, len(names)):
        par = DOG_PARENTS[i] if len(names) == len(DOG_PARENTS) else None
        if par is None:
            continue
        ln = np.concatenate([np.linalg.norm(k["pos"][:, i] - k["pos"][:, par], axis=-1)
                             for k in clips]) / 100.0
        out[f"{names[par]}->{names[i]}"] = {"mean": float(ln.mean()), "sd": float(ln.std())}
    return out


def _body(clips: list[dict]) -> dict:
    res = {"standing": {}, "locomotion": {}}
    for mode in res:
        rows: dict[str, list[np.ndarray]] = {}
        for c in clips:
            j = {n: i for i, n in enumerate(c["names"])}
            P = c["pos"]
            if mode == "standing":
                m = c["upright"] & (c["speed"] < 5) & c["contacts"].all(axis=1)
            else:
                m = c["upright"] & (c["speed"] >= 20)
            if not m.any():
                continue
            q = {
                "Hips": P[m, j["Hips"], 1], "Spine1": P[m, j["Spine1"], 1],
                "Neck": P[m, j["Neck"], 1], "Head": P[m, j["Head"], 1],
                "Tail": P[m, j["Tail"], 1],
                "withers(Shoulder joints, mean L/R)":
                    P[m][:, [j["LeftShoulder"], j["RightShoulder"]], 1].mean(1),
                "shoulder_joint(Arm, mean L/R)":
                    P[m][:, [j["LeftArm"], j["RightArm"]], 1].mean(1),
                "hip_joint(UpLeg, mean L/R)":
                    P[m][:, [j["LeftUpLeg"], j["RightUpLeg"]], 1].mean(1),
            }
            hipc = P[m][:, [j["LeftUpLeg"], j["RightUpLeg"]]].mean(1)
            shc = P[m][:, [j["LeftArm"], j["RightArm"]]].mean(1)
            q["trunk_length_hipjoint_to_shoulderjoint_3d"] = np.linalg.norm(shc - hipc, axis=-1)
            q["shoulder_width(Arm-Arm)"] = np.linalg.norm(
                P[m, j["LeftArm"]] - P[m, j["RightArm"]], axis=-1)
            q["hip_width(UpLeg-UpLeg)"] = np.linalg.norm(
                P[m, j["LeftUpLeg"]] - P[m, j["RightUpLeg"]], axis=-1)
            for k, v in q.items():
                rows.setdefault(k, []).append(v)
        res[mode] = {k: _msd(np.concatenate(v) / 100.0) for k, v in rows.items()}
    return res


def motion_stats(motion, params: StatsParams | None = None) -> dict:
    """Pooled statistics of one :class:`gfnn.motion.Motion` (positions taken in cm)."""
    c = clip_stats(motion.global_positions(), motion.skeleton.names, motion.fps, params)
    return pooled_stats([c])


def params_dict(params: StatsParams | None = None) -> dict:
    return asdict(StatsParams() if params is None else params)
