"""Sword takes from two-actor mocap (gfnn.sword.mocap, ``gfnn sword from-bvh``): a take put
into a capture's world frame, in metres, with the rig's own joint names and an extra joint,
saved as BVH and converted back, is the take again."""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from gfnn.cli import app
from gfnn.motion import load_bvh, save_bvh
from gfnn.motion import quat as Q
from gfnn.motion.skeleton import Motion, Skeleton
from gfnn.sword.mocap import read_strikes, subset_skeleton, take_from_motion
from gfnn.sword.take import SwordTakeError, load_npz

from sword_toy import toy_take

runner = CliRunner()
RIG = {"SwordHilt": "Blade", "SwordTip": "BladeEnd", "Spine2": "Chest"}
YAW = math.radians(70.0)
SHIFT = np.array([300.0, 0.0, -150.0])


def _world(p):
    r = np.array([0.0, math.sin(YAW / 2), 0.0, math.cos(YAW / 2)])
    return Q.qrot(r, p) + SHIFT, r


def capture(take, units="m"):
    """(character, player) motions of ``take`` in a capture frame: yawed 70 degrees, shifted,
    in ``units``, the sword joints named as a rig might, a finger joint added under LeftHand;
    the player stands 3 m in front of the character's body centroid."""
    s = 0.01 if units == "m" else 1.0
    sk = take.skeleton
    names = [RIG.get(n, n) for n in sk.names] + ["LeftFinger"]
    lh = sk.names.index("LeftHand")
    skel = Skeleton(names, np.r_[sk.parents, lh], np.r_[sk.offsets, [[8.0, 0.0, 0.0]]] * s)
    gpos, r = _world(take.positions)
    grot = Q.qmul(r, take.rotations)
    finger = gpos[:, lh] + Q.qrot(grot[:, lh], np.array([8.0, 0.0, 0.0]))
    char = Motion.from_global(skel, 30.0, np.concatenate([gpos, finger[:, None]], 1) * s,
                              np.concatenate([grot, grot[:, lh:lh + 1]], 1), name="fighter")
    c = _expected_shift(take)
    hips = np.broadcast_to([c[0], 100.0, c[2] + 300.0], take.player_hilt.shape)
    pg = np.stack([_world(hips)[0], _world(take.player_hilt)[0], _world(take.player_tip)[0]], 1)
    pl = Motion.from_global(Skeleton(["PHips", "PHilt", "PTip"], [-1, 0, 1], np.zeros((3, 3))), 30.0, pg * s,
                            np.tile([0.0, 0.0, 0.0, 1.0], (len(pg), 3, 1)), name="player")
    return char, pl


def _expected_shift(take):
    body = [i for i, n in enumerate(take.skeleton.names) if n not in ("SwordHilt", "SwordTip")]
    c = take.positions[:, body].reshape(-1, 3).mean(0)      # the body centroid over the take
    return np.array([c[0], 0.0, c[2]])


def _check_same(back, take):
    d = _expected_shift(take)
    assert back.skeleton.names == take.skeleton.names
    np.testing.assert_array_equal(back.skeleton.parents, take.skeleton.parents)
    np.testing.assert_allclose(back.skeleton.offsets, take.skeleton.offsets, atol=1e-4)
    np.testing.assert_allclose(back.positions, take.positions - d, atol=2e-3)
    np.testing.assert_allclose(np.abs((back.rotations * take.rotations).sum(-1)), 1.0, atol=1e-6)
    np.testing.assert_allclose(back.player_hilt, take.player_hilt - d, atol=2e-3)
    np.testing.assert_allclose(back.player_tip, take.player_tip - d, atol=2e-3)
    assert back.player_valid.all() and back.fps == 30.0


def test_a_take_survives_a_trip_through_a_capture():
    take = toy_take(0, frames=90)
    char, pl = capture(take)
    keep = [n for n in char.skeleton.names if n != "LeftFinger"]
    back = take_from_motion(char, pl, player_hilt="PHilt", player_tip="PTip", hilt="Blade", tip="BladeEnd",
                            chest="Chest", joints=keep, units="m")
    _check_same(back, take)
    assert back.meta["roles"] == {"SwordHilt": "Blade", "SwordTip": "BladeEnd", "Spine2": "Chest"}


def test_dropping_a_joint_reparents_its_children_to_the_kept_ancestor():
    take = toy_take(1, frames=4)
    sk = take.skeleton
    keep = [j for j in range(len(sk)) if sk.names[j] != "LeftForeArm"]
    sub = subset_skeleton(sk, keep)
    hand = sub.names.index("LeftHand")
    assert sub.names[sub.parents[hand]] == "LeftArm"
    rest = sk.rest_global_positions()
    np.testing.assert_allclose(sub.rest_global_positions(), rest[keep])
    with pytest.raises(ValueError, match="root"):
        subset_skeleton(sk, keep[1:])


def test_a_player_at_another_rate_and_a_longer_clip_are_resampled_and_cut():
    take = toy_take(2, frames=60)
    char, pl = capture(take, units="cm")
    char = char.resample(120.0)          # the capture's own rate
    back = take_from_motion(char, pl, player_hilt="PHilt", player_tip="PTip", hilt="Blade", tip="BladeEnd",
                            chest="Chest", joints=[n for n in char.skeleton.names if n != "LeftFinger"])
    assert back.num_frames == 60 and back.meta["source_fps"] == 120.0
    np.testing.assert_allclose(back.positions, take.positions - _expected_shift(take), atol=0.05)
    # the player captured at 90 fps and stopped early: resampled to 30 fps, and both clips cut
    # to the shorter one (45 frames), the shift taken over what is kept
    pl90 = pl.trim(0, 45).resample(90.0)
    cut = take_from_motion(char, pl90, player_hilt="PHilt", player_tip="PTip", hilt="Blade", tip="BladeEnd",
                           chest="Chest", joints=[n for n in char.skeleton.names if n != "LeftFinger"])
    assert cut.num_frames == 45
    body = [i for i, n in enumerate(take.skeleton.names) if n not in ("SwordHilt", "SwordTip")]
    c = take.positions[:45, body].reshape(-1, 3).mean(0)
    shift = np.array([c[0], 0.0, c[2]])
    np.testing.assert_allclose(cut.positions, take.positions[:45] - shift, atol=0.05)
    np.testing.assert_allclose(cut.player_hilt, take.player_hilt[:45] - shift, atol=0.05)
    np.testing.assert_allclose(cut.player_tip, take.player_tip[:45] - shift, atol=0.05)


def test_the_cli_writes_a_take_that_trains(tmp_path):
    take = toy_take(3, frames=150)
    char, pl = capture(take)
    save_bvh(char, tmp_path / "fighter.bvh")
    save_bvh(pl, tmp_path / "player.bvh")
    (tmp_path / "s.csv").write_text("label,windup_s,cut_s,end_s\nUp,0.5,1.0,1.5\nright,2.0,2.5,3.0\n")
    data = tmp_path / "takes"
    data.mkdir()
    keep = ",".join(n for n in load_bvh(tmp_path / "fighter.bvh").skeleton.names if n != "LeftFinger")
    args = ["sword", "from-bvh", str(tmp_path / "fighter.bvh"), str(data / "t.npz"), "--player",
            str(tmp_path / "player.bvh"), "--player-hilt", "PHilt", "--player-tip", "PTip", "--hilt", "Blade",
            "--tip", "BladeEnd", "--chest", "Chest", "--units", "m", "--strikes", str(tmp_path / "s.csv")]
    r = runner.invoke(app, [*args, "--joints", keep])
    assert r.exit_code == 0, r.output
    assert "150 frames at 30 fps, 25 joints, 2 strikes" in r.output and "warning" not in r.output
    back = load_npz(data / "t.npz")
    _check_same(back, take)
    assert [(s.label, s.windup, s.cut, s.end) for s in back.strikes] == [(0, 15, 30, 45), (2, 60, 75, 90)]
    r = runner.invoke(app, ["sword", "train", "--data", str(data), "--out", str(tmp_path / "run"), "--steps", "2",
                            "--val-fraction", "0", "--model", "mlp"])
    assert r.exit_code == 0, r.output
    assert (tmp_path / "run" / "model.json").is_file()
    # the model records its skeleton; the fight refuses it for a character of other joints
    from gfnn.runtime import load_runtime
    from gfnn.sword.runtime import check_sword_runtime
    from gfnn.sword.skeleton import JOINTS

    rt = load_runtime(tmp_path / "run" / "model.json")
    assert rt.header["meta"]["sword"]["joints"] == list(JOINTS)          # the toy rig is the thesis's
    check_sword_runtime(rt, joints=JOINTS)
    other = ["Pelvis" if j == "Hips" else j for j in JOINTS]
    with pytest.raises(ValueError, match=r"trained on another skeleton \(25 joints against the character's 25; Hips vs Pelvis"):
        check_sword_runtime(rt, joints=other)
    r = runner.invoke(app, [*args[:3], str(tmp_path / "all.npz"), *args[4:]])      # the finger kept: 26 joints
    assert r.exit_code == 0 and "this rig (26 joints)" in r.output and "refuse it" in r.output


@pytest.mark.parametrize("text,frames,match", [
    ("label,windup_s,cut_s,end_s\nUp,0.1,0.2,0.3\nsideways,0.1,0.2,0.3\n", None, r"s\.csv: line 3: column 'label'"),
    ("label,windup_s,cut_s,end_s\nUp,0.1,0.2,5.0\n", 30, r"line 2: the strike ends at 5 s, after the clip"),
    ("label,windup_s,cut_s,end_s\nnone,0.1,0.2,0.3\n", None, r"a strike direction, one of Up, .*Up-left; got .none."),
    ("label,windup_s,cut_s,end_s\nUp,0.3,0.2,0.4\n", None, r"line 2: need 0 <= windup_s <= cut_s <= end_s"),
    ("start,end\n0,1\n", None, "line 1: the header must name the columns label,windup_s,cut_s,end_s"),
    ("label,windup_s,cut_s,end_s\nUp,2.0,2.2,2.5\nDown,0.5,0.7,2.1\n", None,
     r"line 2: the strike from 2 s starts before the one of line 3 \(0\.5-2\.1 s\) ends"),
])
def test_strike_file_errors_name_the_line(tmp_path, text, frames, match):
    (tmp_path / "s.csv").write_text(text)
    with pytest.raises(SwordTakeError, match=match):
        read_strikes(tmp_path / "s.csv", frames=frames)


def test_strikes_are_sorted_and_may_touch(tmp_path):
    (tmp_path / "s.csv").write_text("label,windup_s,cut_s,end_s\nDown,1.0,1.2,1.5\nUp,0.5,0.7,1.0\n")
    assert [(s.label, s.windup, s.end) for s in read_strikes(tmp_path / "s.csv")] == [(0, 15, 30), (4, 30, 45)]


def test_errors_name_the_joint_or_line(tmp_path):
    take = toy_take(0, frames=30)
    char, pl = capture(take)
    kw = dict(player_hilt="PHilt", player_tip="PTip", hilt="Blade", tip="BladeEnd", chest="Chest")
    with pytest.raises(SwordTakeError, match=r"fighter: no joint 'Sword' for the SwordHilt role"):
        take_from_motion(char, pl, **{**kw, "hilt": "Sword"})
    with pytest.raises(SwordTakeError, match="the tip joint 'Chest' must be the child of the hilt"):
        take_from_motion(char, pl, **{**kw, "tip": "Chest", "chest": "Spine1"})
    with pytest.raises(SwordTakeError, match="leaves out 'Blade'"):
        take_from_motion(char, pl, **kw, joints=["Hips", "Chest", "BladeEnd"])
    with pytest.raises(SwordTakeError, match="needs the player's clip"):
        take_from_motion(char, None, **kw)
    with pytest.raises(SwordTakeError, match="player: no joint 'Hand'"):
        take_from_motion(char, pl, **{**kw, "player_hilt": "Hand"})
    with pytest.raises(SwordTakeError, match="units"):
        take_from_motion(char, pl, **kw, units="mm")
    alone = take_from_motion(char, None, **kw, kind="attack", forward="-z")
    assert not alone.player_valid.any() and alone.kind == "attack"
    r = runner.invoke(app, ["sword", "from-bvh", str(tmp_path / "none.bvh"), str(tmp_path / "o.npz")])
    assert r.exit_code == 2 and "none.bvh" in r.output and "Traceback" not in r.output


def test_one_model_is_trained_on_one_skeleton(tmp_path):
    from dataclasses import replace

    from gfnn.sword.train import SwordTrainConfig, train_sword

    a = toy_take(0, frames=60)
    sk = a.skeleton
    b = replace(toy_take(1, frames=60), skeleton=Skeleton(["Pelvis", *sk.names[1:]], sk.parents, sk.offsets))
    with pytest.raises(ValueError, match=r"take 'toy1': its joints \(Pelvis, .*one model animates one skeleton"):
        train_sword(SwordTrainConfig(steps=1), [a], tmp_path, val_takes=[b])


BANDAI = Path(os.environ.get("GFNN_DATA", Path(__file__).resolve().parents[2].parent / "shared" / "data")) / "bvh" / "bandai"


@pytest.mark.skipif(not BANDAI.exists(), reason=f"real mocap not found at {BANDAI} (set GFNN_DATA)")
def test_real_bvh_clips_convert(tmp_path):
    """Two real clips (Bandai Namco, CC BY-NC; a rig whose root is a floor marker, 6 channels
    on every joint): a slash as the character, its forearm and hand standing in for the sword,
    and a punch moved 2.5 m along the capture's +x as the player. The character then faces
    the player (the player's body on +z), every kept bone keeps its length, the toes left out
    hand nothing down, and the take saves and loads."""
    from gfnn.sword.take import save_npz

    char = load_bvh(BANDAI / "dataset-1_slash_normal_001.bvh")
    pl = load_bvh(BANDAI / "dataset-1_punch_normal_001.bvh")
    pl.positions[:, 0] += [250.0, 0.0, 0.0]                       # joint_Root: the player stands at +x
    keep = [n for n in char.skeleton.names if not n.startswith("Toes")]
    take = take_from_motion(char, pl, player_hilt="LowerArm_R", player_tip="Hand_R", hilt="LowerArm_R",
                            tip="Hand_R", chest="Chest", joints=keep)
    assert len(take.skeleton) == 20 and take.num_frames == min(char.num_frames, pl.num_frames)
    assert np.isfinite(take.positions).all() and take.player_valid.all()
    # the player's body, in the character frame, straight ahead (+z) at about 2.5 m
    pbody = [i for i, n in enumerate(pl.skeleton.names) if n not in ("LowerArm_R", "Hand_R")]
    _, pg = pl.resample(30.0).global_transforms()
    yaw = math.radians(take.meta["frame"]["yaw_deg"])
    assert abs(take.meta["frame"]["yaw_deg"] + 90) < 10                         # +x turned to +z
    r = np.array([0.0, math.sin(yaw / 2), 0.0, math.cos(yaw / 2)])
    ahead = Q.qrot(r, pg[: take.num_frames, pbody].reshape(-1, 3).mean(0) - take.meta["frame"]["origin_cm"])
    assert abs(ahead[0]) < 1e-6 and 200 < ahead[2] < 300, ahead
    # bones keep their lengths frame by frame
    src = char.global_positions()[: take.num_frames][:, [char.skeleton.names.index(n) for n in keep]]
    par = take.skeleton.parents
    np.testing.assert_allclose(np.linalg.norm(take.positions[:, 1:] - take.positions[:, par[1:]], axis=-1),
                               np.linalg.norm(src[:, 1:] - src[:, par[1:]], axis=-1), atol=1e-6)
    back = load_npz(save_npz(take, tmp_path / "slash.npz"))
    np.testing.assert_allclose(back.positions, take.positions)


def test_a_rig_of_other_joints_trains_evaluates_and_rolls_out(tmp_path):
    """Review 4: a rig without the thesis's 25 joints trained nowhere (the features were sized
    for 25). Now the training takes' joint count sizes the model, evaluate and rollout read it
    from the model file, and a take of another skeleton is named, not a traceback."""
    take = toy_take(4, frames=120)
    char, pl = capture(take)
    save_bvh(char, tmp_path / "f.bvh")
    save_bvh(pl, tmp_path / "p.bvh")
    data = tmp_path / "takes"
    data.mkdir()
    keep = ",".join(n for n in char.skeleton.names if n not in ("LeftFinger", "HeadEnd", "LeftToeBase"))
    base = ["sword", "from-bvh", str(tmp_path / "f.bvh")]
    rig = ["--player", str(tmp_path / "p.bvh"), "--player-hilt", "PHilt", "--player-tip", "PTip", "--hilt", "Blade",
           "--tip", "BladeEnd", "--chest", "Chest", "--units", "m"]
    r = runner.invoke(app, [*base, str(data / "t.npz"), *rig, "--joints", keep])
    assert r.exit_code == 0 and "23 joints" in r.output and "refuse it" in r.output, r.output
    assert load_npz(data / "t.npz").name == "t"                      # named after the file written
    r = runner.invoke(app, ["sword", "train", "--data", str(data), "--out", str(tmp_path / "run"), "--steps", "2",
                            "--val-fraction", "0", "--model", "mlp"])
    assert r.exit_code == 0, r.output
    r = runner.invoke(app, ["sword", "evaluate", str(tmp_path / "run"), "--test", str(data), "--json"])
    assert r.exit_code == 0, r.output
    r = runner.invoke(app, ["sword", "rollout", str(tmp_path / "run"), str(data / "t.npz"), str(tmp_path / "r.bvh")])
    assert r.exit_code == 0 and load_bvh(tmp_path / "r.bvh").num_joints == 23, r.output
    # a take of the thesis's skeleton against the 23-joint model: named
    save_npz_take = tmp_path / "full.npz"
    r = runner.invoke(app, [*base, str(save_npz_take), *rig, "--joints",
                            ",".join(n for n in char.skeleton.names if n != "LeftFinger")])
    assert r.exit_code == 0
    r = runner.invoke(app, ["sword", "rollout", str(tmp_path / "run"), str(save_npz_take), str(tmp_path / "x.bvh")])
    assert r.exit_code == 2 and "is not of the skeleton" in r.output and "23 joints" in r.output


def test_sword_commands_name_bad_takes_and_outputs(tmp_path):
    take = toy_take(5, frames=60)
    char, pl = capture(take)
    save_bvh(char, tmp_path / "f.bvh")
    save_bvh(pl, tmp_path / "p.bvh")
    (tmp_path / "dir").mkdir()
    rig = ["--player", str(tmp_path / "p.bvh"), "--player-hilt", "PHilt", "--player-tip", "PTip", "--hilt", "Blade",
           "--tip", "BladeEnd", "--chest", "Chest"]
    for out, needle in ((tmp_path / "dir", "a folder; give the file"), (tmp_path / "t.bvh", "must end in .npz")):
        r = runner.invoke(app, ["sword", "from-bvh", str(tmp_path / "f.bvh"), str(out), *rig, "--units", "m"])
        assert r.exit_code == 2 and needle in r.output, r.output
    r = runner.invoke(app, ["sword", "from-bvh", str(tmp_path / "f.bvh"), str(tmp_path / "big.npz"), *rig])
    assert r.exit_code == 0 and "tall at its first frame" in r.output and "--units m" in r.output   # metres read as cm
    attack = tmp_path / "atk"
    attack.mkdir()
    r = runner.invoke(app, ["sword", "from-bvh", str(tmp_path / "f.bvh"), str(attack / "a.npz"), "--hilt", "Blade",
                            "--tip", "BladeEnd", "--chest", "Chest", "--units", "m", "--kind", "attack"])
    assert r.exit_code == 0, r.output
    r = runner.invoke(app, ["sword", "train", "--data", str(attack), "--out", str(tmp_path / "run"), "--steps", "1"])
    assert r.exit_code == 2 and "a.npz: an attack clip" in r.output and "Traceback" not in r.output
    r = runner.invoke(app, ["sword", "train", "--data", str(attack), "--out", str(tmp_path / "run"), "--steps", "1",
                            "--val-fraction", "-0.5"])
    assert r.exit_code == 2 and "--val-fraction must be in [0, 1)" in r.output
