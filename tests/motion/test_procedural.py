"""Procedural dog generator (issue 4, part B): kinematics, footfalls, determinism, BVH,
no sliding, realism against the real dog, hysteresis, config hash, CLI."""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import numpy as np
import pytest

from gfnn.motion.procedural import (FEET, FOOT_JOINTS, GAITS, LABEL_NAMES, GeneratorConfig,
                                    config_hash, dog_skeleton, generate)
from gfnn.motion.procedural import generator as G
from gfnn.motion.procedural.program import ProgramConfig, run_program, steady_track
from gfnn.motion.procedural.reference import compare
from gfnn.motion.procedural.stats import clip_stats, motion_stats, pooled_stats

DATA = Path(os.environ.get("GFNN_DATA",
                           Path(__file__).resolve().parents[2].parent / "shared" / "data"))


@pytest.fixture(scope="module")
def clip2():
    return generate(minutes=2.0, seed=1)


def _cdist(a, b):
    d = np.abs(np.asarray(a) - np.asarray(b)) % 1.0
    return np.minimum(d, 1.0 - d)


def test_skeleton_matches_real_dog_topology():
    sk = dog_skeleton()
    assert len(sk.names) == 27 and sk.parents[0] == -1
    npz = DATA / "dog" / "npz" / "D1_008_KAN01_001.npz"
    if not npz.exists():
        pytest.skip(f"real dog data not found at {npz}")
    d = np.load(npz, allow_pickle=False)
    assert list(d["bone_names"]) == sk.names
    assert np.array_equal(d["parent_indices"], sk.parents)
    # bone lengths within 1 mm of the real dog's
    P = d["positions"][0].astype(np.float64) * 100
    par = sk.parents
    real = np.linalg.norm(P[1:] - P[par[1:]], axis=-1)
    ours = np.linalg.norm(sk.offsets[1:], axis=-1)
    assert np.abs(real - ours).max() < 0.1


def test_fk_keeps_bone_lengths(clip2):
    m = clip2.motion
    P = m.global_positions()
    par = m.skeleton.parents
    lengths = np.linalg.norm(P[:, 1:] - P[:, par[1:]], axis=-1)
    rest = np.linalg.norm(m.skeleton.offsets[1:], axis=-1)
    assert np.abs(lengths - rest).max() < 1e-6
    assert m.fps == 24.0 and m.num_frames == 2 * 60 * 24


@pytest.mark.parametrize("gait,speed,label", [
    ("walk", 70.0, "walk"), ("pace", 100.0, "pace"), ("trot", 190.0, "trot"),
    ("canter_l", 200.0, "canter/gallop"), ("canter_r", 200.0, "canter/gallop"),
    ("gallop_l", 320.0, "canter/gallop"), ("gallop_r", 320.0, "canter/gallop")])
def test_footfall_pattern_matches_gait(gait, speed, label):
    cfg = GeneratorConfig()
    g = next(x for x in GAITS if x.name == gait)
    m, lab, _ = G.synthesize(steady_track(gait, speed, 12.0), cfg, np.random.default_rng(0))
    c = clip_stats(m.global_positions(), m.skeleton.names, m.fps)   # measured, not labels
    strides = [s for s in c["strides"] if s["t0"] > 3 * 24]
    assert len(strides) >= 8
    labels = [s["gait"] for s in strides]
    assert labels.count(label) >= 0.8 * len(labels), labels
    for foot, want in zip(("LF", "RF", "RH"), (g.offsets[0], g.offsets[1], g.offsets[3])):
        ph = np.array([s["phase"][foot] for s in strides])
        z = np.exp(2j * np.pi * ph).mean()
        got = (np.angle(z) / (2 * np.pi)) % 1.0
        assert _cdist(got, want) < 0.07, (gait, foot, got, want)
    # footfall order within one cycle: the touchdown sequence of the gait table
    order_want = np.argsort(np.asarray(g.offsets) % 1.0, kind="stable")
    mean_ph = {ft: (np.angle(np.exp(2j * np.pi * np.array([s["phase"][ft] for s in strides]))
                             .mean()) / (2 * np.pi)) % 1.0 for ft in ("LF", "RF", "RH")}
    mean_ph["LH"] = 0.0
    got_order = np.argsort([mean_ph[f] for f in FEET], kind="stable")
    if np.min(_cdist(np.asarray(g.offsets)[:, None], np.asarray(g.offsets)[None, :])
              + np.eye(4)) > 0.05:            # ordering only meaningful without near-ties
        assert list(got_order) == list(order_want)


def test_determinism_by_seed():
    a = generate(minutes=0.3, seed=5)
    b = generate(minutes=0.3, seed=5)
    c = generate(minutes=0.3, seed=6)
    assert np.array_equal(a.motion.rotations, b.motion.rotations)
    assert np.array_equal(a.motion.positions, b.motion.positions)
    assert np.array_equal(a.labels.contacts, b.labels.contacts)
    assert not np.array_equal(a.motion.positions, c.motion.positions)


def test_bvh_round_trip(tmp_path):
    from gfnn.motion.bvh import load_bvh, save_bvh

    res = generate(minutes=0.25, seed=2)
    p = save_bvh(res.motion, tmp_path / "dog.bvh")
    back = load_bvh(p)
    assert back.skeleton.names == res.motion.skeleton.names
    assert np.array_equal(back.skeleton.parents, res.motion.skeleton.parents)
    assert back.num_frames == res.motion.num_frames
    err = np.abs(back.global_positions() - res.motion.global_positions()).max()
    assert err < 1e-5, err  # the round-trip bound (cm)


def test_no_foot_sliding_during_contact(clip2):
    P = clip2.motion.global_positions()
    names = clip2.motion.skeleton.names
    c = clip2.labels.contacts
    for f, foot in enumerate(FEET):
        j = names.index(FOOT_JOINTS[foot])
        planted = c[1:, f] & c[:-1, f]
        assert planted.mean() > 0.2
        v = np.linalg.norm(np.diff(P[:, j], axis=0), axis=-1) * clip2.motion.fps
        assert v[planted].max() < 6.0, (foot, v[planted].max())      # cm/s
        assert np.percentile(v[planted], 99) < 1.0
        # and contacts are on the ground
        assert P[c[:, f], j, 1].max() < 2.0


def test_labels_consistent(clip2):
    lab = clip2.labels
    T = clip2.motion.num_frames
    assert lab.gait.shape == (T,) and lab.phase.shape == (T, 4) and lab.contacts.shape == (T, 4)
    assert set(np.unique(lab.gait)) <= set(range(len(LABEL_NAMES)))
    assert ((lab.phase >= 0) & (lab.phase < 1)).all()
    intended = lab.phase < lab.duty
    assert (intended == lab.contacts).mean() > 0.95
    arrays = lab.to_arrays()
    assert all(a.dtype != object for a in arrays.values())
    names = [LABEL_NAMES[i] for i in np.unique(lab.gait)]
    assert "idle" in names and len(names) >= 4


def test_generated_stats_within_real_ranges():
    res = generate(minutes=6.0, seed=11)
    st = motion_stats(res.motion)
    rows = compare(st)
    bad = [r for r in rows if not r["ok"]]
    assert len(rows) > 90
    assert not bad, bad
    per = st["gait"]["per_gait"]
    for g in ("walk", "pace", "trot", "canter/gallop"):
        assert per[g]["n"] >= 20


def test_gait_not_a_function_of_speed_and_hysteresis():
    cfg = ProgramConfig()
    tr = run_program(cfg, 24 * 60 * 8, 24.0, np.random.default_rng(3))
    labels = np.asarray([g.label for g in GAITS])[tr.gait]
    # 1. overlap: at equal speed (5 cm/s bins) and straight, several gaits occur
    straight = np.abs(tr.turn) < 5
    mixed = []
    for lo in range(0, 400, 5):
        m = straight & (tr.speed >= lo) & (tr.speed < lo + 5)
        if m.sum() < 48:
            continue
        u, n = np.unique(labels[m], return_counts=True)
        if (n >= 0.1 * m.sum()).sum() >= 2:
            mixed.append((lo, tuple(u[n >= 0.1 * m.sum()])))
    pairs = {p for _, p in mixed}
    assert any({"walk", "pace"} <= set(p) for p in pairs), mixed
    assert any({"trot", "canter"} <= set(p) or {"trot", "pace"} <= set(p) for p in pairs), mixed
    # 2. hysteresis: pace->trot switches happen at higher speeds than trot->pace ones
    sw = np.flatnonzero(labels[1:] != labels[:-1]) + 1
    up = [tr.speed[t] for t in sw if labels[t - 1] == "pace" and labels[t] == "trot"
          and tr.speed[t] > tr.speed[t - 3]]
    down = [tr.speed[t] for t in sw if labels[t - 1] == "trot" and labels[t] == "pace"
            and tr.speed[t] < tr.speed[t - 3]]
    assert up and down
    assert np.mean(up) > np.mean(down) + 5.0, (np.mean(up), np.mean(down))


def test_turning_envelope_respected():
    cfg = ProgramConfig()
    tr = run_program(cfg, 24 * 60 * 5, 24.0, np.random.default_rng(4))
    env = np.interp(tr.speed, cfg.envelope_speed_cm_s, cfg.envelope_turn_deg_s)
    assert (np.abs(tr.turn) <= env + 1e-9).all()
    assert np.abs(tr.turn[tr.speed > 250]).max() < 40
    assert np.abs(tr.turn[tr.speed < 30]).max() > 120          # sharp turns when slow


def test_config_frozen_and_hash_stable():
    a, b = GeneratorConfig(), GeneratorConfig()
    assert config_hash(a) == config_hash(b) == config_hash(None)
    assert len(config_hash(a)) == 64
    assert hash(a) == hash(b)
    with pytest.raises(dataclasses.FrozenInstanceError):
        a.fps = 30.0  # type: ignore[misc]
    c = dataclasses.replace(a, transition_s=0.5)
    assert config_hash(c) != config_hash(a)
    d = dataclasses.replace(a, program=dataclasses.replace(a.program, p_idle=0.2))
    assert config_hash(d) != config_hash(a)
    assert generate(minutes=0.1, seed=0).config_hash == config_hash(a)
    with pytest.raises(ValueError, match="fps"):
        GeneratorConfig(fps=0.0)


def test_cli_generate(tmp_path):
    from typer.testing import CliRunner

    from gfnn.motion.procedural.cli import app

    r = CliRunner(env={"COLUMNS": "200"}).invoke(app, ["generate", "--out", str(tmp_path), "--minutes", "0.1", "--seed", "3"])
    assert r.exit_code == 0, r.output
    for name in ("procedural_dog.bvh", "procedural_dog_labels.npz", "procedural_dog.json"):
        assert (tmp_path / name).exists()
    lab = np.load(tmp_path / "procedural_dog_labels.npz", allow_pickle=False)
    assert lab["contacts"].shape == (144, 4)
    for args, needle in ((["--out", str(tmp_path / "z"), "--minutes", "0"], "must be > 0"),
                         (["--out", str(tmp_path / "procedural_dog.bvh")], "a file, not a folder")):
        r = CliRunner(env={"COLUMNS": "200"}).invoke(app, ["generate", *args])
        assert r.exit_code == 2 and needle in r.output, r.output
        assert r.exception is None or isinstance(r.exception, SystemExit)


def test_stats_reproduce_reference_on_real_data():
    npz = DATA / "dog" / "npz"
    if not npz.exists():
        pytest.skip(f"real dog data not found at {npz}")
    want = {"D1_008_KAN01_001": {"walk": 1, "pace": 17},
            "D1_047z_KAN01_005": {"walk": 15, "irregular": 9, "pace": 5}}
    clips = []
    for stem, counts in want.items():
        d = np.load(npz / f"{stem}.npz", allow_pickle=False)
        c = clip_stats(d["positions"].astype(np.float64) * 100, list(d["bone_names"]),
                       float(d["framerate"]))
        got: dict[str, int] = {}
        for s in c["strides"]:
            got[s["gait"]] = got.get(s["gait"], 0) + 1
        assert got == counts, (stem, got)
        clips.append(c)
    pace = pooled_stats(clips)["gait"]["per_gait"]["pace"]
    assert abs(pace["limb_phase"]["circ_mean"] - 0.07) < 0.03


@pytest.mark.parametrize("gait,speed", [("gallop_l", 396.0), ("gallop_r", 380.0), ("canter_l", 300.0)])
def test_leg_bones_do_not_twist_in_one_frame(gait, speed):
    """Regression: the leg-plane normal once flipped when a reaching fore leg pointed along
    the body axis, twisting the leg bones by ~180 deg in one frame at fast gallop."""
    cfg = G.GeneratorConfig()
    m, _, _ = G.synthesize(steady_track(gait, speed, 20.0), cfg, np.random.default_rng(0))
    Gq = m.global_rotations()
    ang = 2 * np.degrees(np.arccos(np.clip(np.abs((Gq[1:] * Gq[:-1]).sum(-1)), 0, 1)))
    names = m.skeleton.names
    legs = [names.index(n) for n in ("LeftArm", "RightArm", "LeftForeArm", "RightForeArm",
                                     "LeftUpLeg", "RightUpLeg", "LeftLeg", "RightLeg")]
    assert ang[:, legs].max() < 100.0


def test_trot_and_pace_at_the_same_speed():
    """As real dogs do, trot and pace both occur at equal speeds (not a function of speed):
    over 25 minutes of control program, some 10 cm/s bin holds >= 5 s of each."""
    tr = run_program(ProgramConfig(), 24 * 60 * 25, 24.0, np.random.default_rng(0))
    labels = np.asarray([g.label for g in GAITS])[tr.gait]
    bins = np.arange(0, 420, 10)
    ht, _ = np.histogram(tr.speed[labels == "trot"], bins)
    hp, _ = np.histogram(tr.speed[labels == "pace"], bins)
    both = (ht >= 120) & (hp >= 120)
    assert both.any(), list(zip(bins, ht, hp))
