"""The fight loop as a stepping engine: one 90 Hz tick at a time (thesis §5.2, fig. 5-1, §5.7).

:class:`FightSession` holds everything one fight needs between two ticks: the gesture
recogniser and its event splitter (§5.4, §5.5.2), the behaviour machine (§5.5), the defence
animator and the attack / block clips with their blends (§5.6), and condition C's
hand-crafted logic. :meth:`FightSession.tick` takes **one tracked sample** (head and hands in
the scene frame for the recogniser, and the player's sword in the character frame for the
animation and the geometry) and advances the fight by 1/90 s.

Two drivers share it, so that what a person fights is what the benchmarks measure:

* :func:`gfnn.interaction.fight.simulate_fight` (``gfnn fight``) feeds a scripted bot's
  precomputed stream and measures the outcomes afterwards against the bot's strikes;
* :mod:`gfnn.web.server` (``gfnn serve``) feeds a person's WebXR or mouse input, or a bot in
  real time, and reads the running score of :class:`OnlineScore` (``online=True``).

The order inside a tick, the blends and the conditions are documented in
``docs/interaction.md`` and in :mod:`gfnn.interaction.fight`. Nothing here imports torch,
aiohttp or a CLI. A NaN never propagates: the recogniser and the animator hold their last
good input, non-finite predictions are rejected and the shown pose keeps its last finite value.
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gfnn.behaviour.directions import STRIKES, parse_direction
from gfnn.motion import quat as Q
from gfnn.sword.geometry import BLOCK_CONTACT_CM, BodyVolume, body_distance, closest_points
from gfnn.sword.take import SWORD_HILT, SWORD_TIP, SwordTake

__all__ = ["CONDITIONS", "VR_FPS", "ANIM_FPS", "FightConfig", "FightSession", "TickOutput", "OnlineScore",
           "load_models"]

#: Evaluation conditions of §5.7: control, aggressive & unskilled, defensive & skilled.
CONDITIONS: tuple[str, ...] = ("C", "A", "D")

VR_FPS = 90.0
ANIM_FPS = 30.0
_SUB = 3  # VR ticks per animation frame


@dataclass(frozen=True)
class FightConfig:
    """One fight. Times in seconds, lengths in cm. ``bot`` and ``distance_cm`` /
    ``dropout_rate`` describe the scripted player of :func:`gfnn.interaction.fight.simulate_fight`;
    a live session ignores them."""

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
        from gfnn.interaction.bots import BOTS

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


# ---------------------------------------------------------------------------- poses and clips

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


def capsule_distance(hilt, tip, head, hip_y, radius):
    """Distance of blades ``hilt -> tip`` (..., 3) to the player's capsule, from the tracked
    ``head`` down to height ``hip_y``, of ``radius`` (negative inside)."""
    low = np.array(head, dtype=np.float64, copy=True)
    low[..., 1] = hip_y
    return closest_points(head, low, hilt, tip)[2] - radius


# ---------------------------------------------------------------------------- online score

@dataclass
class OnlineScore:
    """Running contact counts for a player without ground-truth strikes (``docs/live.md``).

    Each contact is edge-triggered with ``refractory_s`` and counts only while the player's
    tip moves faster than ``strike_speed_cm_s`` (a cut, not two guards resting against each
    other): ``blocks`` (blades within :data:`~gfnn.sword.geometry.BLOCK_CONTACT_CM`),
    ``hits_taken`` (the player's blade enters the character's body volume, not within
    ``refractory_s`` after a block), ``strikes`` (the
    recogniser's gesture runs: each run's first *Player attacking* or *Player attacked*
    event), ``attacks`` (attack clips started) and
    ``hits_landed`` (attack clips whose blade entered the player's capsule during the cut
    before touching the player's blade, once per clip).
    """

    strikes: int = 0
    blocks: int = 0
    hits_taken: int = 0
    attacks: int = 0
    hits_landed: int = 0
    refractory_s: float = 0.3
    strike_speed_cm_s: float = 150.0
    _last_block: float = field(default=-math.inf, init=False, repr=False)
    _last_hit: float = field(default=-math.inf, init=False, repr=False)
    _in_blade: bool = field(default=False, init=False, repr=False)
    _in_body: bool = field(default=False, init=False, repr=False)

    def counts(self) -> dict[str, int]:
        return {"strikes": self.strikes, "blocks": self.blocks, "hits_taken": self.hits_taken,
                "attacks": self.attacks, "hits_landed": self.hits_landed}


@dataclass
class TickOutput:
    """What one tick produced: the recogniser's ``label`` / ``progress`` (``None`` in C), the
    events it raised (``"name:direction"``), ``frame`` (the 30 fps frame index shown, or
    ``None`` when this tick showed none) and the contacts ``flashes`` (kind, position in the
    character frame) of the online score."""

    tick: int
    label: str | None
    progress: float | None
    events: list[str]
    frame: int | None
    flashes: list[tuple[str, np.ndarray]]


# ---------------------------------------------------------------------------- the session

class FightSession:
    """One fight, advanced one 90 Hz tick at a time (see the module docstring).

    ``gesture_model`` / ``sword_model``: loaded models or paths (required in conditions A and
    D, unused in C). ``player_height_cm`` sets the hip height of the player's capsule (online
    ``hits_landed``). ``online=True`` keeps :attr:`score` up to date every tick (the batch
    driver measures outcomes afterwards instead and leaves it off). ``keep_history=False``
    keeps only the last shown frame (a long live session; :meth:`arrays` then holds one frame).
    ``machine``: an already loaded :class:`~gfnn.behaviour.Machine` to run instead of loading
    ``cfg.machine`` (a server checks its machine once at start, and an edit to the file while
    it serves does not reach the fights).
    """

    def __init__(self, cfg: FightConfig, gesture_model=None, sword_model=None, *, online: bool = False,
                 player_height_cm: float = 175.0, keep_history: bool = True, machine=None):
        from gfnn.behaviour import Behaviour, GestureEvents, load_machine
        from gfnn.gesture.runtime import GestureRecognizer
        from gfnn.sword.features import SwordSpec
        from gfnn.sword.runtime import SwordAnimator
        from gfnn.sword.skeleton import HIPS_HEIGHT_RATIO

        t_setup = time.perf_counter()
        self.cfg = cfg
        cond = cfg.condition
        self.framework = framework = cond != "C"
        gmodel, smodel = load_models(gesture_model, sword_model) if framework else (None, None)
        if framework and (gmodel is None or smodel is None):
            raise ValueError(f"condition {cond} runs the framework: it needs a gesture model and a sword model")
        self.gmodel, self.smodel = gmodel, smodel
        self.fighter, self.lib, self.gP, self.gR = _attack_library(cfg.seed, cfg.attack_clips_per_label)
        self.skeleton = self.lib[0][0].skeleton
        self.names = names = list(self.skeleton.names)
        self.ih, self.it = names.index(SWORD_HILT), names.index(SWORD_TIP)
        self.vol = BodyVolume.from_names(names)
        self.n_blend = int(round(cfg.blend_s * ANIM_FPS))
        beh_ss, phys_ss = np.random.SeedSequence([int(cfg.seed), 0xF16]).spawn(2)
        self.phys = np.random.default_rng(phys_ss)   # clip choice, condition C timers
        self.recog = GestureRecognizer(gmodel) if framework else None
        self.splitter = GestureEvents(min_frames=cfg.event_min_frames) if framework else None
        self.behaviour = None
        if framework:
            m = machine if machine is not None else load_machine(cfg.machine)
            self.behaviour = Behaviour(m, rng=np.random.default_rng(beh_ss), preset=cond,
                                       params=dict(cfg.params) or None, keep_trace=False)
        spec = SwordSpec()
        self.animator = (SwordAnimator(smodel, names, np.repeat(self.gP[None], spec.history + 1, axis=0), spec)
                         if framework else None)
        self.blocks, self.block_lead_s = _block_library(cfg, self.fighter) if not framework else ([], 0.0)
        self.block_tips = np.stack([b["tip"] for b in self.blocks]) if self.blocks else np.zeros((0, 3))
        self.ax0, self.ax1 = self.gP[self.vol.hips], self.gP[self.vol.head_end]  # body axis in guard (C)
        self.shown = _Shown(self.gP, self.gR)
        self.online = bool(online)
        self.score = OnlineScore()
        self.hip_y = HIPS_HEIGHT_RATIO * float(player_height_cm)
        # per-frame and per-tick records
        self.keep_history = bool(keep_history)
        self.mode_seconds: dict[str, float] = {}
        self.nan_poses = 0
        self.pos30: list[np.ndarray] = []
        self.rot30: list[np.ndarray] = []
        self.mode30: list[str] = []
        self.clip: _Clip | None = None
        self.clips: list[_Clip] = []
        self.events_log: list[tuple[int, str, str]] = []     # (tick, event, direction)
        self.expressions: list[dict] = []
        self.n_expr: dict[str, int] = {}
        self.trace: list[dict] = []
        self.timers = {"recogniser": 0.0, "behaviour": 0.0, "animation": 0.0, "geometry": 0.0}
        self.hit_events = 0
        self.k = 0
        self._pending: list = []
        self._inside_prev = False
        self._sword_hist: list[tuple[np.ndarray, np.ndarray]] = []   # the last 4 sword samples
        self._last_tip = None
        self._c_idle = 0.0
        self._c_next_attack = (float(self.phys.exponential(1.0 / cfg.control_attack_rate))
                               if cfg.control_attack_rate > 0 else math.inf)
        self._clip_landed: dict[int, str] = {}   # online: id(clip) -> "landed" | "parried"
        self._head = np.full(3, np.nan)           # online: the player's head, character frame
        self._last_event: tuple[str, str] = ("", "")
        self.setup_s = time.perf_counter() - t_setup

    # ------------------------------------------------------------------ state
    @property
    def state(self) -> str | None:
        """The behaviour state (``None`` in condition C)."""
        return self.behaviour.state if self.framework else None

    @property
    def anim(self) -> str:
        """What the last shown frame played (``defence``, ``attack``, ``block``, ``guard``,
        ``+blend`` during a blend)."""
        return self.mode30[-1] if self.mode30 else "guard"

    @property
    def frames(self) -> int:
        """Animation frames shown so far."""
        return (self.k + _SUB - 1) // _SUB

    def pose(self) -> tuple[np.ndarray, np.ndarray]:
        """The last shown pose (positions (J, 3), rotations (J, 4)), character frame."""
        return (self.pos30[-1], self.rot30[-1]) if self.pos30 else (self.gP, self.gR)

    # ------------------------------------------------------------------ clips
    def _start_clip(self, kind: str, take: SwordTake, first: int, last: int, a: int, **kw) -> _Clip:
        if self.clip is not None:  # a new clip replaces one still playing (not reached by the machine)
            self.clip.ended_at = self.clip.cancelled_at = a
        c = _Clip(kind, take, first, last, a, **kw)
        self.shown.blend_from_here(self.n_blend)
        self.clip = c
        self.clips.append(c)
        if kind == "attack":
            self.score.attacks += 1
        return c

    def _end_clip(self, a: int, cancelled: bool) -> None:
        if self.clip is not None:
            self.clip.ended_at = a
            if cancelled:
                self.clip.cancelled_at = a
        self.clip = None
        self.shown.blend_from_here(self.n_blend)

    def _attack_clip(self, label_index: int, a: int, reason: str) -> None:
        takes = self.lib[label_index]
        tk = takes[int(self.phys.integers(len(takes)))]
        self._start_clip("attack", tk, 0, tk.num_frames - 1, a, reason=reason, label=STRIKES[label_index])

    # ------------------------------------------------------------------ the tick
    def tick(self, positions, rotations, valid, hilt, tip, sword_valid: bool) -> TickOutput:
        """Advance the fight by one 90 Hz tick.

        ``positions`` (3, 3) cm / ``rotations`` (3, 4) / ``valid`` (3,): the tracked head, left
        and right hand in the scene frame (what the recogniser reads; NaN or ``valid`` False
        where untracked). ``hilt`` / ``tip`` (3,): the player's sword in the character frame,
        ``sword_valid`` whether it is tracked.
        """
        from gfnn.behaviour import Event, Expression

        cfg, k = self.cfg, self.k
        framework = self.framework
        hilt = np.asarray(hilt, dtype=np.float64)
        tip = np.asarray(tip, dtype=np.float64)
        sword_valid = bool(sword_valid) and bool(np.isfinite(hilt).all() and np.isfinite(tip).all())
        if not sword_valid:
            hilt = np.full(3, np.nan)
            tip = np.full(3, np.nan)
        self._sword_hist.append((hilt, tip))
        if len(self._sword_hist) > _SUB + 1:
            del self._sword_hist[0]
        events: list = self._pending
        self._pending = []
        label, progress = "none", 0.0
        new_events: list[str] = []
        # ---------------------------------------------------------------- gesture recognition
        if framework:
            t0 = time.perf_counter()
            pred = self.recog.step(positions, rotations, valid)
            label, progress = pred.label, pred.progress
            for ev in self.splitter.update(label, progress):
                events.append(ev)
                d = ev.payload.get("direction", "")
                self.events_log.append((k, ev.name, d))
                new_events.append(f"{ev.name}:{d}".rstrip(":"))
                # one strike per recognised gesture run: its first event (a run seen late
                # raises only player_attacked)
                if not (ev.name == "player_attacked" and self._last_event == ("player_attacking", d)):
                    self.score.strikes += 1
                self._last_event = (ev.name, d)
            self.timers["recogniser"] += time.perf_counter() - t0
            if k == 0:
                events.insert(0, Event("is_close"))
            # -------------------------------------------------------------- behaviour
            t0 = time.perf_counter()
            for out in self.behaviour.tick(1.0 / VR_FPS, events):
                if not isinstance(out, Expression):
                    continue
                d = dict(out.data)
                self.n_expr[out.type] = self.n_expr.get(out.type, 0) + 1
                self.expressions.append({"t": round(out.time, 4), "state": out.state, **d})
                a_next = k // _SUB + (1 if k % _SUB else 0)
                if out.type == "attack" and d.get("direction"):
                    lb = STRIKES.index(parse_direction(str(d["direction"])))
                    self._attack_clip(lb, a_next, str(d.get("reason", "")))
                elif out.type == "cancel_attack" and self.clip is not None:
                    self.clip.info["cancel_reason"] = str(d.get("reason", ""))
                    self._end_clip(a_next, cancelled=True)
            self.timers["behaviour"] += time.perf_counter() - t0
        # -------------------------------------------------------------------- animation
        frame = None
        if k % _SUB == 0:
            frame = self._animate(k, tip if sword_valid else None)
        # -------------------------------------------------------------------- geometry (online)
        t0 = time.perf_counter()
        cur = self.pos30[-1]
        clip = self.clip
        body_cm = blade_cm = None
        attacking = framework and clip is not None and clip.kind == "attack"
        if sword_valid and (attacking or cfg.keep_trace or self.online):
            body_cm = float(body_distance(cur[None], hilt[None], tip[None], self.vol)[0])
            blade_cm = float(closest_points(cur[self.ih], cur[self.it], hilt, tip)[2])
        inside = attacking and body_cm is not None and body_cm < 0.0   # (the trace must not change the fight)
        if attacking and inside and not self._inside_prev and "hit_by_player" in self.behaviour.available_events():
            self._pending.append(Event("hit_by_player"))
            self.hit_events += 1
        self._inside_prev = inside
        flashes = self._score_contacts(k, cur, hilt, tip, body_cm, blade_cm) if self.online else []
        self.timers["geometry"] += time.perf_counter() - t0
        if cfg.keep_trace:
            self.trace.append({"t": round(k / VR_FPS, 4), "state": self.behaviour.state if framework else
                               (clip.kind if clip is not None else "idle"), "anim": self.mode30[-1],
                               "clip": clip.take.name if clip is not None else "", "label": label,
                               "progress": round(float(progress), 4),
                               "events": ";".join(f"{e.name}:{e.payload.get('direction', '')}".rstrip(":")
                                                  for e in (events if framework else [])),
                               "player_valid": sword_valid,
                               "blade_cm": None if blade_cm is None else round(blade_cm, 2),
                               "body_cm": None if body_cm is None else round(body_cm, 2)})
        self.k += 1
        return TickOutput(k, label if framework else None, float(progress) if framework else None,
                          new_events, frame, flashes)

    def _animate(self, k: int, tip_now) -> int:
        """Show the 30 fps frame ``a = k / 3`` (``tip_now``: this tick's tip or None)."""
        from gfnn.behaviour import Event

        t0 = time.perf_counter()
        cfg, framework = self.cfg, self.framework
        a = k // _SUB
        h_prev, t_prev = self._sword_hist[0]            # the sword sample of frame a - 1 (tick k - 3)
        if not framework:
            # condition C: hand-crafted logic
            last_tip = self._last_tip
            if self.clip is None and tip_now is not None and last_tip is not None and self.blocks:
                vel = (tip_now - last_tip) * ANIM_FPS
                dist = float(closest_points(self.ax0, self.ax1, tip_now, tip_now)[2])
                closing = float(closest_points(self.ax0, self.ax1, last_tip, last_tip)[2]) - dist
                if dist < cfg.approach_cm and closing * ANIM_FPS > cfg.approach_speed_cm_s:
                    q = tip_now + vel * self.block_lead_s
                    b = self.blocks[int(np.argmin(np.linalg.norm(self.block_tips - q, axis=-1)))]
                    self._start_clip("block", b["take"], b["first"], b["last"], a, info={"source": b["name"]})
            if self.clip is None:
                self._c_idle += 1.0 / ANIM_FPS
                if self._c_idle >= self._c_next_attack:
                    self._attack_clip(int(self.phys.integers(len(STRIKES))), a, "timer")
                    self._c_idle = 0.0
                    self._c_next_attack = float(self.phys.exponential(1.0 / cfg.control_attack_rate))
            self._last_tip = tip_now if tip_now is not None else last_tip
        clip = self.clip
        if clip is not None:
            p, r = self.shown.show(clip.take.positions[clip.i], clip.take.rotations[clip.i])
            mode = f"{clip.kind}+blend" if self.shown.blending else clip.kind
            if framework:
                self.animator.observe(h_prev, t_prev, pose=(p, r))
            clip.i += 1
            if clip.done:
                if clip.kind == "attack" and framework:
                    self._pending.append(Event("attack_finished"))
                self._end_clip(a + 1, cancelled=False)
        elif framework:
            tp, tr = self.animator.step(h_prev, t_prev)
            p, r = self.shown.show(tp, tr)
            mode = "defence+blend" if self.shown.blending else "defence"
        else:
            p, r = self.shown.show(self.gP, self.gR)
            mode = "guard+blend" if self.shown.blending else "guard"
        if not self.keep_history:
            del self.pos30[:], self.rot30[:], self.mode30[:]
        self.pos30.append(p)
        self.rot30.append(r)
        self.mode30.append(mode)
        self.mode_seconds[mode] = self.mode_seconds.get(mode, 0.0) + 1.0 / ANIM_FPS
        self.nan_poses += int(not np.isfinite(p).all())
        self.timers["animation"] += time.perf_counter() - t0
        return a

    def _score_contacts(self, k, cur, hilt, tip, body_cm, blade_cm) -> list[tuple[str, np.ndarray]]:
        """Online contacts of this tick (see :class:`OnlineScore`)."""
        sc, t, out = self.score, k / VR_FPS, []
        in_blade = blade_cm is not None and blade_cm < BLOCK_CONTACT_CM
        in_body = body_cm is not None and body_cm < 0.0
        tip_prev = self._sword_hist[0][1]              # 3 ticks ago (1/30 s)
        n = len(self._sword_hist) - 1
        speed = float(np.linalg.norm(tip - tip_prev)) * VR_FPS / n if n else 0.0
        cutting = np.isfinite(speed) and speed > sc.strike_speed_cm_s
        if in_blade and cutting and not sc._in_blade and t - sc._last_block >= sc.refractory_s:
            sc.blocks += 1
            sc._last_block = t
            c1, c2, _ = closest_points(cur[self.ih], cur[self.it], hilt, tip)
            out.append(("block", 0.5 * (c1 + c2)))
        if (in_body and cutting and not sc._in_body and t - sc._last_hit >= sc.refractory_s
                and t - sc._last_block >= sc.refractory_s):
            sc.hits_taken += 1
            sc._last_hit = t
            out.append(("hit_taken", tip.copy()))
        sc._in_blade, sc._in_body = in_blade, in_body
        clip = self.clip
        if (clip is not None and clip.kind == "attack" and id(clip) not in self._clip_landed
                and np.isfinite(self._head).all()):
            st = clip.take.strikes[0]
            shown_i = clip.i - 1
            if st.cut <= shown_i <= st.end + int(round(self.cfg.after_end_s * ANIM_FPS)):
                ch, ct = cur[self.ih], cur[self.it]
                d_body = float(capsule_distance(ch, ct, self._head, self.hip_y, self.cfg.player_radius_cm))
                if in_blade:
                    self._clip_landed[id(clip)] = "parried"
                elif d_body < 0.0:
                    self._clip_landed[id(clip)] = "landed"
                    sc.hits_landed += 1
                    out.append(("hit_landed", ct.copy()))
        return out

    def set_player_head(self, head_char) -> None:
        """The player's head in the character frame (online ``hits_landed``; NaN: untracked)."""
        self._head = np.asarray(head_char, dtype=np.float64).reshape(3)

    # ------------------------------------------------------------------ records
    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Shown positions (T, J, 3), rotations (T, J, 4) and modes (T,) so far (30 fps)."""
        J = len(self.names)
        if not self.pos30:
            return np.zeros((0, J, 3)), np.zeros((0, J, 4)), np.zeros(0, dtype=object)
        return np.stack(self.pos30), np.stack(self.rot30), np.array(self.mode30, dtype=object)

    def robustness(self) -> dict[str, int]:
        return {"recogniser_missing_samples": int(self.recog.missing_samples) if self.framework else 0,
                "animator_rejected_frames": int(self.animator.rejected) if self.framework else 0,
                "animator_held_inputs": int(self.animator.held_inputs) if self.framework else 0,
                "nan_poses": self.nan_poses}

