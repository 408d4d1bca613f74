"""The headless sword fight: the whole framework of thesis §5.2 in one loop (fig. 5-1, §5.7).

One loop at the VR rate (90 Hz) joins the three modules; they meet only here::

      bot (scripted player, 90 Hz)
        |  head + hands, scene frame           player's sword, character frame
        v                                          |                 |
    GestureRecognizer (§5.4) -- label, progress    |                 |
        v                                          |                 |
    GestureEvents: player_attacking / _attacked    |                 |
        v                                          |                 |
    Behaviour.tick (§5.5, preset A or D) <- is_close, attack_finished, hit_by_player
        |  expressions: attack(direction), cancel_attack           |
        v                                          v                 |
    animation, every 3rd tick (30 fps, §5.6):  SwordAnimator.step   |
        attack clip (character frame) <- 0.5 s linear blends -> defence synthesis
        v                                                            v
    shown pose --------------------------------------------> outcome geometry

* **Physical level.** Every tick the recogniser reads the bot's tracked sample (conditions A
  and D) and :class:`~gfnn.behaviour.events.GestureEvents` splits its stream into *Player
  attacking* / *Player attacked* events (§5.5.2). Every third tick the animation advances one
  30 fps frame: in defence :meth:`SwordAnimator.step` with the player's sword (the pose of
  frame ``a`` from the sword at ``a - 1``); on an ``attack`` expression an attack clip of that
  direction (character frame) plays, blended linearly from the shown pose into the clip over
  ``blend_s`` (positions lerp, rotations slerp) and from its end back into the defence over
  ``blend_s``; ``cancel_attack`` (quick defence, hit) cuts the clip with the same blend back.
  While a clip plays the animator ``observe``\\ s the shown poses, so the model restarts from
  what was shown; during a blend back the model runs on its own outputs and the shown pose
  crossfades from the frozen clip pose to them.
* **Semantic level.** :class:`gfnn.behaviour.Behaviour` with the preset of the condition,
  ``is_close`` delivered at the start (the character starts at fighting distance: no walk),
  ``attack_finished`` when a clip has played to its end, ``hit_by_player`` when the player's
  blade enters the character's body volume while a clip plays (if the machine listens to it).
* **Condition C** (control, §5.7): no recogniser, no behaviour machine, no model. Blocking
  clips cut from generated defence takes of the same fighter (each blocked strike's defender
  motion from shortly before the contact to just after the cut) are indexed by the player's tip
  at contact; when the player's tip comes within ``approach_cm`` of the character's body axis
  and closes in faster than ``approach_speed_cm_s``, the clip whose contact point is nearest
  to the tip extrapolated over the clips' lead time plays. Attack clips start at
  ``control_attack_rate`` per second (exponential gaps) of idle time. Same blends, same
  geometry.

Outcomes use :mod:`gfnn.sword.geometry` on the **shown** character: every performed player
strike is *blocked* / *hit* / *miss* (:func:`~gfnn.sword.geometry.strike_outcomes` at 90 Hz,
the shown pose held between animation frames) and *threatening* when its blade would have
entered the body volume of the character standing in guard; every character attack *landed*
when its blade came within :data:`~gfnn.sword.geometry.BLOCK_CONTACT_CM` of the player's body
(a capsule of ``player_radius_cm`` from the player's tracked head down to hip height) during
the clip's cut (and ``after_end_s``), before touching the player's blade. No physics: blades
pass through each other and bodies; the bot's blade is never stopped.

Everything is deterministic in ``seed`` except ``timings``.
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from gfnn.behaviour.directions import STRIKES, parse_direction
from gfnn.motion import quat as Q
from gfnn.sword.geometry import BLOCK_CONTACT_CM, BodyVolume, body_distance, closest_points, strike_outcomes
from gfnn.sword.skeleton import HIPS_HEIGHT_RATIO
from gfnn.sword.take import SWORD_HILT, SWORD_TIP, SwordTake

from gfnn.interaction.bots import BOTS, BotStream, make_bot

__all__ = ["CONDITIONS", "FightConfig", "FightResult", "simulate_fight", "run_fight", "load_models"]

#: Evaluation conditions of §5.7: control, aggressive & unskilled, defensive & skilled.
CONDITIONS: tuple[str, ...] = ("C", "A", "D")

VR_FPS = 90.0
ANIM_FPS = 30.0
_SUB = 3  # VR ticks per animation frame


@dataclass(frozen=True)
class FightConfig:
    """One headless fight. Times in seconds, lengths in cm."""

    condition: str = "A"
    bot: str = "steady"
    seconds: float = 60.0
    seed: int = 0
    blend_s: float = 0.5                       # §5.6.1 linear blends
    distance_cm: tuple[float, float] = (130.0, 160.0)   # the player's distance (drawn per fight)
    dropout_rate: float | None = None          # override the bot's tracking dropouts
    machine: str = "sword_fighting"
    params: tuple[tuple[str, float], ...] = ()  # behaviour parameter overrides (A/D)
    attack_clips_per_label: int = 2
    event_min_frames: int = 1                  # GestureEvents.min_frames (thesis: 1)
    recognition_slack_s: float = 0.25          # an event this long after the cut end still counts
    after_end_s: float = 0.2                   # outcome window after a cut's end
    player_radius_cm: float = 15.0
    # condition C
    control_attack_rate: float = 0.3
    control_block_takes: int = 3
    control_block_take_s: float = 30.0
    approach_cm: float = 70.0
    approach_speed_cm_s: float = 100.0
    block_lead_s: float = 0.3                  # a block clip starts this long before its contact
    block_tail_s: float = 0.25                 # ... and ends this long after the cut end
    keep_trace: bool = False

    def __post_init__(self) -> None:
        if self.condition not in CONDITIONS:
            raise ValueError(f"condition must be one of {', '.join(CONDITIONS)}, got {self.condition!r}")
        if self.bot not in BOTS:
            raise ValueError(f"unknown bot {self.bot!r}; choose one of: {', '.join(BOTS)}")
        if not (self.seconds > 0 and math.isfinite(self.seconds)):
            raise ValueError(f"seconds must be a positive number, got {self.seconds}")
        if not self.blend_s >= 0:
            raise ValueError(f"blend_s must be >= 0, got {self.blend_s}")
        if self.attack_clips_per_label < 1 or self.control_block_takes < 1:
            raise ValueError("attack_clips_per_label and control_block_takes must be >= 1")

    def to_dict(self) -> dict:
        d = asdict(self)
        d["distance_cm"] = list(self.distance_cm)
        d["params"] = dict(self.params)
        return d


# ---------------------------------------------------------------------------- models

def load_models(gesture_model=None, sword_model=None):
    """Load what is a path; pass loaded models (or None) through."""
    from gfnn.gesture.runtime import GestureModel, load_gesture_model
    from gfnn.runtime import load_runtime

    g = gesture_model
    if g is not None and not isinstance(g, GestureModel):
        g = load_gesture_model(g)
    s = sword_model
    if s is not None and isinstance(s, (str, Path)):
        s = load_runtime(s)
    return g, s


# ---------------------------------------------------------------------------- poses

class _Shown:
    """The shown pose: a target stream, crossfaded from a frozen pose over ``n`` frames."""

    def __init__(self, pos: np.ndarray, rot: np.ndarray):
        self.pos, self.rot = pos.copy(), rot.copy()
        self.src: tuple[np.ndarray, np.ndarray] | None = None
        self.k = self.n = 0

    def blend_from_here(self, n: int) -> None:
        if n > 0:
            self.src = (self.pos.copy(), self.rot.copy())
            self.k, self.n = 0, n

    @property
    def blending(self) -> bool:
        return self.src is not None

    def show(self, pos: np.ndarray, rot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self.src is not None:
            self.k += 1
            w = self.k / self.n
            p0, r0 = self.src
            pos = (1.0 - w) * p0 + w * pos
            rot = Q.qslerp(r0, rot, np.full(rot.shape[:-1], w))
            if self.k >= self.n:
                self.src = None
        if np.isfinite(pos).all() and np.isfinite(rot).all():  # never propagate NaN
            self.pos, self.rot = np.asarray(pos, float), Q.qnormalize(np.asarray(rot, float))
        return self.pos, self.rot


@dataclass
class _Clip:
    kind: str                 # "attack" | "block"
    take: SwordTake
    first: int                # first clip frame played
    last: int                 # last clip frame played (inclusive)
    start_frame: int          # fight frame (30 fps) showing clip frame ``first``
    reason: str = ""
    label: str = ""           # character-frame direction (attacks)
    i: int = 0                # next clip frame to show
    cancelled_at: int | None = None
    ended_at: int | None = None   # first fight frame no longer showing the clip
    info: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.i = self.first

    @property
    def done(self) -> bool:
        return self.i > self.last


class _Strike90(NamedTuple):
    cut: int
    end: int


# ---------------------------------------------------------------------------- libraries

@functools.lru_cache(maxsize=4)
def _attack_library(seed: int, per_label: int):
    """The fighter of ``seed``, its attack clips (``per_label`` per direction) and its guard
    (cached: deterministic in the arguments, never modified)."""
    from gfnn.sword.procedural import generate_attack_library, guard_pose, sample_fighter

    fighter = sample_fighter(np.random.default_rng([int(seed), 0xA77]))
    lib = generate_attack_library(int(seed), per_label, fighter=fighter)
    gP, gR = guard_pose(fighter)
    return fighter, lib, gP, gR


def _block_library(cfg: FightConfig, fighter) -> tuple[list[dict], float]:
    return _block_library_cached(int(cfg.seed), cfg.control_block_takes, float(cfg.control_block_take_s),
                                 float(cfg.block_lead_s), float(cfg.block_tail_s), fighter)


@functools.lru_cache(maxsize=4)
def _block_library_cached(seed: int, n_takes: int, take_s: float, lead_s: float, tail_s: float, fighter):
    """Blocking clips of condition C: each blocked strike of generated defence takes of
    ``fighter``, frames [contact - lead, end + tail], indexed by the player's tip at contact."""
    from gfnn.sword.procedural import generate_defence_take

    out = []
    lead, tail = int(round(lead_s * ANIM_FPS)), int(round(tail_s * ANIM_FPS))
    for i in range(n_takes):
        tk = generate_defence_take(np.random.default_rng([seed, 0xC0, i]), take_s,
                                   fighter=fighter, name=f"block_source_{i}")
        for s, r in zip(tk.strikes, tk.meta["strike_outcomes"]):
            if r["outcome"] != "blocked" or r["contact"] is None:
                continue
            c = int(math.floor(r["contact"]))
            a, b = max(s.windup, c - lead), min(s.end + tail, tk.num_frames - 1)
            if b - a < 4 or not tk.player_valid[c]:
                continue
            out.append({"take": tk, "first": a, "last": b, "tip": tk.player_tip[c].copy(),
                        "lead_s": (c - a) / ANIM_FPS, "name": f"{tk.name}:{a}-{b}"})
    return out, (float(np.median([c["lead_s"] for c in out])) if out else lead_s)


# ---------------------------------------------------------------------------- result

@dataclass
class FightResult:
    """A finished fight: ``summary`` (the JSON of ``gfnn fight``), the shown character at
    30 fps (``positions`` (T, J, 3), ``rotations`` (T, J, 4), ``skeleton``), the bot and the
    per-tick ``trace`` rows (when kept) and the played ``clips`` (kind, name, first and
    end fight frame at 30 fps, the clip frames played), the takes they come from by name and
    the fighter's ``guard`` pose (positions, rotations)."""

    summary: dict
    positions: np.ndarray
    rotations: np.ndarray
    skeleton: Any
    bot: BotStream
    trace: list[dict]
    clips: list[dict]
    clip_takes: dict[str, SwordTake]
    guard: tuple[np.ndarray, np.ndarray]

    def to_take(self) -> SwordTake:
        h, t, v = self.bot.sword_30fps()
        n = len(self.positions)
        return SwordTake(self.skeleton, self.positions, self.rotations, h[:n], t[:n], v[:n], [], "defence",
                         ANIM_FPS, f"fight_{self.summary['condition']}_{self.summary['bot']}_{self.summary['seed']}",
                         {"fight": {k: self.summary[k] for k in ("condition", "bot", "seed", "seconds")}})


def _capsule_distance(hilt, tip, head, hip_y, radius):
    """Distance (T,) of blades (T, 3) to the player's capsule head -> hip height (negative inside)."""
    low = head.copy()
    low[..., 1] = hip_y
    return closest_points(head, low, hilt, tip)[2] - radius


# ---------------------------------------------------------------------------- the loop

def simulate_fight(cfg: FightConfig, gesture_model=None, sword_model=None) -> FightResult:
    """Run one fight (see the module docstring). ``gesture_model`` / ``sword_model``: loaded
    models or paths; both are required for conditions A and D and unused in C."""
    from gfnn.behaviour import Behaviour, Event, Expression, GestureEvents, load_machine
    from gfnn.gesture.runtime import GestureRecognizer
    from gfnn.sword.runtime import SwordAnimator
    from gfnn.sword.features import SwordSpec

    t_setup = time.perf_counter()
    cond = cfg.condition
    framework = cond != "C"
    gmodel, smodel = load_models(gesture_model, sword_model) if framework else (None, None)
    if framework and (gmodel is None or smodel is None):
        raise ValueError(f"condition {cond} runs the framework: it needs a gesture model and a sword model")
    bot = make_bot(cfg.bot, cfg.seed, cfg.seconds, distance_cm=cfg.distance_cm, dropout_rate=cfg.dropout_rate)
    fighter, lib, gP, gR = _attack_library(cfg.seed, cfg.attack_clips_per_label)
    sk = lib[0][0].skeleton
    names = list(sk.names)
    ih, it = names.index(SWORD_HILT), names.index(SWORD_TIP)
    vol = BodyVolume.from_names(names)
    n_blend = int(round(cfg.blend_s * ANIM_FPS))
    ss = np.random.SeedSequence([int(cfg.seed), 0xF16])
    beh_ss, phys_ss = ss.spawn(2)
    phys = np.random.default_rng(phys_ss)   # clip choice, condition C timers

    T90 = min(bot.frames, int(round(cfg.seconds * VR_FPS)))
    T30 = (T90 + _SUB - 1) // _SUB
    rec = bot.recording
    P_h, P_t, P_v = bot.sword.hilt, bot.sword.tip, bot.sword.valid
    hip_y = HIPS_HEIGHT_RATIO * bot.height_cm

    recog = GestureRecognizer(gmodel) if framework else None
    splitter = GestureEvents(min_frames=cfg.event_min_frames) if framework else None
    behaviour = None
    if framework:
        behaviour = Behaviour(load_machine(cfg.machine), rng=np.random.default_rng(beh_ss), preset=cond,
                              params=dict(cfg.params) or None, keep_trace=False)
    spec = SwordSpec()
    animator = None
    if framework:
        animator = SwordAnimator(smodel, names, np.repeat(gP[None], spec.history + 1, axis=0), spec)
    blocks, block_lead_s = _block_library(cfg, fighter) if not framework else ([], 0.0)
    block_tips = np.stack([b["tip"] for b in blocks]) if blocks else np.zeros((0, 3))
    # the character's body axis in guard (condition C's approach test)
    ax0, ax1 = gP[vol.hips], gP[vol.head_end]

    shown = _Shown(gP, gR)
    pos30 = np.empty((T30, len(names), 3))
    rot30 = np.empty((T30, len(names), 4))
    mode30 = np.empty(T30, dtype=object)
    clip: _Clip | None = None
    clips: list[_Clip] = []
    pending: list[Event] = []
    events_log: list[tuple[int, str, str]] = []     # (tick, event, direction)
    expressions: list[dict] = []
    n_expr: dict[str, int] = {}
    trace: list[dict] = []
    timers = {"recogniser": 0.0, "behaviour": 0.0, "animation": 0.0, "geometry": 0.0}
    inside_prev = False
    hit_events = 0
    c_next_attack = float(phys.exponential(1.0 / cfg.control_attack_rate)) if cfg.control_attack_rate > 0 else math.inf
    c_idle = 0.0
    t_setup = time.perf_counter() - t_setup
    t_loop = time.perf_counter()
    last_tip = None

    def start_clip(kind: str, take: SwordTake, first: int, last: int, a: int, **kw) -> _Clip:
        nonlocal clip
        if clip is not None:  # a new clip replaces one still playing (not reached by the machine)
            clip.ended_at = clip.cancelled_at = a
        c = _Clip(kind, take, first, last, a, **kw)
        shown.blend_from_here(n_blend)
        clip = c
        clips.append(c)
        return c

    def end_clip(a: int, cancelled: bool) -> None:
        nonlocal clip
        if clip is not None:
            clip.ended_at = a
            if cancelled:
                clip.cancelled_at = a
        clip = None
        shown.blend_from_here(n_blend)

    for k in range(T90):
        events: list = pending
        pending = []
        label, progress = "none", 0.0
        # ---------------------------------------------------------------- gesture recognition
        if framework:
            t0 = time.perf_counter()
            pred = recog.step(rec.positions[k], rec.rotations[k], rec.valid[k])
            label, progress = pred.label, pred.progress
            for ev in splitter.update(label, progress):
                events.append(ev)
                events_log.append((k, ev.name, ev.payload.get("direction", "")))
            timers["recogniser"] += time.perf_counter() - t0
            if k == 0:
                events.insert(0, Event("is_close"))
            # -------------------------------------------------------------- behaviour
            t0 = time.perf_counter()
            for out in behaviour.tick(1.0 / VR_FPS, events):
                if not isinstance(out, Expression):
                    continue
                d = dict(out.data)
                n_expr[out.type] = n_expr.get(out.type, 0) + 1
                expressions.append({"t": round(out.time, 4), "state": out.state, **d})
                a_next = k // _SUB + (1 if k % _SUB else 0)
                if out.type == "attack" and d.get("direction"):
                    lb = STRIKES.index(parse_direction(str(d["direction"])))
                    takes = lib[lb]
                    tk = takes[int(phys.integers(len(takes)))]
                    start_clip("attack", tk, 0, tk.num_frames - 1, a_next, reason=str(d.get("reason", "")),
                               label=STRIKES[lb])
                elif out.type == "cancel_attack" and clip is not None:
                    clip.info["cancel_reason"] = str(d.get("reason", ""))
                    end_clip(a_next, cancelled=True)
            timers["behaviour"] += time.perf_counter() - t0
        # -------------------------------------------------------------------- animation
        if k % _SUB == 0:
            t0 = time.perf_counter()
            a = k // _SUB
            j = max(k - _SUB, 0)                       # the sword sample of frame a - 1
            if not framework:
                # condition C: hand-crafted logic
                tip = P_t[k] if P_v[k] else None
                if clip is None and tip is not None and last_tip is not None and blocks:
                    vel = (tip - last_tip) * ANIM_FPS
                    dist = float(closest_points(ax0, ax1, tip, tip)[2])
                    closing = float(closest_points(ax0, ax1, last_tip, last_tip)[2]) - dist
                    if dist < cfg.approach_cm and closing * ANIM_FPS > cfg.approach_speed_cm_s:
                        q = tip + vel * block_lead_s
                        b = blocks[int(np.argmin(np.linalg.norm(block_tips - q, axis=-1)))]
                        start_clip("block", b["take"], b["first"], b["last"], a, info={"source": b["name"]})
                if clip is None:
                    c_idle += 1.0 / ANIM_FPS
                    if c_idle >= c_next_attack:
                        lb = int(phys.integers(len(STRIKES)))
                        takes = lib[lb]
                        tk = takes[int(phys.integers(len(takes)))]
                        start_clip("attack", tk, 0, tk.num_frames - 1, a, reason="timer", label=STRIKES[lb])
                        c_idle = 0.0
                        c_next_attack = float(phys.exponential(1.0 / cfg.control_attack_rate))
                last_tip = tip if tip is not None else last_tip
            if clip is not None:
                p, r = shown.show(clip.take.positions[clip.i], clip.take.rotations[clip.i])
                mode30[a] = f"{clip.kind}+blend" if shown.blending else clip.kind
                if framework:
                    animator.observe(P_h[j], P_t[j], pose=(p, r))
                clip.i += 1
                if clip.done:
                    if clip.kind == "attack" and framework:
                        pending.append(Event("attack_finished"))
                    end_clip(a + 1, cancelled=False)
            elif framework:
                tp, tr = animator.step(P_h[j], P_t[j])
                p, r = shown.show(tp, tr)
                mode30[a] = "defence+blend" if shown.blending else "defence"
            else:
                p, r = shown.show(gP, gR)
                mode30[a] = "guard+blend" if shown.blending else "guard"
            pos30[a], rot30[a] = p, r
            timers["animation"] += time.perf_counter() - t0
        # -------------------------------------------------------------------- geometry (online)
        t0 = time.perf_counter()
        cur = pos30[k // _SUB]
        body_cm = blade_cm = None
        attacking = framework and clip is not None and clip.kind == "attack"
        if P_v[k] and (attacking or cfg.keep_trace):  # the outcomes are measured after the loop
            body_cm = float(body_distance(cur[None], P_h[k][None], P_t[k][None], vol)[0])
            blade_cm = float(closest_points(cur[ih], cur[it], P_h[k], P_t[k])[2])
        inside = attacking and body_cm is not None and body_cm < 0.0   # (the trace must not change the fight)
        if attacking and inside and not inside_prev and "hit_by_player" in behaviour.available_events():
            pending.append(Event("hit_by_player"))
            hit_events += 1
        inside_prev = inside
        timers["geometry"] += time.perf_counter() - t0
        if cfg.keep_trace:
            trace.append({"t": round(k / VR_FPS, 4), "state": behaviour.state if framework else
                          (clip.kind if clip is not None else "idle"), "anim": mode30[k // _SUB],
                          "clip": clip.take.name if clip is not None else "", "label": label,
                          "progress": round(float(progress), 4),
                          "events": ";".join(f"{e.name}:{e.payload.get('direction', '')}".rstrip(":")
                                             for e in (events if framework else [])),
                          "player_valid": bool(P_v[k]),
                          "blade_cm": None if blade_cm is None else round(blade_cm, 2),
                          "body_cm": None if body_cm is None else round(body_cm, 2)})
    t_loop = time.perf_counter() - t_loop

    # ------------------------------------------------------------------------ outcomes
    t0 = time.perf_counter()
    pos90 = np.repeat(pos30, _SUB, axis=0)[:T90]
    after = int(round(cfg.after_end_s * VR_FPS))
    perf = [s for s in bot.strikes if s.end_s * VR_FPS < T90]
    s90 = [_Strike90(int(round(s.cut_s * VR_FPS)), int(round(s.end_s * VR_FPS))) for s in perf]
    ph = np.where(P_v[:T90, None], P_h[:T90], np.nan)
    pt = np.where(P_v[:T90, None], P_t[:T90], np.nan)
    outcomes = strike_outcomes(pos90, pos90[:, ih], pos90[:, it], ph, pt, s90, vol, after_end=after)
    body_guard = body_distance(np.broadcast_to(gP, pos90.shape), ph, pt, vol)
    strike_rows = []
    for s, s9, res in zip(perf, s90, outcomes):
        a, b = s9.cut, min(s9.end + after, T90 - 1)
        threat = bool((np.nan_to_num(body_guard[a:b + 1], nan=np.inf) < 0.0).any())
        w0, w1 = s.windup_s * VR_FPS, (s.end_s + cfg.recognition_slack_s) * VR_FPS
        evs = [(kk, n, d) for kk, n, d in events_log if w0 <= kk <= w1]
        right = [kk for kk, n, d in evs if d == s.label]
        strike_rows.append({
            "label": s.label, "windup_s": round(s.windup_s, 4), "cut_s": round(s.cut_s, 4),
            "end_s": round(s.end_s, 4), "recognised": bool(right), "recognised_any": bool(evs),
            "recognised_labels": sorted({d for _, _, d in evs}),
            "latency_s": round((right[0] - s.windup_s * VR_FPS) / VR_FPS, 4) if right else None,
            "threat": threat, "outcome": res})
    in_window = set()
    for s in perf:
        w0, w1 = s.windup_s * VR_FPS, (s.end_s + cfg.recognition_slack_s) * VR_FPS
        in_window.update(i for i, (kk, _, _) in enumerate(events_log) if w0 <= kk <= w1)
    false_events = len(events_log) - len(in_window)

    head30 = bot.sword.head[::_SUB][:T30]
    h30, t30, v30 = (x[:T30] for x in bot.sword_30fps())
    attack_rows = []
    for c in clips:
        if c.kind != "attack":
            continue
        st = c.take.strikes[0]
        a = c.start_frame + (st.cut - c.first)
        end_cut = c.start_frame + (st.end - c.first) + int(round(cfg.after_end_s * ANIM_FPS))
        b = min(end_cut, T30 - 1, (c.cancelled_at - 1) if c.cancelled_at is not None else T30 - 1)
        landed, parried = False, False
        if b >= a:
            ch, ct = pos30[a:b + 1, ih], pos30[a:b + 1, it]
            ok = v30[a:b + 1] & np.isfinite(head30[a:b + 1]).all(-1)
            hd = np.where(ok[:, None], head30[a:b + 1], 0.0)
            dbody = _capsule_distance(ch, ct, hd, hip_y, cfg.player_radius_cm)
            dblade = closest_points(ch, ct, np.nan_to_num(h30[a:b + 1]), np.nan_to_num(t30[a:b + 1]))[2]
            touch = np.flatnonzero(ok & (dblade < BLOCK_CONTACT_CM))
            hit = np.flatnonzero(ok & (dbody < 0.0))
            parried = bool(touch.size and (not hit.size or touch[0] <= hit[0]))
            landed = bool(hit.size) and not parried
        attack_rows.append({"t": round(c.start_frame / ANIM_FPS, 4), "reason": c.reason, "label": c.label,
                            "clip": c.take.name, "cancelled": c.cancelled_at is not None,
                            "cancel_reason": c.info.get("cancel_reason"), "landed": landed,
                            "touched_player_blade": parried})
    timers["outcomes"] = time.perf_counter() - t0

    # ------------------------------------------------------------------------ summary
    cnt = lambda rows, **kv: sum(all(r[k] == v for k, v in kv.items()) for r in rows)  # noqa: E731
    threat_rows = [r for r in strike_rows if r["threat"]]
    n_blk, n_hit = cnt(threat_rows, outcome="blocked"), cnt(threat_rows, outcome="hit")
    reasons: dict[str, int] = {}
    for r in attack_rows:
        reasons[r["reason"]] = reasons.get(r["reason"], 0) + 1
    modes: dict[str, float] = {}
    for m in mode30:
        modes[str(m)] = modes.get(str(m), 0.0) + 1.0 / ANIM_FPS
    sim_s = T90 / VR_FPS
    summary: dict[str, Any] = {
        "condition": cond, "bot": cfg.bot, "seed": int(cfg.seed), "seconds": round(sim_s, 4),
        "player_strikes": cnt(strike_rows, recognised=True),
        "blocked_fraction": (n_blk / (n_blk + n_hit)) if (n_blk + n_hit) else None,
        "character_attacks": len(attack_rows),
        "hits_taken": cnt(strike_rows, outcome="hit"),
        "hits_landed": cnt(attack_rows, landed=True),
        "player_strikes_performed": len(strike_rows),
        "player_strikes_recognised_any_direction": cnt(strike_rows, recognised_any=True),
        "player_strikes_threatening": len(threat_rows),
        "player_strike_outcomes": {o: cnt(strike_rows, outcome=o) for o in ("blocked", "hit", "miss")},
        "threatening_outcomes": {o: cnt(threat_rows, outcome=o) for o in ("blocked", "hit", "miss")},
        "blocked_fraction_all": (cnt(strike_rows, outcome="blocked") /
                                 (cnt(strike_rows, outcome="blocked") + cnt(strike_rows, outcome="hit"))
                                 if cnt(strike_rows, outcome="blocked") + cnt(strike_rows, outcome="hit") else None),
        "character_attacks_by_reason": reasons,
        "character_attacks_cancelled": cnt(attack_rows, cancelled=True),
        "character_attacks_touched_player_blade": cnt(attack_rows, touched_player_blade=True),
        "hit_by_player_events": hit_events,
        "gesture_events": {"player_attacking": sum(1 for e in events_log if e[1] == "player_attacking"),
                           "player_attacked": sum(1 for e in events_log if e[1] == "player_attacked"),
                           "outside_strikes": false_events},
        "expressions": n_expr,
        "animation_seconds": {k: round(v, 4) for k, v in sorted(modes.items())},
        "state_seconds": ({k: round(v, 4) for k, v in behaviour.occupancy().items()} if framework else None),
        "behaviour_parameters": dict(behaviour.params) if framework else None,
        "models": {
            "gesture": ({"hidden": list(gmodel.config["hidden"]), "kernel": gmodel.kernel,
                         "receptive_field": gmodel.receptive_field,
                         "epochs": (gmodel.meta.get("train") or {}).get("epochs")} if framework else None),
            "sword": ({"meta": _sword_meta(smodel)} if framework else None),
            "attack_clips": sum(len(v) for v in lib.values()),
            "block_clips": len(blocks) if not framework else None,
        },
        "robustness": {"recogniser_missing_samples": int(recog.missing_samples) if framework else 0,
                       "animator_rejected_frames": int(animator.rejected) if framework else 0,
                       "animator_held_inputs": int(animator.held_inputs) if framework else 0,
                       "player_untracked_ticks": int((~P_v[:T90]).sum()),
                       "nan_poses": int((~np.isfinite(pos30).all((1, 2))).sum())},
        "bot_info": bot.summary(),
        "config": cfg.to_dict(),
        "strikes": strike_rows,
        "attacks": attack_rows,
        "timings": {"setup_s": round(t_setup, 4), "loop_s": round(t_loop, 4),
                    **{f"{k}_s": round(v, 4) for k, v in timers.items()},
                    "compute_s_per_simulated_s": round((t_loop + timers["outcomes"]) / sim_s, 5)},
    }
    clip_rows = [{"kind": c.kind, "name": c.take.name, "start_frame": c.start_frame,
                  "end_frame": c.ended_at if c.ended_at is not None else T30, "first": c.first, "last": c.last,
                  "cancelled": c.cancelled_at is not None} for c in clips]
    summary["clips_played"] = {k: sum(1 for c in clips if c.kind == k) for k in ("attack", "block")}
    return FightResult(summary, pos30, rot30, sk, bot, trace, clip_rows, {c.take.name: c.take for c in clips},
                       (gP, gR))


def _sword_meta(model) -> dict:
    h = getattr(model, "header", None)
    if isinstance(h, dict):
        m = h.get("meta") or {}
        sw = m.get("sword") if isinstance(m, dict) else None
        if isinstance(sw, dict):
            return {"train": sw.get("train"), "train_examples": sw.get("train_examples")}
    return {}


def run_fight(cfg: FightConfig, gesture_model=None, sword_model=None) -> dict:
    """:func:`simulate_fight` and return its summary (the JSON of ``gfnn fight``)."""
    return simulate_fight(cfg, gesture_model, sword_model).summary
