"""The browser client when the server refuses a start (headless Chromium; see test_browser.py
for the requirements). Its own module: the server must start before playwright's loop runs."""

from __future__ import annotations

import pytest

pytest.importorskip("aiohttp", reason="the [web] extra (aiohttp) is not installed")
sync_api = pytest.importorskip("playwright.sync_api", reason="the python playwright package is not installed")

from browser_util import SKIP_NO_CHROMIUM, BackgroundServer, launch, open_fight_page  # noqa: E402

pytestmark = [pytest.mark.slow, pytest.mark.timeout(120), SKIP_NO_CHROMIUM]


def test_a_refused_start_says_so_in_the_status():
    """A server without models refuses condition A: the page shows the server's message and its
    status says the start was refused (it kept "start sent" before)."""
    from gfnn.web.server import create_app

    srv = BackgroundServer(create_app(None, None))
    try:
        with sync_api.sync_playwright() as p:
            browser = launch(p)
            pg = open_fight_page(browser, srv.url)
            pg.select_option("select[name=player]", "bot")
            pg.select_option("select[name=condition]", "A")
            pg.click("#btn-start")
            pg.wait_for_function("document.getElementById('status').textContent.includes('refused')", timeout=15000)
            assert "needs the gesture and sword models" in pg.inner_text("#error")
            assert pg.is_enabled("#btn-start")
            # a bot fight is limited to the server's 600 s: the form says so and sends no more
            assert pg.get_attribute("input[name=seconds]", "max") == "600"
            # a refused start on the connection that follows a finished fight frees Start too
            # (it stayed disabled: the new connection kept the old fight's `ready`)
            pg.select_option("select[name=condition]", "C")   # needs no models
            pg.fill("input[name=seconds]", "1")
            pg.click("#btn-start")
            pg.wait_for_function("window.__gfnn.end !== null", timeout=30000)
            pg.wait_for_function("window.__gfnn.connection() === 'open'", timeout=15000)
            pg.select_option("select[name=condition]", "A")
            pg.click("#btn-start")
            pg.wait_for_function("document.getElementById('status').textContent.includes('refused')", timeout=15000)
            assert pg.is_enabled("#btn-start")
            assert pg.problems == [], pg.problems
            browser.close()
    finally:
        srv.close()
