"""``gfnn serve``: the live fight server (aiohttp; protocol in ``docs/live.md``).

    gfnn serve [--host 127.0.0.1] [--port 8765] [--gesture-model M.json] [--sword-model M.json]
               [--machine sword_fighting|FILE.toml] [--max-fights 2]

* ``GET /`` redirects to ``/static/index.html``; ``/static/...`` is the browser client
  (``gfnn/web/static``: three.js, WebXR or mouse input, HUD), so the page's relative imports
  resolve under ``/static/`` and the WebSocket is the absolute path ``/ws``.
* ``GET /ws``: one WebSocket per fight. The first message is ``start``; the server answers
  ``ready``, then paces a :class:`gfnn.interaction.live.LiveFight` against its clock at
  90 ticks per second and sends a ``frame`` for every animation frame (30 per second) and
  ``end`` with the summary when the fight is over (``seconds`` elapsed, ``stop`` received, or
  the client left: then nothing is sent).
* ``GET /health``: ``{"ok": true, "fights": n, ...}``.

Bounds: messages of at most 16 KiB (larger ones close the socket, aiohttp's
``max_msg_size``), 240 messages per second (extra ones dropped and counted), 50 malformed
messages before the server closes with code 1008, ``--max-fights`` fights at once (more get
an ``error`` and a close with code 1013). If the loop falls behind by more than 0.1 s (a
slow machine), the fight's clock is pushed back rather than running ticks in a burst, and
the lag is reported in the summary's ``live.lag_s``.

Binds 127.0.0.1 by default. :func:`create_app` builds the application (tests run it on a
free port); :func:`run` serves it until interrupted.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import time
from dataclasses import dataclass, field
from pathlib import Path

from aiohttp import WSMsgType, web

from gfnn.fsutil import json_clean
from gfnn.interaction.bots import BOTS
from gfnn.interaction.live import HumanPlayer, LiveFight
from gfnn.interaction.session import CONDITIONS, VR_FPS, FightConfig
from gfnn.web.protocol import (MAX_BAD_MESSAGES, MAX_MESSAGE_BYTES, MAX_MESSAGES_PER_S, ProtocolError,
                               RateLimiter, parse_message, parse_start, parse_track)

__all__ = ["create_app", "run", "STATIC_DIR", "JsonSocket", "dumps_message"]

STATIC_DIR = Path(__file__).resolve().parent / "static"
_MAX_BEHIND_TICKS = 9          # run at most this many ticks in one go (0.1 s)
_HUMAN_SWORD_CM = 90.0
_HUMAN_DISTANCE_CM = 145.0     # the middle of the sword data's 130-160 cm
_HUMAN_DELAY_S = 0.03          # a person's samples are resampled this far behind the tick
_log = logging.getLogger("gfnn.web")


@dataclass
class _State:
    """The server's shared state: the loaded models and behaviour machine (checked once, at
    start) and the number of running fights."""

    gesture: object
    sword: object
    max_fights: int
    machine: object                 # gfnn.behaviour.Machine
    fights: int = 0
    build_lock: asyncio.Semaphore = field(default_factory=lambda: asyncio.Semaphore(1))


_STATE = web.AppKey("gfnn_state", _State)


def dumps_message(obj) -> str:
    """One message as compact JSON (non-finite numbers as null: gfnn.fsutil.json_clean)."""
    return json.dumps(json_clean(obj), separators=(",", ":"))


class JsonSocket:
    """A WebSocket that sends JSON and answers malformed messages with ``error``, closing with
    code 1008 after ``MAX_BAD_MESSAGES`` of them (``gfnn serve`` and ``gfnn locomotion play``)."""

    def __init__(self, ws: web.WebSocketResponse, rate: float):
        self.ws = ws
        self.bad = 0
        self.limiter = RateLimiter(rate)

    async def send(self, obj) -> None:
        """Send one message; a peer that has gone (a closed tab mid-send) is not an error: the
        receive loop ends on the close and the connection is cleaned up there."""
        if not self.ws.closed:
            with contextlib.suppress(ConnectionResetError):
                await self.ws.send_str(dumps_message(obj))

    async def error(self, message: str) -> None:
        self.bad += 1
        await self.send({"type": "error", "message": message})
        if self.bad >= MAX_BAD_MESSAGES:
            await self.ws.close(code=1008, message=b"too many malformed messages")

    async def handle(self, text) -> None:  # pragma: no cover - each server defines its messages
        raise NotImplementedError

    async def receive_loop(self, log: logging.Logger) -> None:
        """Hand every text frame to :meth:`handle` until the socket closes; binary frames are
        answered with ``error``, and a message whose handling raises is answered with ``error``
        and logged, never taking the connection down."""
        async for msg in self.ws:
            if msg.type == WSMsgType.TEXT:
                try:
                    await self.handle(msg.data)
                except Exception as exc:
                    log.exception("a message failed")
                    await self.error(f"internal error handling the message: {type(exc).__name__} (please report it)")
            elif msg.type == WSMsgType.BINARY:
                await self.error("binary frames are not part of the protocol: send JSON text frames")
            elif msg.type == WSMsgType.ERROR:
                break
            if self.ws.closed:
                break


class _Connection(JsonSocket):
    """One WebSocket: message validation and one fight's pacing."""

    def __init__(self, app: web.Application, ws: web.WebSocketResponse):
        super().__init__(ws, MAX_MESSAGES_PER_S)
        self.state = app[_STATE]
        self.fight: LiveFight | None = None
        self.task: asyncio.Task | None = None
        self.holds_slot = False
        self.rejected_devices = 0
        self.lag_s = 0.0
        self.stopped = False

    async def handle(self, text) -> None:
        now = time.monotonic()
        if not self.limiter.allow(now):
            return
        try:
            obj = parse_message(text)
            t = obj["type"]
            if t == "start":
                await self._start(obj)
            elif t == "track":
                if self.fight is None or self.fight.human is None:
                    raise ProtocolError("track is for a human player's fight: send start with player "
                                        "\"human\" first")
                if self.task is None or self.task.done():
                    raise ProtocolError("the fight is over: open a new WebSocket for another fight")
                s = parse_track(obj)
                self.rejected_devices += s.rejected
                self.fight.human.update(s.positions, s.rotations, s.valid, now, s.t)
            elif t == "stop":
                if self.fight is None:
                    raise ProtocolError("no fight to stop: send start first")
                if self.task is not None and self.task.done():
                    raise ProtocolError("the fight is over already: open a new WebSocket for another fight")
                self.stopped = True
        except ProtocolError as exc:
            await self.error(str(exc))

    def release(self) -> None:
        """Give the connection's fight slot back (once)."""
        if self.holds_slot:
            self.holds_slot = False
            self.state.fights -= 1

    async def _start(self, obj: dict) -> None:
        if self.fight is not None or self.holds_slot:
            raise ProtocolError("one fight per connection: open a new WebSocket for another fight")
        req = parse_start(obj, tuple(BOTS), CONDITIONS)
        st = self.state
        gm, sm = st.gesture, st.sword
        if req.condition != "C" and (gm is None or sm is None):
            raise ProtocolError(f"condition {req.condition} needs the gesture and sword models, which this "
                                f"server was started without: use condition C, or restart gfnn serve with "
                                f"--gesture-model and --sword-model")
        if st.fights >= st.max_fights:
            await self.send({"type": "error", "message": f"the server runs {st.max_fights} fights "
                             "already: try again later"})
            await self.ws.close(code=1013, message=b"busy")
            return
        st.fights += 1               # reserved before the first await: concurrent starts see it
        self.holds_slot = True
        cfg = FightConfig(condition=req.condition, bot=req.bot, seconds=req.seconds, seed=req.seed,
                          machine=st.machine.label)
        human = None
        if req.player == "human":
            human = HumanPlayer(req.hand, _HUMAN_SWORD_CM, _HUMAN_DISTANCE_CM, req.height_cm,
                                delay_s=_HUMAN_DELAY_S)
        loop = asyncio.get_running_loop()
        # building a fight generates clips (and a bot's take): off the event loop, one at a
        # time (the build holds the GIL much of the time: several at once stall running fights)
        async with st.build_lock:
            self.fight = await loop.run_in_executor(None, lambda: LiveFight(cfg, gm, sm, human, machine=st.machine))
        if self.ws.closed:
            return
        await self.send(self.fight.ready_message())   # (if this raises, the handler releases the slot)
        self.task = asyncio.create_task(self._run())

    async def _run(self) -> None:
        fight = self.fight
        reason = "time"
        try:
            t0 = time.monotonic()
            while not fight.finished:
                if self.stopped:
                    reason = "stop"
                    break
                now = time.monotonic()
                due = int((now - t0) * VR_FPS) + 1 - fight.ticks
                if due > _MAX_BEHIND_TICKS:           # behind: push the clock back, no burst
                    self.lag_s += (due - _MAX_BEHIND_TICKS) / VR_FPS
                    t0 += (due - _MAX_BEHIND_TICKS) / VR_FPS
                    due = _MAX_BEHIND_TICKS
                for _ in range(max(due, 0)):
                    if fight.finished:
                        break
                    msg = fight.tick(t0 + fight.ticks / VR_FPS)   # the tick's own time, also in a burst
                    if msg is not None:
                        await self.send(msg)
                if self.ws.closed:
                    return
                await asyncio.sleep(max(0.0, t0 + (fight.ticks + 0.5) / VR_FPS - time.monotonic()))
            loop = asyncio.get_running_loop()
            summary = await loop.run_in_executor(None, fight.summary, reason)
            summary.setdefault("live", {})
            if isinstance(summary["live"], dict):
                summary["live"].update({"lag_s": round(self.lag_s, 4), "rejected_devices": self.rejected_devices,
                                        "dropped_messages": self.limiter.dropped, "bad_messages": self.bad})
            await self.send({"type": "end", "reason": reason, "summary": summary})
        except asyncio.CancelledError:
            raise
        except Exception as exc:  # a bug in the fight: say so and close, never hang silently
            _log.exception("gfnn serve: the fight failed")
            with contextlib.suppress(Exception):
                await self.send({"type": "error", "message": f"internal error in the fight: {type(exc).__name__}: "
                                 f"{str(exc)[:200]} (please report it)"})
                await self.ws.close(code=1011, message=b"internal error")
        finally:
            self.release()

    async def close(self) -> None:
        if self.task is not None and not self.task.done():
            self.task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self.task
        self.release()


async def _ws_handler(request: web.Request) -> web.WebSocketResponse:
    ws = web.WebSocketResponse(max_msg_size=MAX_MESSAGE_BYTES, heartbeat=20.0)
    await ws.prepare(request)
    conn = _Connection(request.app, ws)
    try:
        await conn.receive_loop(_log)
        if conn.task is not None and not conn.task.done() and not ws.closed:
            await conn.task
    finally:
        await conn.close()
    return ws


async def _index(request: web.Request) -> web.Response:
    raise web.HTTPFound("/static/index.html" + (f"?{request.query_string}" if request.query_string else ""))


async def _health(request: web.Request) -> web.Response:
    st = request.app[_STATE]
    gm, sm = st.gesture, st.sword
    return web.json_response({"ok": True, "protocol": 1, "fights": st.fights, "max_fights": st.max_fights,
                              "models": {"gesture": gm is not None, "sword": sm is not None}, "machine": st.machine.label,
                              "conditions": list(CONDITIONS), "bots": list(BOTS)})


@web.middleware
async def _headers(request: web.Request, handler):
    resp = await handler(request)
    resp.headers.setdefault("Cache-Control", "no-cache")
    resp.headers.setdefault("X-Content-Type-Options", "nosniff")
    return resp


def create_app(gesture_model=None, sword_model=None, *, max_fights: int = 2,
               machine="sword_fighting") -> web.Application:
    """The application: static client, ``/ws`` and ``/health``. ``gesture_model`` /
    ``sword_model``: loaded models or paths (``None``: only condition C can be played);
    ``machine``: the behaviour machine every framework fight runs (a shipped name, a file, or a
    loaded :class:`~gfnn.behaviour.Machine`). It is loaded here, once: editing its file while
    the server runs does not change the fights (restart the server)."""
    from gfnn.behaviour import Machine, load_machine
    from gfnn.interaction.session import load_models

    if max_fights < 1:
        raise ValueError(f"max_fights must be >= 1, got {max_fights}")
    if not (STATIC_DIR / "index.html").exists():
        raise FileNotFoundError(f"the browser client is missing: {STATIC_DIR / 'index.html'} (reinstall gfnn)")
    app = web.Application(middlewares=[_headers], client_max_size=MAX_MESSAGE_BYTES)
    m = machine if isinstance(machine, Machine) else load_machine(machine)
    app[_STATE] = _State(*load_models(gesture_model, sword_model), max_fights=int(max_fights), machine=m)
    app.router.add_get("/", _index)
    app.router.add_get("/ws", _ws_handler)
    app.router.add_get("/health", _health)
    app.router.add_static("/static/", STATIC_DIR, show_index=False, follow_symlinks=False)
    return app


def run(host: str = "127.0.0.1", port: int = 8765, gesture_model=None, sword_model=None, max_fights: int = 2,
        print_fn=print, machine="sword_fighting") -> None:
    """Serve until interrupted."""
    app = create_app(gesture_model, sword_model, max_fights=max_fights, machine=machine)
    msg = (f"gfnn serve: open http://{'127.0.0.1' if host in ('0.0.0.0', '') else host}:{port}/ "
           f"(bound to {host}; Ctrl-C stops)")
    web.run_app(app, host=host, port=port, print=lambda _: print_fn(msg), access_log=None)  # printed once bound
