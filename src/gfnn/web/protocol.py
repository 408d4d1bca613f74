"""Messages of the live fight's WebSocket protocol, validated (``docs/live.md``, protocol 1).

Pure functions from decoded JSON to typed requests; nothing here imports aiohttp, so the
rules are tested without a server. Every structural error raises :class:`ProtocolError`
with a message that says what to send instead; bad *numbers* in a ``track`` sample (NaN,
out of range, not a unit quaternion) are not errors: that device counts as untracked, as a
headset that lost a controller would report it.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

import numpy as np

__all__ = ["PROTOCOL", "MAX_MESSAGE_BYTES", "MAX_MESSAGES_PER_S", "MAX_BAD_MESSAGES", "POSITION_LIMIT_CM",
           "ProtocolError", "StartRequest", "TrackSample", "parse_message", "parse_start", "parse_track",
           "RateLimiter"]

PROTOCOL = 1
MAX_MESSAGE_BYTES = 16 * 1024
MAX_MESSAGES_PER_S = 240
MAX_BAD_MESSAGES = 50
POSITION_LIMIT_CM = 1000.0
QUAT_NORM_TOL = 0.1
MAX_SECONDS = {"human": 3600.0, "bot": 600.0}
DEVICES = ("head", "left", "right")


class ProtocolError(ValueError):
    """A message the server cannot use; ``str()`` says what to send instead."""


@dataclass(frozen=True)
class StartRequest:
    player: str            # "human" | "bot"
    condition: str         # "C" | "A" | "D"
    bot: str
    seed: int
    seconds: float
    hand: str              # "right" | "left"
    height_cm: float


@dataclass(frozen=True)
class TrackSample:
    """One tracked sample: ``positions`` (3, 3) cm and ``rotations`` (3, 4) xyzw in the
    scene frame, devices head, left, right; ``valid`` (3,) False where untracked or
    rejected; ``rejected`` the number of devices that were sent but failed the checks;
    ``t`` the client's timestamp in seconds (``None`` when not sent)."""

    positions: np.ndarray
    rotations: np.ndarray
    valid: np.ndarray
    rejected: int
    t: float | None = None


def parse_message(text: str | bytes, types: tuple[str, ...] = ("start", "track", "stop"),
                  max_bytes: int = MAX_MESSAGE_BYTES) -> dict:
    """Decode one text frame: a JSON object whose string ``type`` is one of ``types`` (the live
    fight's by default; ``gfnn locomotion play`` passes its own)."""
    if isinstance(text, (bytes, bytearray)):
        raise ProtocolError("binary frames are not part of the protocol: send JSON text frames")
    if len(text.encode("utf-8", "replace")) > max_bytes:
        raise ProtocolError(f"message longer than {max_bytes} bytes")
    try:
        obj = json.loads(text, parse_int=_parse_int)
    except (ValueError, RecursionError) as exc:   # JSONDecodeError is a ValueError
        raise ProtocolError(f"not valid JSON: {str(exc)[:120]}") from None
    if not isinstance(obj, dict):
        raise ProtocolError("a message must be a JSON object with a \"type\" field")
    t = obj.get("type")
    if not isinstance(t, str):
        raise ProtocolError(("\"type\" must be a string" if "type" in obj else "missing \"type\"")
                            + f": one of {', '.join(types)}")
    if t not in types:
        raise ProtocolError(f"unknown type {t[:40]!r}: one of {', '.join(types)}")
    return obj


def _parse_int(text: str) -> int | float:
    """JSON integers: plain ints up to 15 digits, floats beyond (no 4 300-digit int, no
    int too large for a float: both would otherwise raise outside the protocol's errors)."""
    if len(text.lstrip("-")) > 15:
        raise ValueError("an integer with more than 15 digits")
    return int(text)


def _choice(obj: dict, key: str, options: tuple[str, ...], default: str) -> str:
    v = obj.get(key, default)
    if not isinstance(v, str) or v not in options:
        raise ProtocolError(f"start.{key} must be one of {', '.join(options)}, got {str(v)[:40]!r}")
    return v


def _number(obj: dict, key: str, lo: float, hi: float, default: float, integer: bool = False) -> float:
    v = obj.get(key, default)
    ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
    if ok and integer:
        ok = float(v).is_integer()
    if not ok or not lo <= v <= hi:
        kind = "an integer" if integer else "a number"
        raise ProtocolError(f"start.{key} must be {kind} in [{lo:g}, {hi:g}], got {str(v)[:40]!r}")
    return int(v) if integer else float(v)


def parse_start(obj: dict, bots: tuple[str, ...], conditions: tuple[str, ...] = ("C", "A", "D")) -> StartRequest:
    """Validate a ``start`` message (``bots``: the known bot names)."""
    player = _choice(obj, "player", ("human", "bot"), "human")
    cond = obj.get("condition", "A")
    cond = cond.upper() if isinstance(cond, str) else cond
    if cond not in conditions:
        raise ProtocolError(f"start.condition must be one of {', '.join(conditions)}, got {str(cond)[:40]!r}")
    bot = _choice(obj, "bot", tuple(bots), bots[0])
    seed = _number(obj, "seed", 0, 2 ** 31 - 1, 0, integer=True)
    seconds = _number(obj, "seconds", 1.0, MAX_SECONDS[player], min(120.0, MAX_SECONDS[player]))
    hand = _choice(obj, "hand", ("right", "left"), "right")
    height = _number(obj, "height_cm", 120.0, 220.0, 175.0)
    return StartRequest(player, cond, bot, int(seed), seconds, hand, height)


def parse_track(obj: dict) -> TrackSample:
    """Validate a ``track`` message: each device 7 numbers ``[px, py, pz, qx, qy, qz, qw]``
    (cm, scene frame) or ``null``; optional ``t``, the client's clock in seconds (finite,
    0 to 1e9). A message naming none of the devices is an error (``null`` says one is untracked)."""
    if not any(name in obj for name in DEVICES):
        raise ProtocolError(f"track names none of {', '.join(DEVICES)}: send each device's 7 numbers, or null "
                            "for one that is not tracked")
    t = obj.get("t")
    if t is not None:
        if isinstance(t, bool) or not isinstance(t, (int, float)) or not (math.isfinite(t) and 0 <= t <= 1e9):
            raise ProtocolError(f"track.t must be the client's clock in seconds (0 to 1e9) or absent, "
                                f"got {str(t)[:40]!r}")
        t = float(t)
    pos = np.full((3, 3), np.nan)
    rot = np.tile(np.array([0.0, 0.0, 0.0, 1.0]), (3, 1))
    valid = np.zeros(3, dtype=bool)
    rejected = 0
    for d, name in enumerate(DEVICES):
        v = obj.get(name)
        if v is None:
            continue
        if not isinstance(v, list) or len(v) != 7:
            raise ProtocolError(f"track.{name} must be null or 7 numbers [px, py, pz, qx, qy, qz, qw]")
        vals = []
        for x in v:
            if isinstance(x, bool) or not isinstance(x, (int, float)) and x is not None:
                raise ProtocolError(f"track.{name} must hold numbers, got {str(x)[:20]!r}")
            vals.append(np.nan if x is None else float(x))
        a = np.asarray(vals)
        p, q = a[:3], a[3:]
        # component bounds first: the norm of a 1e308 would overflow (a warning per message)
        if (not np.isfinite(a).all() or np.abs(p).max() > POSITION_LIMIT_CM or np.abs(q).max() > 2.0
                or np.linalg.norm(p) > POSITION_LIMIT_CM):
            rejected += 1
            continue
        n = float(np.linalg.norm(q))
        if not abs(n - 1.0) <= QUAT_NORM_TOL:
            rejected += 1
            continue
        pos[d], rot[d], valid[d] = p, q / n, True
    return TrackSample(pos, rot, valid, rejected, t)


class RateLimiter:
    """A token bucket: ``rate`` messages per second, bursts up to ``rate``."""

    def __init__(self, rate: float = MAX_MESSAGES_PER_S):
        self.rate = float(rate)
        self.tokens = float(rate)
        self.t = None
        self.dropped = 0

    def allow(self, now: float) -> bool:
        if self.t is not None:
            self.tokens = min(self.rate, self.tokens + (now - self.t) * self.rate)
        self.t = now
        if self.tokens >= 1.0:
            self.tokens -= 1.0
            return True
        self.dropped += 1
        return False
