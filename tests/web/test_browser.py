"""End-to-end smoke test of the browser client (gfnn/web/static, docs/live.md) in headless
Chromium against the real server (gfnn.web.server.create_app on a free port).

Needs the python ``playwright`` package and a system Chromium (``playwright install`` is not
used: the browser is ``$GFNN_CHROMIUM`` when set, else ``/usr/bin/chromium`` or one on the PATH);
without either the test is skipped. WebGL runs on SwiftShader (software), so the page is
opened with ``?quality=low`` (no shadows, no antialiasing) to keep the render loop going.

What it checks: a bot fight (condition A, steady, 5 s) streams frames into the HUD, shows a
behaviour state and ends with the summary panel and its ``player_strikes``; a human fight
(condition D, 4 s) driven by the mouse sends ``track`` messages and the server echoes the
player's sword, equal to the sword the client draws from its own input (same hand
convention and blade length); no console error or page error at any point.
``GFNN_SCREENSHOT=path.png`` saves a screenshot of the bot fight.
"""

from __future__ import annotations

import asyncio
import math
import os
import shutil
import socket
import threading
import time
from pathlib import Path

import pytest

pytest.importorskip("aiohttp", reason="the [web] extra (aiohttp) is not installed")
sync_api = pytest.importorskip("playwright.sync_api", reason="the python playwright package is not installed")

from aiohttp import web  # noqa: E402

CHROMIUM_ARGS = ["--enable-unsafe-swiftshader", "--use-angle=swiftshader", "--no-sandbox",
                 "--disable-gpu-sandbox", "--mute-audio"]


def _chromium() -> str | None:
    """``$GFNN_CHROMIUM`` when set (and only it), else a system Chromium, else None."""
    env = os.environ.get("GFNN_CHROMIUM")
    cands = [env] if env else ["/usr/bin/chromium", shutil.which("chromium"), shutil.which("chromium-browser"),
                               shutil.which("google-chrome")]
    for c in cands:
        if c and Path(c).is_file() and os.access(c, os.X_OK):
            return c
    return None


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class _Server:
    """The real application in a background thread with its own event loop."""

    def __init__(self, app: web.Application):
        self.loop = asyncio.new_event_loop()
        self.runner = web.AppRunner(app)
        self.port = _free_port()
        self.loop.run_until_complete(self.runner.setup())
        self.loop.run_until_complete(web.TCPSite(self.runner, "127.0.0.1", self.port).start())
        self.thread = threading.Thread(target=self.loop.run_forever, daemon=True)
        self.thread.start()

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def close(self) -> None:
        asyncio.run_coroutine_threadsafe(self.runner.cleanup(), self.loop).result(15)
        self.loop.call_soon_threadsafe(self.loop.stop)
        self.thread.join(10)


CHROMIUM = _chromium()
pytestmark = [pytest.mark.slow, pytest.mark.timeout(180),
              pytest.mark.skipif(CHROMIUM is None, reason="no Chromium found (install chromium or set "
                                 "GFNN_CHROMIUM): browser test skipped")]


@pytest.fixture(scope="module")
def server():
    from gfnn.interaction.cli import DEFAULT_GESTURE, DEFAULT_SWORD
    from gfnn.interaction.session import load_models
    from gfnn.web.server import create_app

    srv = _Server(create_app(*load_models(DEFAULT_GESTURE, DEFAULT_SWORD)))
    yield srv
    srv.close()


@pytest.fixture(scope="module")
def page(server):
    exe = CHROMIUM
    with sync_api.sync_playwright() as p:
        try:
            browser = p.chromium.launch(executable_path=exe, args=CHROMIUM_ARGS)
        except Exception as exc:  # a browser that cannot start here is an environment problem
            pytest.skip(f"Chromium at {exe} does not start: {str(exc).splitlines()[0]}")
        pg = browser.new_page(viewport={"width": 1200, "height": 700})
        pg.problems = []
        pg.on("console", lambda m: pg.problems.append(f"console.{m.type}: {m.text}") if m.type == "error" else None)
        pg.on("pageerror", lambda e: pg.problems.append(f"page error: {e}"))
        pg.goto(f"{server.url}/static/index.html?quality=low")
        pg.wait_for_function("window.__gfnn && window.__gfnn.connection() === 'open'", timeout=15000)
        yield pg
        browser.close()


def _start(pg, player: str, condition: str, seconds: int) -> None:
    if pg.is_visible("#summary"):
        pg.click("#summary-close")
    pg.select_option("select[name=player]", player)
    pg.select_option("select[name=condition]", condition)
    if player == "bot":
        pg.select_option("select[name=bot]", "steady")
    pg.fill("input[name=seed]", "0")
    pg.fill("input[name=seconds]", str(seconds))
    pg.click("#btn-start")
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
    if os.environ.get("GFNN_SCREENSHOT"):
        pg.screenshot(path=os.environ["GFNN_SCREENSHOT"])
    pg.wait_for_selector("#summary:not([hidden])", timeout=15000)
    assert pg.evaluate("__gfnn.end.reason") == "time"
    strikes = pg.inner_text("#summary-keys [data-key=player_strikes] .key-value").strip()
    assert strikes.isdigit(), strikes
    assert int(strikes) == pg.evaluate("__gfnn.end.summary.player_strikes")
    assert '"player_strikes"' in pg.text_content("#summary-json")

    # ------------------------------------------------------------------ human fight, mouse
    _start(pg, "human", "D", 4)
    assert pg.evaluate("__gfnn.view()") == "first"
    t0 = time.monotonic()
    i = 0
    while time.monotonic() - t0 < 2.0:          # sweeps across the canvas
        i += 1
        pg.mouse.move(600 + 450 * math.sin(i / 3.0), 350 + 280 * math.cos(i / 4.0), steps=3)
        pg.wait_for_timeout(15)
    pg.mouse.move(700, 300)
    pg.wait_for_timeout(700)                     # at rest: the echo catches up with the local sword
    d = pg.evaluate("({n: __gfnn.frames, tracks: __gfnn.tracks, p: __gfnn.lastFrame.player,"
                    " local: __gfnn.localSword, errors: __gfnn.errors})")
    assert d["n"] > 30 and d["tracks"] > 5, d
    assert d["errors"] == [], d["errors"]
    echo = d["p"]
    assert echo["hilt"] is not None and echo["tip"] is not None and echo["head"] is not None, echo
    for key in ("hilt", "tip"):
        dist = math.dist(echo[key], d["local"][key])
        assert dist < 2.0, f"the server's {key} is {dist:.1f} cm from the client's: {echo[key]} vs {d['local'][key]}"
    pg.wait_for_selector("#summary:not([hidden])", timeout=15000)
    end = pg.evaluate("__gfnn.end")
    assert end["reason"] == "time" and end["summary"]["player"] == "human"
    assert end["summary"]["robustness"]["samples_received"] > 5
    assert pg.inner_text("#summary-keys [data-key=strikes] .key-value").strip().isdigit()
    assert pg.problems == [], pg.problems
