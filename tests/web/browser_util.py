"""Shared by the headless-Chromium tests (test_browser.py, test_viewer_browser.py): finding the
browser, launching it, and running an aiohttp application on a free port in a background thread.

Needs the python ``playwright`` package and a system Chromium (``playwright install`` is not
used: the browser is ``$GFNN_CHROMIUM`` when set, else ``/usr/bin/chromium`` or one on the PATH).
WebGL runs on SwiftShader (software): pages are opened with ``?quality=low``.
"""

from __future__ import annotations

import asyncio
import os
import shutil
import socket
import threading
from pathlib import Path

import pytest

CHROMIUM_ARGS = ["--enable-unsafe-swiftshader", "--use-angle=swiftshader", "--no-sandbox",
                 "--disable-gpu-sandbox", "--mute-audio"]


def chromium() -> str | None:
    """``$GFNN_CHROMIUM`` when set (and only it), else a system Chromium, else None."""
    env = os.environ.get("GFNN_CHROMIUM")
    cands = [env] if env else ["/usr/bin/chromium", shutil.which("chromium"), shutil.which("chromium-browser"),
                               shutil.which("google-chrome")]
    for c in cands:
        if c and Path(c).is_file() and os.access(c, os.X_OK):
            return c
    return None


CHROMIUM = chromium()
SKIP_NO_CHROMIUM = pytest.mark.skipif(CHROMIUM is None, reason="no Chromium found (install chromium or set "
                                      "GFNN_CHROMIUM): browser test skipped")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class BackgroundServer:
    """An aiohttp application in a background thread with its own event loop."""

    def __init__(self, app):
        from aiohttp import web

        self.loop = asyncio.new_event_loop()
        self.runner = web.AppRunner(app)
        self.port = free_port()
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


def launch(p, exe: str | None = None):
    """Launch Chromium with playwright ``p`` (``sync_playwright()``); skips the test when the
    browser cannot start here (an environment problem, not a failure)."""
    exe = exe or CHROMIUM
    try:
        browser = p.chromium.launch(executable_path=exe, args=CHROMIUM_ARGS)
    except Exception as exc:
        pytest.skip(f"Chromium at {exe} does not start: {str(exc).splitlines()[0]}")
    probe = browser.new_page()
    webgl = probe.evaluate("() => { const c = document.createElement('canvas');"
                           " return !!(c.getContext('webgl2') || c.getContext('webgl')); }")
    probe.close()
    if not webgl:  # the client needs WebGL; a Chromium without (software) GL is an environment gap
        browser.close()
        pytest.skip(f"Chromium at {exe} has no WebGL here (SwiftShader missing?): browser test skipped")
    return browser


def watch_problems(pg) -> list[str]:
    """Collect console errors and page errors of page ``pg`` into ``pg.problems`` (returned)."""
    pg.problems = []
    pg.on("console", lambda m: pg.problems.append(f"console.{m.type}: {m.text}") if m.type == "error" else None)
    pg.on("pageerror", lambda e: pg.problems.append(f"page error: {e}"))
    return pg.problems


def open_fight_page(browser, url: str):
    """The live fight's page of the server at ``url`` (low quality, watched for problems), once
    its WebSocket is open."""
    pg = browser.new_page(viewport={"width": 1200, "height": 700})
    watch_problems(pg)
    pg.goto(f"{url}/static/index.html?quality=low")
    pg.wait_for_function("window.__gfnn && window.__gfnn.connection() === 'open'", timeout=15000)
    return pg
