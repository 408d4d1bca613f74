"""Tick-driven runtime of a behaviour machine (thesis §5.5, eq. 5.9).

No threads and no wall clock: the caller advances time with :meth:`Behaviour.tick` and
passes the events detected during that tick; every random draw comes from one seeded
``numpy.random.Generator``, so a fight replays identically from its seed (equal traces).

Semantics, in the order they are applied within ``tick(dt, events)``:

1. **Timers.** On entering a state, each of its timer transitions samples a firing delay:
   exponential ``t = -log(1 - r) / rate`` with ``r ~ U(0, 1)`` (eq. 5.9; rate 0 never
   fires), ``uniform [a, b]`` or a fixed ``after``. A timer fires when the time elapsed in
   the state reaches the sampled delay. The tick detects it when ``elapsed >= delay`` and
   the transition is **stamped at the exact sampled time** ``entered + delay``, not at the
   end of the tick: the next state is entered at that instant and its own timers are armed
   from it, so several timers can fire within one long tick and the time spent in every
   state is exact. The distribution of firing times therefore does not depend on ``dt``;
   only the delivery of the emitted expressions is late by less than one tick. Timers that
   are due at the same instant fire in declaration order.
2. **Events** passed to the tick are then delivered in order, all stamped at the end of the
   tick. In the current state, the transitions listening to the event are tried in
   declaration order: the first whose guard holds and whose Bernoulli draw succeeds
   (probability p; one ``U(0, 1)`` draw per event occurrence when ``0 < p < 1``, none when
   p is 0 or 1) is taken. A declined draw is recorded in the trace (``taken=False``).
   Events with no listening transition in the current state are ignored.
3. After entering any state its ``always`` (immediate) transitions are tried in the same
   way; transient states such as *Proactive attack* use them. Timers of a state that is
   left immediately are never armed.

Taking a transition runs the source's ``on_exit`` actions, the transition's ``actions``,
then the target's ``on_enter`` actions. Expressions and transitions are returned by
``tick`` in the order they happened.
"""

from __future__ import annotations

import math
from collections import defaultdict
from dataclasses import dataclass, field
from typing import Any, Iterable, Mapping, Union

import numpy as np

from gfnn.behaviour.directions import parse_direction
from gfnn.behaviour.expr import Expr, ExprError, Scope
from gfnn.behaviour.machine import Action, Machine, Transition

__all__ = ["Behaviour", "BehaviourError", "Event", "Expression", "TraceEntry", "EventLike"]

_MAX_CHAIN = 256


class BehaviourError(RuntimeError):
    """A runtime failure inside the designer's machine (bad expression value, loop ...)."""


@dataclass(frozen=True)
class Event:
    """An occurrence of a declared event, with its payload (e.g. ``direction``, ``progress``)."""

    name: str
    payload: Mapping[str, Any] = field(default_factory=dict)


EventLike = Union[Event, str, tuple, Mapping[str, Any]]


@dataclass(frozen=True)
class Expression:
    """What the animation module is asked to perform, e.g. ``{"type": "attack", ...}``."""

    time: float
    state: str  # the state (or transition source) whose action emitted it
    data: Mapping[str, Any]
    kind: str = "expression"

    @property
    def type(self) -> str:
        return str(self.data.get("type"))

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "time": self.time, "state": self.state, "data": dict(self.data)}


@dataclass(frozen=True)
class TraceEntry:
    """One transition (``taken``) or declined Bernoulli draw (``not taken``)."""

    time: float
    source: str | None  # None for the Start of the machine
    target: str
    trigger: str  # "start" | "event" | "timer" | "always"
    event: str | None = None
    transition: str | None = None  # Transition.key
    label: str = ""
    taken: bool = True
    kind: str = "transition"

    def to_dict(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


Output = Union[Expression, TraceEntry]


def _as_event(e: EventLike) -> Event:
    if isinstance(e, Event):
        return e
    if isinstance(e, str):
        return Event(e)
    if isinstance(e, tuple) and len(e) in (1, 2) and isinstance(e[0], str):
        return Event(e[0], dict(e[1]) if len(e) == 2 and e[1] else {})
    if isinstance(e, Mapping) and "name" in e:
        return Event(str(e["name"]), {k: v for k, v in e.items() if k != "name"})
    raise TypeError(f"cannot read {e!r} as an event (use a name, (name, payload) or Event)")


class Behaviour:
    """A running instance of a :class:`Machine`.

    Parameters
    ----------
    machine : the validated machine.
    seed, rng : the source of randomness (a ``numpy.random.Generator``; ``seed`` builds one).
    preset, params : parameter preset name and per-parameter overrides.
    strict_events : raise on events the machine does not declare (catches typos).
    keep_trace : record :attr:`trace` (turn off for very long runs).
    """

    def __init__(
        self,
        machine: Machine,
        *,
        seed: int | None = 0,
        rng: np.random.Generator | None = None,
        preset: str | None = None,
        params: Mapping[str, float] | None = None,
        strict_events: bool = True,
        keep_trace: bool = True,
    ):
        self.machine = machine
        self.params = machine.resolve_parameters(preset, params)
        self.preset = preset
        self.rng = rng if rng is not None else np.random.default_rng(seed)
        self.strict_events = strict_events
        self.keep_trace = keep_trace
        self.variables: dict[str, Any] = dict(machine.variables)
        self.time = 0.0
        self.started = False
        self.state: str | None = None
        self.entered_at = 0.0
        self.trace: list[TraceEntry] = []
        self._occupancy: dict[str, float] = defaultdict(float)
        self._timers: list[tuple[float, int, Transition]] = []  # (fire time, order, transition)
        self.event_counts: dict[tuple[str, str], int] = defaultdict(int)
        self.transition_counts: dict[str, int] = defaultdict(int)
        self.declined_counts: dict[str, int] = defaultdict(int)
        self._out: list[Output] = []
        self._sets = {k: tuple(v) for k, v in machine.sets.items()}
        self._maps = {k: dict(v) for k, v in machine.maps.items()}

    # ------------------------------------------------------------------ queries
    @property
    def time_in_state(self) -> float:
        return self.time - self.entered_at

    def occupancy(self) -> dict[str, float]:
        """Seconds spent in each state so far (exact, including the current stay)."""
        occ = dict(self._occupancy)
        if self.state is not None:
            occ[self.state] = occ.get(self.state, 0.0) + self.time - self.entered_at
        return {s: occ.get(s, 0.0) for s in self.machine.states}

    def pending_timers(self) -> list[tuple[float, str]]:
        """Armed timers of the current state: (absolute firing time, transition key)."""
        return [(t, tr.key) for t, _, tr in sorted(self._timers, key=lambda x: (x[0], x[1]))]

    def available_events(self) -> list[str]:
        """Events that can move the current state (for UIs and bots)."""
        if self.state is None:
            return []
        return sorted({t.event for t in self.machine.states[self.state].transitions if t.event})

    # ------------------------------------------------------------------ driving
    def start(self) -> list[Output]:
        """Issue Start (§5.5.2): enter the initial state at the current time."""
        if self.started:
            return []
        self.started = True
        self._out = []
        self._enter(None, self.machine.initial, "start", None, None, {"name": "start"})
        return self._flush()

    def tick(self, dt: float, events: Iterable[EventLike] = ()) -> list[Output]:
        """Advance time by ``dt`` seconds, fire due timers, then deliver ``events``.

        Each timer firing and each event is all-or-nothing: if an action or guard raises
        (say, an event whose payload the machine cannot use), the machine is restored to
        its state before that firing or event and the error propagates; later ticks run
        normally.
        """
        if not (dt >= 0.0 and math.isfinite(dt)):
            raise ValueError(f"dt must be a finite number >= 0, got {dt!r}")
        out = self.start() if not self.started else []
        self._out = []
        t_end = self.time + dt
        while self._timers:
            i = min(range(len(self._timers)), key=lambda k: (self._timers[k][0], self._timers[k][1]))
            ft, order, tr = self._timers[i]
            if ft > t_end:
                break
            snap = self._snapshot()
            try:
                self.time = max(self.time, ft)
                self._timers.pop(i)
                ctx = {"name": "timer"}
                if self._accept(tr, ctx, 0):
                    self._take(tr, ctx, 0)
                else:  # declined (guard or draw): re-arm this timer from now
                    d = self._delay(tr)
                    if d > 0.0:  # a zero delay would retry forever within one instant
                        self._timers.append((self.time + d, order, tr))
            except Exception:
                self._restore(snap)
                raise
        self.time = t_end
        for e in events:
            snap = self._snapshot()
            try:
                self._deliver(_as_event(e))
            except Exception:  # all or nothing: the machine stays as it was before this event
                self._restore(snap)
                raise
        return out + self._flush()

    def _snapshot(self) -> tuple:
        return (self.time, self.state, self.entered_at, list(self._timers), dict(self.variables),
                dict(self._occupancy), dict(self.event_counts), dict(self.transition_counts),
                dict(self.declined_counts), len(self.trace), len(self._out),
                self.rng.bit_generator.state)

    def _restore(self, snap: tuple) -> None:
        (self.time, self.state, self.entered_at, timers, variables, occ, ev, tr, dec, n_trace, n_out,
         rng_state) = snap
        self._timers = timers
        self.variables = variables
        self._occupancy = defaultdict(float, occ)
        self.event_counts = defaultdict(int, ev)
        self.transition_counts = defaultdict(int, tr)
        self.declined_counts = defaultdict(int, dec)
        del self.trace[n_trace:]
        del self._out[n_out:]
        self.rng.bit_generator.state = rng_state

    def dispatch(self, event: EventLike) -> list[Output]:
        """Deliver one event now, without advancing time."""
        return self.tick(0.0, [event])

    # ------------------------------------------------------------------ internals
    def _flush(self) -> list[Output]:
        out, self._out = self._out, []
        return out

    def _scope(self, ctx: Mapping[str, Any] | None) -> Scope:
        return Scope(self.params, self._sets, self._maps, dict(ctx) if ctx else None, self.variables, self.rng)

    def _value(self, v: Any, ctx, where: str) -> Any:
        if isinstance(v, Expr):
            try:
                return v.evaluate(self._scope(ctx))
            except ExprError as exc:
                raise BehaviourError(f"{self.machine.source}: {where}: {exc}") from None
        return v

    def _deliver(self, ev: Event) -> None:
        spec = self.machine.events.get(ev.name)
        if spec is None:
            if self.strict_events:
                raise ValueError(
                    f"{self.machine.source}: unknown event {ev.name!r} (declared: "
                    f"{', '.join(self.machine.events)})"
                )
            return
        payload = dict(ev.payload)
        for k, typ in spec.fields.items():
            if k not in payload:
                continue
            if typ == "direction":
                try:
                    payload[k] = parse_direction(payload[k])
                except ValueError as exc:
                    raise ValueError(f"{self.machine.source}: event {ev.name!r} field {k!r}: {exc}") from None
            elif isinstance(typ, list) and self.strict_events and payload[k] not in typ:
                raise ValueError(
                    f"{self.machine.source}: event {ev.name!r} field {k!r}: {payload[k]!r} is not one of {typ}"
                )
        ctx = {"name": ev.name, **payload}
        self.event_counts[(self.state, ev.name)] += 1
        for tr in self.machine.states[self.state].transitions:
            if tr.trigger == "event" and tr.event == ev.name and self._accept(tr, ctx, 0):
                self._take(tr, ctx, 0)
                return

    def _accept(self, tr: Transition, ctx, depth: int) -> bool:
        if tr.guard is not None and not self._value(tr.guard, ctx, f"{tr.where}.guard"):
            return False
        p = float(self._value(tr.probability, ctx, f"{tr.where}.probability"))
        if not 0.0 <= p <= 1.0:
            raise BehaviourError(f"{self.machine.source}: {tr.where}.probability: {p:g} outside [0, 1]")
        if p >= 1.0:
            return True
        ok = p > 0.0 and float(self.rng.random()) < p
        if not ok:
            self.declined_counts[tr.key] += 1
            if self.keep_trace:
                self.trace.append(
                    TraceEntry(self.time, tr.source, tr.target, tr.trigger, tr.event, tr.key, tr.label, taken=False)
                )
        return ok

    def _run_actions(self, actions: tuple[Action, ...], ctx, state: str, where: str) -> None:
        for i, a in enumerate(actions):
            w = f"{where}[{i}]"
            if a.kind == "set":
                for k, v in a.fields.items():
                    self.variables[k] = self._value(v, ctx, f"{w}.set.{k}")
            else:
                data = {k: self._value(v, ctx, f"{w}.{k}") for k, v in a.fields.items()}
                self._out.append(Expression(self.time, state, data))

    def _take(self, tr: Transition, ctx, depth: int) -> None:
        src = self.machine.states[tr.source]
        self._run_actions(src.on_exit, ctx, src.name, f"states.{src.name}.on_exit")
        self._run_actions(tr.actions, ctx, src.name, f"{tr.where}.actions")
        self._occupancy[src.name] += self.time - self.entered_at
        self.transition_counts[tr.key] += 1
        self._enter(tr.source, tr.target, tr.trigger, tr, ctx, ctx, depth)

    def _enter(self, source, target, trigger, tr: Transition | None, event_ctx, ctx, depth: int = 0) -> None:
        if depth > _MAX_CHAIN:
            raise BehaviourError(
                f"{self.machine.source}: more than {_MAX_CHAIN} immediate transitions in a row "
                f"(last into {target!r}); an `always` loop never settles"
            )
        entry = TraceEntry(
            self.time, source, target, trigger,
            event_ctx.get("name") if (event_ctx and trigger == "event") else None,
            tr.key if tr else None, tr.label if tr else "Start",
        )
        if self.keep_trace:
            self.trace.append(entry)
        self._out.append(entry)
        self.state = target
        self.entered_at = self.time
        self._timers = []
        st = self.machine.states[target]
        self._run_actions(st.on_enter, ctx, target, f"states.{target}.on_enter")
        for t in st.transitions:
            if t.trigger == "always" and self._accept(t, ctx, depth):
                self._take(t, ctx, depth + 1)
                return
        for order, t in enumerate(st.transitions):
            if t.trigger == "timer":
                self._timers.append((self.time + self._delay(t), order, t))

    def _delay(self, tr: Transition) -> float:
        tm = tr.timer
        assert tm is not None
        w = f"{tr.where}.timer"
        if tm.kind == "exponential":
            rate = float(self._value(tm.rate, None, w))
            if rate < 0:
                raise BehaviourError(f"{self.machine.source}: {w}: negative rate {rate:g}")
            r = float(self.rng.random())
            return math.inf if rate == 0 else -math.log1p(-r) / rate  # eq. 5.9
        if tm.kind == "uniform":
            lo = float(self._value(tm.low, None, w))
            hi = float(self._value(tm.high, None, w))
            return lo + (hi - lo) * float(self.rng.random())
        return float(self._value(tm.low, None, w))
