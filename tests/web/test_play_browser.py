"""The locomotion play page (gfnn locomotion play: static/play.html, play.js) in headless
Chromium against the real play application (gfnn.web.play.create_play_app on a free port).

Same requirements and skip rules as test_browser.py (browser_util.py): the python
``playwright`` package and a system Chromium, WebGL on SwiftShader with ``?quality=low``.

Two tiny models trained here with the project's CLI (6 steps on the synthetic data, 8x8
experts: a GFNN on a 3x3 grid and a MANN with 8 experts, so one character has a grid
coordinate and one has none), played side by side; their poses are never rejected
(``diverge_bone_ratio`` wide open: untrained bones are any length). An untrained network does
not follow the request, so the roots are checked to move, and the request to arrive at the
controllers (the frames' ``requested``), not the direction of the walk.

What it checks: ``/`` redirects to the page keeping ``?quality=low``; ``ready`` builds two rigs
with their labels and cards (name and kind); frames arrive and the page's frame index
advances; W sends a control pointing away from the camera (the camera's own forward direction
on the floor) at the walk speed, the controllers receive it and the roots move, controls go
out at most ~30 per second; Shift raises the speed to the run speed, releasing it lowers it and
releasing W sends speed 0; Space pauses (the frame index holds) and resumes; the Path button
sends ``mode``, the frames then carry ``path_error`` and ``laps`` and the lanes' paths are
drawn, Stick goes back; R resets (the first frame after it stands at the lanes' origins); the
grid-coordinate plot shows for the GFNN and is hidden for the MANN; a malformed message sent on
the page's socket is answered with ``error``, shown in the page; nothing in the scene is NaN;
no console or page error. Then: a third session is refused (``busy``, close code 1013, shown in
a second page with its meaning), 50 malformed messages close the socket with 1008 (shown), and
Reconnect opens a new session. Last, on a page whose frames are altered in the browser
(``route_web_socket``): a character's diverged frames show its warning and the
controller's warning text, as text (the other's stay hidden) and its null joints are hidden with their bones, nothing NaN in the scene; a gamepad
(``navigator.getGamepads`` answered from the page) steers: the left stick's direction relative
to the camera, its magnitude past the 0.15 dead zone x the maximum speed, the right trigger
runs, the dead zone stands, Start pauses.
``GFNN_SCREENSHOT=path.png`` saves a screenshot (walking).
"""

from __future__ import annotations

import json
import math
import os
import time

import pytest

pytest.importorskip("aiohttp", reason="the [web] extra (aiohttp) is not installed")
sync_api = pytest.importorskip("playwright.sync_api", reason="the python playwright package is not installed")

from browser_util import SKIP_NO_CHROMIUM, BackgroundServer, launch, watch_problems  # noqa: E402

pytestmark = [pytest.mark.slow, pytest.mark.timeout(240), SKIP_NO_CHROMIUM]

P = "window.__gfnnPlay"
NAMES = ["tiny gfnn", "tiny mann"]
WALK, RUN = 150, 300      # the page's default walk speed; run: min(300, the smallest max_speed 400)


def _train(d, model: str):
    from typer.testing import CliRunner

    from gfnn.locomotion.cli import app

    r = CliRunner().invoke(app, ["train", "--model", model, "--data", "synthetic", "--steps", "6", "--out", str(d),
                                 "--minutes", "0.4", "--test-minutes", "0.2", "--hidden", "8,8", "--kde-n", "500",
                                 "--val-every", "4", "--checkpoint-every", "4", "--no-progress"])
    assert r.exit_code == 0, f"{r.output}\n{r.exception!r}"
    return d / "model.json"


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    from gfnn.locomotion.controller import Controller, ControllerConfig, load_controller
    from gfnn.locomotion.play import PlaySession
    from gfnn.web.play import create_play_app

    root = tmp_path_factory.mktemp("play")
    base = [load_controller(_train(root / m, m)) for m in ("gfnn", "mann8")]
    cfg = ControllerConfig(diverge_bone_ratio=(0.0, 1e9))   # untrained: never reject a pose for its bones

    def factory():
        return PlaySession([Controller(c.model, config=cfg) for c in base], NAMES)

    srv = BackgroundServer(create_play_app(factory, max_sessions=2))
    yield srv
    srv.close()


def _i(pg) -> int:
    return pg.evaluate(f"{P}.frame ? {P}.frame.i : -1")


def _wait(pg, js: str, timeout: float = 10000) -> None:
    pg.wait_for_function(js, timeout=timeout)


def _wait_text(pg, selector: str, text: str, timeout: float = 5000) -> None:
    """Wait until the first element matching ``selector`` contains ``text`` (HUD text is redrawn
    from the animation loop, which SwiftShader on a loaded machine runs at a few frames a second)."""
    pg.wait_for_function("([s, t]) => { const e = document.querySelector(s); return !!e && e.textContent.includes(t); }",
                         arg=[selector, text], timeout=timeout)


def _angle(a: float, b: float) -> float:
    return abs(math.atan2(math.sin(a - b), math.cos(a - b)))


def _roots(pg) -> list[list[float]]:
    return pg.evaluate(f"{P}.frame.characters.map((c) => c.root)")


def _not_finite(pg) -> list[str]:
    """The scene's objects with a non-finite position, scale or rotation."""
    return pg.evaluate(f"""(() => {{
        const bad = [];
        {P}.arena.scene.traverse((o) => {{
          for (const v of [o.position, o.scale, o.quaternion])
            if (![v.x, v.y, v.z].every(Number.isFinite)) bad.push(`${{o.type}} ${{o.name}}`);
        }});
        return bad;
    }})()""")


def test_play_page(server):
    with sync_api.sync_playwright() as p:
        browser = launch(p)
        try:
            pg = browser.new_page(viewport={"width": 960, "height": 600})
            problems = watch_problems(pg)
            pg.goto(f"{server.url}/?quality=low")
            assert pg.url.endswith("/static/play.html?quality=low"), pg.url
            # a rig shows once the loop has posed it, which needs two frames (it interpolates between
            # them): under load the page may render several times before the second frame arrives
            _wait(pg, f"{P} && {P}.frame && {P}.rendered > 2 && {P}.characters.length === 2"
                  f" && {P}.characters.every((c) => c.built) && [0, 1].every((k) => {P}.rig(k).group.visible)", 30000)

            # ---------------------------------------------------------- ready: rigs, labels, cards
            ready = pg.evaluate(f"{P}.ready")
            assert ready["protocol"] == 1 and ready["modes"] == ["stick", "path"] and ready["mode"] == "stick"
            chars = pg.evaluate(f"{P}.characters")
            assert [c["name"] for c in chars] == NAMES
            assert [c["kind"] for c in chars] == ["gfnn cubic 3x3", "mann 8"]
            assert chars[0]["grid"] == [3, 3] and chars[1]["grid"] is None
            assert [c["offset"] for c in chars] == [[-125, 0], [125, 0]]
            for k in range(2):
                rig = pg.evaluate(f"(() => {{ const r = {P}.rig({k});"
                                  " return [r.names.length, r.joints.length, r.bones.length, r.group.visible]; })()")
                assert rig[0] == 27 and rig[1] > 10 and rig[2] > 10 and rig[3], rig
                assert 0.08 <= chars[k]["radiusScale"] < 0.8, chars[k]    # a dog, smaller than the fighter
            labels = pg.locator("#labels .play-label").all_inner_texts()
            assert sorted(" ".join(t.split()) for t in labels) == ["tiny gfnn gfnn cubic 3x3", "tiny mann mann 8"]
            assert pg.locator("#cards .card .name").all_inner_texts() == NAMES
            assert pg.evaluate(f"{P}.connection") == "open" and pg.evaluate(f"{P}.mode") == "stick"

            # ---------------------------------------------------------- frames advance
            i0 = _i(pg)
            _wait(pg, f"{P}.frame.i >= {i0 + 6}")
            assert pg.evaluate(f"{P}.frames") >= 6

            # ---------------------------------------------------------- the grid coordinate: GFNN only
            _wait(pg, f"{P}.characters[0].gammaVisible && !{P}.characters[1].gammaVisible", 5000)
            cards = pg.locator("#cards .card")
            assert cards.nth(0).locator(".gamma").is_visible()
            assert cards.nth(1).locator(".gamma").is_hidden()
            assert pg.evaluate(f"{P}.frame.characters.map((c) => c.gamma === null)") == [False, True]

            # ---------------------------------------------------------- W: away from the camera
            # the standing request went out at the start
            _wait(pg, f"{P}.lastControl && {P}.lastControl.speed === 0", 5000)
            pg.keyboard.down("w")
            _wait(pg, f"{P}.lastControl.speed > 0", 5000)
            c = pg.evaluate(f"{P}.lastControl")
            fx, fz = pg.evaluate(f"{P}.cameraForward()")
            assert _angle(c["direction"], math.atan2(fx, fz)) < 0.02, (c, fx, fz)
            assert c["speed"] == WALK, c
            # the controllers receive it (the frames' request) ...
            _wait(pg, f"{P}.frame.characters.every((c) => c.requested[1] === {WALK})", 5000)
            for r in pg.evaluate(f"{P}.frame.characters.map((c) => c.requested)"):
                assert _angle(r[0], c["direction"]) < 1e-3, (r, c)
            # ... and the roots move (an untrained network goes its own way: no direction check)
            # over 36 frames (1.5 s of motion), not 1.5 s of wall time: a slow machine serves fewer frames
            r0, n0, t0, f0 = _roots(pg), pg.evaluate(f"{P}.controls"), time.monotonic(), _i(pg)
            pg.wait_for_timeout(1500)
            _wait(pg, f"{P}.frame.i >= {f0 + 36}", 10000)
            r1, n1, t1 = _roots(pg), pg.evaluate(f"{P}.controls"), time.monotonic()
            for a, b in zip(r0, r1):
                assert math.hypot(b[0] - a[0], b[1] - a[1]) > 40, (r0, r1)
            assert n1 > n0 and (n1 - n0) / (t1 - t0) <= 31, (n0, n1, t1 - t0)     # repeated, at most ~30/s
            assert pg.evaluate(f"{P}.characters.every((c) => c.arrowVisible)")
            if os.environ.get("GFNN_SCREENSHOT"):
                pg.screenshot(path=os.environ["GFNN_SCREENSHOT"])

            # ---------------------------------------------------------- Shift runs, releasing stands
            pg.keyboard.down("Shift")
            _wait(pg, f"{P}.lastControl.speed === {RUN}", 5000)
            assert pg.evaluate(f"{P}.runSpeed") == RUN
            _wait(pg, f"{P}.frame.characters.every((c) => c.requested[1] === {RUN})", 5000)
            pg.keyboard.up("Shift")
            _wait(pg, f"{P}.lastControl.speed === {WALK}", 5000)
            pg.keyboard.up("w")
            _wait(pg, f"{P}.lastControl.speed === 0", 5000)
            _wait(pg, f"{P}.frame.characters.every((c) => c.requested[1] === 0)", 5000)
            # the readout is the HUD's, redrawn at most every 100 ms from the animation loop: wait for it
            _wait_text(pg, "#request-readout", "stand")

            # ---------------------------------------------------------- Space pauses and resumes
            pg.keyboard.press("Space")
            assert pg.evaluate(f"{P}.paused")
            pg.wait_for_timeout(400)                          # frames already on the way
            i1 = _i(pg)
            pg.wait_for_timeout(800)
            assert _i(pg) == i1, "frames arrived while paused"
            assert "paused" in pg.inner_text("#banner")
            pg.keyboard.press("Space")
            assert not pg.evaluate(f"{P}.paused")
            _wait(pg, f"{P}.frame.i >= {i1 + 3}")
            assert pg.locator("#banner").is_hidden()

            # ---------------------------------------------------------- path mode and back
            sent = pg.evaluate(f"{P}.sent")
            pg.click("#btn-path")
            assert pg.evaluate(f"{P}.mode") == "path" and pg.evaluate(f"{P}.sent") == sent + 1
            _wait(pg, f"{P}.frame.mode === 'path' && {P}.frame.characters.every((c) =>"
                  " Number.isFinite(c.path_error) && Number.isFinite(c.laps))", 5000)
            _wait(pg, f"{P}.characters.every((c) => c.pathVisible)", 5000)
            _wait(pg, "document.querySelector('#cards .card.path') !== null", 5000)
            _wait_text(pg, "#cards .card .path-only", "cm")
            _wait_text(pg, "#request-readout", "path mode")
            pg.click("#btn-stick")
            _wait(pg, f"{P}.frame.mode === 'stick' && {P}.frame.characters.every((c) => !('path_error' in c))", 5000)
            _wait(pg, f"{P}.characters.every((c) => !c.pathVisible)", 5000)

            # ---------------------------------------------------------- R resets
            n = pg.evaluate(f"{P}.restarts.length")
            pg.keyboard.press("r")
            _wait(pg, f"{P}.restarts.length > {n}", 5000)
            first = pg.evaluate(f"{P}.restarts[{P}.restarts.length - 1]")
            assert first["i"] == 1 and first["mode"] == "stick", first
            for root, c in zip(first["roots"], chars):      # standing at the lane's origin
                assert math.hypot(root[0] - c["offset"][0], root[1] - c["offset"][1]) < 20, (first, c)

            # ---------------------------------------------------------- a malformed message: error shown
            pg.evaluate(f"{P}.socket.send(JSON.stringify({{ type: 'bogus' }}))")
            _wait(pg, "document.getElementById('error').textContent.includes(\"unknown type 'bogus'\")", 5000)
            assert pg.locator("#error").is_visible()
            assert any("bogus" in e for e in pg.evaluate(f"{P}.errors"))

            # ---------------------------------------------------------- never NaN in the scene
            assert _not_finite(pg) == []
            assert problems == [], problems

            # ---------------------------------------------------------- busy: 1013 in a second page
            pg.evaluate("window.__extra = new WebSocket(`ws://${location.host}/ws`)")   # the 2nd of 2 sessions
            _wait(pg, "window.__extra.readyState === 1", 5000)
            pg2 = browser.new_page(viewport={"width": 640, "height": 400})
            problems2 = watch_problems(pg2)
            pg2.goto(f"{server.url}/static/play.html?quality=low")
            _wait(pg2, f"{P} && {P}.closes.length > 0", 15000)
            assert pg2.evaluate(f"{P}.closes[0].code") == 1013
            err2 = pg2.inner_text("#error")
            assert "all are taken" in err2 and "1013" in err2 and "busy" in err2, err2
            assert pg2.locator("#btn-reconnect").is_visible()
            pg2.close()
            pg.evaluate("window.__extra.close()")
            assert problems2 == [], problems2

            # ---------------------------------------------------------- 1008, then Reconnect
            pg.evaluate(f"for (let k = 0; k < 50; k++) {P}.socket.send('not json')")
            _wait(pg, f"{P}.closes.length > 0", 10000)
            assert pg.evaluate(f"{P}.closes[0].code") == 1008
            _wait(pg, f"{P}.connection === 'closed'", 5000)
            err = pg.inner_text("#error")
            assert "code 1008" in err and "malformed" in err, err
            assert "(×" in err                                # 49 repeats of one message: one line
            pg.click("#btn-reconnect")
            _wait(pg, f"{P}.connection === 'open' && {P}.frames > 3", 15000)
            assert pg.locator("#error").is_hidden()
            assert pg.evaluate(f"{P}.characters.length") == 2
            assert problems == [], problems
            pg.close()

            # ---------------------------------------------------------- diverged frames, null joints
            # (the server's frames altered in the browser: character 0 diverged, two joints missing)
            pg3 = browser.new_page(viewport={"width": 640, "height": 400})
            problems3 = watch_problems(pg3)

            def alter(ws):
                upstream = ws.connect_to_server()

                def from_server(message):
                    d = json.loads(message) if isinstance(message, str) else None
                    if isinstance(d, dict) and d.get("type") == "frame":
                        c = d["characters"][0]
                        c["diverged"] = True
                        c["joints"][9] = None                 # LeftHand
                        c["joints"][13][1] = None             # RightForeArm, one component
                        c["warnings"] = ["rollout diverged at <b>frame</b> 7", 3]   # shown as text only
                        message = json.dumps(d)
                    ws.send(message)

                upstream.on_message(from_server)

            pg3.route_web_socket("**/ws", alter)
            # and a gamepad: navigator.getGamepads answers with window.__pad (a standard mapping)
            pg3.add_init_script("navigator.getGamepads = () => [window.__pad || null];")
            pg3.goto(f"{server.url}/static/play.html?quality=low")
            _wait(pg3, f"{P} && {P}.frames > 3 && {P}.rendered > 2 && {P}.characters.every((c) => c.built)", 20000)
            _wait(pg3, f"{P}.characters[0].diverged", 5000)
            cards3 = pg3.locator("#cards .card")
            assert cards3.nth(0).locator(".warn").is_visible() and cards3.nth(1).locator(".warn").is_hidden()
            # the controller's warning in words (markup not parsed, a non-string dropped); none for the other
            assert cards3.nth(0).locator(".note").text_content() == "rollout diverged at <b>frame</b> 7"
            assert cards3.nth(0).locator(".note b").count() == 0 and cards3.nth(1).locator(".note").is_hidden()
            assert not pg3.evaluate(f"{P}.characters[1].diverged")
            rig = pg3.evaluate(f"""(() => {{
                const r = {P}.rig(0), joint = (j) => r.joints.find((s) => s.j === j).mesh.visible;
                const bone = (j) => r.bones.find((b) => b.b === j).mesh.visible;
                return {{ joints: [joint(8), joint(9), joint(12), joint(13)],
                          bones: [bone(8), bone(9), bone(10), bone(12), bone(13), bone(14)] }};
            }})()""")
            # the missing joints hidden with their bones, their neighbours drawn
            assert rig == {"joints": [True, False, True, False],
                           "bones": [True, False, False, True, False, False]}, rig
            assert _not_finite(pg3) == []

            # ---------------------------------------------------------- gamepad
            def pad(axes, pressed=()):
                buttons = [{"pressed": k in pressed, "value": 1 if k in pressed else 0} for k in range(17)]
                pg3.evaluate("(p) => { window.__pad = p; }",
                             {"id": "test pad", "connected": True, "mapping": "standard", "axes": axes,
                              "buttons": buttons})

            _wait(pg3, f"{P}.lastControl && {P}.lastControl.speed === 0", 5000)
            pad([0, -0.6, 0, 0])                              # left stick 0.6 forward
            _wait(pg3, f"{P}.lastControl.speed > 0", 5000)
            c = pg3.evaluate(f"{P}.lastControl")
            fx, fz = pg3.evaluate(f"{P}.cameraForward()")
            assert _angle(c["direction"], math.atan2(fx, fz)) < 0.02, (c, fx, fz)
            assert abs(c["speed"] - (0.6 - 0.15) / 0.85 * RUN) < 0.2, c   # past the dead zone, x the max
            assert pg3.evaluate(f"{P}.gamepad") == "test pad" and pg3.evaluate(f"{P}.request.source") == "gamepad"
            pad([0.6, 0, 0, 0], pressed=(7,))                  # right, right trigger: run
            _wait(pg3, f"{P}.lastControl.speed === {RUN}", 5000)
            c = pg3.evaluate(f"{P}.lastControl")
            assert _angle(c["direction"], math.atan2(-fz, fx)) < 0.02, (c, fx, fz)   # the camera's right
            pad([0.1, 0.1, 0, 0])                              # inside the dead zone: stand
            _wait(pg3, f"{P}.lastControl.speed === 0", 5000)
            pad([0, 0, 0, 0], pressed=(9,))                    # Start pauses
            _wait(pg3, f"{P}.paused", 5000)
            assert problems3 == [], problems3
        finally:
            browser.close()
