"""The WebXR input's device handling (gfnn/web/static/input.js; docs/live.md, "WebXR"), run in
headless Chromium on the page's own modules with fake three.js grips and a fake XR session (no
headset here): more than two input sources, a device without 'local-floor', recentring.

Needs the python ``playwright`` package and a system Chromium (browser_util.py); skipped without.
"""

from __future__ import annotations

from pathlib import Path

import pytest

web = pytest.importorskip("aiohttp.web", reason="the [web] extra (aiohttp) is not installed")
sync_api = pytest.importorskip("playwright.sync_api", reason="the python playwright package is not installed")

from browser_util import SKIP_NO_CHROMIUM, BackgroundServer, launch, watch_problems  # noqa: E402

pytestmark = [pytest.mark.timeout(120), SKIP_NO_CHROMIUM]

STATIC = Path(__file__).resolve().parents[2] / "src" / "gfnn" / "web" / "static"


@pytest.fixture(scope="module")
def page():
    async def blank(request):
        return web.Response(text="<!doctype html><title>modules</title>", content_type="text/html")

    app = web.Application()
    async def no_icon(request):
        return web.Response(status=204)

    app.router.add_get("/", blank)
    app.router.add_get("/favicon.ico", no_icon)
    app.router.add_static("/static", STATIC)
    srv = BackgroundServer(app)
    with sync_api.sync_playwright() as p:
        browser = launch(p)
        pg = browser.new_page()
        watch_problems(pg)
        pg.goto(srv.url + "/")
        yield pg
        browser.close()
    srv.close()


GRIPS = """async () => {
  const THREE = await import('/static/vendor/three.module.js');
  const { XRInput, XR_GRIP_SLOTS } = await import('/static/input.js');
  const made = [];
  const renderer = { xr: { getControllerGrip: (i) => { const g = new THREE.Group(); made.push(g); return g; } } };
  const inp = new XRInput(renderer, new THREE.Scene());
  const at = (hand) => made.indexOf(inp.grip(hand));
  const connect = (i, handedness, hand) => made[i].dispatchEvent({ type: 'connected', data: { handedness, hand } });
  const out = { slots: made.length, constant: XR_GRIP_SLOTS, none: at('right') };
  connect(0, 'right', {}); connect(1, 'left', {});      // tracked hands came first
  out.hands = [at('right'), at('left')];
  connect(2, 'right', null); connect(3, 'left');        // then the two controllers
  out.controllers = [at('right'), at('left')];
  made[2].visible = false;                              // the right controller lost this frame
  out.rightLost = at('right');
  made[2].visible = true;
  made[2].dispatchEvent({ type: 'disconnected' });
  out.rightGone = at('right');
  made[0].dispatchEvent({ type: 'disconnected' });
  out.rightNone = at('right');
  out.left = at('left');
  return out;
}"""


def test_a_third_input_source_cannot_take_the_sword_hand(page):
    r = page.evaluate(GRIPS)
    assert r["slots"] == r["constant"] == 4 and r["none"] == -1
    assert r["hands"] == [0, 1]              # only tracked hands: they serve
    assert r["controllers"] == [2, 3]        # a controller before a tracked hand, whatever its slot
    assert r["rightLost"] == 0               # an untracked controller: the tracked hand stands in
    assert r["rightGone"] == 0 and r["rightNone"] == -1 and r["left"] == 3
    assert page.problems == []


FLOOR = """async () => {
  const { floorSpace, installFloorSpace, STANDING_EYE_M } = await import('/static/input.js');
  class T { constructor(position) { this.position = position; } }
  const session = (types) => ({
    asked: [], spaces: [],
    async requestReferenceSpace(type) {
      this.asked.push(type);
      if (!types.includes(type)) throw new DOMException(`no ${type}`, 'NotSupportedError');
      const s = new EventTarget();
      s.name = type;
      s.getOffsetReferenceSpace = (t) => ({ name: `${type} offset`, offset: t.position });
      this.spaces.push(s);
      return s;
    },
  });
  const out = { eye: STANDING_EYE_M };
  const a = await floorSpace(session(['local', 'local-floor']), T);
  out.floor = { type: a.type, fallback: a.fallback, same: a.space === a.base, name: a.space.name };
  const b = await floorSpace(session(['local']), T);
  out.local = { type: b.type, fallback: b.fallback, name: b.space.name, offset: b.space.offset, base: b.base.name };

  // a fake three.js WebXRManager: an event dispatcher with the three methods the hook uses
  const xr = new EventTarget();
  const log = [];
  xr.setSession = async (s) => { log.push(['setSession', s ? xr.type : null]); };
  xr.setReferenceSpaceType = (t) => { xr.type = t; };
  xr.setReferenceSpace = (sp) => { log.push(['custom', sp.name, sp.offset]); };
  const seen = { spaces: [], resets: 0 };
  installFloorSpace(xr, { onSpace: (fs) => seen.spaces.push(fs.type), onReset: () => { seen.resets++; },
                          Transform: T });
  const s1 = session(['local']);
  await xr.setSession(s1);                              // three then requests xr.type itself
  xr.dispatchEvent(new Event('sessionstart'));          // three has reset its custom space by now
  s1.spaces[0].dispatchEvent(new Event('reset'));
  s1.spaces[0].dispatchEvent(new Event('reset'));
  const s2 = session(['local', 'local-floor']);
  await xr.setSession(s2);
  xr.dispatchEvent(new Event('sessionstart'));
  s2.spaces[0].dispatchEvent(new Event('reset'));
  await xr.setSession(null);                            // VRButton ends a session this way
  xr.dispatchEvent(new Event('sessionstart'));
  out.hook = { log, seen, asked: [s1.asked, s2.asked] };
  return out;
}"""


def test_without_local_floor_the_session_falls_back_to_a_lowered_local_space(page):
    r = page.evaluate(FLOOR)
    assert r["floor"] == {"type": "local-floor", "fallback": False, "same": True, "name": "local-floor"}
    # 'local' has its origin at the head's start: lowered by the eye height, y is height above a floor
    assert r["local"] == {"type": "local", "fallback": True, "name": "local offset",
                          "offset": {"x": 0, "y": -r["eye"], "z": 0}, "base": "local"}
    assert r["eye"] == pytest.approx(1.63)
    h = r["hook"]
    # first session: no local-floor -> three is told to request 'local', and gets the lowered space
    # at sessionstart; second: local-floor, no custom space; ending (null) touches nothing
    assert h["log"] == [["setSession", "local"], ["custom", "local offset", {"x": 0, "y": -r["eye"], "z": 0}],
                        ["setSession", "local-floor"], ["setSession", None]]
    assert h["asked"] == [["local-floor", "local"], ["local-floor"]]
    assert h["seen"] == {"spaces": ["local", "local-floor"], "resets": 3}
    assert page.problems == []
