"""gfnn locomotion play over a real socket (gfnn.web.play): ready, paced frames, the client's
messages and their bounds, sessions at once, a failing session; and the CLI's errors."""

from __future__ import annotations

import asyncio
import json
import time

import numpy as np
import pytest

aiohttp = pytest.importorskip("aiohttp", reason="the [web] extra (aiohttp) is not installed")
from ws_util import recv_json as _recv  # noqa: E402
from ws_util import start_client as _client  # noqa: E402

from gfnn.locomotion.controller import Controller, ControllerConfig  # noqa: E402
from gfnn.locomotion.play import PlaySession  # noqa: E402
from gfnn.web.play import MAX_PLAY_MESSAGE_BYTES, create_play_app, parse_control  # noqa: E402
from gfnn.web.protocol import ProtocolError  # noqa: E402

pytestmark = pytest.mark.timeout(120)
CFG = ControllerConfig(diverge_bone_ratio=(0.0, 1e9))


@pytest.fixture
def factory(tiny_runtime):
    rt, _ = tiny_runtime
    return lambda: PlaySession([Controller(rt, config=CFG), Controller(rt, config=CFG)], ["gfnn", "twin"])


async def _next(ws, kind, timeout=10.0) -> dict:
    while True:
        m = await _recv(ws, timeout)
        if m["type"] == kind:
            return m


def test_ready_then_paced_frames_that_follow_the_stick(factory):
    async def go():
        client = await _client(create_play_app(factory))
        try:
            r = await client.get("/", allow_redirects=False)
            assert r.status == 302 and r.headers["Location"] == "/static/play.html"
            assert (await client.get("/static/play.html")).status == 200          # the page ships beside
            h = await (await client.get("/health")).json()
            assert h["ok"] and h["sessions"] == 0 and [c["name"] for c in h["characters"]] == ["gfnn", "twin"]
            ws = await client.ws_connect("/ws")
            ready = await _recv(ws)
            assert ready["type"] == "ready" and ready["fps"] == 24.0 and ready["mode"] == "stick"
            assert [c["name"] for c in ready["characters"]] == ["gfnn", "twin"]
            h = await (await client.get("/health")).json()
            assert h["sessions"] == 1
            first = await _next(ws, "frame")
            await ws.send_str(json.dumps({"type": "control", "direction": 0.0, "speed": 200.0}))
            t0 = time.monotonic()
            frames = []
            while time.monotonic() - t0 < 1.5:
                frames.append(await _next(ws, "frame"))
            rate = len(frames) / (time.monotonic() - t0)
            assert 16 <= rate <= 27, rate                               # 24 per second, paced
            assert [f["i"] for f in frames] == list(range(frames[0]["i"], frames[0]["i"] + len(frames)))
            last = frames[-1]["characters"][0]
            assert last["requested"][1] == pytest.approx(200.0)
            assert last["root"][1] > first["characters"][0]["root"][1] + 20    # moved along +z
            await ws.close()
        finally:
            await client.close()
    asyncio.run(go())


def test_a_burst_past_the_rate_limit_is_dropped_and_counted(factory):
    """120 messages a second: of a burst of 400 stick requests most are dropped, counted in the
    frames, without a reply."""
    from gfnn.web.play import MAX_PLAY_MESSAGES_PER_S

    async def go():
        client = await _client(create_play_app(factory))
        try:
            ws = await client.ws_connect("/ws")
            assert (await _recv(ws))["type"] == "ready"
            assert (await _next(ws, "frame"))["dropped_messages"] == 0
            for k in range(400):
                await ws.send_str(json.dumps({"type": "control", "direction": 0.0, "speed": float(k)}))
            t0, dropped, kinds = time.monotonic(), 0, set()
            while dropped == 0 and time.monotonic() - t0 < 10.0:    # frames queued before the burst count 0
                m = await _recv(ws)
                kinds.add(m["type"])
                dropped = m.get("dropped_messages", 0)
            assert 0 < dropped <= 400 - MAX_PLAY_MESSAGES_PER_S, dropped
            assert kinds == {"frame"}                                 # no reply to a dropped (or valid) message
            await ws.close()
        finally:
            await client.close()
    asyncio.run(go())


def test_mode_reset_pause_and_malformed_messages(factory):
    async def go():
        client = await _client(create_play_app(factory))
        try:
            ws = await client.ws_connect("/ws")
            await _next(ws, "ready")
            await ws.send_str(json.dumps({"type": "mode", "mode": "path"}))
            f = await _next(ws, "frame")
            while f["mode"] != "path":
                f = await _next(ws, "frame")
            assert f["i"] <= 3 and "path_error" in f["characters"][0]
            await ws.send_str(json.dumps({"type": "pause", "paused": True}))
            await asyncio.sleep(0.3)
            last = f["i"]
            while True:                                   # drain what was sent before the pause
                try:
                    last = (await _recv(ws, 0.3))["i"]
                except asyncio.TimeoutError:
                    break
            with pytest.raises(asyncio.TimeoutError):
                await _recv(ws, 0.5)                      # nothing while paused
            await ws.send_str(json.dumps({"type": "pause", "paused": False}))
            held = await _next(ws, "frame")
            assert held["i"] == last + 1                # the clock held, no burst, nothing skipped
            await ws.send_str(json.dumps({"type": "reset"}))
            f = await _next(ws, "frame")
            while f["i"] > 3:
                f = await _next(ws, "frame")
            for bad, needle in [("not json", "not valid JSON"), ('{"type": "fly"}', "control, mode, reset, pause"),
                                ('{"type": "control", "speed": 1}', "control.direction"),
                                ('{"type": "control", "direction": "left", "speed": 1}', "must be a number"),
                                ('{"type": "mode", "mode": "run"}', "stick, path"),
                                ('{"type": "pause", "paused": 1}', "true or false")]:
                await ws.send_str(bad)
                e = await _next(ws, "error")
                assert needle in e["message"], (bad, e)
            await ws.send_bytes(b"\x00")
            assert "binary" in (await _next(ws, "error"))["message"]
            # null and absurd numbers go to the controllers, which ignore or clamp them
            await ws.send_str('{"type": "control", "direction": null, "speed": 1e300}')
            for _ in range(5):
                f = await _next(ws, "frame")
            assert all(np.isfinite(np.asarray(c["joints"])).all() for c in f["characters"])
            await ws.close()
            # too long: aiohttp closes the socket (1009)
            ws = await client.ws_connect("/ws")
            await _next(ws, "ready")
            await ws.send_str(json.dumps({"type": "reset", "pad": "x" * MAX_PLAY_MESSAGE_BYTES}))
            while (m := await ws.receive(timeout=10)).type == aiohttp.WSMsgType.TEXT:
                pass
            assert ws.close_code == 1009
        finally:
            await client.close()
    asyncio.run(go())


def test_too_many_malformed_messages_close_the_socket(factory):
    async def go():
        client = await _client(create_play_app(factory))
        try:
            ws = await client.ws_connect("/ws")
            await _next(ws, "ready")
            for _ in range(50):
                await ws.send_str("{")
            while (await ws.receive(timeout=10)).type == aiohttp.WSMsgType.TEXT:
                pass
            assert ws.close_code == 1008
        finally:
            await client.close()
    asyncio.run(go())


def test_sessions_are_bounded_and_released(factory):
    async def go():
        client = await _client(create_play_app(factory, max_sessions=1))
        try:
            a = await client.ws_connect("/ws")
            await _next(a, "ready")
            b = await client.ws_connect("/ws")
            e = await _recv(b)
            assert e["type"] == "error" and "--max-sessions" in e["message"]
            assert (await b.receive(timeout=5)).type in (aiohttp.WSMsgType.CLOSE, aiohttp.WSMsgType.CLOSED)
            assert b.close_code == 1013
            await a.close()
            for _ in range(50):
                if (await (await client.get("/health")).json())["sessions"] == 0:
                    break
                await asyncio.sleep(0.05)
            c = await client.ws_connect("/ws")
            assert (await _recv(c))["type"] == "ready"          # the slot came back
            await c.close()
        finally:
            await client.close()
    asyncio.run(go())


def test_a_failing_session_says_so_and_closes_1011(tiny_runtime):
    rt, _ = tiny_runtime

    class Broken(PlaySession):
        def step(self):
            if self.index >= 3:
                raise RuntimeError("boom")
            return super().step()

    async def go():
        client = await _client(create_play_app(lambda: Broken([Controller(rt, config=CFG)], ["x"])))
        try:
            ws = await client.ws_connect("/ws")
            e = await _next(ws, "error")
            assert "RuntimeError" in e["message"] and "boom" in e["message"]
            assert (await ws.receive(timeout=5)).type in (aiohttp.WSMsgType.CLOSE, aiohttp.WSMsgType.CLOSED)
            assert ws.close_code == 1011
            h = await (await client.get("/health")).json()
            assert h["sessions"] == 0
        finally:
            await client.close()
    asyncio.run(go())


def test_parse_control():
    assert parse_control({"direction": 1, "speed": 2.5}) == (1.0, 2.5)
    d, v = parse_control({"direction": None, "speed": 3})
    assert np.isnan(d) and v == 3.0
    for bad in ({"speed": 1}, {"direction": True, "speed": 1}, {"direction": [1], "speed": 1}):
        with pytest.raises(ProtocolError):
            parse_control(bad)


def test_create_play_app_refuses_bad_arguments(factory):
    with pytest.raises(ValueError, match="max_sessions"):
        create_play_app(factory, max_sessions=0)


# ------------------------------------------------------------------ the CLI (server stubbed)
@pytest.fixture
def model_file(tiny_runtime, tmp_path):
    from gfnn.io.modelfile import save_model

    _, pred = tiny_runtime
    path = tmp_path / "gfnn_cubic_3x3" / "seed0" / "model.json"
    path.parent.mkdir(parents=True)
    save_model(path, pred)
    return path


@pytest.fixture
def served(monkeypatch):
    import gfnn.web.play as play

    calls = []
    monkeypatch.setattr(play, "run_play", lambda factory, host, port, **kw: calls.append((factory, host, port, kw)))
    return calls


def test_cli_builds_one_session_per_viewer(model_file, served):
    from typer.testing import CliRunner

    from gfnn.cli import app

    r = CliRunner().invoke(app, ["locomotion", "play", str(model_file), str(model_file), "--name", "a",
                                 "--name", "b", "--port", "9001", "--spacing", "100"])
    assert r.exit_code == 0, r.output
    (factory, host, port, kw), = served
    assert host == "127.0.0.1" and port == 9001 and kw["max_sessions"] == 2
    s1, s2 = factory(), factory()
    assert [c.name for c in s1.characters] == ["a", "b"]
    assert s1.characters[0].controller is not s2.characters[0].controller     # each viewer its own state
    assert s1.characters[0].controller.model is s2.characters[0].controller.model   # one runtime
    assert s1.characters[1].offset[0] - s1.characters[0].offset[0] == 100.0
    r = CliRunner().invoke(app, ["locomotion", "play", str(model_file)])
    assert r.exit_code == 0, r.output
    assert [c.name for c in served[-1][0]().characters] == ["gfnn_cubic_3x3/seed0"]


def test_cli_errors_name_what_to_fix(model_file, served, tmp_path):
    from typer.testing import CliRunner

    from gfnn.cli import app

    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    cases = [([str(tmp_path / "none.json")], "no such model file"),
             ([str(bad)], "bad.json"),
             ([str(model_file), "--name", "a", "--name", "b"], "--name given 2"),
             ([str(model_file), "--port", "0"], "--port"),
             ([str(model_file), "--max-sessions", "0"], "--max-sessions"),
             ([str(model_file), "--spacing", "nan"], "--spacing"),
             ([str(model_file), "--limit-turn"], "turn_envelope")]
    for args, needle in cases:
        r = CliRunner().invoke(app, ["locomotion", "play", *args])
        assert r.exit_code == 2 and needle in r.output, (args, r.output)
    assert served == []
