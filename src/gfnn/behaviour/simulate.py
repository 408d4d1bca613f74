"""Run a behaviour machine against a random event stream and measure its rates (thesis §5.5).

:func:`simulate_sword_fight` stands in for the physical level of §5.2 with a scripted,
seeded environment: the character walks for ``walk_seconds`` then *Is close*; the player
strikes at random (exponential gaps, random direction, random duration) and gesture
recognition reports each strike twice, *Player attacking* early in the gesture and
*Player attacked* at progress 0.5 (§5.5.2); each character strike animation lasts a
random time and ends with *Attack finished* unless cancelled; a player strike landing
while the character attacks hits it with ``hit_probability`` (*Hit by player*).

Everything ticks at ``dt`` (default 1/90 s, the VR rate of §5.4.2). The environment and
the behaviour draw from two independent streams spawned from ``seed``.

:func:`simulate_random` runs any machine against independent Poisson streams of its declared
events; :func:`simulate_script` against a designer's own timed event list
(:func:`read_event_script`: a CSV of ``t,event`` and one column per payload field), the way to
try a machine on a scenario of one's choosing.

Reported rates: ``attacks_per_defending_second`` counts only proactive (Random timer)
attacks and divides by the exact time spent in Defending; by eq. 5.9 and the memorylessness
of the exponential it estimates lambda_A even though other events interrupt the wait.
``counter_attacks`` are counted separately, with their opportunities (Player attacked
while Defending) so that ``counter_fraction`` estimates p_C; likewise p_D.
"""

from __future__ import annotations

import heapq
import math
from collections import Counter
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from gfnn.behaviour.directions import STRIKES, parse_direction
from gfnn.behaviour.engine import Behaviour, Event, Expression
from gfnn.behaviour.machine import Machine, load_machine

__all__ = ["SwordScenario", "simulate_sword_fight", "simulate_random", "simulate_script", "read_event_script",
           "EventScriptError", "summarise"]


@dataclass(frozen=True)
class SwordScenario:
    """The scripted physical level of a headless sword fight (all times in seconds)."""

    walk_seconds: float = 2.0
    player_rate: float = 0.6  # player strikes per second of idle player time
    strike_seconds: tuple[float, float] = (0.4, 0.9)
    attacking_at: float = 0.15  # progress at which a strike is first recognised
    attacked_at: float = 0.5  # §5.5.2 split point
    hit_at: float = 0.6  # progress at which the player's blade may land
    hit_probability: float = 0.25
    attack_seconds: tuple[float, float] = (0.6, 1.1)
    dt: float = 1.0 / 90.0


def _wilson(k: int, n: int, z: float = 1.959964) -> list[float] | None:
    if n == 0 or not 0 <= k <= n:   # (k > n: not a fraction of these opportunities)
        return None
    p = k / n
    den = 1 + z * z / n
    c = (p + z * z / (2 * n)) / den
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return [max(0.0, c - h), min(1.0, c + h)]


def expression_key(e: Expression) -> str:
    """How :func:`summarise` counts an emitted expression: its ``type``, with its ``direction``
    when it has one (``attack:Up-right``)."""
    d = e.data.get("direction")
    return e.type if d is None else f"{e.type}:{d}"


def summarise(b: Behaviour, expressions: Counter | None = None) -> dict[str, Any]:
    """Counts, occupancy and per-transition statistics of a finished run; ``expressions``: the
    emitted expressions counted by :func:`expression_key`."""
    m = b.machine
    occ = b.occupancy()
    pairs = Counter((t.source, t.target) for t in m.transitions())
    trans = {}
    for t in m.transitions():   # parallel transitions (same source and target) apart: Source->Target#index
        k = f"{t.source}->{t.target}" if pairs[t.source, t.target] == 1 else t.key
        trans[k] = b.transition_counts.get(t.key, 0)
    return {
        "machine": m.name,
        "preset": b.preset,
        "parameters": dict(b.params),
        "seconds": b.time,
        "state_seconds": occ,
        "transitions": trans,
        "declined": {k: v for k, v in b.declined_counts.items()},
        "events": {f"{s}:{e}": n for (s, e), n in sorted(b.event_counts.items(), key=str)},
        "expressions": dict(sorted((expressions or {}).items())),
    }


def _count(b: Behaviour, source: str, target: str, trigger: str | None = None, event: str | None = None) -> int:
    return sum(
        b.transition_counts.get(t.key, 0)
        for t in b.machine.states[source].transitions
        if t.target == target and (trigger is None or t.trigger == trigger) and (event is None or t.event == event)
    )


def simulate_sword_fight(
    preset: str | None = "A",
    seconds: float = 600.0,
    seed: int = 0,
    *,
    machine: Machine | str = "sword_fighting",
    params: dict[str, float] | None = None,
    scenario: SwordScenario = SwordScenario(),
    keep_trace: bool = False,
) -> tuple[dict[str, Any], Behaviour]:
    """Headless sword fight; returns (statistics dict, the behaviour with its trace)."""
    m = load_machine(machine) if isinstance(machine, str) else machine
    env_ss, beh_ss = np.random.SeedSequence(seed).spawn(2)
    env = np.random.default_rng(env_ss)
    b = Behaviour(m, rng=np.random.default_rng(beh_ss), preset=preset, params=params, keep_trace=keep_trace)
    sc = scenario
    queue: list[tuple[float, int, str, dict]] = []
    seq = 0
    emitted: Counter = Counter()

    def push(t: float, kind: str, payload: dict | None = None) -> None:
        nonlocal seq
        heapq.heappush(queue, (t, seq, kind, payload or {}))
        seq += 1

    def schedule_strike(start: float) -> None:
        d = STRIKES[int(env.integers(len(STRIKES)))]
        dur = float(env.uniform(*sc.strike_seconds))
        push(start + sc.attacking_at * dur, "player_attacking", {"direction": d, "progress": sc.attacking_at})
        push(start + sc.attacked_at * dur, "player_attacked", {"direction": d, "progress": sc.attacked_at})
        push(start + sc.hit_at * dur, "hit_check", {})
        end = start + dur
        push(end + float(env.exponential(1.0 / sc.player_rate)) if sc.player_rate > 0 else math.inf, "strike", {})

    push(sc.walk_seconds, "is_close")
    push(sc.walk_seconds + (float(env.exponential(1.0 / sc.player_rate)) if sc.player_rate > 0 else math.inf), "strike")
    attack_token = 0
    player_strikes = 0
    character_attacks = 0
    hits = 0
    n_ticks = _tick_count(seconds, sc.dt, round)
    emitted.update(expression_key(o) for o in b.start() if isinstance(o, Expression))   # the initial state's
    for k in range(n_ticks):
        t_end = (k + 1) * sc.dt
        events: list[Event] = []
        while queue and queue[0][0] <= t_end:
            t, _, kind, payload = heapq.heappop(queue)
            if kind == "strike":
                player_strikes += 1
                schedule_strike(t)
            elif kind == "hit_check":
                if b.state == "Attacking" and env.random() < sc.hit_probability:
                    hits += 1
                    events.append(Event("hit_by_player"))
            elif kind == "attack_finished":
                if payload["token"] == attack_token and b.state == "Attacking":
                    events.append(Event("attack_finished"))
            else:
                events.append(Event(kind, payload))
        for out in b.tick(t_end - b.time, events):
            if isinstance(out, Expression):
                emitted[expression_key(out)] += 1
                if out.type == "attack":
                    character_attacks += 1
                    attack_token += 1
                    push(out.time + float(env.uniform(*sc.attack_seconds)), "attack_finished", {"token": attack_token})
                elif out.type == "cancel_attack":
                    attack_token += 1  # the animation module drops the pending finish

    stats = summarise(b, emitted)
    defending = stats["state_seconds"].get("Defending", 0.0)
    proactive = _count(b, "Defending", "ProactiveAttack", "timer")
    # the fractions of §5.5.3 count the transitions their opportunities' events take (a designer's
    # extra transition into the same state, on another event, is not one of them)
    counters = _count(b, "Defending", "CounterAttack", event="player_attacked")
    quick = _count(b, "Attacking", "QuickDefence", event="player_attacking")
    c_opp = b.event_counts.get(("Defending", "player_attacked"), 0)
    q_opp = b.event_counts.get(("Attacking", "player_attacking"), 0)
    rate = proactive / defending if defending > 0 else float("nan")
    half = 1.959964 * math.sqrt(max(proactive, 1)) / defending if defending > 0 else float("nan")
    stats.update(
        {
            "seed": seed,
            "dt": sc.dt,
            "scenario": asdict(sc),
            "lambda_A": b.params.get("lambda_A"),
            "p_C": b.params.get("p_C"),
            "p_D": b.params.get("p_D"),
            "defending_seconds": defending,
            "proactive_attacks": proactive,
            "attacks_per_defending_second": rate,
            "attacks_per_defending_second_ci95": [rate - half, rate + half],
            "counter_attacks": counters,
            "counter_opportunities": c_opp,
            "counter_fraction": counters / c_opp if c_opp else None,
            "counter_fraction_ci95": _wilson(counters, c_opp),
            "quick_defences": quick,
            "quick_defence_opportunities": q_opp,
            "quick_defence_fraction": quick / q_opp if q_opp else None,
            "quick_defence_fraction_ci95": _wilson(quick, q_opp),
            "attacks_finished": _count(b, "Attacking", "Defending"),
            "attacks_interrupted": _count(b, "Attacking", "AttackInterrupted"),
            "character_attacks": character_attacks,
            "player_strikes": player_strikes,
            "hits_taken": hits,
        }
    )
    return stats, b


def _random_payload(spec_fields: dict, rng: np.random.Generator) -> dict:
    out = {}
    for k, typ in spec_fields.items():
        if isinstance(typ, list):
            out[k] = typ[int(rng.integers(len(typ)))]
        elif typ == "direction":
            out[k] = STRIKES[int(rng.integers(len(STRIKES)))]
        elif typ in ("unit", "float"):
            out[k] = float(rng.random())
        elif typ == "int":
            out[k] = int(rng.integers(0, 10))
        elif typ == "bool":
            out[k] = bool(rng.random() < 0.5)
        else:
            out[k] = "x"
    return out


def simulate_random(
    machine: Machine | str,
    seconds: float = 60.0,
    seed: int = 0,
    *,
    preset: str | None = None,
    event_rate: float = 1.0,
    dt: float = 1.0 / 90.0,
    keep_trace: bool = False,
) -> tuple[dict[str, Any], Behaviour]:
    """Any machine against independent Poisson streams (``event_rate`` per second for each
    declared event) with payloads drawn from the declared field types."""
    m = load_machine(machine) if isinstance(machine, str) else machine
    env_ss, beh_ss = np.random.SeedSequence(seed).spawn(2)
    env = np.random.default_rng(env_ss)
    b = Behaviour(m, rng=np.random.default_rng(beh_ss), preset=preset, keep_trace=keep_trace)
    names = list(m.events)
    emitted: Counter = Counter(expression_key(o) for o in b.start() if isinstance(o, Expression))
    n_ticks = _tick_count(seconds, dt, round)
    counts = env.poisson(event_rate * dt, size=(n_ticks, len(names))) if names else None
    for k in range(n_ticks):
        evs = []
        if counts is not None:
            for j in np.flatnonzero(counts[k]):
                for _ in range(int(counts[k, j])):
                    evs.append(Event(names[j], _random_payload(dict(m.events[names[j]].fields), env)))
        emitted.update(expression_key(o) for o in b.tick((k + 1) * dt - b.time, evs) if isinstance(o, Expression))
    stats = summarise(b, emitted)
    stats.update({"seed": seed, "dt": dt, "event_rate": event_rate})
    return stats, b


#: The most ticks one simulation runs (31 h at 90 Hz; a Python tick loop would take hours).
MAX_TICKS = 10_000_000


def _tick_count(seconds: float, dt: float, to_int) -> int:
    """``seconds / dt`` ticks, rounded by ``to_int``; ValueError past :data:`MAX_TICKS` or for a
    length or tick that is not a positive finite number."""
    if not (math.isfinite(seconds) and seconds > 0 and math.isfinite(dt) and dt > 0):
        raise ValueError(f"simulated seconds and the tick length must be positive numbers, got {seconds!r} and {dt!r}")
    n = seconds / dt
    if not n <= MAX_TICKS:
        raise ValueError(f"{seconds:g} s in ticks of {dt:g} s is {n:.3g} ticks, more than {MAX_TICKS:,}: "
                         "simulate less time or use longer ticks")
    return int(to_int(n))


class EventScriptError(ValueError):
    """A bad event script; the message names the file, line and column."""


_TRUE, _FALSE = ("1", "true", "yes"), ("0", "false", "no")


def _cell(path, line: int, col: str, typ, text: str):
    """One payload cell read as the machine declares its field (``unit``, ``float``, ``int``,
    ``bool``, ``direction``, or a list of choices; anything else stays text)."""
    where = f"{path}: line {line}: column {col!r}"
    if typ in ("unit", "float"):
        try:
            v = float(text)
        except ValueError:
            raise EventScriptError(f"{where}: not a number: {text!r}") from None
        if not math.isfinite(v) or (typ == "unit" and not 0.0 <= v <= 1.0):
            raise EventScriptError(f"{where}: must be {'in [0, 1]' if typ == 'unit' else 'finite'}, got {text!r}")
        return v
    if typ == "int":
        try:
            return int(text)
        except ValueError:
            raise EventScriptError(f"{where}: not a whole number: {text!r}") from None
    if typ == "bool":
        if text.lower() not in _TRUE + _FALSE:
            raise EventScriptError(f"{where}: must be true or false (or 1 / 0), got {text!r}")
        return text.lower() in _TRUE
    if typ == "direction":
        try:
            return parse_direction(text)
        except ValueError as exc:
            raise EventScriptError(f"{where}: {exc}") from None
    if isinstance(typ, list):
        for choice in typ:
            if text == str(choice):
                return choice
        raise EventScriptError(f"{where}: {text!r} is not one of {', '.join(map(str, typ))}")
    return text


def read_event_script(path, machine: Machine) -> list[tuple[float, Event]]:
    """A timed event list for ``machine`` from CSV: a header row ``t,event`` then one column per
    payload field the events use (e.g. ``direction``, ``progress``); each row is one event at
    ``t`` seconds (non-decreasing, >= 0), its payload the non-empty cells of the fields its
    event declares (cells of other events' fields must be empty). Every value is checked
    against the machine's declaration; errors name the file, line and column."""
    from gfnn.fsutil import read_csv_rows

    rows = read_csv_rows(path, ("t", "event"), error=EventScriptError,
                         hint="then one column per payload field, e.g. t,event,direction,progress")
    declared = {k for spec in machine.events.values() for k in spec.fields}
    out: list[tuple[float, Event]] = []
    last = 0.0
    for line, r in rows:
        if None in r or None in r.values():
            raise EventScriptError(f"{path}: line {line}: the row's cells do not match the header's columns")
        extra = [c for c in r if c not in ("t", "event") and c not in declared]
        if extra:
            raise EventScriptError(f"{path}: line 1: column {extra[0]!r} is no field of the machine's events "
                                   f"(fields: {', '.join(sorted(declared)) or 'none'})")
        try:
            t = float(r["t"])
        except ValueError:
            raise EventScriptError(f"{path}: line {line}: column 't' is not a number: {r['t']!r}") from None
        if not (math.isfinite(t) and t >= last):
            raise EventScriptError(f"{path}: line {line}: column 't' must be finite, >= 0 and not before "
                                   f"the row above ({last:g} s), got {r['t']!r}")
        last = t
        name = r["event"].strip()
        spec = machine.events.get(name)
        if spec is None:
            raise EventScriptError(f"{path}: line {line}: column 'event': {name!r} is not declared by "
                                   f"{machine.name} (events: {', '.join(machine.events)})")
        payload = {}
        for col, text in r.items():
            if col in ("t", "event") or not text.strip():
                continue
            if col not in spec.fields:
                raise EventScriptError(f"{path}: line {line}: column {col!r}: event {name!r} has no such field "
                                       f"(its fields: {', '.join(spec.fields) or 'none'}); leave the cell empty")
            payload[col] = _cell(path, line, col, spec.fields[col], text.strip())
        out.append((t, Event(name, payload)))
    if not out:
        raise EventScriptError(f"{path}: no events (a header row, then one row per event)")
    return out


def simulate_script(
    machine: Machine | str,
    script: list[tuple[float, Event]],
    seconds: float | None = None,
    seed: int = 0,
    *,
    preset: str | None = None,
    dt: float = 1.0 / 90.0,
    keep_trace: bool = False,
) -> tuple[dict[str, Any], Behaviour]:
    """``machine`` against a timed event list (:func:`read_event_script`) for ``seconds``
    (default: one second past the last event). An event at ``t`` arrives with the first tick
    that reaches ``t``; the behaviour draws from ``seed``."""
    m = load_machine(machine) if isinstance(machine, str) else machine
    if seconds is None:
        seconds = script[-1][0] + 1.0 if script else 1.0
    b = Behaviour(m, rng=np.random.default_rng(np.random.SeedSequence(seed).spawn(2)[1]), preset=preset,
                  keep_trace=keep_trace)
    emitted: Counter = Counter(expression_key(o) for o in b.start() if isinstance(o, Expression))
    n_ticks = max(1, _tick_count(seconds, dt, lambda v: math.ceil(v - 1e-9)))
    times = np.array([t for t, _ in script])
    due = np.searchsorted(times, (np.arange(n_ticks) + 1) * dt + 1e-9, side="right")  # events up to each tick
    j = 0
    for k in range(n_ticks):
        evs = [e for _, e in script[j: due[k]]]
        j = int(due[k])
        emitted.update(expression_key(o) for o in b.tick((k + 1) * dt - b.time, evs) if isinstance(o, Expression))
    stats = summarise(b, emitted)
    stats.update({"seed": seed, "dt": dt, "script_events": len(script), "script_events_delivered": j})
    return stats, b
