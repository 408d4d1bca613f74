"""The motion viewer page (gfnn view: static/viewer.html, viewer.js) in headless Chromium
against the real viewer application (gfnn.web.viewer.create_viewer_app on a free port).

Same requirements and skip rules as test_browser.py (browser_util.py): the python
``playwright`` package and a system Chromium, WebGL on SwiftShader with ``?quality=low``.

Two files made here with the project's own code (no real data): a procedural sword take
saved as a BVH of the fighter and as a take ``.npz`` (the player's sword as a segment).
What it checks: both clips listed with their names (panel and labels) and laid out side by
side; Space plays (the time advances) and pauses (it holds); the timeline sets the time
(exactly when set, about where clicked); the arrow keys and the step button change the first
clip's frame by one; the npz clip's segment is drawn at the data's position plus the clip's
offset, interpolated between frames; the overlay option and the speed; no console error or
page error. Then, on a second page with the answers altered in the browser: a clip that fails
to load (HTTP 500) is reported in the page while the other plays; joints sent as null (the
whole joint, or one component on odd frames) hide their spheres and bones and nothing in the
scene is NaN; an empty clip list is reported in the page.
``GFNN_SCREENSHOT=path.png`` saves a screenshot (of the first page).
"""

from __future__ import annotations

import os

import numpy as np
import pytest

pytest.importorskip("aiohttp", reason="the [web] extra (aiohttp) is not installed")
sync_api = pytest.importorskip("playwright.sync_api", reason="the python playwright package is not installed")

from browser_util import SKIP_NO_CHROMIUM, BackgroundServer, launch, watch_problems  # noqa: E402

pytestmark = [pytest.mark.slow, pytest.mark.timeout(120), SKIP_NO_CHROMIUM]

V = "window.__gfnnViewer"


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    from gfnn.motion import save_bvh
    from gfnn.sword.procedural import generate_defence_take
    from gfnn.sword.take import save_npz, to_motion
    from gfnn.web.viewer import create_viewer_app, load_clip

    d = tmp_path_factory.mktemp("viewer")
    take = generate_defence_take(np.random.default_rng(0), 3.0)
    save_bvh(to_motion(take), d / "fighter.bvh")
    save_npz(take, d / "take.npz")
    clips = [load_clip(d / "fighter.bvh"), load_clip(d / "take.npz")]
    srv = BackgroundServer(create_viewer_app(clips))
    srv.clips, srv.take = clips, take
    yield srv
    srv.close()


def _rendered(pg, n: int = 2) -> None:
    """Wait for n more rendered frames (SwiftShader draws a few per second)."""
    r = pg.evaluate(f"{V}.rendered")
    pg.wait_for_function(f"{V}.rendered >= {r + n}", timeout=10000)


def _seg(pg, i: int = 1, k: int = 0) -> dict:
    return pg.evaluate(f"JSON.parse(JSON.stringify({V}.clips[{i}].segments[{k}]))")


def test_viewer_page(server):
    fighter, take = server.clips[0], server.take
    fps = take.fps
    with sync_api.sync_playwright() as p:
        browser = launch(p)
        try:
            pg = browser.new_page(viewport={"width": 1200, "height": 700})
            problems = watch_problems(pg)
            pg.goto(f"{server.url}/static/viewer.html?quality=low")
            pg.wait_for_function(f"{V} && {V}.ready && {V}.rendered > 3", timeout=20000)

            # ---------------------------------------------------------- clips listed, side by side
            info = pg.evaluate(f"JSON.parse(JSON.stringify({V}.clips))")
            assert [c["name"] for c in info] == ["fighter", "take"], info
            assert [c["status"] for c in info] == ["ready", "ready"], info
            assert info[0]["frames"] == info[1]["frames"] == take.num_frames and info[0]["joints"] == 25
            rows = pg.locator("#clip-list .clip-name").all_inner_texts()
            assert rows == ["fighter", "take"], rows
            labels = pg.locator("#labels .clip-label").all_inner_texts()
            assert sorted(labels) == ["fighter", "take"], labels
            box0 = fighter.positions[..., 0].max()           # x extent of the whole clips (cm)
            min1 = min(take.positions[..., 0].min(), take.player_hilt[:, 0].min(), take.player_tip[:, 0].min())
            assert info[0]["offsetCm"] == 0
            # the take's box (joints and sword) starts 50 cm after the fighter's
            assert abs(info[1]["offsetCm"] + min1 - (box0 + 50.0)) < 0.5, (info[1]["offsetCm"], min1, box0)
            assert pg.evaluate(f"{V}.time") == 0 and not pg.evaluate(f"{V}.playing")
            dur = pg.evaluate(f"{V}.duration")
            assert abs(dur - (take.num_frames - 1) / fps) < 1e-9

            # ---------------------------------------------------------- Space: play, pause
            pg.keyboard.press("Space")
            pg.wait_for_function(f"{V}.time > 0.3", timeout=5000)
            assert pg.evaluate(f"{V}.playing")
            pg.keyboard.press("Space")
            assert not pg.evaluate(f"{V}.playing")
            t1 = pg.evaluate(f"{V}.time")
            pg.wait_for_timeout(250)
            assert pg.evaluate(f"{V}.time") == t1, "the time moved while paused"

            # ---------------------------------------------------------- timeline scrub
            pg.fill("#timeline", "1.5")
            assert abs(pg.evaluate(f"{V}.time") - 1.5) < 1e-9
            assert pg.evaluate(f"[{V}.frameOf(0), {V}.frameOf(1)]") == [45, 45]
            tl = pg.locator("#timeline").bounding_box()
            pg.mouse.click(tl["x"] + 0.25 * tl["width"], tl["y"] + tl["height"] / 2)
            t = pg.evaluate(f"{V}.time")
            assert abs(t - 0.25 * dur) < 0.08 * dur, (t, dur)
            assert not pg.evaluate(f"{V}.playing")

            # ---------------------------------------------------------- stepping
            pg.fill("#timeline", str(45 / fps))
            pg.keyboard.press("ArrowRight")
            assert pg.evaluate(f"{V}.frameOf(0)") == 46
            pg.keyboard.press("ArrowLeft")
            pg.keyboard.press("ArrowLeft")
            assert pg.evaluate(f"{V}.frameOf(0)") == 44
            pg.click("#btn-fwd")
            assert pg.evaluate(f"{V}.frameOf(0)") == 45
            pg.wait_for_function("document.getElementById('frame-readout').textContent.startsWith('frame 45 /')",
                                 timeout=3000)

            # ---------------------------------------------------------- the npz clip's segment
            _rendered(pg)                                    # drawn at frame 45
            off = info[1]["offsetCm"]
            s = _seg(pg)
            assert s["name"] == "player sword" and s["visible"], s
            np.testing.assert_allclose(s["a"], take.player_hilt[45] + [off, 0, 0], atol=0.2)
            np.testing.assert_allclose(s["b"], take.player_tip[45] + [off, 0, 0], atol=0.2)
            assert pg.evaluate(f"{V}.clips[1].segments.length") == 1
            assert pg.evaluate(f"{V}.arena.scene.getObjectByName('clip 1').children.some("
                               "(o) => o.visible && o.type === 'Group' && o.name !== 'character')")
            pg.fill("#timeline", str(45.5 / fps))            # halfway between frames 45 and 46
            _rendered(pg)
            s = _seg(pg)
            np.testing.assert_allclose(s["b"], (take.player_tip[45] + take.player_tip[46]) / 2 + [off, 0, 0],
                                       atol=0.2)

            # ---------------------------------------------------------- overlay, speed
            pg.check("#opt-overlay")
            assert pg.evaluate(f"{V}.clips[1].offsetCm") == 0
            _rendered(pg)                                    # overlaid: one anchor, two labels
            boxes = pg.evaluate(f"JSON.parse(JSON.stringify({V}.labels))")
            assert sorted(b["name"] for b in boxes) == ["fighter", "take"], boxes
            lo, hi = sorted(boxes, key=lambda b: b["bottom"])
            assert lo["bottom"] <= hi["bottom"] - hi["h"], f"the labels overlap: {boxes}"
            pg.select_option("#speed", "2")
            assert pg.evaluate(f"{V}.speed") == 2
            pg.uncheck("#opt-overlay")
            assert pg.evaluate(f"{V}.clips[1].offsetCm") == info[1]["offsetCm"]
            _rendered(pg)
            if os.environ.get("GFNN_SCREENSHOT"):
                pg.screenshot(path=os.environ["GFNN_SCREENSHOT"])
            assert pg.locator("#error").is_hidden()
            assert problems == [], problems

            # ---------------------------------------------------------- errors in the page, nulls
            pg2 = browser.new_page(viewport={"width": 800, "height": 500})
            problems2 = watch_problems(pg2)

            def nulls(route):                  # the left hand missing, the right one partly
                resp = route.fetch()
                d = resp.json()
                for t, frame in enumerate(d["positions"]):
                    frame[10] = None
                    frame[14][1] = None if t % 2 else frame[14][1]
                route.fulfill(response=resp, json=d)

            pg2.route("**/clips/0", nulls)
            pg2.route("**/clips/1", lambda route: route.fulfill(status=500, body="broken on purpose"))
            pg2.goto(f"{server.url}/static/viewer.html?quality=low")
            pg2.wait_for_function(f"{V} && {V}.ready && {V}.rendered > 3", timeout=20000)
            assert pg2.evaluate(f"{V}.clips.map((c) => c.status)") == ["ready", "error"]
            err = pg2.inner_text("#error")
            assert "clip 1 (take)" in err and "HTTP 500" in err and "broken on purpose" in err, err
            pg2.fill("#timeline", str(1 / fps))       # frame 1: the right hand is missing too
            _rendered(pg2)
            rig = pg2.evaluate(f"""(() => {{
                const bad = [];
                {V}.arena.scene.traverse((o) => {{
                  for (const v of [o.position, o.scale, o.quaternion])
                    if (![v.x, v.y, v.z].every(Number.isFinite)) bad.push(`${{o.type}} ${{o.name}}`);
                }});
                const r = {V}.rig(0), joint = (j) => r.joints.find((s) => s.j === j).mesh.visible;
                const bone = (j) => r.bones.find((b) => b.b === j).mesh.visible;
                return {{ bad, joints: [joint(9), joint(10), joint(13), joint(14)],
                          bones: [bone(9), bone(10), bone(13), bone(14)] }};
            }})()""")
            assert rig["bad"] == [], rig["bad"]        # never NaN in the scene
            # LeftHand (10) and, at an odd frame, RightHand (14) hidden with their bones
            assert rig["joints"] == [True, False, True, False] and rig["bones"] == [True, False, True, False], rig
            assert pg2.evaluate(f"{V}.frameOf(0)") == 1 and pg2.evaluate(f"{V}.frameOf(1)") is None
            pg2.route("**/clips", lambda route: route.fulfill(json=[]))
            pg2.reload()
            pg2.wait_for_function(f"{V} && {V}.ready", timeout=20000)
            assert "lists no clips" in pg2.inner_text("#error")
            # the browser's own log line for the deliberate 500 is the only one allowed
            assert [m for m in problems2 if "status of 500" not in m] == [], problems2
        finally:
            browser.close()
