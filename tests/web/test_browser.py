"""End-to-end smoke test of the browser client (gfnn/web/static, docs/live.md) in headless
Chromium against the real server (gfnn.web.server.create_app on a free port).

Needs the python ``playwright`` package and a system Chromium (``playwright install`` is not
used: the browser is ``$GFNN_CHROMIUM`` when set, else ``/usr/bin/chromium`` or one on the PATH;
see browser_util.py); without either the test is skipped. WebGL runs on SwiftShader (software), so the page is
opened with ``?quality=low`` (no shadows, no antialiasing) to keep the render loop going.

What it checks: a bot fight (condition A, steady, 5 s) streams frames into the HUD, shows a
behaviour state and ends with the summary panel and its ``player_strikes``; a human fight
(condition D, 12 s) driven by the mouse sends ``track`` messages and the server echoes the
player's sword, equal to the sword the client draws from its own input (same hand
convention and blade length); no console error or page error at any point.
``GFNN_SCREENSHOT=path.png`` saves a screenshot of the bot fight.
"""

from __future__ import annotations

import math
import os
import time

import numpy as np
import pytest

pytest.importorskip("aiohttp", reason="the [web] extra (aiohttp) is not installed")
sync_api = pytest.importorskip("playwright.sync_api", reason="the python playwright package is not installed")

from browser_util import SKIP_NO_CHROMIUM, BackgroundServer, launch, open_fight_page  # noqa: E402

pytestmark = [pytest.mark.slow, pytest.mark.timeout(180), SKIP_NO_CHROMIUM]


@pytest.fixture(scope="module")
def server():
    from gfnn.interaction.cli import DEFAULT_GESTURE, DEFAULT_SWORD
    from gfnn.interaction.session import load_models
    from gfnn.web.server import create_app

    srv = BackgroundServer(create_app(*load_models(DEFAULT_GESTURE, DEFAULT_SWORD)))
    yield srv
    srv.close()


@pytest.fixture(scope="module")
def page(server):
    with sync_api.sync_playwright() as p:
        browser = launch(p)
        pg = open_fight_page(browser, server.url)
        yield pg
        browser.close()


def _start(pg, player: str, condition: str, seconds: int, during_build=None) -> None:
    if pg.is_visible("#summary"):
        pg.click("#summary-close")
    pg.select_option("select[name=player]", player)
    pg.select_option("select[name=condition]", condition)
    if player == "bot":
        pg.select_option("select[name=bot]", "steady")
    pg.fill("input[name=seed]", "0")
    pg.fill("input[name=seconds]", str(seconds))
    pg.click("#btn-start")
    if during_build is not None:
        during_build()
    # the server builds the fight (clips, the bot's take) before `ready`
    pg.wait_for_function(f"window.__gfnn.ready && window.__gfnn.ready.player === '{player}'"
                         " && window.__gfnn.end === null", timeout=30000)


def _hud_frames(pg) -> int:
    return int(pg.inner_text("#hud-frames") or 0)


def test_bot_then_human_fight(page, server):
    pg = page
    # ------------------------------------------------------------------ bot fight
    _start(pg, "bot", "A", 5)
    pg.wait_for_function("Number(document.getElementById('hud-frames').textContent) > 30", timeout=6000)
    assert _hud_frames(pg) > 30
    state = pg.inner_text("#hud-state").strip()
    assert state not in ("", "–"), "no behaviour state shown"
    d = pg.evaluate("({f: __gfnn.lastFrame, n: __gfnn.frames, r: __gfnn.ready})")
    assert d["r"]["condition"] == "A" and len(d["f"]["character"]) == len(d["r"]["skeleton"]["names"]) == 25
    # the drawn character, not only the messages: the rig is built, shown, and posed where the
    # server's frames put the fighter (read in one go with the newest frame; the page plays the
    # frames back a little behind, so the centroids agree to a few cm, not exactly)
    rig = pg.evaluate("(() => { const c = __gfnn.arena.character;"
                      " return {visible: c.group.visible, names: c.names, shown: c.joints.filter((s) => s.mesh.visible)"
                      ".map((s) => [s.j, ...s.mesh.position.toArray()]), frame: __gfnn.lastFrame.character}; })()")
    assert rig["visible"] and rig["names"] == d["r"]["skeleton"]["names"]
    js = np.asarray(rig["shown"], dtype=float)
    idx, shown = js[:, 0].astype(int), js[:, 1:] * 100.0            # metres in the scene -> cm
    assert len(shown) >= 20 and np.isfinite(shown).all(), rig
    off = np.linalg.norm(shown - np.asarray(rig["frame"], dtype=float)[idx], axis=1)
    assert np.median(off) < 30.0, off                               # each joint near the frame's joint
    assert np.ptp(shown[:, 1]) > 100.0                              # a standing fighter's height, not a dot
    if os.environ.get("GFNN_SCREENSHOT"):
        pg.screenshot(path=os.environ["GFNN_SCREENSHOT"])
    pg.wait_for_selector("#summary:not([hidden])", timeout=15000)
    assert pg.evaluate("__gfnn.end.reason") == "time"
    strikes = pg.inner_text("#summary-keys [data-key=player_strikes] .key-value").strip()
    assert strikes.isdigit(), strikes
    assert int(strikes) == pg.evaluate("__gfnn.end.summary.player_strikes")
    assert '"player_strikes"' in pg.text_content("#summary-json")

    # ------------------------------------------------------------------ human fight, mouse
    # the form changed while the server builds the fight: the client keeps the hand it sent
    # (it drove and drew the other one, so the echo check below failed)
    pg.select_option("select[name=hand]", "right")
    _start(pg, "human", "D", 12,         # long enough that the echo check below runs mid-fight under load
           during_build=lambda: pg.select_option("select[name=hand]", "left"))
    assert pg.evaluate("__gfnn.hand()") == "right" and pg.evaluate("__gfnn.ready.player") == "human"
    assert pg.evaluate("__gfnn.view()") == "first"
    t0 = time.monotonic()
    i = 0
    while time.monotonic() - t0 < 2.0:          # sweeps across the canvas
        i += 1
        pg.mouse.move(600 + 450 * math.sin(i / 3.0), 350 + 280 * math.cos(i / 4.0), steps=3)
        pg.wait_for_timeout(15)
    pg.mouse.move(700, 300)
    pg.wait_for_timeout(700)                     # at rest: the echo catches up with the local sword
    # Wait for a frame whose echo is tracked and at the resting sword. Under load a stalled render
    # loop sends no track for > 0.25 s (the server then marks the player untracked until the next
    # sample) and the frames lag the samples by more than a quiet machine's 300 ms; the fight lasts
    # 12 s so that this runs mid-fight. On a timeout the asserts below say what the echo was.
    snap = None   # the echo and the local sword of the frame that met the condition, read together
    try:
        snap = pg.wait_for_function(
            "(() => { const e = __gfnn.lastFrame.player, l = __gfnn.localSword;"
            " if (!e || !l || !e.hilt || !e.tip || !l.hilt || !l.tip) return false;"
            " const d = (a, b) => Math.hypot(a[0] - b[0], a[1] - b[1], a[2] - b[2]);"
            " return d(e.hilt, l.hilt) < 2 && d(e.tip, l.tip) < 2 ? {p: e, local: l} : false; })()",
            timeout=15000).json_value()
    except sync_api.TimeoutError:
        pass
    d = pg.evaluate("({n: __gfnn.frames, tracks: __gfnn.tracks, p: __gfnn.lastFrame.player,"
                    " local: __gfnn.localSword, errors: __gfnn.errors})")
    if snap is not None:
        d.update(snap)
    assert d["n"] > 30 and d["tracks"] > 5, d
    assert d["errors"] == [], d["errors"]
    echo = d["p"]
    assert echo["hilt"] is not None and echo["tip"] is not None and echo["head"] is not None, echo
    for key in ("hilt", "tip"):
        dist = math.dist(echo[key], d["local"][key])
        assert dist < 2.0, f"the server's {key} is {dist:.1f} cm from the client's: {echo[key]} vs {d['local'][key]}"
    pg.wait_for_selector("#summary:not([hidden])", timeout=30000)
    end = pg.evaluate("__gfnn.end")
    assert end["reason"] == "time" and end["summary"]["player"] == "human"
    assert end["summary"]["robustness"]["samples_received"] > 5
    assert pg.inner_text("#summary-keys [data-key=strikes] .key-value").strip().isdigit()
    assert pg.problems == [], pg.problems

