"""gfnn.locomotion.play.PlaySession: controllers side by side under one request, or each on its
lane's copy of the evaluation path (the messages of docs/locomotion_play.md)."""

from __future__ import annotations

import json
import math
import warnings

import numpy as np
import pytest

from gfnn.locomotion.controller import Control, Controller, ControllerConfig, PathFollower
from gfnn.locomotion.play import PlaySession

CFG = ControllerConfig(diverge_bone_ratio=(0.0, 1e9))   # an untrained model: no bone check


def _session(rt, n=2, **kw):
    return PlaySession([Controller(rt, config=CFG) for _ in range(n)], [f"m{i}" for i in range(n)], **kw)


def test_each_character_is_exactly_a_controller_under_the_same_request(tiny_runtime):
    rt, _ = tiny_runtime
    s = _session(rt, 2, spacing_cm=300.0)
    assert [c.offset.tolist() for c in s.characters] == [[-150.0, 0.0, 0.0], [150.0, 0.0, 0.0]]
    refs = [Controller(rt, config=CFG, root=(x, 0.0, 0.0)) for x in (-150.0, 150.0)]
    requests = [(0.4, 120.0)] * 10 + [(-1.2, 200.0)] * 10 + [(0.0, 0.0)] * 5
    for k, (d, v) in enumerate(requests):
        s.set_request(d, v)
        msg = s.step()
        assert msg["type"] == "frame" and msg["i"] == k + 1 and msg["mode"] == "stick"
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            frs = [c.step(Control(d, v)) for c in refs]
        for rec, fr in zip(msg["characters"], frs):
            assert rec["root"] == pytest.approx(fr.root[[0, 2]].tolist(), abs=0.01)
            assert rec["yaw"] == pytest.approx(fr.yaw, abs=1e-4)
            assert np.asarray(rec["joints"]) == pytest.approx(fr.joint_positions, abs=0.05)
            assert rec["requested"] == pytest.approx([d, v], abs=0.05)
            # the trajectory samples around the current root: last past and first future sample
            assert rec["past"][-1] == pytest.approx(rec["root"], abs=0.1) == rec["future"][0]
            assert len(rec["past"]) == 7 and len(rec["future"]) == 6
            assert rec["gamma"] is not None and len(rec["gamma"]) == 2
    json.dumps(msg, allow_nan=False)          # JSON-ready, no NaN


def test_actual_speed_is_the_root_speed_over_one_second(tiny_runtime):
    rt, _ = tiny_runtime
    s = _session(rt, 1)
    s.set_request(0.3, 150.0)
    roots = [s.characters[0].controller.root[[0, 2]].copy()]
    for _ in range(40):
        rec = s.step()["characters"][0]
        roots.append(np.asarray(rec["root"]))
    want = np.linalg.norm(roots[-1] - roots[-25]) * 24.0 / 24
    assert rec["speed"] == pytest.approx(want, abs=0.2)


def test_path_mode_follows_each_lanes_copy_of_the_evaluation_path(tiny_runtime):
    rt, _ = tiny_runtime
    s = _session(rt, 2, spacing_cm=400.0)
    s.set_request(1.0, 100.0)
    s.step()
    s.set_mode("path")
    assert s.index == 0 and s.request.speed == 0.0
    refs = []
    for ch in s.characters:
        p0 = ch.path.point_at(0.0)
        assert np.allclose(ch.path.points - s.path.points, ch.offset[[0, 2]])
        assert ch.controller.root[[0, 2]] == pytest.approx(p0)
        c = Controller(rt, config=CFG, root=(p0[0], 0.0, p0[1]), yaw=float(ch.path.yaw_at(0.0)))
        refs.append((c, PathFollower(ch.path, s.profile)))
    s.set_request(2.5, 300.0)                 # the stick has no say in path mode
    for _ in range(30):
        msg = s.step()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            frs = [c.step(f) for c, f in refs]
        for rec, fr, (_, f) in zip(msg["characters"], frs, refs):
            assert rec["root"] == pytest.approx(fr.root[[0, 2]].tolist(), abs=0.01)
            assert rec["path_error"] == pytest.approx(f.history["distance"][-1], abs=0.05)
            assert rec["laps"] == pytest.approx(f.laps, abs=1e-4)
    info = s.info()
    assert info["mode"] == "path" and len(info["path"]) > 50
    assert info["path_length_cm"] == pytest.approx(s.path.length, abs=0.1)
    with pytest.raises(ValueError, match="stick, path"):
        s.set_mode("fly")


def test_bad_requests_are_counted_and_never_reach_the_pose(tiny_runtime):
    rt, _ = tiny_runtime
    s = _session(rt, 1)
    sent = []
    for d, v in [(math.nan, 100.0), (0.2, math.inf), (1e30, 50.0), (0.1, -5.0), (0.0, 1e9)]:
        s.set_request(d, v)
        msg = s.step()
        json.dumps(msg, allow_nan=False)
        assert np.isfinite(np.asarray(msg["characters"][0]["joints"])).all()
        sent += msg["characters"][0]["warnings"]
    rec = msg["characters"][0]
    assert rec["control_ignored"] + rec["control_clamped"] >= 4
    # the controller's warnings are caught, counted and sent as text in the frame they were raised
    assert len(sent) == s.characters[0].warnings >= 1
    assert all(isinstance(w, str) and 0 < len(w) <= 200 for w in sent)
    assert any("clamped" in w for w in sent) and any("not finite" in w or "invalid" in w for w in sent)
    assert s.step()["characters"][0]["warnings"] == []      # a good frame sends none


def test_info_and_reset(tiny_runtime):
    rt, _ = tiny_runtime
    s = _session(rt, 2)
    info = s.info()
    ch = info["characters"][0]
    assert info["fps"] == 24.0 and info["modes"] == ["stick", "path"]
    assert ch["kind"] == "gfnn cubic 3x3" and ch["grid"] == [3, 3]
    assert len(ch["names"]) == len(ch["parents"]) == 27 and ch["parents"][0] == -1
    s.set_request(0.0, 200.0)
    for _ in range(10):
        s.step()
    s.reset()
    assert s.index == 0 and s.request.speed == 0.0
    assert s.characters[0].controller.root[[0, 2]] == pytest.approx(s.characters[0].offset[[0, 2]])


def test_bad_sessions_are_refused(tiny_runtime):
    rt, _ = tiny_runtime
    with pytest.raises(ValueError, match="at least one"):
        PlaySession([], [])
    with pytest.raises(ValueError, match="names"):
        PlaySession([Controller(rt, config=CFG)], ["a", "b"])
    with pytest.raises(ValueError, match="spacing"):
        PlaySession([Controller(rt, config=CFG)], ["a"], spacing_cm=math.nan)
    fast = Controller(rt, config=CFG)
    fast.spec = type(fast.spec)(**{**fast.spec.to_dict(), "fps": 30.0})
    with pytest.raises(ValueError, match="frame rates"):
        PlaySession([Controller(rt, config=CFG), fast], ["a", "b"])
