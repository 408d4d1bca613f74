"""gfnn serve over a real socket: the WebSocket protocol of docs/live.md, its bounds and the
static client (gfnn.web.server; the fights run in real time, so they are short)."""

from __future__ import annotations

import asyncio
import json

import numpy as np
import pytest

aiohttp = pytest.importorskip("aiohttp", reason="the [web] extra (aiohttp) is not installed")
from ws_util import recv_json as _recv  # noqa: E402
from ws_util import start_client as _client  # noqa: E402

from gfnn.interaction.cli import DEFAULT_GESTURE, DEFAULT_SWORD  # noqa: E402
from gfnn.interaction.session import load_models  # noqa: E402
from gfnn.web.server import create_app  # noqa: E402

pytestmark = pytest.mark.timeout(120)


@pytest.fixture(scope="module")
def models():
    return load_models(DEFAULT_GESTURE, DEFAULT_SWORD)


def _run(coro):
    return asyncio.run(coro)


async def _until(ws, kind, timeout=15.0):
    seen = []
    while True:
        m = await _recv(ws, timeout)
        seen.append(m)
        if m["type"] == kind:
            return m, seen


def test_bot_fight_streams_frames_and_ends_with_the_fight_json(models):
    async def go():
        client = await _client(create_app(*models))
        try:
            ws = await client.ws_connect("/ws")
            await ws.send_str(json.dumps({"type": "start", "player": "bot", "condition": "A", "bot": "aggressive",
                                          "seed": 1, "seconds": 3}))
            ready = await _recv(ws, 60)
            assert ready["type"] == "ready" and ready["protocol"] == 1 and ready["player"] == "bot"
            assert ready["bot"] == "aggressive"
            assert len(ready["skeleton"]["names"]) == 25 == len(ready["skeleton"]["parents"])
            end, seen = await _until(ws, "end")
            frames = [m for m in seen if m["type"] == "frame"]
            assert 85 <= len(frames) <= 91                              # 3 s at 30 fps
            ts = [f["t"] for f in frames]
            assert ts == sorted(ts)
            assert all(len(f["character"]) == 25 and f["state"] for f in frames)
            assert any(f["player"]["tip"] is not None for f in frames)
            s = end["summary"]
            assert end["reason"] == "time"
            for key in ("player_strikes", "blocked_fraction", "character_attacks", "hits_taken", "hits_landed"):
                assert key in s
            assert s["live"]["lag_s"] < 1.0 and s["seconds"] == 3.0
            await ws.close()
        finally:
            await client.close()
    _run(go())


def test_human_fight_tracks_stop_and_bad_samples(models):
    async def go():
        client = await _client(create_app(*models))
        try:
            ws = await client.ws_connect("/ws")
            await ws.send_str(json.dumps({"type": "start", "player": "human", "condition": "D", "seconds": 30,
                                          "hand": "right", "height_cm": 180}))
            ready = await _recv(ws, 60)
            assert ready["player"] == "human" and ready["bot"] is None   # a person plays: no bot named
            D = ready["distance_cm"]
            q = [0.0, 1.0, 0.0, 0.0]                 # blade along scene -z, toward the character
            frames = []
            for i in range(60):
                bad = i % 10 == 9                    # every 10th sample: a NaN right hand
                right = [float("nan")] * 7 if bad else [20.0, 120.0, -40.0, *q]
                await ws.send_str(json.dumps({"type": "track", "head": [0, 175, 0, 0, 0, 0, 1],
                                              "left": [20, 110, -35, *q], "right": right}))
                await asyncio.sleep(1 / 90)
                while True:
                    try:
                        m = await ws.receive_json(timeout=0.001)
                    except asyncio.TimeoutError:
                        break
                    frames.append(m)
            await ws.send_str(json.dumps({"type": "track"}))            # names no device
            await ws.send_str(json.dumps({"type": "stop"}))
            end, seen = await _until(ws, "end")
            frames += [m for m in seen if m["type"] == "frame"]
            assert end["reason"] == "stop"
            errors = [m["message"] for m in seen if m["type"] == "error"]
            assert len(errors) == 1 and "names none of head, left, right" in errors[0], seen
            for late in ("stop", "track"):                               # after the end: said so
                await ws.send_str(json.dumps({"type": late, "head": None}))
                m = await _recv(ws)
                assert m["type"] == "error" and "over" in m["message"], (late, m)
            tipped = [f for f in frames if f["type"] == "frame" and f["player"]["tip"] is not None]
            assert tipped, "the server echoes the player's sword"
            # the sword: 90 cm from the right hand along its +z (scene -z)
            np.testing.assert_allclose(tipped[-1]["player"]["tip"], [20.0, 120.0, -130.0], atol=0.11)
            assert all(abs(np.mean([p[2] for p in f["character"]]) + D) < 40 for f in frames if f["type"] == "frame")
            s = end["summary"]
            assert s["player"] == "human" and s["live"]["rejected_devices"] == 6
            assert s["robustness"]["samples_received"] == 60 and s["robustness"]["nan_poses"] == 0
            await ws.close()
        finally:
            await client.close()
    _run(go())


def test_a_burst_past_the_rate_limit_is_dropped_and_counted(models):
    """240 messages a second (docs/live.md): a burst of 600 track samples is cut to what the
    token bucket allows, the rest dropped without a reply and counted in the summary."""
    from gfnn.web.protocol import MAX_MESSAGES_PER_S

    async def go():
        client = await _client(create_app(*models))
        try:
            ws = await client.ws_connect("/ws")
            await ws.send_str(json.dumps({"type": "start", "player": "human", "condition": "C", "seconds": 30}))
            assert (await _recv(ws, 60))["type"] == "ready"
            q = [0.0, 1.0, 0.0, 0.0]
            track = json.dumps({"type": "track", "head": [0, 175, 0, 0, 0, 0, 1], "left": [20, 110, -35, *q],
                                "right": [20, 120, -40, *q]})
            for _ in range(600):
                await ws.send_str(track)
            await asyncio.sleep(1.0)                        # the bucket refills
            await ws.send_str(json.dumps({"type": "stop"}))
            end, _ = await _until(ws, "end")
            live, rob = end["summary"]["live"], end["summary"]["robustness"]
            assert live["dropped_messages"] > 0
            assert rob["samples_received"] + live["dropped_messages"] == 600       # each one accounted for
            assert rob["samples_received"] < 600 and rob["samples_received"] >= MAX_MESSAGES_PER_S
            await ws.close()
        finally:
            await client.close()
    _run(go())


def test_malformed_messages_get_errors_then_a_close(models):
    async def go():
        client = await _client(create_app(*models))
        try:
            ws = await client.ws_connect("/ws")
            for text, expect in [("{nope", "JSON"), ('{"type": "jump"}', "unknown type"),
                                 ('{"type": "track", "head": null}', "start"),
                                 ('{"type": "stop"}', "start first"),
                                 ('{"type": "start", "condition": "B"}', "condition"),
                                 ('{"type": "start", "player": "bot", "bot": "ninja"}', "bot")]:
                await ws.send_str(text)
                m = await _recv(ws)
                assert m["type"] == "error" and expect in m["message"], (text, m)
            await ws.send_bytes(b"\x00\x01")
            assert "binary" in (await _recv(ws))["message"]
            for _ in range(50 - 7):
                await ws.send_str("[]")
            for _ in range(50 - 7 - 1):
                assert (await _recv(ws))["type"] == "error"
            last = await _recv(ws)
            assert last["type"] == "error"
            msg = await ws.receive(timeout=5)
            assert msg.type in (aiohttp.WSMsgType.CLOSE, aiohttp.WSMsgType.CLOSED)
            assert ws.close_code == 1008
        finally:
            await client.close()
    _run(go())


def test_oversize_message_closes_and_busy_server_refuses(models):
    async def go():
        client = await _client(create_app(*models, max_fights=1))
        try:
            ws = await client.ws_connect("/ws")
            await ws.send_str(json.dumps({"type": "track", "pad": "x" * 20000}))
            msg = await ws.receive(timeout=5)
            assert msg.type in (aiohttp.WSMsgType.CLOSE, aiohttp.WSMsgType.CLOSED)
            assert ws.close_code == 1009                                 # message too big
            a = await client.ws_connect("/ws")
            await a.send_str(json.dumps({"type": "start", "player": "human", "condition": "C", "seconds": 5}))
            assert (await _recv(a, 60))["type"] == "ready"
            b = await client.ws_connect("/ws")
            await b.send_str(json.dumps({"type": "start", "player": "human", "condition": "C", "seconds": 5}))
            m = await _recv(b, 10)
            assert m["type"] == "error" and "fights already" in m["message"]
            await b.receive(timeout=5)
            assert b.close_code == 1013
            await a.close()
            r = await client.get("/health")
            h = await r.json()
            assert h["ok"] and h["max_fights"] == 1 and h["models"] == {"gesture": True, "sword": True}
        finally:
            await client.close()
    _run(go())


def test_static_client_and_models_missing():
    async def go():
        client = await _client(create_app(None, None))
        try:
            r = await client.get("/", allow_redirects=False)
            assert r.status == 302 and r.headers["Location"] == "/static/index.html"
            r = await client.get("/static/index.html")
            assert r.status == 200 and "<html" in (await r.text()).lower()
            assert (await client.get("/static/../server.py")).status in (403, 404)
            ws = await client.ws_connect("/ws")
            await ws.send_str(json.dumps({"type": "start", "condition": "A"}))
            m = await _recv(ws)
            assert m["type"] == "error" and "--gesture-model" in m["message"]
            await ws.close()
        finally:
            await client.close()
    _run(go())


def test_fight_slots_are_never_leaked_nor_exceeded(models):
    """A close right after start, a close mid-fight and a stop all give the slot back;
    simultaneous starts never exceed max_fights (review findings 1, 2)."""
    async def go():
        app = create_app(*models, max_fights=2)
        client = await _client(app)
        try:
            async def fights():
                return (await (await client.get("/health")).json())["fights"]

            start = json.dumps({"type": "start", "player": "human", "condition": "D", "seconds": 30})
            for _ in range(3):                                  # close before ready
                ws = await client.ws_connect("/ws")
                await ws.send_str(start)
                await ws.close()
            for _ in range(50):
                if await fights() == 0:
                    break
                await asyncio.sleep(0.1)
            assert await fights() == 0
            ws = await client.ws_connect("/ws")                 # close mid-fight
            await ws.send_str(start)
            assert (await _recv(ws, 60))["type"] == "ready"
            await ws.close()
            ws = await client.ws_connect("/ws")                 # stop
            await ws.send_str(start)
            assert (await _recv(ws, 60))["type"] == "ready"
            await ws.send_str('{"type": "stop"}')
            await _until(ws, "end")
            await ws.send_str('{"type": "track", "head": null}')
            m = await _recv(ws)
            assert m["type"] == "error" and "over" in m["message"]  # no track after the end
            await ws.close()
            await asyncio.sleep(0.3)
            assert await fights() == 0
            socks = [await client.ws_connect("/ws") for _ in range(5)]   # five at once
            await asyncio.gather(*[s.send_str(start) for s in socks])
            first = await asyncio.gather(*[_recv(s, 60) for s in socks])
            kinds = sorted(m["type"] for m in first)
            assert kinds.count("ready") == 2 and kinds.count("error") == 3, kinds
            assert await fights() == 2
            for s in socks:
                await s.close()
        finally:
            await client.close()
    _run(go())


def test_hostile_numbers_and_a_failing_fight(models, monkeypatch):
    """Integers of hundreds of digits get an error, not a dropped connection; a fight that
    raises says so and closes with 1011 (review findings 3, 6)."""
    from gfnn.interaction.live import LiveFight

    async def go():
        client = await _client(create_app(*models))
        try:
            ws = await client.ws_connect("/ws")
            for text, why in [('{"type": "start", "seed": ' + "9" * 400 + "}", "more than 15 digits"),
                              ('{"type": "start", "seed": ' + "9" * 5000 + "}", "more than 15 digits"),
                              ('{"type": "start", "seconds": 1e400}', "start.seconds must be a number")]:
                await ws.send_str(text)
                m = await _recv(ws)
                assert m["type"] == "error" and why in m["message"], (text[:40], m)   # the protocol's own check
            await ws.send_str(json.dumps({"type": "start", "player": "human", "condition": "C", "seconds": 5}))
            assert (await _recv(ws, 60))["type"] == "ready"      # the connection survived
            head = [0, 175, 0, 0, 0, 0, 1]
            for t in (-1, 1e400, "soon"):                        # a track's clock out of range, inside a fight
                await ws.send_str(json.dumps({"type": "track", "t": t, "head": head}).replace("Infinity", "1e400"))
                while (m := await _recv(ws))["type"] == "frame":
                    pass
                assert m["type"] == "error" and "track.t must be the client's clock" in m["message"], (t, m)
            await ws.close()

            def boom(self, now=0.0):
                raise RuntimeError("simulated bug")
            monkeypatch.setattr(LiveFight, "tick", boom)
            ws = await client.ws_connect("/ws")
            await ws.send_str(json.dumps({"type": "start", "player": "bot", "condition": "C", "seconds": 5}))
            assert (await _recv(ws, 60))["type"] == "ready"
            m = await _recv(ws, 10)
            assert m["type"] == "error" and "simulated bug" in m["message"]
            await ws.receive(timeout=5)
            assert ws.close_code == 1011
            h = await (await client.get("/health")).json()
            assert h["fights"] == 0
        finally:
            await client.close()
    _run(go())
