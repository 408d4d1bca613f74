"""Evaluation metrics on hand-made trajectories with known errors; path geometry."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gfnn.locomotion.evaluate import (actual_speed, bootstrap_ratio, error_stats, evaluate_path,
                                      evaluate_trajectory, motion_quality, plot_path, plot_speed,
                                      step_speeds)
from gfnn.locomotion.path import ClosedPath, SpeedProfile, evaluation_path, evaluation_speed_profile


def _circle(R=1000.0):
    a = np.linspace(0, 2 * np.pi, 24, endpoint=False)
    return ClosedPath.from_control_points(np.stack([R * np.sin(a), R * np.cos(a)], 1), spacing=2.0)


def test_constant_offset_and_constant_speed_give_the_known_errors():
    path = _circle()
    fps, v, off = 24.0, 100.0, 10.0
    T = 1200                                              # 50 s, well under a lap (62.8 m)
    s = np.arange(T) * v / fps
    p = path.point_at(s)
    t = path.tangent_at(s)
    n = np.stack([-t[:, 1], t[:, 0]], 1)                  # left normal in (x, z)
    q = p + off * n
    roots = np.stack([q[:, 0], np.zeros(T), q[:, 1]], 1)
    r = evaluate_trajectory(roots, path, SpeedProfile(((0.0, 150.0), (1.0, 150.0))), fps)
    assert r["path"]["mean"] == pytest.approx(off, abs=0.2)
    assert r["path"]["sd"] < 0.3
    # the offset curve is 1 % longer or shorter than the path (R = 10 m): speed 100 +- 1
    assert r["speed"]["median"] == pytest.approx(50.0, abs=1.5)
    assert r["laps"] == pytest.approx(v * T / fps / path.length, abs=0.01)


def test_actual_speed_is_a_centred_one_second_average():
    fps = 24.0
    v = np.r_[np.zeros(48), np.full(48, 120.0)]
    x = np.concatenate([[0.0], np.cumsum(v[:-1] / fps)])
    roots = np.stack([np.zeros_like(x), np.zeros_like(x), x], 1)
    a = actual_speed(roots, fps, 1.0)
    assert a[10] == pytest.approx(0.0, abs=1e-9) and a[-10] == pytest.approx(120.0)
    assert a[47] == pytest.approx(60.0, abs=120 / 24 + 1e-9)   # half way through the ramp
    assert np.all(np.diff(a[30:70]) >= -1e-9)
    assert actual_speed(roots, fps, 2.0)[52] < a[52]           # longer window, slower response



def test_step_speeds_are_ground_speeds_of_each_step():
    roots = np.array([[0.0, 5.0, 0.0], [3.0, 90.0, 4.0], [3.0, -7.0, 4.0]])   # height ignored
    assert step_speeds(roots, 24.0) == pytest.approx([5.0 * 24, 0.0])
    assert step_speeds(roots[:, [0, 2]], 10.0) == pytest.approx([50.0, 0.0])   # planar input
    assert step_speeds(roots[:1], 24.0).shape == (0,)


def test_error_stats_and_bootstrap():
    s = error_stats(np.array([1.0, 2.0, 3.0, np.nan]))
    assert s == {"median": 2.0, "mean": 2.0, "sd": pytest.approx(math.sqrt(2 / 3)), "n": 3}
    r = bootstrap_ratio([30.0, 30.0, 30.0], [60.0, 60.0, 60.0])
    assert r["ratio"] == 0.5 and r["ci95"] == [0.5, 0.5]
    r = bootstrap_ratio([30, 32, 34, 31, 33, 32], [50, 80, 60, 75, 55, 70])
    assert r["ci95"][0] < r["ratio"] < r["ci95"][1] < 1.0
    zero = bootstrap_ratio([1, 2, 3], [5, 5, 6], stat="sd")   # some resampled denominators have sd 0
    assert zero["ci95"][1] == float("inf")
    assert 0 < zero["resamples_undefined"] < 1000   # 0/0 (both sds 0): about 1/27 of 10 000, dropped
    sd = bootstrap_ratio([1, 2, 3], [10, 20, 30], stat="sd")
    assert sd["ratio"] == pytest.approx(0.1)
    # paired: each seed's two models resampled together; a per-seed halving is exactly 0.5 in every
    # resample, where independent resampling mixes seeds and spreads the interval
    b = [10.0, 40.0, 20.0, 80.0]
    pr = bootstrap_ratio([v / 2 for v in b], b, paired=True)
    assert pr["paired"] and pr["ci95"] == pytest.approx([0.5, 0.5])
    un = bootstrap_ratio([v / 2 for v in b], b)
    assert un["ratio"] == pytest.approx(0.5) and un["ci95"][0] < 0.3 and un["ci95"][1] > 0.9 and not un["paired"]
    with pytest.raises(ValueError, match="paired"):
        bootstrap_ratio([1.0, 2.0], [1.0], paired=True)


def test_evaluation_path_is_fixed_and_closed():
    p = evaluation_path()
    assert p.length == pytest.approx(13071.26, abs=0.5)
    np.testing.assert_allclose(p.point_at(0.0), [0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(p.point_at(p.length), p.point_at(0.0), atol=1e-9)
    prof = evaluation_speed_profile()
    assert prof(0.0) == prof(1.0) == 60.0 and prof(0.5) == 300.0
    assert p.distance(p.points[::50] + [0.0, 0.0]).max() < 1e-6


def test_motion_quality_of_a_static_pose_is_clean(small_data):
    from gfnn.motion.procedural import dog_skeleton

    g = dog_skeleton().rest_global_positions() + [0.0, 46.5, 0.0]
    P = np.repeat(g[None], 60, axis=0)
    q = motion_quality(P, small_data.skeleton, small_data.spec.feet)
    assert q["bone_length_rel_error_max"] < 1e-6 and q["jerk_mean_cm_s3"] == 0.0
    assert q["foot_sliding_mean_cm_s"] == 0.0 and q["contact_fraction"] == [1.0] * 4
    stretched = P.copy()
    stretched[:, 4] += [0.0, 0.0, 5.0]                   # Head moved 5 cm forward: two bones change
    assert motion_quality(stretched, small_data.skeleton, small_data.spec.feet)["bone_length_rel_error_max"] > 0.1


def test_evaluate_path_runs_a_controller_and_plots(tiny_runtime, tmp_path):
    import warnings

    from gfnn.locomotion.controller import Controller, ControllerConfig

    rt, _ = tiny_runtime
    c = Controller(rt, config=ControllerConfig(diverge_bone_ratio=(0.0, 1e9)))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = evaluate_path(c, max_seconds=3.0)
    assert r["frames"] == 72 and not r["completed"]
    assert len(r["path_error"]) == 72 and np.isfinite(r["speed_error"]).all()
    assert set(r["speed_other_windows"]) == {"0.5s", "2s"}
    assert plot_path(tmp_path / "p.png", trajectories={"m": np.stack([f.root for f in r["frames_list"]])}).is_file()
    assert plot_speed(tmp_path / "s.png", {"m": r}).is_file()


def test_dataset_contact_reference_and_side_by_side_render(tmp_path, small_data):
    from gfnn.locomotion.evaluate import dataset_contact_profile, render_side_by_side

    ref = dataset_contact_profile("synthetic", minutes=0.5, seed=3)
    duty = ref["duty_by_speed"]
    assert set(duty) == {"0-50", "50-120", "120-200", "200+"}
    moving = [d for b, d in duty.items() if d["frames"] > 50 and b != "0-50"]
    assert moving and all(0.1 < v < 0.9 for d in moving for v in d["duty"])   # feet alternate
    assert min(duty["0-50"]["duty"]) > max(moving[-1]["duty"])                 # slower: longer stance
    from gfnn.motion.procedural import dog_skeleton

    g = dog_skeleton().rest_global_positions() + [0.0, 46.5, 0.0]
    P = np.repeat(g[None], 6, axis=0) + np.arange(6)[:, None, None] * [0.0, 0.0, 5.0]
    out = render_side_by_side({"a": P, "b": P}, small_data.skeleton, tmp_path / "x.gif", max_seconds=0.25)
    assert out.is_file() and out.stat().st_size > 0
    from PIL import Image

    with Image.open(out) as im:  # two panels side by side; 6 frames at 24 fps drawn at 12 fps
        assert im.size[0] == 2 * im.size[1] and im.n_frames == 3
    late = render_side_by_side({"a": P}, small_data.skeleton, tmp_path / "y.gif", max_seconds=None,
                               start_seconds=4 / 24)
    with Image.open(late) as im:
        assert im.size[0] == im.size[1] and im.n_frames == 1   # frames 4 (and 5 skipped)


def test_speed_lag_finds_a_known_delay():
    from gfnn.locomotion.evaluate import speed_lag

    t = np.arange(24 * 60) / 24.0
    req = 150 + 100 * np.sin(2 * np.pi * t / 17.0) + 30 * np.sin(2 * np.pi * t / 5.3)
    act = np.roll(req, 36)  # 1.5 s late
    act[:36] = np.nan
    r = speed_lag(req, act)
    assert r["lag_s"] == pytest.approx(1.5) and r["correlation"] > 0.99
    assert speed_lag(req, req)["lag_s"] == 0.0


def test_glide_fraction_flags_a_frozen_pose_sliding_along_and_not_a_gait():
    from gfnn.locomotion.evaluate import glide_fraction

    T, fps, v = 120, 24.0, 150.0
    t = np.arange(T) / fps
    root = np.stack([np.zeros(T), np.full(T, 40.0), v * t], 1)
    offs = np.array([[-10, -38, 20], [10, -38, 20], [-10, -38, -20], [10, -38, -20]], float)
    frozen = np.concatenate([root[:, None], root[:, None] + offs[None]], 1)        # (T, 5, 3)
    swing = 15.0 * np.sin(2 * np.pi * 2.0 * t)[:, None] * np.array([1, -1, -1, 1])  # trot-like leg swing
    gait = frozen.copy()
    gait[:, 1:, 2] += swing
    feet = [1, 2, 3, 4]
    assert glide_fraction(frozen, feet, fps)["glide_fraction"] == pytest.approx(1.0)
    assert glide_fraction(gait, feet, fps)["glide_fraction"] == 0.0
    still = np.repeat(frozen[:1], T, axis=0)                                        # standing: no moving frame
    assert glide_fraction(still, feet, fps) == {"glide_fraction": 0.0, "moving_frames": 0}
    half = np.concatenate([gait[:60], frozen[60:] - frozen[60] + gait[59]])          # walks, then freezes
    assert 0.3 < glide_fraction(half, feet, fps)["glide_fraction"] < 0.7
    assert glide_fraction(frozen[:10], feet, fps)["glide_fraction"] == pytest.approx(1.0)  # shorter than 1 s


def test_lap_quality_reads_the_bvh_and_sees_it_rewritten(tmp_path):
    """The report's gliding metric comes from the lap BVH, read once per file version (kept
    beside it): a rewritten BVH (new size/mtime) is read again, not answered from the cache."""
    import gfnn.locomotion.experiment as ex
    from gfnn.locomotion.experiment import lap_quality

    def lap_glide_fraction(f, model_file):
        q = lap_quality(f, model_file)
        return None if q is None else q["glide_fraction"]
    from gfnn.motion import Motion, save_bvh
    from gfnn.motion.procedural.generator import generate

    m = generate(minutes=0.25, seed=3).motion
    f = tmp_path / "evaluation_lap.bvh"
    save_bvh(m, f)
    walking = lap_glide_fraction(f, None)
    assert walking is not None and walking < 0.2
    assert (tmp_path / ex.LAP_QUALITY_CACHE).is_file()
    with pytest.MonkeyPatch.context() as mp:                              # an unchanged lap is not read again
        mp.setattr(ex, "_lap_quality", lambda *a: pytest.fail("re-read an unchanged lap"))
        assert lap_glide_fraction(f, None) == walking
    rot = np.repeat(m.rotations[:1], len(m.rotations), axis=0)            # one pose, carried along
    pos = np.repeat(m.positions[:1], len(m.positions), axis=0)
    pos[:, 0] = m.positions[0, 0] + np.linspace(0, 1, len(pos))[:, None] * (m.positions[-1, 0] - m.positions[0, 0])
    save_bvh(Motion(m.skeleton, m.fps, rot, pos), f)
    assert lap_glide_fraction(f, None) > 0.8
    assert lap_glide_fraction(tmp_path / "missing.bvh", None) is None


def test_speed_by_band_splits_the_lap_by_requested_speed(tmp_path):
    """Hand-made lap: each band's mean actual speed and error, its shares of frames and error,
    NaN frames left out, empty bands absent, the last band open above."""
    from gfnn.locomotion.experiment import speed_by_band

    f = tmp_path / "evaluation_lap.npz"
    req = np.array([60.0, 80.0, 120.0, 260.0, 400.0, 90.0])
    act = np.array([70.0, 80.0, 100.0, 160.0, 300.0, np.nan])
    np.savez(f, requested_speed=req, actual_speed=act)
    bands = speed_by_band(f)
    assert [b["band"] for b in bands] == [[0.0, 100.0], [100.0, 150.0], [250.0, None]]
    lo, mid, hi = bands
    assert lo["frames"] == pytest.approx(2 / 5) and lo["actual"] == pytest.approx(75.0)
    assert lo["requested"] == pytest.approx(70.0) and lo["error"] == pytest.approx(5.0)
    assert mid["error"] == pytest.approx(20.0) and hi["error"] == pytest.approx(100.0)
    assert [b["error_share"] for b in bands] == pytest.approx([10 / 230, 20 / 230, 200 / 230])
    assert speed_by_band(tmp_path / "missing.npz") is None
    np.savez(f, requested_speed=req[:1], actual_speed=np.array([np.nan]))
    assert speed_by_band(f) is None
    np.savez(f, requested_speed=req, actual_speed=req)             # a perfect lap: no error to share
    assert all(b["error"] == 0.0 and b["error_share"] == 0.0 for b in speed_by_band(f))
    # custom edges: requests below the first are left out of the shares too, which still sum to one
    np.savez(f, requested_speed=req, actual_speed=act)
    b = speed_by_band(f, edges=(100.0, 200.0))
    assert [x["band"] for x in b] == [[100.0, 200.0], [200.0, None]]
    assert sum(x["error_share"] for x in b) == pytest.approx(1.0) and sum(x["frames"] for x in b) == pytest.approx(1.0)
    with pytest.raises(ValueError, match="increasing"):
        speed_by_band(f, edges=(100.0, 50.0))
    np.savez(f, requested_speed=req, actual_speed=act[:3])
    with pytest.raises(ValueError, match=r"evaluation_lap\.npz: requested_speed \(6,\) and actual_speed \(3,\)"):
        speed_by_band(f)


def test_path_lost_fraction_counts_far_and_nan_frames_and_sees_the_file_rewritten(tmp_path):
    """The lost-path share (amendment 2026-12-14 02:06) counts frames over LOST_CM and NaN
    roots; a rewritten lap file is read again, not answered from the cache."""
    import os

    from gfnn.locomotion.claims import LOST_CM
    from gfnn.locomotion.experiment import path_lost_fraction

    f = tmp_path / "evaluation_lap.npz"
    np.savez(f, path_error=np.array([1.0, LOST_CM, LOST_CM + 1, np.nan]))
    assert path_lost_fraction(f) == pytest.approx(0.5)          # LOST_CM itself is on the path
    st = f.stat()
    np.savez(f, path_error=np.array([1.0, 2.0, 3.0, 4.0, 5.0]))
    os.utime(f, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))    # a new version even within one mtime tick
    assert path_lost_fraction(f) == 0.0
    np.savez(f, path_error=np.zeros(0))
    assert path_lost_fraction(f) is None
    assert path_lost_fraction(tmp_path / "missing.npz") is None


def test_contacts_measured_from_a_given_ground_survive_a_foot_dipping_below_it():
    """A foot that stands on the floor (y = 0) for half the time and swings otherwise, with a
    few frames pushed 6 cm below the floor: the percentile ground follows the dips and loses
    the stance; the controller's ground plane keeps it."""
    from gfnn.locomotion.evaluate import CONTROLLER_GROUND, contact_profile

    T, fps = 240, 24.0
    t = np.arange(T) / fps
    skel = {"names": ["Root", "Foot"], "parents": [-1, 0], "offsets": [[0, 0, 0], [0, -40, 0]]}
    P = np.zeros((T, 2, 3))
    P[:, 0] = [0.0, 40.0, 0.0]
    swing = (np.sin(2 * np.pi * t) > 0)                     # 1 Hz: half stance, half swing
    P[:, 1, 1] = np.where(swing, 8.0 * np.sin(2 * np.pi * t), 0.0)
    P[:, 1, 2] = np.where(swing, 10.0 * np.cos(2 * np.pi * t), 0.0)
    P[::40, 1, 1] = -6.0                                     # six frames below the floor
    auto = contact_profile(P, skel, ["Foot"], fps)["contact_fraction"][0]
    floor = contact_profile(P, skel, ["Foot"], fps, ground=CONTROLLER_GROUND)["contact_fraction"][0]
    assert floor > 0.25 and auto < 0.1, (floor, auto)
