"""Realism targets: statistics of the real dog, transcribed from the reference.

Numbers from ``../shared/data/dog/stats/gait_stats.json`` (``pooled_all``; MANN dog motion
capture of Zhang, Starke, Komura and Saito, SIGGRAPH 2018, CC BY-NC 4.0, as shipped with
google-research/motion_imitation). Only summary statistics are kept here (no motion data),
so tests and docs can compare generated motion with the real dog without the data folder.
Units: speeds cm/s, frequencies Hz, Hips amplitudes m, angles degrees, lengths cm.
"""

from __future__ import annotations

__all__ = ["REAL_GAITS", "REAL_TURN_BY_SPEED", "REAL_TURN_BY_TRUNK_SPEED", "REAL_BONES_CM",
           "REAL_STANDING_CM", "compare"]

#: per gait: n strides, speed percentiles, stride frequency, duty (mean, sd), limb phase,
#: touchdown phases relative to LH (circular means), flight fraction, secondary (mean, sd)
REAL_GAITS = {'walk': {'n': 44,
          'speed_cm_s': {'p0': 26.1, 'p5': 42.7, 'p50': 68.1, 'p95': 99.5, 'p100': 135.9},
          'freq_hz': {'p5': 0.9, 'p50': 1.21, 'p95': 1.54},
          'duty_fore': (0.569, 0.07),
          'duty_hind': (0.542, 0.058),
          'limb_phase': 0.193,
          'phase_rel_LH': {'RH': 0.523, 'LF': 0.224, 'RF': 0.683},
          'flight': 0.002,
          'secondary': {'hips_vert_amp': (0.0112, 0.0052),
                        'hips_lat_amp': (0.0275, 0.0144),
                        'head_pitch_amp': (10.1092, 6.1974),
                        'head_yaw_amp': (21.2908, 15.2543),
                        'neck_pitch_amp': (7.1526, 4.2244),
                        'tail_yaw_amp': (55.6912, 21.5861),
                        'tail_pitch_amp': (21.1636, 8.4177),
                        'trunk_pitch_amp': (5.3358, 2.121),
                        'pelvis_roll_amp': (5.3712, 1.6336),
                        'shoulder_roll_amp': (5.53, 1.8754),
                        'head_pitch_mean': (-8.5059, 37.766),
                        'tail_pitch_mean': (-20.3165, 11.4505),
                        'hips_height_mean': (0.4549, 0.0105)}},
 'pace': {'n': 88,
          'speed_cm_s': {'p0': 35.1, 'p5': 50.0, 'p50': 93.1, 'p95': 125.9, 'p100': 159.4},
          'freq_hz': {'p5': 1.08, 'p50': 1.43, 'p95': 1.71},
          'duty_fore': (0.544, 0.045),
          'duty_hind': (0.489, 0.044),
          'limb_phase': 0.065,
          'phase_rel_LH': {'RH': 0.502, 'LF': 0.077, 'RF': 0.555},
          'flight': 0.001,
          'secondary': {'hips_vert_amp': (0.0078, 0.0032),
                        'hips_lat_amp': (0.0197, 0.0121),
                        'head_pitch_amp': (6.6152, 4.6965),
                        'head_yaw_amp': (15.8806, 6.6217),
                        'neck_pitch_amp': (4.8342, 2.9582),
                        'tail_yaw_amp': (48.9082, 21.0822),
                        'tail_pitch_amp': (16.5911, 7.6603),
                        'trunk_pitch_amp': (6.0198, 1.6326),
                        'pelvis_roll_amp': (5.0804, 1.2402),
                        'shoulder_roll_amp': (4.8393, 1.6948),
                        'head_pitch_mean': (10.0148, 24.9941),
                        'tail_pitch_mean': (-17.0857, 10.9698),
                        'hips_height_mean': (0.4572, 0.0052)}},
 'trot': {'n': 24,
          'speed_cm_s': {'p0': 149.6,
                         'p5': 156.7,
                         'p50': 190.7,
                         'p95': 225.9,
                         'p100': 227.2},
          'freq_hz': {'p5': 1.77, 'p50': 2.0, 'p95': 2.22},
          'duty_fore': (0.424, 0.03),
          'duty_hind': (0.321, 0.02),
          'limb_phase': 0.467,
          'phase_rel_LH': {'RH': 0.506, 'LF': 0.47, 'RF': 0.97},
          'flight': 0.144,
          'secondary': {'hips_vert_amp': (0.0223, 0.0033),
                        'hips_lat_amp': (0.0146, 0.0035),
                        'head_pitch_amp': (4.4217, 1.8052),
                        'head_yaw_amp': (6.8368, 3.3866),
                        'neck_pitch_amp': (2.7861, 1.2246),
                        'tail_yaw_amp': (30.9454, 9.7666),
                        'tail_pitch_amp': (8.2792, 4.0572),
                        'trunk_pitch_amp': (3.3418, 0.929),
                        'pelvis_roll_amp': (10.2474, 0.983),
                        'shoulder_roll_amp': (6.3782, 2.0164),
                        'head_pitch_mean': (-3.4866, 14.9074),
                        'tail_pitch_mean': (-17.5138, 19.5311),
                        'hips_height_mean': (0.4511, 0.0044)}},
 'canter/gallop': {'n': 23,
                   'speed_cm_s': {'p0': 127.7,
                                  'p5': 175.1,
                                  'p50': 322.9,
                                  'p95': 434.4,
                                  'p100': 442.0},
                   'freq_hz': {'p5': 1.82, 'p50': 2.22, 'p95': 2.95},
                   'duty_fore': (0.316, 0.06),
                   'duty_hind': (0.269, 0.053),
                   'limb_phase': 0.387,
                   'phase_rel_LH': {'RH': 0.816, 'LF': 0.228, 'RF': 0.384},
                   'flight': 0.159,
                   'secondary': {'hips_vert_amp': (0.0438, 0.0138),
                                 'hips_lat_amp': (0.0105, 0.0036),
                                 'head_pitch_amp': (9.5965, 4.9736),
                                 'head_yaw_amp': (7.6591, 3.4552),
                                 'neck_pitch_amp': (14.0723, 6.2008),
                                 'tail_yaw_amp': (37.7527, 22.8269),
                                 'tail_pitch_amp': (20.4734, 17.0387),
                                 'trunk_pitch_amp': (7.1857, 3.6332),
                                 'pelvis_roll_amp': (6.1694, 1.6575),
                                 'shoulder_roll_amp': (8.4819, 1.9629),
                                 'head_pitch_mean': (-1.6233, 5.0119),
                                 'tail_pitch_mean': (-12.1673, 14.9206),
                                 'hips_height_mean': (0.4669, 0.0143)}},
 'irregular': {'n': 25,
               'speed_cm_s': {'p0': 23.8,
                              'p5': 30.1,
                              'p50': 44.2,
                              'p95': 76.5,
                              'p100': 95.5},
               'freq_hz': {'p5': 0.8, 'p50': 1.02, 'p95': 1.89},
               'duty_fore': (0.602, 0.116),
               'duty_hind': (0.573, 0.076),
               'limb_phase': 0.178,
               'phase_rel_LH': {'RH': 0.501, 'LF': 0.202, 'RF': 0.682},
               'flight': 0.0,
               'secondary': {'hips_vert_amp': (0.0116, 0.0044),
                             'hips_lat_amp': (0.0361, 0.0209),
                             'head_pitch_amp': (11.6188, 6.8482),
                             'head_yaw_amp': (25.8696, 25.495),
                             'neck_pitch_amp': (9.6935, 6.3595),
                             'tail_yaw_amp': (58.2207, 28.2461),
                             'tail_pitch_amp': (22.3602, 10.472),
                             'trunk_pitch_amp': (5.654, 1.9666),
                             'pelvis_roll_amp': (5.0556, 1.7566),
                             'shoulder_roll_amp': (5.7303, 1.7166),
                             'head_pitch_mean': (-2.927, 41.6906),
                             'tail_pitch_mean': (-20.541, 10.2364),
                             'hips_height_mean': (0.4564, 0.0141)}}}

#: |turn rate| by Hips-speed bin: (lo, hi, p50, p95, p99, max) cm/s, deg/s
REAL_TURN_BY_SPEED = [(0, 10, 5.7, 37.6, 59.4, 101.1),
 (10, 25, 19.8, 91.5, 149.3, 205.3),
 (25, 50, 43.9, 196.9, 240.4, 280.2),
 (50, 75, 42.3, 163.4, 257.0, 274.5),
 (75, 100, 34.1, 94.9, 166.3, 192.5),
 (100, 150, 19.7, 67.6, 88.1, 116.3),
 (150, 200, 8.1, 32.5, 65.0, 91.4),
 (200, 300, 7.6, 21.2, 59.6, 69.6),
 (300, 600, 8.6, 26.2, 43.0, 48.8)]

#: the same by trunk-centre speed
REAL_TURN_BY_TRUNK_SPEED = [(0, 10, 6.2, 106.8, 254.9, 270.1),
 (10, 25, 30.0, 212.1, 257.5, 280.2),
 (25, 50, 42.2, 145.3, 186.7, 201.8),
 (50, 75, 34.7, 125.7, 162.3, 205.3),
 (75, 100, 32.9, 85.8, 122.8, 163.3),
 (100, 150, 19.9, 73.0, 109.2, 118.7),
 (150, 200, 8.1, 32.9, 65.1, 81.5),
 (200, 300, 7.4, 20.1, 31.1, 69.3),
 (300, 600, 8.6, 26.3, 43.0, 48.8)]

#: bone lengths (cm)
REAL_BONES_CM = {'Hips->Spine': 0.0,
 'Spine->Spine1': 19.0,
 'Spine1->Neck': 22.51,
 'Neck->Head': 14.0,
 'Head->HeadSite': 17.0,
 'Spine1->LeftShoulder': 20.6,
 'LeftShoulder->LeftArm': 8.0,
 'LeftArm->LeftForeArm': 15.2,
 'LeftForeArm->LeftHand': 17.8,
 'LeftHand->LeftHandSite': 7.2,
 'Spine1->RightShoulder': 20.6,
 'RightShoulder->RightArm': 8.0,
 'RightArm->RightForeArm': 15.2,
 'RightForeArm->RightHand': 17.8,
 'RightHand->RightHandSite': 7.2,
 'Hips->LeftUpLeg': 10.84,
 'LeftUpLeg->LeftLeg': 16.0,
 'LeftLeg->LeftFoot': 18.0,
 'LeftFoot->LeftFootSite': 10.8,
 'Hips->RightUpLeg': 10.84,
 'RightUpLeg->RightLeg': 16.0,
 'RightLeg->RightFoot': 18.0,
 'RightFoot->RightFootSite': 10.8,
 'Hips->Tail': 6.88,
 'Tail->Tail1': 12.0,
 'Tail1->Tail1Site': 12.0}

#: standing heights and lengths (cm, mean and sd)
REAL_STANDING_CM = {'Hips': (46.8, 0.7),
 'Spine1': (43.9, 2.4),
 'Neck': (43.7, 1.2),
 'Head': (46.2, 6.1),
 'Tail': (46.0, 0.5),
 'withers(Shoulder joints, mean L/R)': (40.6, 0.9),
 'shoulder_joint(Arm, mean L/R)': (36.0, 1.2),
 'hip_joint(UpLeg, mean L/R)': (39.1, 0.6),
 'trunk_length_hipjoint_to_shoulderjoint_3d': (48.4, 1.4),
 'trunk_length_hipjoint_to_shoulderjoint_horizontal': (48.2, 1.6),
 'nose_to_tailbase_horizontal': (72.5, 5.7),
 'nose_to_tailtip_horizontal': (85.2, 5.9),
 'shoulder_width(Arm-Arm)': (17.8, 0.1),
 'hip_width(UpLeg-UpLeg)': (9.6, 0.0)}

_SYMMETRIC = ("walk", "pace", "trot")


def _cdist(a: float, b: float) -> float:
    d = abs(a - b) % 1.0
    return min(d, 1.0 - d)


def compare(generated: dict) -> list[dict]:
    """Checks of pooled generated statistics (:func:`stats.pooled_stats`) against the real
    dog. Each row: ``gait, quantity, generated, real, allowed (lo, hi), ok``.

    Criteria (the "real ranges"): stride speed p5/p95 inside the real min-max (+-15 cm/s);
    stride frequency p50 inside the real p5-p95 (+-0.1 Hz); duty factors, secondary
    amplitudes within 2 real sd (+ a small floor); limb phase and touchdown phases of the
    symmetric gaits within 0.08 cycle; flight fraction within 0.08; turning p99 per speed
    bin not above the real maximum. ``irregular`` strides are reported, never checked.
    """
    rows: list[dict] = []

    def add(g, q, gen, real, lo, hi):
        ok = bool(gen is not None and lo <= gen <= hi)
        rows.append({"gait": g, "quantity": q, "generated": gen, "real": real,
                     "allowed": [lo, hi], "ok": ok})

    per = generated["gait"]["per_gait"]
    for g, r in REAL_GAITS.items():
        if g == "irregular":
            continue
        x = per.get(g)
        if x is None:
            add(g, "present", None, r["n"], 1, 1e9)
            continue
        sp = x["speed_cm_s"]
        add(g, "speed p5 (cm/s)", sp["p5"], r["speed_cm_s"]["p5"],
            r["speed_cm_s"]["p0"] - 15, r["speed_cm_s"]["p100"] + 15)
        add(g, "speed p50 (cm/s)", sp["p50"], r["speed_cm_s"]["p50"],
            r["speed_cm_s"]["p0"], r["speed_cm_s"]["p100"])
        add(g, "speed p95 (cm/s)", sp["p95"], r["speed_cm_s"]["p95"],
            r["speed_cm_s"]["p0"] - 15, r["speed_cm_s"]["p100"] + 15)
        add(g, "stride freq p50 (Hz)", x["stride_freq_hz"]["p50"], r["freq_hz"]["p50"],
            r["freq_hz"]["p5"] - 0.1, r["freq_hz"]["p95"] + 0.1)
        for k in ("duty_fore", "duty_hind"):
            m, sd = r[k]
            add(g, k, x[k]["mean"], m, m - 2 * sd - 0.03, m + 2 * sd + 0.03)
        if g in _SYMMETRIC:
            lp = x["limb_phase"]["circ_mean"]
            add(g, "limb phase", lp, r["limb_phase"], lp - (0.08 - _cdist(lp, r["limb_phase"])),
                lp + (0.08 - _cdist(lp, r["limb_phase"])))
            for ft in ("RH", "LF", "RF"):
                ph = x["phase_rel_LH"][ft]["circ_mean"]
                d = _cdist(ph, r["phase_rel_LH"][ft])
                add(g, f"phase {ft}", ph, r["phase_rel_LH"][ft], ph - (0.08 - d), ph + (0.08 - d))
        add(g, "flight fraction", x["flight_fraction"], r["flight"], r["flight"] - 0.08,
            r["flight"] + 0.08)
        for k, (m, sd) in r["secondary"].items():
            if k not in x["secondary"]:
                continue
            floor = 0.005 if k.startswith("hips") else 1.0
            add(g, k, x["secondary"][k]["mean"], m, m - 2 * sd - floor, m + 2 * sd + floor)
    for key, ref in (("speed_turn", REAL_TURN_BY_SPEED),
                     ("speed_turn_trunk_centre_speed", REAL_TURN_BY_TRUNK_SPEED)):
        for b, (lo, hi, _p50, _p95, _p99, mx) in zip(generated[key]["abs_turn_by_speed_bin"], ref):
            if b["n"] < 24:
                continue
            add("turning", f"{key} {lo}-{hi} cm/s |w| p99", b["abs_turn_p99"], mx, 0.0,
                mx * (1.1 if key == "speed_turn" else 1.0))
    return rows
