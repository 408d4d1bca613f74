"""A fight in real time: a person's tracked devices, or a bot played at its own pace
(thesis §5.2, §5.7; the protocol is ``docs/live.md``).

:class:`LiveFight` wraps a :class:`~gfnn.interaction.session.FightSession` with its running
score on and one of two players:

* :class:`HumanPlayer`: the tracked samples of head and hands (scene frame) as a client
  sends them, one per tick in arrival order (a short queue); the player's sword runs
  ``sword_cm`` from the top hand along that hand's local +z (the convention of
  ``gfnn.gesture``'s players); a sample older than ``stale_s`` counts as untracked;
* a :class:`~gfnn.interaction.bots.BotStream`: its precomputed stream, one sample per tick.

Scene frame: cm, y up; the player starts near the origin facing -z and the character stands
at ``(0, 0, -D)`` facing +z, so the character frame of :mod:`gfnn.sword` (x its left, y up,
z toward the player) is the scene frame translated: ``p_char = p_scene + (0, 0, D)``.

:meth:`LiveFight.tick` advances 1/90 s and returns the ``frame`` message (a dict) when an
animation frame was shown. Nothing here knows about sockets; :mod:`gfnn.web.server` paces
the ticks against the clock.
"""

from __future__ import annotations

import math
from collections import Counter, deque

import numpy as np

from gfnn.motion import quat as Q

from gfnn.interaction.bots import BotStream, make_bot
from gfnn.interaction.session import ANIM_FPS, VR_FPS, FightConfig, FightSession

__all__ = ["HumanPlayer", "LiveFight", "scene_offset", "scripted_person"]

_Z = np.array([0.0, 0.0, 1.0])


def scene_offset(distance_cm: float) -> np.ndarray:
    """``p_char - p_scene``: the character stands at ``(0, 0, -D)``."""
    return np.array([0.0, 0.0, float(distance_cm)])


#: rise of the clock-offset estimate, s per s (200 ppm: above two crystals' relative drift,
#: small against the transit jitter the minimum filters out)
CLOCK_LEAK = 2e-4


class HumanPlayer:
    """A person's tracked samples, resampled to the ticks (see the module docstring).

    Samples carry a time: the client's clock ``t_client`` when it sends one (mapped to the
    server's clock by the smallest offset seen, i.e. the fastest transit, an estimate that
    rises by :data:`CLOCK_LEAK` seconds per second between samples so that it follows a client
    clock running slow against the server's: a headset's crystal drifts tens of ppm, which in
    a long fight would otherwise outgrow the resampling delay), else the arrival time. :meth:`sample` returns the devices **interpolated at the tick's time minus
    ``delay_s``** (positions linearly, rotations by slerp), so a client at 60 or 72 Hz, or
    samples that arrive in bursts, still give the recogniser a smooth 90 Hz stream (it was
    trained on 90 Hz motion: a held sample would read as zero speed). Past the newest sample
    the newest is held (``held_ticks``); a tick whose newest sample arrived more than
    ``stale_s`` ago is untracked (``stale_ticks``); a sample not newer than the previous one
    is dropped (``out_of_order``). The buffer keeps the last ``history`` samples.

    ``hand``: the sword hand (``right`` or ``left``); ``sword_cm``: blade length from the top
    hand; ``distance_cm``: the character's distance D.
    """

    def __init__(self, hand: str = "right", sword_cm: float = 90.0, distance_cm: float = 145.0,
                 height_cm: float = 175.0, stale_s: float = 0.25, delay_s: float = 0.0, history: int = 64):
        if hand not in ("right", "left"):
            raise ValueError(f"hand must be 'right' or 'left', got {hand!r}")
        if not (delay_s >= 0 and stale_s > 0 and history >= 2):
            raise ValueError("delay_s must be >= 0, stale_s > 0 and history >= 2")
        self.top = 2 if hand == "right" else 1          # devices: head, left, right
        self.sword_cm = float(sword_cm)
        self.distance_cm = float(distance_cm)
        self.height_cm = float(height_cm)
        self.stale_s = float(stale_s)
        self.delay_s = float(delay_s)
        self.samples = 0
        self.stale_ticks = 0
        self.held_ticks = 0
        self.out_of_order = 0
        self._offset: float | None = None               # server clock - client clock (leaky min)
        self._offset_t = 0.0                             # arrival time of the offset's last update
        self._buf: deque = deque(maxlen=int(history))   # (client t, positions, rotations, valid, arrival)

    def update(self, positions, rotations, valid, t: float, t_client: float | None = None) -> None:
        """Add a sample that arrived at ``t`` (seconds, the server's clock), sent at
        ``t_client`` (the client's clock) when known."""
        t = float(t)
        if t_client is not None:
            off = t - float(t_client)
            if self._offset is None:
                self._offset = off
            else:
                self._offset = min(self._offset + CLOCK_LEAK * max(t - self._offset_t, 0.0), off)
            self._offset_t = t
            tc = float(t_client)
        else:
            tc = t - (self._offset or 0.0)
        if self._buf and tc <= self._buf[-1][0]:
            self.out_of_order += 1
            return
        self._buf.append((tc, np.asarray(positions, dtype=np.float64).reshape(3, 3),
                          np.asarray(rotations, dtype=np.float64).reshape(3, 4),
                          np.asarray(valid, dtype=bool).reshape(3), t))
        self.samples += 1

    def _at(self, target: float):
        """Devices interpolated at ``target`` (server clock)."""
        buf, off = self._buf, self._offset or 0.0
        times = [b[0] + off for b in buf]
        if target <= times[0]:
            return buf[0][1], buf[0][2], buf[0][3]
        if target >= times[-1]:
            if target - times[-1] > 1.5 / VR_FPS:
                self.held_ticks += 1
            return buf[-1][1], buf[-1][2], buf[-1][3]
        i = int(np.searchsorted(times, target, side="right")) - 1
        (_, p0, r0, v0, _), (_, p1, r1, v1, _) = buf[i], buf[i + 1]
        w = (target - times[i]) / (times[i + 1] - times[i])
        both = v0 & v1
        pos = np.where(both[:, None], (1.0 - w) * p0 + w * p1, p1 if w >= 0.5 else p0)
        rot = np.where(both[:, None], Q.qslerp(r0, r1, np.full(3, w)), r1 if w >= 0.5 else r0)
        valid = np.where(both, True, v1 if w >= 0.5 else v0)
        return pos, rot, valid

    def sample(self, now: float):
        """``(positions, rotations, valid, hilt, tip, sword_valid, head)`` for the tick at
        ``now`` (server clock): the scene-frame devices for the recogniser, the sword and head
        in the character frame."""
        if not self._buf:
            self.stale_ticks += 1
            pos, rot, valid = np.full((3, 3), np.nan), np.tile(np.array([0.0, 0.0, 0.0, 1.0]), (3, 1)), \
                np.zeros(3, dtype=bool)
        else:
            pos, rot, valid = self._at(now - self.delay_s)
            valid = valid.copy()
            if now - self._buf[-1][4] > self.stale_s:
                valid[:] = False
                self.stale_ticks += 1
        off = scene_offset(self.distance_cm)
        pos = np.where(valid[:, None], pos, np.nan)
        top = self.top
        if valid[top]:
            hilt = pos[top] + off
            tip = hilt + self.sword_cm * Q.qrot(rot[top], _Z)
        else:
            hilt = tip = np.full(3, np.nan)
        head = pos[0] + off if valid[0] else np.full(3, np.nan)
        return pos, rot, valid, hilt, tip, bool(valid[top]), head


class LiveFight:
    """One real-time fight (see the module docstring).

    ``player``: a :class:`HumanPlayer`, or ``None`` to play bot ``cfg.bot`` (its take is
    generated for ``cfg.seconds``). The fight ends after ``cfg.seconds`` (:attr:`finished`).
    """

    def __init__(self, cfg: FightConfig, gesture_model=None, sword_model=None, player: HumanPlayer | None = None,
                 *, machine=None):
        self.cfg = cfg
        self.human = player
        self.bot: BotStream | None = None
        if player is None:
            self.bot = make_bot(cfg.bot, cfg.seed, cfg.seconds, distance_cm=cfg.distance_cm,
                                dropout_rate=cfg.dropout_rate)
            self.distance_cm = self.bot.distance_cm
            self.sword_cm = self.bot.sword_cm
            height = self.bot.height_cm
            self.total_ticks = min(self.bot.frames, int(round(cfg.seconds * VR_FPS)))
        else:
            self.distance_cm, self.sword_cm, height = player.distance_cm, player.sword_cm, player.height_cm
            self.total_ticks = int(round(cfg.seconds * VR_FPS))
        self.session = FightSession(cfg, gesture_model, sword_model, online=True, player_height_cm=height,
                                    keep_history=player is None, machine=machine)
        self._off = scene_offset(self.distance_cm)
        self._events: list[str] = []
        self._flashes: list[dict] = []
        self._player = (None, None, None)

    @property
    def ticks(self) -> int:
        return self.session.k

    @property
    def finished(self) -> bool:
        return self.session.k >= self.total_ticks

    def ready_message(self) -> dict:
        sk = self.session.skeleton
        return {"type": "ready", "protocol": 1, "player": "bot" if self.bot is not None else "human",
                "condition": self.cfg.condition, "seed": int(self.cfg.seed),
                "bot": self.cfg.bot if self.bot is not None else None,   # (a person plays: no bot)
                "seconds": round(self.total_ticks / VR_FPS, 4), "tick_hz": VR_FPS, "fps": ANIM_FPS,
                "distance_cm": round(self.distance_cm, 2), "sword_cm": round(self.sword_cm, 2),
                "skeleton": {"names": list(sk.names), "parents": [int(p) for p in sk.parents]},
                "character_origin": [0.0, 0.0, round(-self.distance_cm, 2)]}

    def tick(self, now: float = 0.0) -> dict | None:
        """Advance 1/90 s (``now``: the server clock, for a human player's stale samples);
        returns the ``frame`` message when this tick showed an animation frame."""
        k = self.session.k
        if self.bot is not None:
            b = self.bot
            rec, sw = b.recording, b.sword
            args = (rec.positions[k], rec.rotations[k], rec.valid[k], sw.hilt[k], sw.tip[k], bool(sw.valid[k]))
            head = sw.head[k]
        else:
            pos, rot, valid, hilt, tip, sv, head = self.human.sample(now)
            args = (pos, rot, valid, hilt, tip, sv)
        self.session.set_player_head(head)
        out = self.session.tick(*args)
        hilt, tip, sv = args[3], args[4], args[5]
        self._player = (head, hilt if sv else None, tip if sv else None)
        self._events.extend(out.events)
        for kind, at in out.flashes:
            if len(self._flashes) < 16:
                self._flashes.append({"kind": kind, "at": self._scene(at)})
        if out.frame is None:
            return None
        return self._frame_message(out)

    def _scene(self, p) -> list[float] | None:
        if p is None:
            return None
        p = np.asarray(p, dtype=np.float64) - self._off
        if not np.isfinite(p).all():
            return None
        return [round(float(v), 1) for v in p]

    def _frame_message(self, out) -> dict:
        s = self.session
        pos = s.pose()[0] - self._off
        head, hilt, tip = self._player
        msg = {"type": "frame", "t": round(out.tick / VR_FPS, 4),
               "character": np.round(pos, 1).tolist(),
               "player": {"head": self._scene(head), "hilt": self._scene(hilt), "tip": self._scene(tip)},
               "state": s.state, "anim": s.anim,
               "gesture": (None if out.label is None else
                           {"label": out.label, "progress": round(float(out.progress), 3)}),
               "events": self._events[-16:], "score": s.score.counts(), "flashes": self._flashes}
        self._events, self._flashes = [], []
        return msg

    def summary(self, reason: str = "time") -> dict:
        """The ``end`` message's summary: for a bot, the JSON of ``gfnn fight`` for the
        ticks played; for a person, the online counts and the loop's records."""
        s = self.session
        played = s.k
        if self.bot is not None:
            from gfnn.interaction.fight import fight_summary

            res = fight_summary(s, self.bot, played)
            out = dict(res.summary)
            out["live"] = {"reason": reason, "score": s.score.counts()}
            return out
        sc = s.score
        both = sc.blocks + sc.hits_taken
        h = self.human
        return {
            "player": "human", "condition": self.cfg.condition, "seed": int(self.cfg.seed),
            "seconds": round(played / VR_FPS, 4), "reason": reason, "score": sc.counts(),
            "blocked_fraction_online": (sc.blocks / both) if both else None,
            "gesture_events": {n: sum(1 for e in s.events_log if e[1] == n)
                               for n in ("player_attacking", "player_attacked")} if s.framework else None,
            "strike_directions": _count(e[2] for e in s.events_log if e[1] == "player_attacking"),
            "character_attacks_by_reason": _count(c.reason for c in s.clips if c.kind == "attack"),
            "character_attacks_cancelled": sum(1 for c in s.clips if c.kind == "attack" and c.cancelled_at is not None),
            "expressions": dict(s.n_expr),
            "animation_seconds": {k: round(v, 4) for k, v in sorted(s.mode_seconds.items())},
            "state_seconds": ({k: round(v, 4) for k, v in s.behaviour.occupancy().items()} if s.framework else None),
            "robustness": {**s.robustness(), "samples_received": h.samples, "stale_ticks": h.stale_ticks,
                           "held_ticks": h.held_ticks, "out_of_order_samples": h.out_of_order},
            "distance_cm": round(self.distance_cm, 2), "sword_cm": round(self.sword_cm, 2),
            "config": self.cfg.to_dict(),
        }


def scripted_person(bot: str, seed: int, seconds: float):
    """Bot ``bot``'s take (the same draw as :func:`~gfnn.interaction.bots.make_bot`) as a
    person would send it: head and hands in the live scene frame (the player at the origin
    facing -z, steps and turns removed: ``R_y(pi - yaw) (p - body origin)``). Returns
    ``(positions (T, 3, 3), rotations (T, 3, 4), valid (T, 3), hand, height_cm)`` at 90 Hz,
    to drive a :class:`HumanPlayer` (tests, and a client without a headset). The hand
    rotations keep the simulated player's grip offset (a few degrees per axis, as a real
    controller sits in a hand), so this sword differs from the bot's
    (:func:`~gfnn.sword.procedural.player_sword_track` undoes the offset) by ~10-14 degrees."""
    from gfnn.gesture.procedural import generate_take_with_truth
    from gfnn.interaction.bots import BOTS

    if bot not in BOTS:
        raise ValueError(f"unknown bot {bot!r}; choose one of: {', '.join(BOTS)}")
    rng = np.random.default_rng([int(seed), 0xB07])
    rec, truth = generate_take_with_truth(rng, float(seconds), BOTS[bot].config, name=f"bot_{bot}")
    T = len(rec)
    y = np.broadcast_to(np.array([0.0, 1.0, 0.0]), (T, 3))
    # body frame (TakeTruth.to_body: R_y(-yaw) (p - o)), then turned 180 degrees to face -z
    pos = Q.qrot(np.broadcast_to(Q.q_from_axis_angle(y[:1], np.array([math.pi]))[:, None], (T, 3, 4)),
                 truth.to_body(rec.positions))
    qy = np.broadcast_to(Q.q_from_axis_angle(y, math.pi - truth.body_yaw)[:, None], (T, 3, 4))
    rot = Q.qmul(qy, rec.rotations)
    pm = rec.meta["player"]
    return pos, rot, rec.valid.copy(), ("left" if pm["left_handed"] else "right"), float(pm["height_cm"])


def _count(items) -> dict[str, int]:
    return dict(Counter(map(str, items)))
