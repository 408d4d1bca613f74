"""``gfnn locomotion play``: drive trained locomotion models in the browser (``docs/locomotion_play.md``).

    gfnn locomotion play MODEL.json [MODEL.json ...] [--host 127.0.0.1] [--port 8767]

One WebSocket (``/ws``) per viewer; each gets its own :class:`gfnn.locomotion.play.PlaySession`
(its own controllers on the shared, stateless numpy runtimes) and is paced at the models'
frame rate (24 fps): the server sends ``ready`` (skeletons, lanes, the evaluation path) and
then one ``frame`` per model frame. Client messages (JSON text, at most 1 KiB, at most 120
per second, extra ones dropped and counted in each frame's ``dropped_messages``; 50 malformed
ones close the socket with code 1008):

* ``{"type": "control", "direction": rad, "speed": cm/s}``: the stick's request (world
  direction, 0 = +z, + towards +x). ``null`` or absurd numbers reach the controllers, which
  ignore or clamp them and count it in the frame (``control_ignored`` / ``control_clamped``).
* ``{"type": "mode", "mode": "stick" | "path"}``: switch and start again.
* ``{"type": "reset"}``: start again; ``{"type": "pause", "paused": bool}``: hold the clock.

``--max-sessions`` viewers at once (more get an ``error`` and a close with code 1013). If the
loop falls behind by more than 0.25 s the clock is pushed back (no burst of frames) and the
frame's ``lag_s`` says by how much in all. Binds 127.0.0.1 by default. HTTP: ``/`` redirects to
``/static/play.html``; ``/health``.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import time
from dataclasses import dataclass
from typing import Callable

from aiohttp import web

from gfnn.locomotion.play import MODES, PlaySession
from gfnn.web.protocol import ProtocolError, parse_message
from gfnn.web.server import STATIC_DIR, JsonSocket, dumps_message

__all__ = ["create_play_app", "run_play", "parse_control", "MAX_PLAY_MESSAGE_BYTES", "MAX_PLAY_MESSAGES_PER_S"]

MAX_PLAY_MESSAGE_BYTES = 1024
MAX_PLAY_MESSAGES_PER_S = 120
TYPES = ("control", "mode", "reset", "pause")
_MAX_BEHIND_S = 0.25
_log = logging.getLogger("gfnn.web.play")


def parse_control(obj: dict) -> tuple[float, float]:
    """Validate a ``control`` message: ``direction`` and ``speed`` numbers or ``null``
    (``null`` becomes NaN, which the controllers ignore and count)."""
    out = []
    for key in ("direction", "speed"):
        if key not in obj:
            raise ProtocolError(f"control.{key} is missing: send {{\"type\": \"control\", \"direction\": rad, "
                                f"\"speed\": cm/s}}")
        v = obj[key]
        if v is None:
            out.append(math.nan)
        elif isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ProtocolError(f"control.{key} must be a number (or null), got {str(v)[:40]!r}")
        else:
            out.append(float(v))
    return out[0], out[1]


@dataclass
class _PlayState:
    factory: Callable[[], PlaySession]
    max_sessions: int
    sessions: int = 0


_STATE = web.AppKey("gfnn_play_state", _PlayState)


class _Viewer(JsonSocket):
    """One WebSocket: validation and one session's pacing."""

    def __init__(self, ws: web.WebSocketResponse, session: PlaySession):
        super().__init__(ws, MAX_PLAY_MESSAGES_PER_S)
        self.session = session
        self.paused = False
        self.lag_s = 0.0
        self.restart = True        # re-anchor the clock (start, reset, mode, resume)

    async def handle(self, text) -> None:
        if not self.limiter.allow(time.monotonic()):
            return
        try:
            obj = parse_message(text, TYPES, MAX_PLAY_MESSAGE_BYTES)
            t = obj["type"]
            if t == "control":
                self.session.set_request(*parse_control(obj))
            elif t == "mode":
                m = obj.get("mode")
                if m not in MODES:
                    raise ProtocolError(f"mode.mode must be one of {', '.join(MODES)}, got {str(m)[:40]!r}")
                self.session.set_mode(m)
                self.restart = True
            elif t == "reset":
                self.session.reset()
                self.restart = True
            elif t == "pause":
                p = obj.get("paused")
                if not isinstance(p, bool):
                    raise ProtocolError(f"pause.paused must be true or false, got {str(p)[:40]!r}")
                self.paused = p
                self.restart = True
        except ProtocolError as exc:
            await self.error(str(exc))

    async def run(self) -> None:
        """Send ``ready``, then one frame per model frame until the socket closes; a failing
        session says so and closes with code 1011 (never a silent hang)."""
        try:
            await self._frames()
        except asyncio.CancelledError:
            raise
        except Exception as exc:
            _log.exception("gfnn locomotion play: the session failed")
            with contextlib.suppress(Exception):
                await self.send({"type": "error", "message": f"internal error: {type(exc).__name__}: "
                                 f"{str(exc)[:200]} (please report it)"})
                await self.ws.close(code=1011, message=b"internal error")

    async def _frames(self) -> None:
        s = self.session
        dt = 1.0 / s.fps
        await self.send({"type": "ready", "protocol": 1, **s.info()})
        t0, n = time.monotonic(), 0
        while not self.ws.closed:
            if self.paused:
                await asyncio.sleep(0.05)
                continue
            if self.restart:
                t0, n, self.restart = time.monotonic(), 0, False
            behind = time.monotonic() - (t0 + n * dt)
            if behind > _MAX_BEHIND_S:          # a slow machine: push the clock back, no burst
                self.lag_s += behind - _MAX_BEHIND_S
                t0 += behind - _MAX_BEHIND_S
            msg = s.step()
            msg["lag_s"] = round(self.lag_s, 3)
            msg["dropped_messages"] = self.limiter.dropped     # past the rate limit, in all
            await self.send(msg)
            n += 1
            await asyncio.sleep(max(0.0, t0 + n * dt - time.monotonic()))


async def _ws_handler(request: web.Request) -> web.WebSocketResponse:
    st = request.app[_STATE]
    ws = web.WebSocketResponse(max_msg_size=MAX_PLAY_MESSAGE_BYTES, heartbeat=20.0)
    await ws.prepare(request)
    if st.sessions >= st.max_sessions:
        await ws.send_str(dumps_message({"type": "error", "message": f"the server plays {st.max_sessions} session(s) at "
                                  "once and all are taken: try again later (gfnn locomotion play --max-sessions)"}))
        await ws.close(code=1013, message=b"busy")
        return ws
    st.sessions += 1
    task = None
    try:
        try:
            session = st.factory()
        except Exception as exc:   # (one was built at start: this is unexpected)
            _log.exception("gfnn locomotion play: cannot build a session")
            await ws.send_str(dumps_message({"type": "error", "message": f"cannot start a session: {type(exc).__name__}: "
                                      f"{str(exc)[:200]}"}))
            await ws.close(code=1011, message=b"internal error")
            return ws
        viewer = _Viewer(ws, session)
        task = asyncio.create_task(viewer.run())
        await viewer.receive_loop(_log)
    finally:
        if task is not None and not task.done():
            task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await task
        st.sessions -= 1
    return ws


def create_play_app(factory: Callable[[], PlaySession], *, max_sessions: int = 2) -> web.Application:
    """The application: ``factory()`` makes one viewer's session (new controllers each time)."""
    if max_sessions < 1:
        raise ValueError(f"max_sessions must be >= 1, got {max_sessions}")
    if not (STATIC_DIR / "play.html").exists():
        raise FileNotFoundError(f"the play page is missing: {STATIC_DIR / 'play.html'} (reinstall gfnn)")
    # fail at start, not at the first viewer; keep only what /health reports, not the session
    characters = [{"name": c["name"], "kind": c["kind"]} for c in factory().info()["characters"]]

    async def index(request):
        raise web.HTTPFound("/static/play.html" + (f"?{request.query_string}" if request.query_string else ""))

    async def health(request):
        st = request.app[_STATE]
        return web.json_response({"ok": True, "protocol": 1, "sessions": st.sessions,
                                  "max_sessions": st.max_sessions,
                                  "characters": characters})

    app = web.Application(client_max_size=MAX_PLAY_MESSAGE_BYTES)
    app[_STATE] = _PlayState(factory, int(max_sessions))
    app.router.add_get("/", index)
    app.router.add_get("/ws", _ws_handler)
    app.router.add_get("/health", health)
    app.router.add_static("/static/", STATIC_DIR, show_index=False, follow_symlinks=False)
    return app


def run_play(factory: Callable[[], PlaySession], host: str = "127.0.0.1", port: int = 8767, max_sessions: int = 2,
             print_fn=print) -> None:
    """Serve until interrupted."""
    app = create_play_app(factory, max_sessions=max_sessions)
    msg = (f"gfnn locomotion play: open http://{'127.0.0.1' if host in ('0.0.0.0', '') else host}:{port}/ "
           f"(bound to {host}; Ctrl-C stops)")
    web.run_app(app, host=host, port=port, print=lambda _: print_fn(msg), access_log=None)
