"""gfnn view: loading BVH files and sword takes for the browser viewer (gfnn.web.viewer)."""

from __future__ import annotations

import asyncio
import json
from pathlib import Path

import numpy as np
import pytest

from gfnn.motion import Motion, load_bvh, save_bvh
from gfnn.sword.take import save_npz, to_motion
from gfnn.web.viewer import MAX_FRAMES, load_clip

REAL_BVH = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "bvh"


@pytest.fixture(scope="module")
def sword_take():
    from gfnn.sword.procedural import generate_defence_take

    return generate_defence_take(np.random.default_rng(4), 3.0, name="view_take")


def test_bvh_and_sword_take_positions(tmp_path, sword_take):
    bvh = tmp_path / "fighter.bvh"
    save_bvh(to_motion(sword_take), bvh)
    c = load_clip(bvh)
    ref = load_bvh(bvh).global_positions()
    assert c.units == "cm" and c.fps == 30.0 and c.names[0] == "Hips" and c.parents[0] == -1
    np.testing.assert_allclose(c.positions, ref)
    npz = tmp_path / "take.npz"
    save_npz(sword_take, npz)
    t = load_clip(npz)
    assert [s["name"] for s in t.segments] == ["player sword"]
    ok = sword_take.player_valid
    np.testing.assert_allclose(t.segments[0]["b"][ok], sword_take.player_tip[ok])
    assert np.isnan(t.segments[0]["b"][~ok]).all()
    np.testing.assert_allclose(t.positions, sword_take.positions, atol=1e-6)
    d = json.loads(json.dumps(t.to_json(), allow_nan=False))
    assert np.array(d["positions"], dtype=float).shape == sword_take.positions.shape
    assert d["frames"] == sword_take.num_frames and len(d["segments"][0]["a"]) == sword_take.num_frames


def test_units_auto_detects_metres(tmp_path, sword_take):
    m = to_motion(sword_take)
    sk = m.skeleton.copy()
    sk.offsets = sk.offsets / 100.0
    sk.end_sites = {k: v / 100.0 for k, v in sk.end_sites.items()}
    metres = Motion(sk, m.fps, m.rotations, m.positions / 100.0)
    p = tmp_path / "metres.bvh"
    save_bvh(metres, p)
    c = load_clip(p)
    assert c.units == "m"
    np.testing.assert_allclose(c.positions, load_bvh(p).global_positions() * 100.0)
    assert load_clip(p, units="cm").units == "cm"
    with pytest.raises(ValueError, match="units"):
        load_clip(p, units="inch")


def test_errors_name_the_file(tmp_path):
    with pytest.raises(ValueError, match="no such file"):
        load_clip(tmp_path / "missing.bvh")
    txt = tmp_path / "clip.txt"
    txt.write_text("hello")
    with pytest.raises(ValueError, match="clip.txt"):
        load_clip(txt)
    bad = tmp_path / "bad.bvh"
    bad.write_text("HIERARCHY\nROOT Hips\n{\n OFFSET 0 0\n")
    with pytest.raises(ValueError, match="bad.bvh"):
        load_clip(bad)
    assert MAX_FRAMES >= 100_000


@pytest.mark.realdata
def test_real_bvh_files():
    files = sorted(REAL_BVH.rglob("*.bvh"))[:3] if REAL_BVH.is_dir() else []
    if not files:
        pytest.skip(f"no real BVH files under {REAL_BVH} (../shared/data is absent on a fresh clone)")
    for f in files:
        c = load_clip(f)
        assert c.positions.shape[1] == len(c.names) and np.isfinite(c.positions).all()
        assert 100.0 < np.ptp(c.positions[0][:, 1]) < 250.0       # a person, in cm


def test_viewer_app_serves_clips(tmp_path, sword_take):
    pytest.importorskip("aiohttp", reason="the [web] extra (aiohttp) is not installed")
    from aiohttp.test_utils import TestClient, TestServer

    from gfnn.web.viewer import create_viewer_app

    npz = tmp_path / "take.npz"
    save_npz(sword_take, npz)
    clips = [load_clip(npz)]

    async def go():
        client = TestClient(TestServer(create_viewer_app(clips)))
        await client.start_server()
        try:
            r = await client.get("/", allow_redirects=False)
            assert r.status == 302 and r.headers["Location"] == "/static/viewer.html"
            assert (await client.get("/static/viewer.html")).status == 200
            listing = await (await client.get("/clips")).json()
            assert listing[0]["name"] == "take" and listing[0]["frames"] == sword_take.num_frames
            d = await (await client.get("/clips/0")).json()
            assert len(d["positions"]) == sword_take.num_frames and d["segments"][0]["name"] == "player sword"
            assert (await client.get("/clips/1")).status == 404
            assert (await client.get("/clips/x")).status == 404
        finally:
            await client.close()
    asyncio.run(go())


def test_view_cli_takes_a_folder_for_its_clips(tmp_path, sword_take, monkeypatch):
    """`gfnn view DIR` (say, what convert-dog wrote) once answered "DIR: no such file"."""
    from typer.testing import CliRunner

    import gfnn.web.viewer as viewer
    from gfnn.cli import app

    pytest.importorskip("aiohttp")
    m = to_motion(sword_take)
    save_bvh(m, tmp_path / "b.bvh")
    save_npz(sword_take, tmp_path / "a.npz")
    (tmp_path / "notes.txt").write_text("not a clip")
    shown = {}
    monkeypatch.setattr(viewer, "run_viewer", lambda clips, *a, **k: shown.setdefault("names", [c.name for c in clips]))
    r = CliRunner().invoke(app, ["view", str(tmp_path)])
    assert r.exit_code == 0, r.output
    assert len(shown["names"]) == 2                      # the .npz and the .bvh, not the .txt
    (tmp_path / "empty").mkdir()
    r = CliRunner().invoke(app, ["view", str(tmp_path / "empty")])
    assert r.exit_code == 2 and "a folder with no .bvh or .npz files" in r.output


def test_view_cli_skips_a_folders_other_npz_files(tmp_path, sword_take, monkeypatch):
    """The folder `gfnn motion generate` writes holds a labels .npz beside the BVH: it is
    skipped with a warning (the whole folder was refused); a file named on the command line
    that is not a clip is still an error."""
    from typer.testing import CliRunner

    import gfnn.web.viewer as viewer
    from gfnn.cli import app

    pytest.importorskip("aiohttp")
    save_bvh(to_motion(sword_take), tmp_path / "clip.bvh")
    np.savez(tmp_path / "clip_labels.npz", contacts=np.zeros((4, 4)))
    shown = {}
    monkeypatch.setattr(viewer, "run_viewer", lambda clips, *a, **k: shown.setdefault("names", [c.name for c in clips]))
    r = CliRunner().invoke(app, ["view", str(tmp_path)])
    assert r.exit_code == 0, r.output
    assert shown["names"] == ["clip"] and f"warning: skipped {tmp_path / 'clip_labels.npz'}" in r.output
    r = CliRunner().invoke(app, ["view", str(tmp_path / "clip_labels.npz")])
    assert r.exit_code == 2 and "cannot view" in r.output


def test_a_dog_mocap_npz_plays(tmp_path):
    """A dog take (positions, global quaternions, bone names: the real data's npz) plays in cm."""
    from gfnn.motion.dog import DOG_JOINTS, DOG_PARENTS

    T, J = 5, len(DOG_JOINTS)
    rng = np.random.default_rng(0)
    pos = np.cumsum(rng.normal(0, 0.05, (T, J, 3)), axis=0).astype(np.float32) + [0, 0.5, 0]
    np.savez(tmp_path / "D1_test.npz", positions=pos, quaternions=np.tile([0, 0, 0, 1.0], (T, J, 1)).astype(np.float32),
             bone_names=np.array(DOG_JOINTS), parent_indices=np.array(DOG_PARENTS, np.int32), framerate=np.array(60.0),
             name=np.array("D1_test"))
    clip = load_clip(tmp_path / "D1_test.npz")
    assert clip.fps == 60.0 and clip.positions.shape == (T, J, 3)
    # metres in the file, cm on screen: the root (the joints follow from the take's rotations)
    assert clip.units == "cm"
    np.testing.assert_allclose(clip.positions[:, 0], pos[:, 0] * 100.0, rtol=1e-5, atol=1e-3)


def test_a_gesture_take_is_named_as_such(tmp_path):
    from gfnn.gesture.procedural import generate_dataset
    from gfnn.gesture.recording import save_npz as save_gesture

    rec = generate_dataset(0, 1, 2.0)[0]
    save_gesture(rec, tmp_path / "g.npz")
    with pytest.raises(ValueError, match=r"g\.npz: a tracked gesture take .*gfnn gesture plot"):
        load_clip(tmp_path / "g.npz")
