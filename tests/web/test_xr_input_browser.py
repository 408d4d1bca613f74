"""The WebXR input's device handling (gfnn/web/static/input.js; docs/live.md, "The client"),
run in headless Chromium on the page's own modules (no headset here): grips by handedness with
more than two input sources, on fake three.js grips; and the session start on three.js r187's
own WebXRManager with a fake XR session (WebGL layer stubbed): a device without
'local-floor', a browser that does not list its enabled features, recentring, a session that
cannot start.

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


# three.js r187's own WebXRManager on a fake session: the WebGL layer and XR compatibility are
# stubbed, the rest (its setSession, reference space request, input-source slots) is three's
SESSION = r"""async ({ features, types, early, eye }) => {
  const THREE = await import('/static/vendor/three.module.js');
  const { XRInput, installFloorSpace } = await import('/static/input.js');
  globalThis.XRWebGLBinding = class {};
  globalThis.XRWebGLLayer = class {
    constructor() { this.framebufferWidth = 64; this.framebufferHeight = 64; this.ignoreDepthValues = true; this.framebuffer = null; }
  };
  class T { constructor(position) { this.position = position; } }
  const canvas = document.createElement('canvas');
  const renderer = new THREE.WebGLRenderer({ canvas });
  renderer.xr.enabled = true;
  renderer.xr.setReferenceSpaceType('local-floor');          // as scene.js does
  renderer.getContext().makeXRCompatible = async () => {};
  const inp = new XRInput(renderer, new THREE.Scene());
  const log = [];
  const session = new EventTarget();
  Object.assign(session, {
    renderState: {}, visibilityState: 'visible', inputSources: [], ended: false, spaces: [],
    updateRenderState() {}, requestAnimationFrame: () => 1, cancelAnimationFrame() {},
    async end() { this.ended = true; this.dispatchEvent(new Event('end')); },
    async requestReferenceSpace(t) {
      await new Promise((r) => setTimeout(r, 5));
      log.push(`request ${t}`);
      if (!types.includes(t)) throw new DOMException(`no ${t}`, 'NotSupportedError');
      const sp = new EventTarget();
      sp.name = t;
      sp.getOffsetReferenceSpace = (tr) => Object.assign(new EventTarget(), { name: `${t} offset`, offset: tr.position });
      this.spaces.push(sp);
      return sp;
    },
  });
  if (features) session.enabledFeatures = Object.freeze(features);
  // tracked hands first, then two controllers, then a fifth source three has no slot for
  const sources = ['right', 'left', 'right', 'left', 'none'].map((handedness, i) => (
    { handedness, hand: i < 2 ? { values() { return []; } } : null, gripSpace: {}, targetRaySpace: {}, profiles: [] }));
  const announce = () => {
    session.inputSources = sources;
    const e = new Event('inputsourceschange');
    e.added = sources; e.removed = [];
    session.dispatchEvent(e);
  };
  if (early) setTimeout(announce, 0);    // a device announcing its sources as soon as it can
  const seen = { spaces: [], resets: 0, errors: [] };
  installFloorSpace(renderer.xr, {
    eyeM: () => eye, Transform: T, onSpace: (fs) => seen.spaces.push(fs),
    onReset: () => { seen.resets++; }, onError: (e) => seen.errors.push(String(e && e.name)),
  });
  let rejected = null;
  try { await renderer.xr.setSession(session); } catch (e) { rejected = e.name; }
  if (!early && !rejected) announce();
  const ref = renderer.xr.getReferenceSpace();
  if (!rejected) session.spaces[session.spaces.length - 1].dispatchEvent(new Event('reset'));   // three's own
  return { log, seen, rejected, ended: session.ended, presenting: renderer.xr.isPresenting,
           ref: ref ? { name: ref.name, offset: ref.offset || null } : null,
           grips: inp.grips.map((g) => g.userData.handedness + (g.userData.isHand ? ' hand' : '')) };
}"""

GRIPS_ALL = ["right hand", "left hand", "right", "left"]


def _session(page, **kw):
    return page.evaluate(SESSION, {"features": None, "types": ["local", "local-floor"], "early": False,
                                   "eye": 1.7, **kw})


def test_a_device_with_local_floor_starts_on_it(page):
    r = _session(page, features=["local", "local-floor"], early=True)
    assert r["log"] == ["request local-floor"]           # three's own request, nothing probed
    assert r["ref"] == {"name": "local-floor", "offset": None} and r["presenting"]
    assert r["seen"]["spaces"] == [{"type": "local-floor", "fallback": False, "probed": False}]
    assert r["grips"] == GRIPS_ALL                        # sources announced at once still reach three
    assert page.problems == []


def test_without_local_floor_three_gets_local_lowered_by_the_eye_height(page):
    r = _session(page, features=["local"], types=["local"], early=True)
    # three.js alone requests 'local-floor' here, is refused, and never starts the session
    assert r["log"] == ["request local"] and r["presenting"] and r["rejected"] is None
    assert r["ref"] == {"name": "local offset", "offset": {"x": 0, "y": -1.7, "z": 0}}
    assert r["seen"]["spaces"] == [{"type": "local", "fallback": True, "probed": False, "eyeM": 1.7}]
    assert r["grips"] == GRIPS_ALL
    assert page.problems == []


def test_a_browser_without_enabled_features_is_probed_and_its_sources_announced_again(page):
    r = _session(page, types=["local"], early=True)       # announced while the probe waits
    assert r["log"] == ["request local-floor", "request local"]
    assert r["ref"]["name"] == "local offset" and r["seen"]["spaces"][0]["probed"] is True
    assert r["grips"] == GRIPS_ALL                        # re-announced once three listened
    r = _session(page, types=["local", "local-floor"])
    assert r["log"] == ["request local-floor", "request local-floor"] and r["ref"]["name"] == "local-floor"
    assert page.problems == []


def test_a_recentring_of_threes_space_is_reported(page):
    assert _session(page, features=["local", "local-floor"])["seen"]["resets"] == 1
    assert _session(page, features=["local"], types=["local"])["seen"]["resets"] == 1   # the lowered space's base


def test_a_session_that_cannot_start_is_ended_and_reported(page):
    r = _session(page, features=["local"], types=[])      # not even 'local': three's request fails
    assert r["rejected"] == "NotSupportedError" and r["ended"] and not r["presenting"]
    assert r["seen"]["errors"] == ["NotSupportedError"]
    assert page.problems == []
