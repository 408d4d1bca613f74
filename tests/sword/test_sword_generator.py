"""The procedural sword fighter (gfnn.sword.skeleton, gfnn.sword.procedural): rig, kinematics,
reactions, attack clips, config identity and files. Short takes only (the whole file runs in
well under 30 s on one core)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from gfnn.behaviour.directions import STRIKES
from gfnn.motion import load_bvh, save_bvh
from gfnn.motion import quat as Q
from gfnn.sword.geometry import BLOCK_CONTACT_CM, closest_points
from gfnn.sword.procedural import (SwordGeneratorConfig, config_hash, config_json, generate_attack_clip,
                                   generate_attack_library, generate_dataset, generate_defence_take,
                                   guard_pose, sample_fighter)
from gfnn.sword.skeleton import JOINTS, TABLE_5_2_BONES, grip_geometry, grip_points, humanoid_skeleton
from gfnn.sword.take import SWORD_HILT, SWORD_TIP, load_npz, save_npz, to_motion


@pytest.fixture(scope="module")
def fighter():
    return sample_fighter(np.random.default_rng([11, 1]))


@pytest.fixture(scope="module")
def take(fighter):
    return generate_defence_take(np.random.default_rng([12, 1]), 45.0, fighter=fighter)


@pytest.fixture(scope="module")
def clips(fighter):
    return {lb: generate_attack_clip(np.random.default_rng([13, lb]), lb, fighter=fighter)
            for lb in range(len(STRIKES))}


def _local_jumps(tk) -> np.ndarray:
    """Largest per-frame change (degrees) of each joint's local rotation."""
    q = to_motion(tk).rotations
    d = np.abs(np.sum(q[1:] * q[:-1], -1))
    return np.degrees(2 * np.arccos(np.clip(d, 0.0, 1.0))).max(0)


# ------------------------------------------------------------------------------ rig

def test_skeleton_has_25_joints_and_the_thesis_bones():
    sk = humanoid_skeleton()
    assert len(sk) == 25 and sk.names == list(JOINTS) and sk.names[0] == "Hips"
    assert all(0 <= p < j for j, p in enumerate(sk.parents) if j > 0)
    for parent, child in TABLE_5_2_BONES.values():
        assert sk.parents[sk.index(child)] == sk.index(parent)
    assert sk.parents[sk.index(SWORD_TIP)] == sk.index(SWORD_HILT)
    assert sk.parents[sk.index(SWORD_HILT)] == sk.index("RightHand")
    rest = sk.rest_global_positions()
    assert rest[sk.index("LeftHand"), 0] > 50 and rest[sk.index("RightHand"), 0] < -50   # +x is the left
    assert np.isclose(np.linalg.norm(sk.offsets[sk.index(SWORD_TIP)]), 95.0)
    tall = humanoid_skeleton(190.0, 95.0)
    ratio = tall.bone_lengths()[sk.index("LeftForeArm")] / sk.bone_lengths()[sk.index("LeftForeArm")]
    assert np.isclose(ratio, 190.0 / 175.0)
    assert np.isclose(grip_geometry(tall)[2], 0.5 * 0.06 * 190.0)          # height read back from offsets


# ------------------------------------------------------------------------------ kinematics

def test_deterministic_in_seed(fighter):
    a = generate_defence_take(np.random.default_rng(5), 6.0)
    b = generate_defence_take(np.random.default_rng(5), 6.0)
    c = generate_defence_take(np.random.default_rng(6), 6.0)
    assert np.array_equal(a.positions, b.positions) and np.array_equal(a.rotations, b.rotations)
    assert np.array_equal(a.player_tip, b.player_tip, equal_nan=True) and a.strikes == b.strikes
    assert a.meta == b.meta
    assert not np.allclose(a.positions, c.positions)


def test_bone_lengths_are_the_skeleton_offsets(take, clips):
    for tk in (take, clips[0], clips[5]):
        P, par = tk.positions, tk.skeleton.parents
        want = np.linalg.norm(tk.skeleton.offsets[1:], axis=-1)
        got = np.linalg.norm(P[:, 1:] - P[:, par[1:]], axis=-1)
        assert np.abs(got - want).max() < 1e-6, tk.name
        # positions are forward kinematics of the rotations and offsets
        fk = to_motion(tk).global_positions()
        assert np.abs(fk - P).max() < 1e-6


def test_feet_planted_finite_unit_and_above_floor(take, clips):
    for tk in (take, *clips.values()):
        assert np.isfinite(tk.positions).all() and np.isfinite(tk.rotations).all()
        assert np.abs(np.linalg.norm(tk.rotations, axis=-1) - 1.0).max() < 1e-9
        assert tk.positions[..., 1].min() >= 0.0, tk.name
        for j in ("LeftFoot", "RightFoot", "LeftToeBase", "RightToeBase"):
            p = tk.positions[:, tk.joint(j)]
            assert np.linalg.norm(p - p[0], axis=-1).max() < 1.0, (tk.name, j)


def test_the_fists_hold_the_handle_around_the_hilt(take):
    left, right = grip_points(take.skeleton, take.positions, take.rotations)
    _, _, half, _ = grip_geometry(take.skeleton)
    b = take.tip - take.hilt
    b /= np.linalg.norm(b, axis=-1, keepdims=True)
    along_r = np.sum((right - take.hilt) * b, -1)
    along_l = np.sum((left - take.hilt) * b, -1)
    assert (along_r > 0).all() and (along_l < 0).all()            # hilt between the two fists
    assert np.linalg.norm(right - (take.hilt + half * b), axis=-1).max() < 1e-6
    assert np.linalg.norm(left - (take.hilt - half * b), axis=-1).max() < 1.5   # the left arm reaches


def test_no_snaps_between_frames(take, clips):
    for tk in (take, *clips.values()):
        jumps = _local_jumps(tk)
        assert jumps.max() < 75.0, (tk.name, tk.skeleton.names[int(jumps.argmax())], jumps.max())
        # trunk and legs move slowly
        for j in ("Hips", "Spine", "Spine2", "LeftUpLeg", "RightLeg"):
            assert jumps[tk.joint(j)] < 15.0


# ------------------------------------------------------------------------------ reactions

def _blocked_fraction(tk) -> float:
    th = [o for o in tk.meta["strike_outcomes"] if o["threat"]]
    return sum(o["outcome"] == "blocked" for o in th) / len(th)


def test_most_threatening_strikes_are_blocked_by_reacting(take, fighter):
    oc = take.meta["strike_outcomes"]
    assert len(take.strikes) == len(oc) >= 10
    assert sum(o["threat"] for o in oc) >= 0.5 * len(oc)          # the distance lets most cuts reach
    assert [s.blocked for s in take.strikes] == [o["outcome"] == "blocked" for o in oc]
    real = [_blocked_fraction(take)]
    static = []
    for k, f in ((1, fighter), (2, sample_fighter(np.random.default_rng([11, 3])))):
        if k == 2:
            real.append(_blocked_fraction(generate_defence_take(np.random.default_rng([12, 3]), 45.0, fighter=f)))
        frozen = dataclasses.replace(f, omega=1e-3, return_omega=1e-3)        # a fighter that never moves
        static.append(_blocked_fraction(generate_defence_take(np.random.default_rng([12, k if k == 1 else 3]),
                                                              45.0, fighter=frozen)))
    assert 0.65 <= np.mean(real) <= 1.0
    assert np.mean(real) >= np.mean(static) + 0.2


def test_blades_meet_during_cuts_and_the_sword_moves_toward_them(take, fighter):
    d = closest_points(take.hilt, take.tip, take.player_hilt, take.player_tip)[2]
    g = guard_pose(fighter)[0][take.joint(SWORD_TIP)]
    moved = np.linalg.norm(take.tip - g, axis=-1)
    threat = [s for s, o in zip(take.strikes, take.meta["strike_outcomes"]) if o["threat"]]
    cut_min = np.median([d[s.cut:s.end + 1].min() for s in threat])
    busy = np.zeros(take.num_frames, bool)
    for s in take.strikes:
        busy[max(s.windup - 10, 0):s.end + 30] = True
    assert cut_min < BLOCK_CONTACT_CM and cut_min < 0.5 * np.median(d[~busy])
    assert np.median([moved[s.windup:s.end + 6].max() for s in threat]) > 3.0 * np.median(moved[~busy])


def test_feints_get_a_twitch_not_a_block(fighter):
    tk = generate_defence_take(np.random.default_rng([12, 7]), 60.0, fighter=fighter)
    g = guard_pose(fighter)[0][tk.joint(SWORD_HILT)]
    disp = np.linalg.norm(tk.hilt - g, axis=-1)
    base = np.median(disp)
    feints = [disp[e["start"]:e["stop"] + 8].max() - base for e in tk.meta["player_distractors"]
              if e["kind"] == "feint"]
    strikes = [disp[s.windup:s.end + 8].max() - base for s in tk.strikes]
    assert len(feints) >= 2
    assert 1.0 < np.median(feints) < 0.75 * np.median(strikes)


def test_player_labels_are_in_the_players_frame(take):
    # a player's "right" travels to the player's right, which faces the character's +x (left)
    dx = {}
    for s in take.strikes:
        v = take.player_tip[s.end] - take.player_tip[s.cut]
        dx.setdefault(STRIKES[s.label], []).append(v)
    assert np.median([v[0] for v in dx["right"]]) > 20 and np.median([v[0] for v in dx["left"]]) < -20
    assert np.median([v[1] for v in dx["up"]]) > 20 and np.median([v[1] for v in dx["down"]]) < -20
    assert take.meta["strike_label_frame"] == "player"


# ------------------------------------------------------------------------------ attack clips

def test_attack_clips_start_and_end_in_the_defence_guard(take, clips, fighter):
    gP, gR = guard_pose(fighter)
    busy = np.zeros(take.num_frames, bool)
    for s in take.strikes:
        busy[max(s.windup - 15, 0):s.end + 30] = True
    for e in take.meta["player_distractors"]:
        busy[max(e["start"] - 5, 0):e["stop"] + 30] = True
    idle = np.median(take.positions[~busy], axis=0)                         # the defence guard
    for j in ("SwordHilt", "RightHand", "LeftHand", "Head"):
        assert np.linalg.norm(idle[take.joint(j)] - gP[take.joint(j)]) < 4.0, j
    for lb, c in clips.items():
        assert c.kind == "attack" and len(c.strikes) == 1
        s = c.strikes[0]
        assert s.label == lb and 0 < s.windup < s.cut < s.end < c.num_frames - 1
        assert 1.2 <= c.num_frames / c.fps <= 2.0
        for fr in (0, -1):
            assert np.abs(c.positions[fr] - gP).max() < 1e-2
            assert np.abs(np.abs(np.sum(c.rotations[fr] * gR, -1)) - 1.0).max() < 1e-6


def test_attack_blade_travels_along_its_label(clips):
    def travel(lb):
        c = clips[STRIKES.index(lb)]
        s = c.strikes[0]
        return c.tip[s.end] - c.tip[s.cut]

    # character frame: +x is the character's left, so its "right" runs toward -x
    assert travel("right")[0] < -40 and travel("left")[0] > 40
    assert travel("up")[1] > 40 and travel("down")[1] < -40
    assert travel("down_right")[0] < 0 and travel("down_right")[1] < 0
    assert travel("up_left")[0] > 0 and travel("up_left")[1] > 0
    for lb in STRIKES:                                                      # toward the player
        assert travel(lb)[2] > 0


def test_attack_library_one_fighter_per_library():
    lib = generate_attack_library(3, clips_per_label=1)
    assert sorted(lib) == list(range(8)) and all(len(v) == 1 for v in lib.values())
    f0 = lib[0][0].meta["fighter"]
    assert all(v[0].meta["fighter"] == f0 for v in lib.values())
    assert not np.allclose(lib[0][0].positions[0], lib[0][0].positions[len(lib[0][0]) // 2])


# ------------------------------------------------------------------------------ config and files

def test_config_hash_names_the_config():
    a = SwordGeneratorConfig()
    assert config_hash(a) == config_hash(SwordGeneratorConfig()) == config_hash(None)
    assert config_hash(dataclasses.replace(a, reaction_delay_s=(0.1, 0.3))) != config_hash(a)
    player = dataclasses.replace(a.player, cut_s=(0.1, 0.2))
    assert config_hash(dataclasses.replace(a, player=player)) != config_hash(a)
    assert '"player":' in config_json(a)
    with pytest.raises(ValueError):
        SwordGeneratorConfig(distance_cm=(170.0, 150.0))


def test_dataset_takes_differ_and_record_their_actors(tmp_path):
    tks = generate_dataset(4, 2, 4.0)
    assert [t.name for t in tks] == ["defence_000", "defence_001"]
    for t in tks:
        m = t.meta
        assert m["config_hash"] == config_hash() and m["seed"][0] == 4
        assert {"fighter", "player", "distance_cm", "player_sword_cm"} <= set(m)
        assert 130.0 <= m["distance_cm"] <= 160.0
    assert tks[0].meta["fighter"] != tks[1].meta["fighter"]
    assert tks[0].meta["player"] != tks[1].meta["player"]
    # round trip through the take file
    p = save_npz(tks[0], tmp_path / "t.npz")
    back = load_npz(p)
    assert np.array_equal(back.positions, tks[0].positions) and back.strikes == tks[0].strikes
    assert np.array_equal(back.player_tip, tks[0].player_tip, equal_nan=True)
    assert back.meta == tks[0].meta and back.kind == "defence"
    # and as BVH (the viewer's format): same global positions
    save_bvh(to_motion(tks[0]), tmp_path / "t.bvh")
    assert np.abs(load_bvh(tmp_path / "t.bvh").global_positions() - tks[0].positions).max() < 1e-3
    l0, r0 = grip_points(tks[0].skeleton, tks[0].positions, tks[0].rotations)
    l1, r1 = grip_points(back.skeleton, back.positions, back.rotations)
    assert np.allclose(l0, l1) and np.allclose(r0, r1)


def test_rotations_agree_with_the_sword_axis(take):
    # the sword joint's local +z is the blade
    q = take.rotations[:, take.joint(SWORD_HILT)]
    z = Q.qrot(q, np.broadcast_to([0.0, 0.0, 1.0], (take.num_frames, 3)))
    b = take.tip - take.hilt
    assert np.allclose(z, b / np.linalg.norm(b, axis=-1, keepdims=True), atol=1e-9)
