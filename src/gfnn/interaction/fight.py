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
when its blade entered the player's body (a capsule of ``player_radius_cm`` around the segment
from the player's tracked head down to hip height: capsule distance below 0) during
the clip's cut (and ``after_end_s``), before touching the player's blade. No physics: blades
pass through each other and bodies; the bot's blade is never stopped.

Everything is deterministic in ``seed`` except ``timings``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Callable, NamedTuple

import numpy as np

from gfnn.sword.geometry import BLOCK_CONTACT_CM, body_distance, closest_points, strike_outcomes
from gfnn.sword.skeleton import HIPS_HEIGHT_RATIO
from gfnn.sword.take import SwordTake

from gfnn.interaction.bots import BotStream, make_bot
from gfnn.interaction.session import (ANIM_FPS, CONDITIONS, VR_FPS, FightConfig, FightSession, _SUB,
                                      capsule_distance, load_models)

__all__ = ["CONDITIONS", "FightConfig", "FightResult", "simulate_fight", "run_fight", "load_models",
           "fight_summary"]


class _Strike90(NamedTuple):
    cut: int
    end: int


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


# ---------------------------------------------------------------------------- the loop

def simulate_fight(cfg: FightConfig, gesture_model=None, sword_model=None, *, machine=None,
                   progress: Callable[[int, int], None] | None = None) -> FightResult:
    """Run one fight (see the module docstring): a :class:`~gfnn.interaction.session.FightSession`
    fed the bot's stream tick by tick, then :func:`fight_summary`. ``gesture_model`` /
    ``sword_model``: loaded models or paths; both are required for conditions A and D and
    unused in C. ``machine``: an already loaded behaviour machine (else ``cfg.machine`` is loaded).
    ``progress(ticks_done, ticks)``: called once per simulated second and at the end."""
    t_setup = time.perf_counter()
    bot = make_bot(cfg.bot, cfg.seed, cfg.seconds, distance_cm=cfg.distance_cm, dropout_rate=cfg.dropout_rate)
    session = FightSession(cfg, gesture_model, sword_model, machine=machine)
    T90 = min(bot.frames, int(round(cfg.seconds * VR_FPS)))
    rec = bot.recording
    P_h, P_t, P_v = bot.sword.hilt, bot.sword.tip, bot.sword.valid
    t_setup = time.perf_counter() - t_setup
    t_loop = time.perf_counter()
    for k in range(T90):
        session.tick(rec.positions[k], rec.rotations[k], rec.valid[k], P_h[k], P_t[k], P_v[k])
        if progress is not None and (k + 1) % int(VR_FPS) == 0:
            progress(k + 1, T90)
    if progress is not None:
        progress(T90, T90)
    t_loop = time.perf_counter() - t_loop
    return fight_summary(session, bot, T90, t_setup=t_setup, t_loop=t_loop)


def fight_summary(session: FightSession, bot: BotStream, T90: int, *, t_setup: float = 0.0,
                  t_loop: float = 0.0) -> FightResult:
    """Measure a bot fight of ``T90`` ticks played by ``session`` (the offline outcomes
    against the bot's ground-truth strikes) and return the :class:`FightResult`."""
    cfg = session.cfg
    cond, framework = cfg.condition, session.framework
    pos30, rot30, mode30 = session.arrays()
    T30 = len(pos30)
    ih, it, vol, gP = session.ih, session.it, session.vol, session.gP
    P_h, P_t, P_v = bot.sword.hilt, bot.sword.tip, bot.sword.valid
    hip_y = HIPS_HEIGHT_RATIO * bot.height_cm
    timers = dict(session.timers)
    events_log = session.events_log
    lib = session.lib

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
    for c in session.clips:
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
            dbody = capsule_distance(ch, ct, hd, hip_y, cfg.player_radius_cm)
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
    behaviour, gmodel, smodel = session.behaviour, session.gmodel, session.smodel
    robust = session.robustness()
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
        "hit_by_player_events": session.hit_events,
        "gesture_events": {"player_attacking": sum(1 for e in events_log if e[1] == "player_attacking"),
                           "player_attacked": sum(1 for e in events_log if e[1] == "player_attacked"),
                           "outside_strikes": false_events},
        "expressions": session.n_expr,
        "animation_seconds": {k: round(v, 4) for k, v in sorted(modes.items())},
        "state_seconds": ({k: round(v, 4) for k, v in behaviour.occupancy().items()} if framework else None),
        "behaviour_parameters": dict(behaviour.params) if framework else None,
        "models": {
            "gesture": ({"arch": gmodel.arch, "hidden": list(gmodel.config["hidden"]), "kernel": gmodel.kernel,
                         "receptive_field": gmodel.receptive_field,
                         "epochs": (gmodel.meta.get("train") or {}).get("epochs")} if framework else None),
            "sword": ({"meta": _sword_meta(smodel)} if framework else None),
            "attack_clips": sum(len(v) for v in lib.values()),
            "block_clips": len(session.blocks) if not framework else None,
        },
        "robustness": {**{k: v for k, v in robust.items() if k != "nan_poses"},
                       "player_untracked_ticks": int((~P_v[:T90]).sum()), "nan_poses": robust["nan_poses"]},
        "bot_info": bot.summary(),
        "config": cfg.to_dict(),
        "strikes": strike_rows,
        "attacks": attack_rows,
        "timings": {"setup_s": round(t_setup + session.setup_s, 4), "loop_s": round(t_loop, 4),
                    **{f"{k}_s": round(v, 4) for k, v in timers.items()},
                    "compute_s_per_simulated_s": round((t_loop + timers["outcomes"]) / sim_s, 5)},
    }
    clips = session.clips
    clip_rows = [{"kind": c.kind, "name": c.take.name, "start_frame": c.start_frame,
                  "end_frame": c.ended_at if c.ended_at is not None else T30, "first": c.first, "last": c.last,
                  "cancelled": c.cancelled_at is not None} for c in clips]
    summary["clips_played"] = {k: sum(1 for c in clips if c.kind == k) for k in ("attack", "block")}
    return FightResult(summary, pos30, rot30, session.skeleton, bot, session.trace, clip_rows,
                       {c.take.name: c.take for c in clips}, (gP, session.gR))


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
